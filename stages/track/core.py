"""The track stage's core: frames, masks and Θ_fit in; the walker's own posture Θ_D(k) out (§VI).

Pure: numpy and OpenCV; no pxr, no printing. The USD edge (stages.track.usd) reads the
composed stage into `TrackInputs` and writes the result back.

Per frame k, in order (the paper tracks frame to frame from the anchor A_1 on):
1. Initial posture: the prior at the recognised pose, Θ_M(p(k) + δ) with the previous frame's
   local phase offset δ (Θ_fit(k) itself when δ = 0), plus the previous frame's deviation from
   it, and the previous torso-centre correction (a walker's own style persists).
2. Image measurements on a crop around the walker: the grey frame blurred per level (coarse
   to fine) with gradients; the walker mask's signed distance and its contour points.
3. Hypotheses (search): the local phase δ on a grid, then each limb chain on a grid of its
   proximal and middle joint angles, scored against the mask; the best is the starting pose,
   and Θ_M(p(k) + δ) the prior mean of step 4.
4. Chain by chain — head+torso (with the torso centre u, v), then the front arm and front leg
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
   - priors: θ towards the prior mean (σ per joint), the deviation from it towards the
     previous frame's, the torso-centre correction towards 0 and towards the previous frame's;
   robust IRLS weights (Huber or Tukey), bounded steps, joint limits, and an early stop once a
   step moves no outline point by `converge_px`. `outer_passes` repeats the chain order at the
   coarse levels so the torso sees the limbs' pose (`fine_passes` at the finest level).
5. Templates of the visible interior points are refreshed from the final pose; the model
   silhouette is rasterised (raster) for the frame's IoU with the mask and the outline's RMS
   distance to it (the per-frame residual); the parts' widths are measured against the mask
   (shape) and the running width scales updated.
After the pass, anchors and complement anchors are refined by the AR(1) prediction and SSD
search of eq. 10 (anchors).

Frames without a usable mask are not measured: they carry the prior plus the last deviation
(both fading).

numpy, not torch (DESIGN §2 names torch for recognize/track): a frame holds a few thousand
sample points and the chain solves are sequential (front limbs before back limbs, frame after
frame), so the work is many small array operations, where torch's per-call overhead on a CPU
costs more than the arithmetic. Everything is vectorised over points; no per-pixel loops.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from scipy.spatial import cKDTree

from schemas.body import Body
from schemas.gait import GaitPrior
from stages.track import kernel
from stages.track.anchors import search_anchors, silhouette_patch
from stages.track.config import TrackConfig
from stages.track.images import FrameMaps, crop_box, frame_maps, mask_box, sample
from stages.track.manipulator import (
    N_PARAMS,
    ChainPose,
    chain_pose,
    image_points,
    planar_chain,
    project,
)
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
from stages.track.raster import iou as _iou
from stages.track.raster import rasterise
from stages.track.search import limb_search, phase_search
from stages.track.shape import (
    WidthEstimator,
    flank_sides,
    scale_samples,
    scale_shape,
    width_residuals,
)
from stages.track.solver import (
    NormalEquations,
    bounded_update,
    robust_scale,
    robust_weights,
)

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
        pose: (N,) the layer below's gait pose p(k) in cycles, or None; with `prior`, when
            Θ_fit(k) = Θ_M(p(k)) (recognize's layer), the local phase search is possible.
        prior: the deterministic gait model Θ_M(p), or None.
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
    pose: np.ndarray | None = None
    prior: GaitPrior | None = None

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
        iou_initial: (N,) the same for Θ_fit on the uncorrected root track, unscaled widths.
        brightness_rms: (N,) RMS brightness-constancy residual (grey, 0..1) of the visible
            interior points at the final pose (NaN where none).
        anchors, complement_anchors: refined anchor frames.
        width_scales: (12,) each part's in-plane width over the body model's (shape).
        phase_offset: (N,) the local phase offset δ(k) of the prior mean, cycles.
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
    width_scales: np.ndarray = field(default_factory=lambda: np.ones(12))
    phase_offset: np.ndarray | None = None
    notes: tuple[str, ...] = field(default=())


# ---------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class TrackModel:
    """Per-shot constants: the body, its sample points, chain stages, priors and limits.

    `shape`, `interior`, `outline` and `search_points` are at the current width scales
    (`with_widths`); the `base_*` ones are the body model's.
    """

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
    search_points: PartSamples
    base_shape: PartShape
    base_interior: PartSamples
    base_outline: PartSamples
    base_search: PartSamples
    flank: np.ndarray  # (S_o,) outline point on a part's flank (shape.flank_sides)
    side: np.ndarray  # (S_o,) ±1 its side of the axis
    widths: np.ndarray  # (12,) the current width scales

    def with_widths(self, scales: np.ndarray) -> TrackModel:
        """This model with the parts' in-plane widths at `scales` (12,) of the body model's."""
        s = np.asarray(scales, dtype=np.float64)
        return replace(
            self,
            shape=scale_shape(self.base_shape, s),
            interior=scale_samples(self.base_interior, self.base_shape, s),
            outline=scale_samples(self.base_outline, self.base_shape, s),
            search_points=scale_samples(self.base_search, self.base_shape, s),
            widths=s.copy(),
        )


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
    search_pts = interior_samples(shape, cfg.search_spacing_px / px_per_m, 0.0)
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
    flank, side_sign = flank_sides(shape, outline)
    return TrackModel(body, shape, interior, outline, z, stages, stage_chains, lower, upper, sigma, step, px_per_m,
                      search_pts, shape, interior, outline, search_pts, flank, side_sign, np.ones(12))


def to_local(model: TrackModel, q: np.ndarray, h_parts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(S, 12, 2) pixels x (S, 2) in every part's joint-local frame (through its chain plane)."""
    joints, phi = planar_chain(q, model.body)
    return np.stack([_part_local(np.linalg.inv(h_parts[j]), joints[j], phi[j], x) for j in range(12)], axis=1)


def _part_local(h_inv: np.ndarray, joint: np.ndarray, phi: float, x: np.ndarray) -> np.ndarray:
    """(S, 2) pixels x (S, 2) in one part's joint-local frame (plane through h_inv, then rotated)."""
    ph = x @ h_inv[:, :2].T + h_inv[:, 2]
    p = ph[:, :2] / ph[:, 2:3] - joint
    c, s = math.cos(phi), math.sin(phi)
    return np.stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]], axis=1)


def signed_distance_px(model: TrackModel, q: np.ndarray, h_parts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(S, 12) signed distance of pixels x to every part's outline, pixels (negative inside)."""
    return part_signed_distance(model.shape, to_local(model, q, h_parts, x)) * model.px_per_m


def part_homographies(h_chains: np.ndarray) -> np.ndarray:
    """(12, 3, 3) each part's chain-plane homography from the (5, 3, 3) chain ones."""
    return h_chains[PART_CHAIN]


def frame_px_per_m(h_torso: np.ndarray) -> float:
    """The image scale at the torso centre of one frame (pixels per metre of the torso plane)."""
    _, d = project(h_torso[None], np.zeros((1, 2)))
    return float(np.sqrt(abs(np.linalg.det(d[0]))))


# ---------------------------------------------------------------------------- one frame


@dataclass
class Templates:
    """Per interior point and level, its grey value when last seen (and whether it has one)."""

    value: np.ndarray  # (L, S)
    valid: np.ndarray  # (S,)


def _visibility(model: TrackModel, q: np.ndarray, h_parts: np.ndarray, x_int: np.ndarray, x_out: np.ndarray,
                margin_px: float) -> tuple[np.ndarray, np.ndarray]:
    """(visible interior points (S_i,), outline points on the union silhouette (S_o,)).

    An interior point is hidden when it lies within `margin_px` of (or inside) a nearer part;
    an outline point is off the union boundary when it lies more than ¼ px inside another part.
    A point is tested only against the parts whose image bounding box (plus a margin that covers
    the distance's metre-to-pixel conversion at any zoom) holds it: the same answer as testing
    every point against every part, for a fraction of the work. All (point, part) pairs go
    through one vectorised signed-distance evaluation (kernel.visibility).
    """
    return _FrameGeometry(model, h_parts).visibility(chain_pose(q, model.body), x_int.T, x_out.T, margin_px)


class _FrameGeometry:
    """One frame's constants for the point kernels: the model's point sets under this frame's
    homographies, their inverses, and the visibility's tables."""

    def __init__(self, model: TrackModel, h_parts: np.ndarray):
        h_t = kernel.transposed_homographies(h_parts)
        self.h_inv_t = kernel.transposed_homographies(np.linalg.inv(h_parts))
        self.outline = kernel.PointSet.of(model.outline.points, model.outline.part, h_t, model.outline.normal)
        self.interior = kernel.PointSet.of(model.interior.points, model.interior.part, h_t)
        self.table = kernel.shape_table(model.shape)
        self.px_per_m = model.px_per_m
        part_i, part_o = model.interior.part, model.outline.part
        # Outline points run part by part (parts.outline_samples): each part's box in one reduction.
        self.starts = np.searchsorted(part_o, np.arange(12))
        self.nearer = model.part_rank[None, :] > model.part_rank[part_i][:, None] + 1e-9  # (S_i, 12)
        self.other = part_o[:, None] != np.arange(12)[None, :]
        # Per chain stage: the interior and outline points of its chains (indices and point sets).
        self.stage_points = []
        for chains in model.stage_chains:
            in_chain = np.isin(PART_CHAIN, chains)
            sel_i, act_o = np.flatnonzero(in_chain[part_i]), np.flatnonzero(in_chain[part_o])
            self.stage_points.append((sel_i, self.interior.subset(sel_i), self.nearer[sel_i],
                                      act_o, self.outline.subset(act_o)))

    def visibility(self, pose: ChainPose, x_int: np.ndarray, x_out: np.ndarray, margin_px: float,
                   nearer: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """kernel.visibility of interior points x_int (all, or those whose rows of `nearer` are given)."""
        return kernel.visibility(pose, self.h_inv_t, self.table, self.px_per_m, x_int, x_out, self.starts,
                                 self.nearer if nearer is None else nearer, self.other, margin_px)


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
    after_torso: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """Refine q (14,) for one frame (all chain stages, coarse to fine). Pure; returns new q.

    `mu` (12,) is the prior mean of the joint angles; `prev_dev` the previous frame's deviation
    from its prior mean, `prev_root` its torso-centre correction (None: no temporal prior).
    `after_torso(q) -> q`, when given, runs once after the first head+torso solve (coarsest
    level, first pass): the limb search, once the torso and root sit where the mask is.

    The work is thousands of small array operations (a few thousand points, 14 parameters), so
    what does not change within a loop is taken out of it (the chain pose once per q, the
    frame's per-point homographies once, each chain stage's point subsets once per stage, only
    the active parameters' Jacobian columns), and the points are rows of arrays (kernel).
    """
    q = np.array(q0, dtype=np.float64)
    body = model.body
    sigma_s = cfg.silhouette_scale_px
    w_sil = math.sqrt(cfg.silhouette_weight)
    w_int = math.sqrt(cfg.brightness_weight)
    smooth = math.radians(cfg.smooth_sigma_deg)
    part_o = model.outline.part
    geo = _FrameGeometry(model, h_parts)
    use_int = templates is not None and templates.valid.any() and cfg.brightness_weight > 0
    use_sil = maps.sdf is not None and cfg.silhouette_weight > 0
    has_contour = use_sil and len(maps.contour) > 0
    for level in reversed(range(cfg.levels)):
        inten = maps.intensity[level]
        sigma_i = None
        for _ in range(cfg.outer_passes if level else cfg.fine_passes):
            for active, (sel_i, i_stage, nearer, act_o, o_act) in zip(model.stages, geo.stage_points):
                # Visibility (which interior points are hidden, which outline points are on the
                # union silhouette) changes slowly with the pose: once per chain stage, after the
                # previous chains moved. Only this stage's interior points are tested (the
                # brightness rows are theirs); every outline point is (the contour pairs with
                # any point of the union silhouette).
                pose = chain_pose(q, body)
                x_out, _ = kernel.project(geo.outline.h, kernel.plane(pose, geo.outline), derivative=False)
                x_int0, tested = np.zeros((2, 0)), nearer[:0]
                if use_int:
                    x_int0, _ = kernel.project(i_stage.h, kernel.plane(pose, i_stage), derivative=False)
                    tested = nearer
                vis, boundary = geo.visibility(pose, x_int0, x_out, cfg.occlusion_margin_px, tested)
                cand = np.flatnonzero(boundary)
                pairing = has_contour and len(cand) > 0
                idx = np.flatnonzero(active)
                cols = kernel.Columns.of(idx)
                # act_o: the outline points that move
                pos_o = np.full(len(part_o), -1)
                pos_o[act_o] = np.arange(len(act_o))
                on_bnd = np.flatnonzero(boundary[act_o])
                anc_o = cols.ancestors(o_act.part)
                if use_int:
                    seen = np.flatnonzero(vis & templates.valid[sel_i])
                    m_int = sel_i[seen]
                    i_act = i_stage.subset(seen)
                    anc_i = cols.ancestors(i_act.part)
                    tmpl = templates.value[level, m_int]
                moves_all = bool(active[2])  # the torso angle (and the root) carry every chain
                if pairing and not moves_all:
                    # Only this stage's chains move: the other boundary points' distances to the
                    # contour are measured once per contour point (when it first comes within
                    # reach of the moving ones; NaN until then), and each iteration needs a tree
                    # of the moving ones only (a contour point pairs when its nearest moving point
                    # is nearer than every other, and within reach).
                    moving = pos_o[cand] >= 0
                    cand_m, cand_f = cand[moving], cand[~moving]
                    d_fixed = np.full(len(maps.contour), np.inf if len(cand_f) == 0 else np.nan)
                    tree_f = cKDTree(x_out[:, cand_f].T) if len(cand_f) else None
                joints_p = idx[idx >= 2]
                roots_p = idx[idx < 2]
                x_prev = None
                for _ in range(cfg.iterations):
                    ne = NormalEquations(len(idx))
                    pose = chain_pose(q, body)
                    if moves_all:
                        # Every outline point moves: project them all once, the active ones are a subset.
                        p_all = kernel.plane(pose, geo.outline)
                        x_out, d_all = kernel.project(geo.outline.h, p_all)
                        p_act, x_act, d_act = p_all[:, act_o], x_out[:, act_o], d_all[:, :, act_o]
                    else:
                        p_act = kernel.plane(pose, o_act)
                        x_act, d_act = kernel.project(o_act.h, p_act)
                        x_out[:, act_o] = x_act
                    # Converged: the last step moved none of these chains' outline points by
                    # more than converge_px (the torso's steps, and most steps at the fine
                    # level, shrink to a fraction of a pixel within one or two iterations).
                    if x_prev is not None and np.max(np.abs(x_act - x_prev)) < cfg.converge_px:
                        break
                    x_prev = x_act
                    j_act = kernel.jacobian(p_act, d_act, pose, cols, anc_o)
                    if pairing:
                        # Correspondences (mask contour → nearest silhouette outline point),
                        # renewed every iteration (ICP), point-to-line residuals. The other
                        # chains' outline points move only when the torso does (they hang on it).
                        if moves_all:
                            dist, nn = cKDTree(x_out[:, cand].T).query(maps.contour)
                            s_idx = cand[nn]
                            pair = (dist <= cfg.max_contour_px) & (pos_o[s_idx] >= 0)
                        elif len(cand_m):
                            # Only contour points within reach of the moving points' bounding box
                            # can pair with them: the others are not queried (the same pairs).
                            x_m = x_out[:, cand_m]
                            lo = x_m.min(axis=1) - cfg.max_contour_px
                            hi = x_m.max(axis=1) + cfg.max_contour_px
                            near = np.flatnonzero((maps.contour[:, 0] >= lo[0]) & (maps.contour[:, 0] <= hi[0])
                                                  & (maps.contour[:, 1] >= lo[1]) & (maps.contour[:, 1] <= hi[1]))
                            pair = np.zeros(len(maps.contour), dtype=bool)
                            s_idx = np.zeros(len(maps.contour), dtype=np.int64)
                            if len(near):
                                need = near[np.isnan(d_fixed[near])]
                                if len(need):
                                    d_fixed[need] = tree_f.query(maps.contour[need], distance_upper_bound=cfg.max_contour_px)[0]
                                dist, nn = cKDTree(x_m.T).query(maps.contour[near], distance_upper_bound=cfg.max_contour_px)
                                ok = (dist <= cfg.max_contour_px) & (dist < d_fixed[near])
                                pair[near[ok]] = True
                                s_idx[near[ok]] = cand_m[nn[ok]]
                        else:
                            pair = np.zeros(len(maps.contour), dtype=bool)
                    if use_int and len(m_int):
                        p_i = kernel.plane(pose, i_act)
                        x_i, d_i = kernel.project(i_act.h, p_i)
                        j_i = kernel.jacobian(p_i, d_i, pose, cols, anc_i)
                        v, ok = sample(inten, x_i.T, maps.origin)
                        r = v[0] - tmpl
                        if sigma_i is None:
                            sigma_i = robust_scale(r[ok], 0.02)
                        r = r / sigma_i
                        jac = kernel.rows(v[1:], j_i) / sigma_i
                        wt = robust_weights(r, cfg.robust, cfg.huber_k, cfg.tukey_c) * ok
                        ne.add(w_int * jac, w_int * r, wt)
                    if use_sil:
                        if len(on_bnd):
                            v, ok = sample(maps.sdf, x_act.take(on_bnd, axis=1).T, maps.origin)
                            r = v[0] / sigma_s
                            jac = kernel.rows(v[1:], j_act.take(on_bnd, axis=2)) / sigma_s
                            wt = robust_weights(r, cfg.robust, cfg.huber_k, cfg.tukey_c) * ok
                            ne.add(w_sil * jac, w_sil * r, wt)
                        if pairing and pair.any():
                            s_k = pos_o[s_idx[pair]]
                            nrm = kernel.normals(pose, o_act.subset(s_k), d_act.take(s_k, axis=2))
                            tgt = maps.contour[pair]
                            r = (nrm[0] * (x_act[0, s_k] - tgt[:, 0]) + nrm[1] * (x_act[1, s_k] - tgt[:, 1])) / sigma_s
                            jac = kernel.rows(nrm, j_act.take(s_k, axis=2)) / sigma_s
                            wt = robust_weights(r, cfg.robust, cfg.huber_k, cfg.tukey_c)
                            ne.add(w_sil * jac, w_sil * r, wt)
                    # Priors on the active parameters (paper eq. 3: the stochastic posture model).
                    if len(joints_p):
                        at = np.searchsorted(idx, joints_p)
                        ne.add_prior(at, q[joints_p] - mu[joints_p - 2], model.prior_sigma[joints_p])
                        if prev_dev is not None:
                            ne.add_prior(at, q[joints_p] - mu[joints_p - 2] - prev_dev[joints_p - 2],
                                         np.full(len(joints_p), smooth))
                    if len(roots_p):
                        at = np.searchsorted(idx, roots_p)
                        ne.add_prior(at, q[roots_p], model.prior_sigma[roots_p])
                        if prev_root is not None:
                            ne.add_prior(at, q[roots_p] - prev_root[roots_p], np.full(len(roots_p), cfg.root_smooth_m))
                    dq = ne.step()
                    q = bounded_update(q, dq, active, model.step_limit, model.lower, model.upper)
                if after_torso is not None:
                    q = after_torso(q)
                    after_torso = None
    return q


# ---------------------------------------------------------------------------- the shot


def _grey(frame: np.ndarray) -> np.ndarray:
    g = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY) if frame.ndim == 3 else frame
    return g.astype(np.float32) * (1.0 / 255.0)


def _touches_border(mask: np.ndarray, width: int) -> bool:
    """Whether the mask reaches within `width` pixels of the image border (walker cut off)."""
    w = int(width)
    return bool(mask[:w].any() or mask[-w:].any() or mask[:, :w].any() or mask[:, -w:].any())


def median_px_per_m(inputs: TrackInputs) -> float:
    """The walker's median image scale over the shot (pixels per metre, torso plane)."""
    h = inputs.homographies[:, 0]
    _, d = project(h, np.zeros((len(h), 2)))  # ∂x/∂P at the torso centre, (N, 2, 2)
    return float(np.median(np.sqrt(np.abs(np.linalg.det(d)))))


def _phase_grid(cfg: TrackConfig) -> np.ndarray:
    n = round(cfg.phase_search_range / cfg.phase_search_step)
    return np.arange(-n, n + 1) * cfg.phase_search_step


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
    base = build_model(body, inputs.near_side, px_per_m, cfg)
    model = base
    widths = WidthEstimator(base.base_shape.radius.mean(axis=1), cfg.width_limits, cfg.width_frames,
                            cfg.width_min_frames)
    phased = cfg.search_phase and inputs.pose is not None and inputs.prior is not None
    deltas = _phase_grid(cfg)
    theta = np.array(inputs.theta_fit, dtype=np.float64)
    root = np.zeros((n, 2))
    phase = np.zeros(n)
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
    delta = 0.0
    it_m = iter(masks) if masks is not None else None
    margin = math.ceil(cfg.max_contour_px) + 4
    anchor_set = set(inputs.anchors) | set(inputs.complement_anchors)
    k = 0
    for frame in frames:
        if k >= n:
            break
        mask = next(it_m, None) if it_m is not None else None
        fit = inputs.theta_fit[k]
        mu = inputs.prior.theta(np.array(inputs.pose[k] + delta)) if phased and delta else fit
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
            mc = mask[box[1]:box[3], box[0]:box[2]]
            if phased:
                pen = cfg.phase_weight * ((deltas / cfg.phase_sigma) ** 2 + ((deltas - delta) / cfg.phase_smooth_sigma) ** 2)
                thetas = inputs.prior.theta(inputs.pose[k] + deltas)
                best = phase_search(model, q0, dev, thetas, pen, mc, box, h_parts)
                delta, mu = float(deltas[best]), thetas[best]
                q0[2:] = np.clip(mu + dev, model.lower[2:], model.upper[2:])
            grey = _grey(frame)
            maps = frame_maps(grey, mask, box, cfg.levels, cfg.contour_points)
            search = None
            if cfg.search_limbs:
                # Before the refinement (a limb lost inside the torso) and again once the torso
                # and root have been fitted (at the shot's start the recognised pose can be far
                # off, and limbs placed against a misplaced torso go astray).
                q0 = limb_search(model, q0, mu, mc, box, h_parts, cfg)

                def search(q, model=model, mu=mu, mc=mc, box=box, h_parts=h_parts):
                    return limb_search(model, q, mu, mc, box, h_parts, cfg)
            q = track_frame(model, q0, mu, prev_dev, prev_root, maps, h_parts, templates, cfg, search)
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
            iou[k] = _iou(rasterise(model, q, h_parts, box), mc)
            iou0[k] = _iou(rasterise(base, np.concatenate([[0.0, 0.0], fit]), h_parts, box), mc)
            d, okd = sample(maps.sdf, x_fin, maps.origin)
            on = boundary & okd
            residual[k] = float(np.sqrt(np.mean(d[0, on] ** 2))) if on.any() else np.nan
            if cfg.estimate_widths and not widths.done:
                res_m = width_residuals(d[0], model.outline.part, on & model.flank, model.side,
                                        frame_px_per_m(inputs.homographies[k, 0]), cfg.width_min_points)
                if widths.add(res_m, model.widths):
                    scales = widths.scales()
                    if np.any(scales != model.widths):
                        model = base.with_widths(scales)
            theta[k] = q[2:]
            root[k] = q[:2]
            phase[k] = delta
            dev = q[2:] - mu
            prev_dev, prev_root = dev, q[:2].copy()
            tracked[k] = True
        else:
            # Not measured: the deviation from the prior and the local phase offset fade (a
            # plausible walker through occlusions, not the last measurement frozen).
            dev = dev * cfg.carry_decay
            delta = delta * cfg.carry_decay
            mu = inputs.prior.theta(np.array(inputs.pose[k] + delta)) if phased and delta else fit
            theta[k] = np.clip(mu + dev, model.lower[2:], model.upper[2:])
            root[k] = root[k - 1] if k else 0.0
            phase[k] = delta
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
    return TrackResult(theta, root, tracked, residual, iou, iou0, bright, anchors, comps,
                       model.widths.copy(), phase, tuple(notes))


__all__ = [
    "TrackInputs",
    "TrackModel",
    "TrackResult",
    "build_model",
    "frame_px_per_m",
    "median_px_per_m",
    "rasterise",
    "signed_distance_px",
    "track",
    "track_frame",
]
