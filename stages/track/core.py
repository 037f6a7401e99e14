"""The track stage's core: frames, masks and Θ_fit in; the walker's own posture Θ_D(k) out (§VI).

Pure: numpy and OpenCV; no pxr, no printing. The USD edge (stages.track.usd) reads the
composed stage into `TrackInputs` and writes the result back.

Per frame k, in order (the paper tracks frame to frame from the anchor A_1 on):
1. Initial posture: Θ_fit(k) (the layer below) plus the previous frame's deviation from
   Θ_fit, and the previous torso-centre correction (a walker's own style persists).
2. Image measurements on a crop around the walker: the grey frame blurred per level (coarse
   to fine) with gradients; the walker mask's signed distance and its contour points.
3. Chain by chain — head+torso (with the torso centre u, v), then the front arm and front leg
   together, then the back arm and back leg — Gauss-Newton (solver) on
   - brightness constancy (eqs. 21–26): each visible interior point's grey value against its
     template, the value it had when last seen (templates refresh wherever a point is visible,
     so a back limb keeps the appearance from its last unoccluded frame), with the Jacobian
     ∇I · ∂x/∂θ of the planar manipulators under the camera (manipulator, eqs. 13–16);
   - the silhouette (not in the paper; brightness alone drifts, and uniform clothing gives it
     nothing to hold on to): model outline points on the union silhouette's boundary pulled to
     the mask's zero level set by its signed distance, and mask-contour points pulled to the
     nearest model outline point along its normal (a two-way chamfer, so a limb the model
     misses pulls the model out, and a model limb outside the mask is pulled in);
   - priors: θ towards Θ_fit(k) (σ per joint), the deviation from Θ_fit towards the previous
     frame's, the torso-centre correction towards 0 and towards the previous frame's;
   robust IRLS weights (Huber or Tukey), bounded steps, joint limits. `outer_passes` repeats
   the chain order so the torso sees the limbs' final pose.
4. Templates of the visible interior points are refreshed from the final pose; the model
   silhouette is rasterised (closed form, parts.part_signed_distance) for the frame's IoU with
   the mask and the outline's RMS distance to it (the per-frame residual).
After the pass, anchors and complement anchors are refined by the AR(1) prediction and SSD
search of eq. 10 (anchors).

Frames without a usable mask are not measured: they carry Θ_fit plus the last deviation.

numpy, not torch (DESIGN §2 names torch for recognize/track): a frame holds a few thousand
sample points and the chain solves are sequential (front limbs before back limbs, frame after
frame), so the work is many small array operations, where torch's per-call overhead on a CPU
costs more than the arithmetic. Everything is vectorised over points; no per-pixel loops.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial import cKDTree

from schemas.body import Body
from stages.track.anchors import search_anchors, silhouette_patch
from stages.track.config import TrackConfig
from stages.track.images import FrameMaps, crop_box, frame_maps, mask_box, sample
from stages.track.manipulator import N_PARAMS, image_points, planar_chain, plane_from_image, project
from stages.track.parts import (
    CHAIN_NAMES,
    PART_CHAIN,
    PartSamples,
    PartShape,
    chain_lateral_offsets,
    interior_samples,
    outline_samples,
    part_shape,
    part_signed_distance,
)
from stages.track.solver import NormalEquations, bounded_update, robust_scale, robust_weights

CHAIN_INDEX = {name: i for i, name in enumerate(CHAIN_NAMES)}


@dataclass(frozen=True)
class TrackInputs:
    """What tracking needs from the composed stage, on the processing raster.

    Attributes:
        homographies: (N, 5, 3, 3) per frame, each chain plane's (u, v, 1) → pixels
            (manipulator.chain_homographies; chain order parts.CHAIN_NAMES).
        theta_fit: (N, 12) radians, the posture of the layer below (Θ_fit).
        usable: (N,) bool frames that may be measured (walker seen).
        near_side: +1 when the walker's right side faces the camera, −1 the left.
        body: the walker's dimensions.
        image_size: (w, h) processing raster.
        period_frames: gait period (frames), 0 when unknown.
        anchors, complement_anchors: the layer below's anchor frames.
    """

    homographies: np.ndarray
    theta_fit: np.ndarray
    usable: np.ndarray
    near_side: int
    body: Body
    image_size: tuple[int, int]
    period_frames: float = 0.0
    anchors: tuple[int, ...] = ()
    complement_anchors: tuple[int, ...] = ()

    @property
    def frame_count(self) -> int:
        return len(self.theta_fit)


@dataclass(frozen=True)
class TrackResult:
    """What tracking measured.

    Attributes:
        theta: (N, 12) radians, the refined posture Θ_D(k).
        root_offset: (N, 2) metres, torso-centre correction (forward, up) in the walker's plane.
        tracked: (N,) bool, frames measured (the rest carry the prior plus the last deviation).
        residual_px: (N,) RMS distance of the model's silhouette outline to the mask contour,
            pixels (NaN where not tracked).
        iou: (N,) model silhouette vs mask IoU (NaN where not tracked).
        iou_initial: (N,) the same for Θ_fit on the uncorrected root track.
        brightness_rms: (N,) RMS brightness-constancy residual (grey, 0..1) of the visible
            interior points at the final pose (NaN where none).
        anchors, complement_anchors: refined anchor frames.
        notes: remarks for run.json.
    """

    theta: np.ndarray
    root_offset: np.ndarray
    tracked: np.ndarray
    residual_px: np.ndarray
    iou: np.ndarray
    iou_initial: np.ndarray
    brightness_rms: np.ndarray
    anchors: list[int]
    complement_anchors: list[int]
    notes: tuple[str, ...] = field(default=())


# ---------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class TrackModel:
    """Per-shot constants: the body, its sample points, chain stages, priors and limits."""

    body: Body
    shape: PartShape
    interior: PartSamples
    outline: PartSamples
    part_rank: np.ndarray  # (12,) nearness to the camera (larger is nearer)
    stages: tuple[np.ndarray, ...]  # active parameter masks (14,) per chain stage
    stage_chains: tuple[tuple[int, ...], ...]
    lower: np.ndarray
    upper: np.ndarray
    prior_sigma: np.ndarray  # (14,) u, v then joints
    step_limit: np.ndarray
    px_per_m: float


def _chain_params(chain: int) -> np.ndarray:
    act = np.zeros(N_PARAMS, dtype=bool)
    act[2 + np.flatnonzero(PART_CHAIN == chain)] = True
    if chain == CHAIN_INDEX["head_torso"]:
        act[:2] = True
    return act


def build_model(body: Body, near_side: int, px_per_m: float, cfg: TrackConfig) -> TrackModel:
    """The per-shot tracking model for a walker seen at `px_per_m` pixels per metre."""
    shape = part_shape(body)
    spacing = cfg.sample_spacing_px / px_per_m
    interior = interior_samples(shape, spacing, cfg.interior_margin_px / px_per_m)
    outline = outline_samples(shape, spacing)
    z = chain_lateral_offsets(body)[PART_CHAIN] * near_side
    side = "r" if near_side > 0 else "l"
    other = "l" if side == "r" else "r"
    stage_chains = (
        (CHAIN_INDEX["head_torso"],),
        (CHAIN_INDEX[f"{side}_arm"], CHAIN_INDEX[f"{side}_leg"]),
        (CHAIN_INDEX[f"{other}_arm"], CHAIN_INDEX[f"{other}_leg"]),
    )
    stages = tuple(np.any([_chain_params(c) for c in chains], axis=0) for chains in stage_chains)
    lim = np.radians(np.asarray(cfg.joint_limits_deg, dtype=np.float64))
    lower = np.concatenate([[-np.inf, -np.inf], lim[:, 0]])
    upper = np.concatenate([[np.inf, np.inf], lim[:, 1]])
    sigma = np.concatenate([[cfg.root_sigma_m] * 2, np.radians(cfg.prior_sigma_deg)])
    step = np.concatenate([[0.05, 0.05], np.full(12, math.radians(cfg.step_limit_deg))])
    return TrackModel(body, shape, interior, outline, z, stages, stage_chains, lower, upper, sigma, step, px_per_m)


def to_local(model: TrackModel, q: np.ndarray, h_parts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(S, 12, 2) pixels x (S, 2) in every part's joint-local frame (through its chain plane)."""
    joints, phi = planar_chain(q, model.body)
    planes = plane_from_image(h_parts[[np.flatnonzero(PART_CHAIN == c)[0] for c in range(5)]], x)  # (5, S, 2)
    p = planes[PART_CHAIN]  # (12, S, 2)
    rel = p - joints[:, None, :]
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    loc = np.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], axis=-1)
    return np.moveaxis(loc, 0, 1)


def signed_distance_px(model: TrackModel, q: np.ndarray, h_parts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(S, 12) signed distance of pixels x to every part's outline, pixels (negative inside)."""
    return part_signed_distance(model.shape, to_local(model, q, h_parts, x)) * model.px_per_m


def rasterise(model: TrackModel, q: np.ndarray, h_parts: np.ndarray, box: tuple[int, int, int, int],
              supersample: int = 4) -> np.ndarray:
    """(h, w) bool model silhouette over the crop `box`: pixels at least half covered.

    Every part's projected outline polygon (the outline samples run round each part in order)
    is scan-converted with sub-pixel vertices on a `supersample`× finer grid and area-averaged.
    """
    x0, y0, x1, y1 = box
    x, _ = image_points(q, model.body, model.outline.points, model.outline.part, h_parts, jacobian=False)
    ss = int(supersample)
    fine = np.zeros(((y1 - y0) * ss, (x1 - x0) * ss), np.uint8)
    shift = 4
    # walkcap pixel → fine cv2 grid (centres at integers), crop origin removed.
    poly = np.rint(((x - np.array([x0, y0])) * ss - 0.5) * (1 << shift)).astype(np.int32)
    for j in range(12):  # one call per part: a multi-polygon call fills overlaps even-odd
        cv2.fillPoly(fine, [poly[model.outline.part == j]], 255, lineType=cv2.LINE_8, shift=shift)
    cover = cv2.resize(fine, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    return cover >= 128


def part_homographies(h_chains: np.ndarray) -> np.ndarray:
    """(12, 3, 3) each part's chain-plane homography from the (5, 3, 3) chain ones."""
    return h_chains[PART_CHAIN]


# ---------------------------------------------------------------------------- one frame


@dataclass
class Templates:
    """Per interior point and level, its grey value when last seen (and whether it has one)."""

    value: np.ndarray  # (L, S)
    valid: np.ndarray  # (S,)


def _visibility(model: TrackModel, q: np.ndarray, h_parts: np.ndarray, x_int: np.ndarray, x_out: np.ndarray,
                margin_px: float) -> tuple[np.ndarray, np.ndarray]:
    """(visible interior points (S_i,), outline points on the union silhouette (S_o,))."""
    sd_i = signed_distance_px(model, q, h_parts, x_int)
    nearer = model.part_rank[None, :] > model.part_rank[model.interior.part][:, None] + 1e-9
    vis = ~np.any(nearer & (sd_i < margin_px), axis=1)
    return vis, _silhouette_boundary(model, q, h_parts, x_out)


def _silhouette_boundary(model: TrackModel, q: np.ndarray, h_parts: np.ndarray, x_out: np.ndarray) -> np.ndarray:
    """(S_o,) outline points on the union silhouette: inside no other part."""
    sd_o = signed_distance_px(model, q, h_parts, x_out)
    sd_o[np.arange(len(x_out)), model.outline.part] = np.inf
    return ~np.any(sd_o < -0.25, axis=1)


def _image_normals(model: TrackModel, q: np.ndarray, h_parts: np.ndarray, x_out: np.ndarray) -> np.ndarray:
    eps = 1e-3
    x_eps, _ = image_points(q, model.body, model.outline.points + eps * model.outline.normal, model.outline.part,
                            h_parts, jacobian=False)
    n = x_eps - x_out
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def track_frame(
    model: TrackModel,
    q0: np.ndarray,
    mu: np.ndarray,
    prev_dev: np.ndarray | None,
    prev_root: np.ndarray | None,
    maps: FrameMaps,
    h_parts: np.ndarray,
    templates: Templates | None,
    cfg: TrackConfig,
) -> np.ndarray:
    """Refine q (14,) for one frame (all chain stages, coarse to fine). Pure; returns new q."""
    q = np.array(q0, dtype=np.float64)
    sigma_s = cfg.silhouette_scale_px
    w_sil = math.sqrt(cfg.silhouette_weight)
    w_int = math.sqrt(cfg.brightness_weight)
    smooth = math.radians(cfg.smooth_sigma_deg)
    part_i, part_o = model.interior.part, model.outline.part
    chain_i, chain_o = PART_CHAIN[part_i], PART_CHAIN[part_o]
    use_int = templates is not None and templates.valid.any() and cfg.brightness_weight > 0
    use_sil = maps.sdf is not None and cfg.silhouette_weight > 0
    for level in reversed(range(cfg.levels)):
        inten = maps.intensity[level]
        sigma_i = None
        for _ in range(cfg.outer_passes):
            # Visibility (which interior points are hidden, which outline points are on the union
            # silhouette) changes slowly with the pose: once per pass over the chains.
            x_out, _ = image_points(q, model.body, model.outline.points, part_o, h_parts, jacobian=False)
            x_int0, _ = image_points(q, model.body, model.interior.points, part_i, h_parts, jacobian=False)
            vis, boundary = _visibility(model, q, h_parts, x_int0, x_out, cfg.occlusion_margin_px)
            cand = np.flatnonzero(boundary)
            pairing = use_sil and len(maps.contour) > 0 and len(cand) > 0
            for n_stage, (active, chains) in enumerate(zip(model.stages, model.stage_chains)):
                idx = np.flatnonzero(active)
                sel_i = np.isin(chain_i, chains)
                sel_o_chain = np.isin(chain_o, chains)
                if n_stage:  # the union silhouette after the previous chains moved
                    x_out, _ = image_points(q, model.body, model.outline.points, part_o, h_parts, jacobian=False)
                    x_int0, _ = image_points(q, model.body, model.interior.points, part_i, h_parts, jacobian=False)
                    vis, boundary = _visibility(model, q, h_parts, x_int0, x_out, cfg.occlusion_margin_px)
                    cand = np.flatnonzero(boundary)
                    pairing = use_sil and len(maps.contour) > 0 and len(cand) > 0
                for it in range(cfg.iterations):
                    ne = NormalEquations(len(idx))
                    x_out, j_out = image_points(q, model.body, model.outline.points, part_o, h_parts)
                    normals = _image_normals(model, q, h_parts, x_out)
                    if pairing:
                        # Correspondences (mask contour → nearest silhouette outline point),
                        # renewed every iteration (ICP), point-to-line residuals.
                        dist, nn = cKDTree(x_out[cand]).query(maps.contour)
                        s_idx = cand[nn]
                        pair = (dist <= cfg.max_contour_px) & sel_o_chain[s_idx]
                    if use_int:
                        m = sel_i & vis & templates.valid
                        if m.any():
                            x_i, j_i = image_points(q, model.body, model.interior.points[m], part_i[m], h_parts)
                            v, ok = sample(inten, x_i, maps.origin)
                            r = v[0] - templates.value[level, m]
                            if sigma_i is None:
                                sigma_i = robust_scale(r[ok], 0.02)
                            r = r / sigma_i
                            jac = np.einsum("sa,saq->sq", v[1:].T, j_i)[:, idx] / sigma_i
                            wt = robust_weights(r, cfg.robust, cfg.huber_k, cfg.tukey_c) * ok
                            ne.add(w_int * jac, w_int * r, wt)
                    if use_sil:
                        m = sel_o_chain & boundary
                        if m.any():
                            v, ok = sample(maps.sdf, x_out[m], maps.origin)
                            r = v[0] / sigma_s
                            jac = np.einsum("sa,saq->sq", v[1:].T, j_out[m])[:, idx] / sigma_s
                            wt = robust_weights(r, cfg.robust, cfg.huber_k, cfg.tukey_c) * ok
                            ne.add(w_sil * jac, w_sil * r, wt)
                        if pairing and pair.any():
                            s_k = s_idx[pair]
                            nrm = normals[s_k]
                            r = np.sum(nrm * (x_out[s_k] - maps.contour[pair]), axis=1) / sigma_s
                            jac = np.einsum("sa,saq->sq", nrm, j_out[s_k])[:, idx] / sigma_s
                            wt = robust_weights(r, cfg.robust, cfg.huber_k, cfg.tukey_c)
                            ne.add(w_sil * jac, w_sil * r, wt)
                    # Priors on the active parameters (paper eq. 3: the stochastic posture model).
                    joints = idx[idx >= 2]
                    if len(joints):
                        ne.add_prior(np.searchsorted(idx, joints), q[joints] - mu[joints - 2], model.prior_sigma[joints])
                        if prev_dev is not None:
                            ne.add_prior(np.searchsorted(idx, joints), q[joints] - mu[joints - 2] - prev_dev[joints - 2],
                                         np.full(len(joints), smooth))
                    roots = idx[idx < 2]
                    if len(roots):
                        ne.add_prior(np.searchsorted(idx, roots), q[roots], model.prior_sigma[roots])
                        if prev_root is not None:
                            ne.add_prior(np.searchsorted(idx, roots), q[roots] - prev_root[roots],
                                         np.full(len(roots), cfg.root_smooth_m))
                    dq = ne.step()
                    q = bounded_update(q, dq, active, model.step_limit, model.lower, model.upper)
                    if np.max(np.abs(dq)) < 1e-4:
                        break
    return q


# ---------------------------------------------------------------------------- the shot


def _grey(frame: np.ndarray) -> np.ndarray:
    g = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY) if frame.ndim == 3 else frame
    return g.astype(np.float32) * (1.0 / 255.0)


def _touches_border(mask: np.ndarray, width: int) -> bool:
    """Whether the mask reaches within `width` pixels of the image border (walker cut off)."""
    w = int(width)
    return bool(mask[:w].any() or mask[-w:].any() or mask[:, :w].any() or mask[:, -w:].any())


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else float("nan")


def median_px_per_m(inputs: TrackInputs) -> float:
    """The walker's median image scale over the shot (pixels per metre, torso plane)."""
    h = inputs.homographies[:, 0]
    _, d = project(h, np.zeros((len(h), 2)))  # ∂x/∂P at the torso centre, (N, 2, 2)
    return float(np.median(np.sqrt(np.abs(np.linalg.det(d)))))


def track(
    frames: Iterable[np.ndarray],
    masks: Iterable[np.ndarray | None] | None,
    inputs: TrackInputs,
    cfg: TrackConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> TrackResult:
    """Track the walker's 14 DOF in `frames` (paper §VI).

    Args:
        frames: (h, w, 3) uint8 RGB (or (h, w) grey) frames on the processing raster, in order.
        masks: (h, w) bool walker masks in step with `frames` (None: no silhouette term).
        inputs: the shot's geometry and the posture below (TrackInputs).
        cfg: stage settings (default TrackConfig()).
        progress: optional callback(done, total) in frames.
    """
    cfg = cfg or TrackConfig()
    n = inputs.frame_count
    body = inputs.body
    px_per_m = median_px_per_m(inputs)
    model = build_model(body, inputs.near_side, px_per_m, cfg)
    theta = np.array(inputs.theta_fit, dtype=np.float64)
    root = np.zeros((n, 2))
    tracked = np.zeros(n, dtype=bool)
    residual = np.full(n, np.nan)
    iou = np.full(n, np.nan)
    iou0 = np.full(n, np.nan)
    bright = np.full(n, np.nan)
    patches: list[np.ndarray | None] = [None] * n
    templates: Templates | None = None
    prev_dev: np.ndarray | None = None
    prev_root: np.ndarray | None = None
    dev = np.zeros(12)
    it_m = iter(masks) if masks is not None else None
    margin = int(math.ceil(cfg.max_contour_px)) + 4
    anchor_set = set(inputs.anchors) | set(inputs.complement_anchors)
    k = 0
    for frame in frames:
        if k >= n:
            break
        mask = next(it_m, None) if it_m is not None else None
        mu = inputs.theta_fit[k]
        h_parts = part_homographies(inputs.homographies[k])
        q0 = np.concatenate([root[k - 1] if k else np.zeros(2), mu + dev])
        q0[2:] = np.clip(q0[2:], model.lower[2:], model.upper[2:])
        measurable = bool(inputs.usable[k]) and mask is not None and int(mask.sum()) >= cfg.min_mask_px
        if measurable and cfg.skip_cut_masks:
            measurable = not _touches_border(mask, 1)
        box = None
        if measurable:
            x_out, _ = image_points(q0, body, model.outline.points, model.outline.part, h_parts, jacobian=False)
            box = crop_box(x_out, mask_box(mask), inputs.image_size, margin)
            # A mask much smaller or larger than the walker it should show (a fragment, a merge
            # with another mover) would drag the chains: such frames carry the posture.
            ratio = int(mask.sum()) / max(int(rasterise(model, q0, h_parts, box).sum()), 1)
            lo, hi = cfg.mask_area_ratio
            measurable = lo <= ratio <= hi
        if mask is not None and mask.any():
            patches[k] = silhouette_patch(mask, inputs.homographies[k, 0], body.height_m, cfg.anchor_patch_px)
        if measurable:
            grey = _grey(frame)
            maps = frame_maps(grey, mask, box, cfg.levels, cfg.contour_points)
            q = track_frame(model, q0, mu, prev_dev, prev_root, maps, h_parts, templates, cfg)
            # Templates: every interior point visible at the final pose takes this frame's value.
            x_int, _ = image_points(q, body, model.interior.points, model.interior.part, h_parts, jacobian=False)
            x_fin, _ = image_points(q, body, model.outline.points, model.outline.part, h_parts, jacobian=False)
            vis, boundary = _visibility(model, q, h_parts, x_int, x_fin, cfg.occlusion_margin_px)
            values = np.stack([sample(maps.intensity[lv], x_int, maps.origin)[0][0] for lv in range(cfg.levels)])
            ok = sample(maps.intensity[0], x_int, maps.origin)[1] & vis
            if templates is None:
                templates = Templates(np.zeros((cfg.levels, len(x_int))), np.zeros(len(x_int), dtype=bool))
            else:
                both = ok & templates.valid
                if both.any():
                    bright[k] = float(np.sqrt(np.mean((values[0, both] - templates.value[0, both]) ** 2)))
            renew = ok if (cfg.template_refresh == "frame" or (cfg.template_refresh == "anchor" and k in anchor_set)) \
                else ok & ~templates.valid
            templates.value[:, renew] = values[:, renew]
            templates.valid |= renew
            mc = mask[box[1]:box[3], box[0]:box[2]]
            iou[k] = _iou(rasterise(model, q, h_parts, box), mc)
            iou0[k] = _iou(rasterise(model, np.concatenate([[0.0, 0.0], mu]), h_parts, box), mc)
            d, okd = sample(maps.sdf, x_fin[boundary], maps.origin)
            residual[k] = float(np.sqrt(np.mean(d[0, okd] ** 2))) if okd.any() else np.nan
            theta[k] = q[2:]
            root[k] = q[:2]
            dev = q[2:] - mu
            prev_dev, prev_root = dev, q[:2].copy()
            tracked[k] = True
        else:
            # Not measured: the deviation from Θ_fit fades towards the prior (a plausible walker
            # through occlusions, not the last measurement frozen).
            dev = dev * cfg.carry_decay
            theta[k] = np.clip(mu + dev, model.lower[2:], model.upper[2:])
            root[k] = root[k - 1] if k else 0.0
        k += 1
        if progress is not None:
            progress(k, n)
    if k < n:
        raise ValueError(f"the video gave {k} frames; the shot has {n}")
    notes: list[str] = []
    anchors = list(inputs.anchors)
    comps = list(inputs.complement_anchors)
    if inputs.period_frames > 0:
        if anchors:
            anchors = search_anchors(patches, anchors[0], inputs.period_frames, cfg.alpha0_frames)
        if comps:
            comps = search_anchors(patches, comps[0], inputs.period_frames, cfg.alpha0_frames)
    if not tracked.any():
        notes.append("no frame had a usable walker mask: the posture below was kept (plus nothing)")
    return TrackResult(theta, root, tracked, residual, iou, iou0, bright, anchors, comps, tuple(notes))


__all__ = [
    "TrackInputs",
    "TrackModel",
    "TrackResult",
    "build_model",
    "median_px_per_m",
    "rasterise",
    "signed_distance_px",
    "track",
    "track_frame",
]
