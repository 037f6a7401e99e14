"""The recognize stage's core: frames in, gait period, phase and per-frame pose out (paper §V).

Pure: numpy, OpenCV, torch/kornia; no pxr, no printing. The USD edge (stages.recognize.usd)
turns the composed stage into a `WalkerGeometry` and writes the result back.

Pipeline, per shot:
1. Canonical raster and view (model_walker): the walker's assumed height gives the canonical
   scale; the camera's place relative to the walker (median over the shot) gives which side is
   near and the perspective of the templates; each frame's obliquity (how far the camera is
   ahead of or behind the walker, per metre of distance) puts it in an obliquity group.
2. For each obliquity group present, P model walkers of the gait prior at poses i / P,
   rasterised once; their edges (silhouette and occlusion contours), distance maps Γ_M (eq. 5),
   phase maps Φ_M (eq. 6) and the phase-filtered look-up table of eq. 8 (maps, similarity).
   A static camera sees the walker from ahead, then side-on, then from behind: near limbs shift
   against far ones by up to a few pixels, which would read as a pose change if one set of
   templates served the whole shot (it biased the period by up to 1 % in our synthetic tests).
3. Streamed over frames, in batches: each frame's walker region is resampled into the
   canonical raster by the affine map of its torso centre pixel and the image directions of
   the walker's forward and up axes (pre-blurred when that shrinks it, against aliasing); Canny
   edges and the data phase inside the walker's region (the dilated preprocess mask, or the
   model support when there is none); s(k, p) for all poses at the best small translation.
4. p_sim(k) = argmax_p s(k, p); the robust, wrap-aware line fit (eq. 9) with the left/right
   choice (posture_fit); Θ_fit(k) = Θ_M(p_fit(k)).

5. The shape fit (shape_fit): each part group's width and each frame's torso-centre correction
   from the walker masks, kept packed in the canonical raster while streaming.

Memory is O(frames × P) for the similarity matrix (256 bytes a frame at P = 64), under a
kilobyte a frame of packed canonical masks, and one batch of canonical frames.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Self

import cv2
import numpy as np
import torch

from pipeline.camera_model import CameraTrack
from pipeline.threads import pool_threads
from schemas.body import Body
from schemas.gait import GaitPrior
from stages.recognize.config import RecognizeConfig
from stages.recognize.maps import (
    data_edges,
    dilate,
    distance_map,
    model_phase_map,
    model_support,
)
from stages.recognize.model_walker import (
    CanonicalFrame,
    ModelWalkers,
    ViewGeometry,
    canonical_frame,
    model_edges,
    prior_model_walkers,
    render_silhouettes,
    template_poses,
)
from stages.recognize.posture_fit import (
    GaitFit,
    anchor_frames,
    fit_gait,
    peak_poses,
    peak_prominence,
)
from stages.recognize.shape_fit import best_shifts, fit_widths
from stages.recognize.similarity import (
    chance_similarity,
    phase_table,
    search_shifts,
    similarity,
)

WORLD_UP = np.array([0.0, 1.0, 0.0])
"""World up in the USD contract (upAxis = "Y")."""

PROMINENCE_FULL_WEIGHT = 3.0
"""A frame whose similarity peak stands this many spreads above its median gets full weight in
the line fit; flatter curves (an occluded or ambiguous frame) get proportionally less."""


def torch_threads(count: int):
    """Run the block with `count` torch CPU threads (0: unchanged), restoring the old count."""
    return pool_threads(torch.get_num_threads, torch.set_num_threads, count)


def resolve_device(name: str) -> torch.device:
    """'auto' → cuda when available, else cpu; anything else is passed to torch."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


# ---------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class WalkerGeometry:
    """Where the walker is in each frame, on the processing raster.

    Attributes:
        root_px: (N, 2) float64, the torso centre's pixel (walkcap convention).
        axes: (N, 2, 2) float64, columns: image displacement in pixels per metre along the
            walker's forward axis and along world up, at the torso centre.
        usable: (N,) bool, frames the fit may use (preprocess's fullyVisible).
        view: the camera relative to the walker (median over the shot).
        obliquity: (N,) float64 or None (zeros): how far the camera is ahead of the walker per
            metre of lateral distance (tan of the angle between the line of sight and the
            walker's lateral axis); it shifts near limbs against far ones in the image.
    """

    root_px: np.ndarray
    axes: np.ndarray
    usable: np.ndarray
    view: ViewGeometry
    obliquity: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.root_px)
        if self.obliquity is not None and np.shape(self.obliquity) != (n,):
            raise ValueError(f"obliquity must be ({n},), got {np.shape(self.obliquity)}")
        if np.shape(self.root_px) != (n, 2) or np.shape(self.axes) != (n, 2, 2) or np.shape(self.usable) != (n,):
            raise ValueError(
                f"root_px {np.shape(self.root_px)}, axes {np.shape(self.axes)} and usable "
                f"{np.shape(self.usable)} must be (N, 2), (N, 2, 2) and (N,)"
            )

    @property
    def frame_count(self) -> int:
        return len(self.root_px)


def walker_geometry(
    camera: CameraTrack,
    root_world: np.ndarray,
    forward_world: np.ndarray,
    scale_xy: tuple[float, float] = (1.0, 1.0),
    usable: np.ndarray | None = None,
    up: np.ndarray | None = None,
    step_m: float = 0.05,
) -> WalkerGeometry:
    """The per-frame canonical mapping from a camera track and the walker's root track.

    Args:
        camera: per-frame pinhole camera on its own raster (e.g. the full video raster).
        root_world: (N, 3) torso centre, world metres.
        forward_world: (N, 3) walking direction (the walker's facing), world; its component
            along `up` is ignored.
        scale_xy: processing-raster pixels per camera-raster pixel (x, y).
        usable: (N,) bool frames allowed in the fit (default all).
        up: world up (default +Y, the USD contract's upAxis).
        step_m: finite-difference step of the projection's derivatives, metres.
    """
    root = np.asarray(root_world, dtype=np.float64)
    n = len(root)
    up = WORLD_UP if up is None else np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    fwd = np.asarray(forward_world, dtype=np.float64)
    fwd = fwd - (fwd @ up)[:, None] * up
    fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-12)
    right = np.cross(fwd, up)  # the walker's own right (schemas.body: forward × up)
    sx, sy = scale_xy
    s = np.array([sx, sy])
    centre = np.empty((n, 2))
    axes = np.empty((n, 2, 2))
    rel = np.empty((n, 3))
    for k in range(n):
        pts = np.stack([root[k], root[k] + step_m * fwd[k], root[k] - step_m * fwd[k],
                        root[k] + step_m * up, root[k] - step_m * up])
        px, _ = camera.project(pts, k)
        px = px * s
        centre[k] = px[0]
        axes[k, :, 0] = (px[1] - px[2]) / (2 * step_m)
        axes[k, :, 1] = (px[3] - px[4]) / (2 * step_m)
        eye = camera.cam_to_world[k, :3, 3] - root[k]
        rel[k] = [eye @ fwd[k], eye @ up, eye @ right[k]]
    lateral = float(np.median(rel[:, 2]))
    near = 1 if lateral >= 0 else -1
    view = ViewGeometry(
        near_side=near,
        distance_m=max(abs(lateral), 0.5),
        height_m=float(np.median(rel[:, 1])),
        forward_m=float(np.median(rel[:, 0])),
    )
    use = np.ones(n, dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    obliquity = rel[:, 0] / np.maximum(np.abs(rel[:, 2]), 0.5)
    return WalkerGeometry(centre, axes, use, view, obliquity)


def canonical_affines(geometry: WalkerGeometry, frame: CanonicalFrame) -> np.ndarray:
    """(N, 2, 3) canonical → processing-raster pixel maps (walkcap coordinates)."""
    return np.stack([frame.canonical_to_image(c, a) for c, a in zip(geometry.root_px, geometry.axes)])


def warp_to_canonical(
    image: np.ndarray,
    affine: np.ndarray,
    frame: CanonicalFrame,
    mask: np.ndarray | None = None,
    interpolation: int = cv2.INTER_LINEAR,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Resample one frame's walker region into the canonical raster.

    Args:
        image: (h, w, 3) uint8 RGB or (h, w) grey frame.
        affine: (2, 3) canonical → image pixel map (walkcap coordinates).
        frame: the canonical raster.
        mask: optional (h, w) bool walker mask.

    Returns:
        (grey (H, W) float32 in [0, 1], inside (H, W) bool: canonical pixels whose source lies
        inside the image, mask (H, W) bool or None).
    """
    a = np.asarray(affine, dtype=np.float64)
    lin = a[:, :2]
    scale = math.sqrt(abs(np.linalg.det(lin)))  # image px per canonical px
    h_img, w_img = image.shape[:2]
    corners = np.array([[0, 0, 1], [frame.width, 0, 1], [0, frame.height, 1], [frame.width, frame.height, 1]], float)
    pts = corners @ a.T
    sigma = 0.5 * math.sqrt(scale * scale - 1.0) if scale > 1.3 else 0.0
    pad = math.ceil(3 * sigma) + 2
    x0 = int(max(math.floor(pts[:, 0].min()) - pad, 0))
    y0 = int(max(math.floor(pts[:, 1].min()) - pad, 0))
    x1 = int(min(math.ceil(pts[:, 0].max()) + pad, w_img))
    y1 = int(min(math.ceil(pts[:, 1].max()) + pad, h_img))
    size = (frame.width, frame.height)
    if x1 - x0 < 2 or y1 - y0 < 2:  # the canonical box is off the image
        return (np.zeros((frame.height, frame.width), np.float32), np.zeros((frame.height, frame.width), bool),
                None if mask is None else np.zeros((frame.height, frame.width), bool))
    crop = image[y0:y1, x0:x1]
    grey = cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY) if crop.ndim == 3 else crop
    grey = grey.astype(np.float32) * (1.0 / 255.0)
    if sigma > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), sigma)
    # cv2 puts pixel centres at integers, walkcap at +0.5: src_cv = lin·dst_cv + lin·½ + t − ½ − crop.
    t = a[:, 2] + lin @ np.array([0.5, 0.5]) - 0.5 - np.array([x0, y0])
    m = np.concatenate([lin, t[:, None]], axis=1)
    flags = interpolation | cv2.WARP_INVERSE_MAP
    out = cv2.warpAffine(grey, m, size, flags=flags, borderMode=cv2.BORDER_REPLICATE)
    # Canonical pixels whose source point lies inside the image (the rest is padding).
    xs = np.arange(frame.width) + 0.5
    ys = np.arange(frame.height) + 0.5
    src_x = a[0, 0] * xs[None, :] + a[0, 1] * ys[:, None] + a[0, 2]
    src_y = a[1, 0] * xs[None, :] + a[1, 1] * ys[:, None] + a[1, 2]
    inside = (src_x >= 0) & (src_x <= w_img) & (src_y >= 0) & (src_y <= h_img)
    mask_c = None
    if mask is not None:
        mcrop = np.asarray(mask[y0:y1, x0:x1], dtype=np.uint8) * 255
        mask_c = cv2.warpAffine(mcrop, m, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0) >= 128
    return out, inside, mask_c


# ---------------------------------------------------------------------------- templates


@dataclass(frozen=True)
class Templates:
    """Everything eq. 8 needs from the P model walkers.

    Attributes:
        frame: the canonical raster.
        walkers: the rasterised model walkers.
        edges: (P, H, W) bool model edges.
        gamma: (P, H, W) Γ_M (eq. 5).
        phi: (P, H, W) Φ_M (eq. 6), radians in [0, π).
        table: (K·H·W, P) phase-filtered look-up table (similarity.phase_table).
        support: (H, W) bool, where a model walker can be (dilated union of silhouettes).
    """

    frame: CanonicalFrame
    walkers: ModelWalkers
    edges: torch.Tensor
    gamma: torch.Tensor
    phi: torch.Tensor
    table: torch.Tensor
    support: torch.Tensor


def build_templates(
    prior: GaitPrior,
    body: Body,
    view: ViewGeometry,
    cfg: RecognizeConfig,
    device: torch.device | str = "cpu",
) -> Templates:
    """Render the P model walkers and precompute their maps (once per shot)."""
    frame = canonical_frame(body, cfg.canonical_body_px)
    if not cfg.perspective:
        view = ViewGeometry(near_side=view.near_side)
    walkers = prior_model_walkers(prior, body, frame, cfg.poses, view, device=device, symmetric_trunk=cfg.symmetric_trunk)
    edges = model_edges(walkers, internal=cfg.internal_edges)
    gamma = distance_map(edges, cfg.alpha_px, cfg.delta_gamma_px)
    phi = model_phase_map(walkers.coverage, cfg.beta_px)
    table = phase_table(gamma, phi, cfg.orientation_bins, math.radians(cfg.delta_phi_deg))
    support = model_support(walkers.silhouette, math.ceil(cfg.delta_gamma_px) + cfg.shift_radius_px)
    return Templates(frame, walkers, edges, gamma, phi, table, support)


class TemplateSets(Mapping[int, Templates]):
    """Template sets per obliquity group, built on first use and kept `capacity` at a time.

    A set costs ~40 MB (mostly the (K·H·W, P) look-up table); frames arrive in order and their
    group changes slowly as the walker crosses the view, so a few recent sets serve every batch
    and memory does not grow with the number of views a long shot shows. A set evicted and
    needed again is rebuilt (the same bytes: building is deterministic).

    With `prefetch`, `prefetch(g)` builds set g in a worker thread while the caller matches
    frames against the current set (the stage runs torch on one thread: the build's OpenCV and
    torch calls release the GIL and take the other core); at most one set is being built ahead,
    so memory holds `capacity` + 1 sets at most. Use as a context manager to stop the worker.

    Args:
        build: group → its template set.
        groups: every group that may be asked for (the mapping's keys).
        capacity: sets kept at once.
        prefetch: build ahead in a worker thread when asked (`prefetch`).
    """

    def __init__(self, build: Callable[[int], Templates], groups: Iterable[int], capacity: int = 2,
                 prefetch: bool = False) -> None:
        self._build = build
        self._keys = tuple(sorted({int(g) for g in groups}))
        self._capacity = max(int(capacity), 1)
        self._sets: OrderedDict[int, Templates] = OrderedDict()
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="recognize-templates") if prefetch else None
        self._ahead: tuple[int, Future] | None = None
        self.builds = 0
        """How many sets were built (rebuilds included)."""

    def prefetch(self, group: int) -> None:
        """Start building `group`'s set in the worker if it is neither kept nor being built (and
        no other set is being built ahead); a no-op without `prefetch`."""
        group = int(group)
        if self._pool is None or self._ahead is not None or group in self._sets or group not in self._keys:
            return
        self._ahead = (group, self._pool.submit(self._build, group))
        self.builds += 1

    def __getitem__(self, group: int) -> Templates:
        group = int(group)
        if group not in self._keys:
            raise KeyError(group)
        if group in self._sets:
            self._sets.move_to_end(group)
            return self._sets[group]
        if self._ahead is not None and self._ahead[0] == group:
            t = self._ahead[1].result()
            self._ahead = None
        else:
            t = self._build(group)
            self.builds += 1
        while len(self._sets) >= self._capacity:
            self._sets.popitem(last=False)
        self._sets[group] = t
        return t

    def __iter__(self) -> Iterator[int]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop the worker (waiting for a build in progress) and drop a set built ahead."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._ahead = None


# ---------------------------------------------------------------------------- result


@dataclass(frozen=True)
class RecognizeResult:
    """What recognize measured.

    Attributes:
        poses: (P,) template poses.
        similarity: (N, P) float32 s(k, p) (eq. 8, clutter-corrected when configured).
        p_sim: (N,) argmax poses (sub-pose interpolated).
        peak: (N,) s at p_sim.
        prominence: (N,) peak height over the curve's median, in spreads.
        edge_count: (N,) data edge pixels in the walker's region.
        shift: (N, 2) model translation (dx, dy) at p_sim, canonical px.
        weight: (N,) prior weight of each frame in the fit (0: not used).
        fit: the gait line (period, phase, p_fit, residuals, left/right decision).
        theta_fit: (N, 12) Θ_fit(k) = Θ_M(p_fit(k)), radians.
        anchors: frames nearest p_fit = 0 (left heel strikes).
        complement_anchors: frames nearest p_fit = ½.
        view: the view geometry the templates used.
        notes: human-readable remarks (for run.json warnings).
        width_scales: (12,) each part's fitted in-plane width scale (joint order; ones when the
            shape fit is off or has no masks).
        root_offset: (N, 2) the torso-centre correction (forward, up) in metres, walker axes.
        shape_iou: (before, after) median canonical silhouette IoU of the width-fit frames.
    """

    poses: np.ndarray
    similarity: np.ndarray
    p_sim: np.ndarray
    peak: np.ndarray
    prominence: np.ndarray
    edge_count: np.ndarray
    shift: np.ndarray
    weight: np.ndarray
    fit: GaitFit
    theta_fit: np.ndarray
    anchors: list[int]
    complement_anchors: list[int]
    view: ViewGeometry
    notes: tuple[str, ...] = field(default=())
    width_scales: np.ndarray = field(default_factory=lambda: np.ones(12))
    root_offset: np.ndarray | None = None
    shape_iou: tuple[float, float] = (float("nan"), float("nan"))


# ---------------------------------------------------------------------------- the stage core


def _batches(frames: Iterable[np.ndarray], masks: Iterable[np.ndarray] | None, size: int) -> Iterator[list]:
    it_f = iter(frames)
    it_m = iter(masks) if masks is not None else None
    batch: list = []
    for img in it_f:
        m = next(it_m, None) if it_m is not None else None
        batch.append((img, m))
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch


def obliquity_groups(geometry: WalkerGeometry, step: float) -> np.ndarray:
    """(N,) int template group of each frame: its obliquity rounded to multiples of `step`.

    Frames the fit may not use (`geometry.usable` false: the walker absent, hidden or cut by the
    frame edge, where the root track is interpolated or extrapolated, e.g. far out of view) take
    the nearest group of the usable frames: a template set costs ~40 MB, and one per view that
    only such frames have would make memory grow with the shot (a looped clip whose walker is
    detected once had twice the groups at 1800 frames as at 600)."""
    if step <= 0 or geometry.obliquity is None:
        return np.zeros(geometry.frame_count, dtype=np.int64)
    groups = np.rint(np.asarray(geometry.obliquity) / step).astype(np.int64)
    usable = np.asarray(geometry.usable, dtype=bool)
    if usable.any():
        groups = np.clip(groups, groups[usable].min(), groups[usable].max())
    return groups


def group_view(view: ViewGeometry, group: int, step: float) -> ViewGeometry:
    """The view of template group `group`: the camera `group·step` lateral distances ahead."""
    return ViewGeometry(view.near_side, view.distance_m, view.height_m,
                        group * step * view.distance_m if math.isfinite(view.distance_m) else 0.0)


def similarity_matrix(
    frames: Iterable[np.ndarray],
    geometry: WalkerGeometry,
    templates: Mapping[int, Templates],
    groups: np.ndarray,
    cfg: RecognizeConfig,
    masks: Iterable[np.ndarray] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(k, p) for every frame and pose (eq. 8), streamed over `frames`.

    Args:
        templates: template set per obliquity group (all on one canonical raster; a dict or
            a `TemplateSets`, which is asked to build ahead the next group the frames show).
        groups: (N,) the group of each frame.

    Returns:
        (s (N, P) float32, shift (N, P, 2) int16, edge_count (N,) int64, masked (N,) bool:
        whether a walker mask restricted the frame's region; a mask stream that ends early
        leaves the remaining frames to the model support region; packed (N, ⌈H·W/8⌉) uint8:
        each frame's walker mask in the canonical raster, np.packbits of the (H, W) bool,
        zeros where there is none; under a kilobyte a frame, for the shape fit).
    """
    n = geometry.frame_count
    prefetch = getattr(templates, "prefetch", None)
    first = templates[int(groups[0])]
    frame, device, p = first.frame, first.table.device, first.table.shape[1]
    del first  # holding a set here would keep it alive past its eviction from `templates`

    def build_ahead(k: int) -> None:  # the first group after frame k's that differs from it
        if prefetch is not None and k < n:
            later = np.flatnonzero(groups[k:] != groups[k])
            if len(later):
                prefetch(int(groups[k + later[0]]))

    build_ahead(0)
    affines = canonical_affines(geometry, frame)
    shifts = search_shifts(cfg.shift_radius_px)
    s_out = np.zeros((n, p), np.float32)
    shift_out = np.zeros((n, p, 2), np.int16)
    count_out = np.zeros(n, np.int64)
    masked_out = np.zeros(n, bool)
    packed_out = np.zeros((n, (frame.height * frame.width + 7) // 8), np.uint8)
    use_masks = masks is not None and cfg.use_masks
    delta_phi = math.radians(cfg.delta_phi_deg)
    k = 0
    for batch in _batches(frames, masks if use_masks else None, cfg.batch_frames):
        if k >= n:
            break
        batch = batch[: n - k]
        b = len(batch)
        greys, insides, mks = [], [], []
        for i, (img, m) in enumerate(batch):
            g, inside, mc = warp_to_canonical(img, affines[k + i], frame, m)
            greys.append(g)
            insides.append(inside)
            mks.append(mc)
        grey = torch.as_tensor(np.stack(greys), device=device)
        inside = torch.as_tensor(np.stack(insides), device=device)
        gk = groups[k:k + b]
        # Erode the valid area so the image border's edge is never a data edge.
        region = ~dilate(~inside, 2)
        if use_masks:
            have = np.array([m is not None for m in mks])
            full = np.ones((frame.height, frame.width), bool)
            mk = torch.as_tensor(np.stack([m if m is not None else full for m in mks]), device=device)
            region = region & dilate(mk, cfg.mask_dilate_px)
            masked_out[k:k + b] = have
            packed_out[k:k + b] = np.packbits(mk.cpu().numpy().reshape(b, -1) & have[:, None], axis=1)
        # One template set at a time, groups in the order the frames show them (the order the
        # set cache was filled in): a batch never needs more sets at once than the cache holds.
        _, first_seen = np.unique(gk, return_index=True)
        for g in gk[np.sort(first_seen)]:
            t = templates[int(g)]
            sel = np.flatnonzero(gk == g)
            idx = torch.as_tensor(sel, device=device)
            reg = region[idx] & t.support
            edges, phi_d = data_edges(grey[idx], reg, cfg.canny_low, cfg.canny_high, cfg.beta_px)
            chance = chance_similarity(reg, t.gamma, delta_phi) if cfg.clutter_correction else None
            res = similarity(edges, phi_d, t.table, cfg.orientation_bins, shifts, chance, cfg.coarse_poses)
            s_out[k + sel] = res.s.cpu().numpy()
            shift_out[k + sel] = res.shift.cpu().numpy().astype(np.int16)
            count_out[k + sel] = res.edge_count.cpu().numpy()
            del t
        k += b
        build_ahead(k - 1)
        if progress is not None:
            progress(k, n)
    if k < n:
        raise ValueError(f"the video gave {k} frames; the walker geometry has {n}")
    return s_out, shift_out, count_out, masked_out, packed_out


def unpack_masks(packed: np.ndarray, frame: CanonicalFrame) -> np.ndarray:
    """(F, H, W) bool canonical masks from `similarity_matrix`'s packed rows (F, ⌈H·W/8⌉)."""
    hw = frame.height * frame.width
    return np.unpackbits(packed, axis=1, count=hw).reshape(-1, frame.height, frame.width).view(bool)


def fit_shape(
    prior: GaitPrior,
    body: Body,
    frame: CanonicalFrame,
    views: list[ViewGeometry],
    p_fit: np.ndarray,
    fit_weight: np.ndarray,
    usable: np.ndarray,
    shift: np.ndarray,
    packed: np.ndarray,
    masked: np.ndarray,
    cfg: RecognizeConfig,
    chunk: int = 256,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The per-shot widths and per-frame torso-centre corrections (stages.recognize.shape_fit).

    Args:
        frame, views: the canonical raster and each frame's view of the model walker.
        p_fit: (N,) fitted poses; fit_weight: (N,) their robust weights (> 0: on the line).
        usable: (N,) frames whose mask may place the model (fully visible, with edges).
        shift: (N, P, 2) eq. 8's best translation per pose; packed, masked: from
            `similarity_matrix`.

    Returns:
        (width scales (12,) joint order, root shift (N, 2) float64 canonical px (dx, dy) of the
        model (`cfg.root_correction`: zeros, the fitted frames' median, or each frame's own,
        interpolated over frames without a usable mask),
        median IoU of the width-fit frames before and after).
    """
    n, p = shift.shape[:2]
    start = shift[np.arange(n), np.rint(np.mod(p_fit, 1.0) * p).astype(np.int64) % p].astype(np.int64)
    sample = np.flatnonzero((fit_weight > 0) & masked)
    if len(sample) < 3:
        return np.ones(12), np.zeros((n, 2)), float("nan"), float("nan")
    sample = sample[np.unique(np.linspace(0, len(sample) - 1, min(cfg.shape_frames, len(sample))).round().astype(int))]
    theta = prior.theta(p_fit)
    widths = fit_widths(theta[sample], body, frame, [views[i] for i in sample], unpack_masks(packed[sample], frame),
                        start[sample],
                        cfg.root_search_px, cfg.width_range)
    scales = widths.part_scales
    root_shift = np.zeros((n, 2))
    if cfg.root_correction == "shot":
        root_shift[:] = np.median(widths.shifts, axis=0)
    placed = np.flatnonzero(usable & masked) if cfg.root_correction == "frame" else np.zeros(0, np.int64)
    if len(placed):
        for a in range(0, len(placed), chunk):  # a chunk of frames at a time: memory flat in frames
            idx = placed[a:a + chunk]
            model = np.stack([render_silhouettes(theta[i:i + 1], body, frame, views[i], scales)[0] for i in idx])
            root_shift[idx], _ = best_shifts(model, unpack_masks(packed[idx], frame), start[idx], cfg.root_search_px)
        k = np.arange(n)
        for c in range(2):
            root_shift[:, c] = np.interp(k, placed, root_shift[placed, c])
    return scales, root_shift, float(np.median(widths.iou_before)), float(np.median(widths.iou))


def recognize(
    frames: Iterable[np.ndarray],
    geometry: WalkerGeometry,
    body: Body,
    prior: GaitPrior,
    fps: float,
    cfg: RecognizeConfig | None = None,
    masks: Iterable[np.ndarray] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> RecognizeResult:
    """Gait period, phase and per-frame pose of the walker in `frames` (paper §V).

    Args:
        frames: (h, w, 3) uint8 RGB frames on the processing raster, in order (streamed).
        geometry: the walker's per-frame placement on that raster (`walker_geometry`).
        body: the walker's dimensions (its assumed height sets the canonical scale).
        prior: the gait prior whose model walkers are matched.
        fps: frame rate (turns `period_range_s` into frames).
        cfg: stage settings (default RecognizeConfig()).
        masks: optional (h, w) bool walker masks, one per frame, in step with `frames`.
        progress: optional callback(done, total) in frames.
    """
    cfg = cfg or RecognizeConfig()
    device = resolve_device(cfg.device)
    groups = obliquity_groups(geometry, cfg.obliquity_step if cfg.perspective else 0.0)
    with torch_threads(cfg.threads), TemplateSets(
            lambda g: build_templates(prior, body, group_view(geometry.view, g, cfg.obliquity_step), cfg, device),
            np.unique(groups), capacity=2, prefetch=device.type == "cpu") as templates:
        s, shift, count, masked, packed = similarity_matrix(frames, geometry, templates, groups, cfg, masks, progress)
    p_sim, peak = peak_poses(s)
    prominence = peak_prominence(s)
    notes: list[str] = []
    n = geometry.frame_count
    if masks is not None and cfg.use_masks and not masked.all():
        notes.append(f"the walker masks ended after {int(masked.sum())} of {n} frames; the rest were matched "
                     "in the model support region")
    seen = count >= cfg.min_edges
    usable = geometry.usable & seen
    if usable.sum() < max(3, 0.1 * n) and seen.sum() >= max(3, 0.1 * n):
        # A visibility flag that rules out nearly every frame where the walker's edges are seen
        # is more likely wrong than the edges; the robust fit still rejects bad frames.
        notes.append(f"only {int(usable.sum())} of {n} frames are flagged fully visible; "
                     "using every frame with enough edges instead")
        usable = seen
    weight = np.where(usable, np.clip(prominence / PROMINENCE_FULL_WEIGHT, 0.0, 1.0), 0.0)
    if (weight > 0).sum() < 3:
        raise ValueError(
            f"only {int((weight > 0).sum())} of {n} frames show the walker well enough to match "
            "(fully visible, with edges) and recognize needs 3; capture the frames where the walker "
            "crosses the view side-on and whole (--frames A:B; preprocess's warnings above say where "
            "the walker was not detected or was cut)"
        )
    lo, hi = cfg.period_range_s
    fit = fit_gait(s, p_sim, weight, (lo * fps, hi * fps), cfg.fit_tolerance)
    if fit.inlier_fraction < 0.5:
        notes.append(f"only {fit.inlier_fraction:.0%} of usable frames agree with the gait line")
    if fit.lr_confidence < 0.9:
        notes.append(f"left/right choice is uncertain (confidence {fit.lr_confidence:.2f})")
    idx = np.argmax(s, axis=1)
    best_shift = shift[np.arange(n), idx].astype(np.float64)
    used = fit.weight > 0
    if used.any() and cfg.shift_radius_px > 0:
        offset = np.median(best_shift[used], axis=0)
        if np.hypot(*offset) >= cfg.shift_radius_px - 0.5:
            px = offset / canonical_frame(body, cfg.canonical_body_px).px_per_m * 100.0
            notes.append(f"the model fits best {offset[0]:+.0f}, {offset[1]:+.0f} canonical px from the projected "
                         f"torso centre (≈ {px[0]:+.0f}, {-px[1]:+.0f} cm forward, up), at the edge of the "
                         f"translation search: the root track may be off")
    width_scales, root_shift = np.ones(12), np.zeros((n, 2))
    iou_before = iou_after = float("nan")
    if cfg.shape_fit and masks is not None and cfg.use_masks:
        # Each frame's model walker seen from its obliquity group's view, as its templates were.
        views = [group_view(geometry.view, int(g), cfg.obliquity_step) if cfg.perspective
                 else ViewGeometry(near_side=geometry.view.near_side) for g in groups]
        width_scales, root_shift, iou_before, iou_after = fit_shape(
            prior, body, canonical_frame(body, cfg.canonical_body_px), views, fit.p_fit, fit.weight, usable, shift,
            packed, masked, cfg)
    px_per_m = canonical_frame(body, cfg.canonical_body_px).px_per_m
    # Rounded (1e-4 in scale, 1e-6 m): what is authored must not carry the last bits of a sum.
    root_offset = np.round(np.stack([root_shift[:, 0], -root_shift[:, 1]], axis=1) / px_per_m, 6)
    return RecognizeResult(
        poses=template_poses(cfg.poses),
        similarity=s,
        p_sim=p_sim,
        peak=peak,
        prominence=prominence,
        edge_count=count,
        shift=best_shift,
        weight=weight,
        fit=fit,
        theta_fit=prior.theta(fit.p_fit),
        anchors=anchor_frames(fit.period_frames, fit.phase, n, 0.0),
        complement_anchors=anchor_frames(fit.period_frames, fit.phase, n, 0.5),
        view=geometry.view,
        notes=tuple(notes),
        width_scales=np.round(width_scales, 4),
        root_offset=root_offset,
        shape_iou=(iou_before, iou_after),
    )


__all__ = [
    "RecognizeResult",
    "TemplateSets",
    "Templates",
    "WalkerGeometry",
    "build_templates",
    "canonical_affines",
    "fit_shape",
    "recognize",
    "resolve_device",
    "similarity_matrix",
    "unpack_masks",
    "walker_geometry",
    "warp_to_canonical",
]
