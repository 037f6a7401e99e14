"""Texture recovery (Cheng & Moura §VII): each part's texture from the frames that see it.

The paper takes each part's 2-D template from the least occluded frames (anchors and complement
anchors) and unwarps it into the part's texture space. We do the same for every texel of every
part in every frame, with the visibility made explicit, and merge:

1. Each part's texels are surface points (`stages.texture.atlas`); per frame they move with the
   tracked joints and are projected through the camera onto the processing raster.
2. Visibility: a texel counts only if it faces the camera within `max_view_angle_deg`, is not
   hidden by another, nearer part (per-part z-buffers of the front-facing texels, splatted to
   pixels and closed by a 3×3 minimum filter so a one-pixel gap in a near part does not let a
   far texel show through it), falls inside the frame and inside the detected walker mask
   (optionally eroded; frames where the walker is hidden or absent thus add nothing).
3. Its colour is the frame bilinearly sampled there, in linear light, and the texture is the
   weighted mean over frames (weight cos(view angle)^power, times `anchor_weight` on anchor
   and complement-anchor frames). The equal-weight mean is the value that best reproduces all
   those frames in the least-squares sense; but a frame whose pose is off, or whose light
   differs, pulls every texel it sees towards its own misfit. So the merge is robust across
   frames: after the plain mean, each frame's samples are weighted by (their RMS residual
   against the merged texture)^−`frame_weight_power` and the merge redone (iteratively
   reweighted, `reweight_passes` more passes over the samples).
   The light on the walker still changes as she walks (sun and shade: gains 0.6–1.15 per
   channel on the real clip): a last pass over the samples measures each frame's gain per
   channel on the merged texture (`_fit_frame_gains`, `TextureResult.frame_gain`), which the
   layer authors as walkcap:walker:lightGain so a render shows her in each frame's light. The
   texture itself stays the robust merge, not a merge of gain-normalised samples: that one
   (frames in shade no longer discounted, so their pose errors weigh fully) measured 23.96 dB
   of walker box on the real clip, against 24.10 dB without gains and 24.22 dB this way.
4. Texels no frame saw (the far side of a side view) take the colour of the nearest seen texel
   in texture space; a part never seen (or glimpsed at fewer than `min_observed_fraction` of
   its texels) takes its left/right counterpart's texture, else the walker's mean colour. The renderer never shows them from the capture camera, but a
   remix or a DCC user may turn the walker round.

Streaming: per frame O(texels) work and O(texels) accumulators; nothing in memory grows with
the shot. The first pass keeps the samples in a temporary file (`_SampleSpill`, 21 bytes a sample:
~0.6 MB a frame of the real clip at 640×360), which the reweighted passes read back: they cost
the accumulation only, not the projection, the visibility and the decoding of every frame and
mask again. The merge takes the samples in batches of consecutive frames (`_SampleBatch`).
Pure numpy + OpenCV; no pxr.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Self

import cv2
import numpy as np
from scipy import ndimage

from pipeline.bilinear import remap_points
from pipeline.colourspace import linear_to_srgb8, srgb8_to_linear
from stages.texture.atlas import PartAtlas
from stages.texture.config import TextureConfig


@dataclass(frozen=True)
class TextureInputs:
    """What the core needs besides the frames and masks.

    Attributes:
        part_names: the parts, in joint order (schemas.body.JOINT_NAMES).
        atlases: one PartAtlas per part (joint-local texel points and normals).
        part_to_world: (T, P, 4, 4) float64 joint-local → world matrices per frame and part.
        world_to_camera: (T, 4, 4) float64 world → camera (USD camera: looks down −Z, +Y up).
        focal_px: (T, 2) float64 focal lengths (fx, fy) in PROCESSING pixels (the processing
            raster's sides are rounded, so its pixels are square only to ~0.1 %).
        principal_px: (cx, cy) principal point in processing pixels (origin: top-left corner).
        image_size: (width, height) of the processing raster.
        anchor_frames: frames (indices into T) whose samples get `anchor_weight`.
        mirror: part index → its left/right counterpart's index (itself for torso and head).
    """

    part_names: tuple[str, ...]
    atlases: tuple[PartAtlas, ...]
    part_to_world: np.ndarray
    world_to_camera: np.ndarray
    focal_px: np.ndarray
    principal_px: tuple[float, float]
    image_size: tuple[int, int]
    anchor_frames: frozenset[int] = frozenset()
    mirror: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        t = self.part_to_world.shape[0]
        p = len(self.part_names)
        if self.part_to_world.shape != (t, p, 4, 4):
            raise ValueError(f"part_to_world must be (T, {p}, 4, 4), got {self.part_to_world.shape}")
        if self.world_to_camera.shape != (t, 4, 4):
            raise ValueError(f"world_to_camera must be ({t}, 4, 4), got {self.world_to_camera.shape}")
        if self.focal_px.shape != (t, 2):
            raise ValueError(f"focal_px must be ({t}, 2), got {self.focal_px.shape}")
        if len(self.atlases) != p:
            raise ValueError(f"need one atlas per part ({p}), got {len(self.atlases)}")
        if self.mirror and len(self.mirror) != p:
            raise ValueError(f"mirror must name a counterpart for each of the {p} parts")

    @property
    def frame_count(self) -> int:
        return int(self.part_to_world.shape[0])


@dataclass(frozen=True)
class TextureResult:
    """Recovered textures and how well they are supported.

    Attributes:
        textures: part name → uint8 sRGB (S, S, 3) image (row 0 = top = v 1).
        observed_fraction: part name → fraction of the part's texels that some frame saw.
        frames_used: part name → number of frames that gave the part at least one sample.
        source: part name → 'video', 'mirrored from <part>' or 'walker mean colour'.
        samples_per_frame: (T,) number of texel samples each frame gave (all parts).
        frame_gain: (T, 3) float32 linear gain per frame and channel of the light on the walker
            relative to the textures: rendering frame k should show gain[k] × texture (all ones
            without `TextureConfig.frame_gain`). Frames without samples take the gain
            interpolated between their neighbours'.
        notes: what the stage found, for the log.
    """

    textures: dict[str, np.ndarray]
    observed_fraction: dict[str, float]
    frames_used: dict[str, int]
    source: dict[str, str]
    samples_per_frame: np.ndarray
    frame_gain: np.ndarray
    notes: tuple[str, ...] = field(default=())


_GAIN_RANGE = 4.0
"""A frame's light gain is clamped to [1/4, 4]: beyond that what the frame shows is not the
walker in other light (a wrong pose over the background)."""

_GAIN_MIN_SAMPLES = 100
"""A frame's gain in a channel needs at least this many usable samples (else it stays 1)."""

_RMS_FLOOR = 1e-4
"""Added to a frame's RMS residual (linear light, ~0.03 sRGB code values in the mid-tones) before
it is raised to −frame_weight_power, so a frame that matches exactly (a painted test shot) gets a
finite weight."""


class _Texels:
    """Every part's texels in one array (part after part), so a frame is a few array operations
    rather than a loop over parts (float32: micrometres at walker scale). Coordinates are kept
    as rows (3, M): each per-part transform is then one small matrix product over contiguous
    rows, and each coordinate a contiguous vector for the elementwise steps."""

    def __init__(self, atlases: tuple[PartAtlas, ...]):
        self.offsets = np.concatenate([[0], np.cumsum([len(a.texel) for a in atlases])]).astype(np.int64)
        self.points = np.ascontiguousarray(np.concatenate([a.points for a in atlases]).T, dtype=np.float32)
        self.normals = np.ascontiguousarray(np.concatenate([a.normals for a in atlases]).T, dtype=np.float32)
        self.part = np.repeat(np.arange(len(atlases), dtype=np.int16), np.diff(self.offsets))
        self.count = int(self.offsets[-1])


def nearest_other_depth(pix: np.ndarray, part: np.ndarray, depth: np.ndarray, box: tuple[int, int],
                        n_parts: int, select: np.ndarray | None = None) -> np.ndarray:
    """Per sample, the depth of the nearest surface of ANOTHER part on its pixel (inf: none).

    Args:
        pix: (n,) int64 flat pixel indices (row · width + column) into a (height, width) box.
        part: (n,) integer part index of each sample, in [0, n_parts).
        depth: (n,) float32 depths (metres, > 0).
        box: (width, height) of the pixel box.
        n_parts: number of parts.
        select: (m,) int64 indices of the samples to answer for (None: all); every sample
            still goes into the z-buffers.

    Returns:
        (m,) float32 (or (n,) without `select`).

    One z-buffer per part: the nearest sample of each part per pixel, closed by a 3×3 minimum
    filter (so a one-pixel gap in a near part does not let a far sample show through it), then
    per pixel the nearest and second-nearest of the parts' depths; a sample is compared with
    the nearest part that is not its own: the second-nearest where its own part is the
    nearest (equal depths: either way the same value), else the nearest.
    """
    bw, bh = box
    # The parts' z-buffers stacked vertically, each followed by a row of +inf: for a minimum
    # filter, +inf beyond an edge is the same as replicating the edge, so ONE erode of the
    # stack filters every part as if alone.
    stride = (bh + 1) * bw
    flat = part.astype(np.int64) * stride + pix
    zbuf = np.full(n_parts * stride, np.inf, dtype=np.float32)
    np.minimum.at(zbuf, flat, depth.astype(np.float32))
    zbuf = cv2.erode(zbuf.reshape(n_parts * (bh + 1), bw), np.ones((3, 3), np.uint8),
                     borderType=cv2.BORDER_REPLICATE).reshape(n_parts, stride)
    first = zbuf[0].copy()
    second = np.full(stride, np.inf, dtype=np.float32)
    larger = np.empty_like(first)
    for p in range(1, n_parts):  # running smallest and second smallest over the parts
        np.maximum(first, zbuf[p], out=larger)
        np.minimum(second, larger, out=second)
        np.minimum(first, zbuf[p], out=first)
    if select is not None:
        pix, flat = pix[select], flat[select]
    nearest = first[pix]
    return np.where(zbuf.reshape(-1)[flat] == nearest, second[pix], nearest)


def _frame_samples(
    inputs: TextureInputs, texels: _Texels, k: int, cfg: TextureConfig, cos_min: float,
    mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(texel indices (n,) into `texels`, processing-pixel positions (n, 2) float64, view cosines
    (n,) float32) of the texels frame k shows: in view, facing the camera within the view
    angle, not hidden by another part, and (given a bool (H, W) `mask`) on a mask pixel."""
    w, h = inputs.image_size
    # Everything in camera space (one matrix per part): the camera sits at the origin, so the
    # direction to it from a point is minus the point.
    mats = np.einsum("ab,pbc->pac", inputs.world_to_camera[k], inputs.part_to_world[k]).astype(np.float32)
    pts = np.empty_like(texels.points)
    nrm = np.empty_like(texels.normals)
    for p in range(len(inputs.atlases)):
        sl = slice(texels.offsets[p], texels.offsets[p + 1])
        np.matmul(mats[p, :3, :3], texels.points[:, sl], out=pts[:, sl])
        pts[:, sl] += mats[p, :3, 3:4]
        np.matmul(mats[p, :3, :3], texels.normals[:, sl], out=nrm[:, sl])
    px, py, pz = pts
    dot = nrm[0] * px
    dot += nrm[1] * py
    dot += nrm[2] * pz
    cand = np.flatnonzero(dot < 0.0)  # facing the camera: -n·p > 0
    x, y, depth = px[cand], py[cand], -pz[cand]
    fx, fy = inputs.focal_px[k]
    cx, cy = inputs.principal_px
    safe = np.maximum(depth, np.float32(1e-9))
    u = cx + fx * x / safe  # float64 (fx is)
    v = cy - fy * y / safe
    inside = (depth > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if not inside.all():  # usually the whole walker is in the frame
        cand, x, y, depth, u, v = cand[inside], x[inside], y[inside], depth[inside], u[inside], v[inside]
    if not len(cand):
        return cand, np.zeros((0, 2)), np.zeros(0, np.float32)
    norm = x * x
    norm += y * y
    norm += depth * depth
    cos = -dot[cand] / np.maximum(np.sqrt(norm), np.float32(1e-12))
    col, row = u.astype(np.int64), v.astype(np.int64)
    # Every facing texel in view can hide another; only those that pass the view-angle and
    # mask tests need the occlusion test.
    want = cos >= cos_min
    if mask is not None:
        want &= mask.reshape(-1)[row * w + col]
    # Occlusion by OTHER parts only (a convex part's front-facing texels never hide each other,
    # and comparing a part with itself would make an obliquely seen part hide its own far
    # texels), over the walker's box.
    x0, y0 = int(col.min()), int(row.min())
    bw, bh = int(col.max()) - x0 + 1, int(row.max()) - y0 + 1
    pix = (row - y0) * bw + (col - x0)
    part = texels.part[cand]
    sel = np.flatnonzero(want)
    occluder = nearest_other_depth(pix, part, depth, (bw, bh), len(inputs.atlases), sel)
    sel = sel[depth[sel] <= occluder + cfg.occlusion_tolerance_m]
    return cand[sel], np.stack([u[sel], v[sel]], axis=1), cos[sel]


def _bilinear_linear(frame: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Sample a uint8 sRGB (H, W, 3) frame at (n, 2) pixel positions (origin at the top-left
    corner of the top-left pixel, so pixel centres are at integers + ½), interpolating in
    linear light; only the box around the points is linearised."""
    if len(xy) == 0:
        return np.zeros((0, 3), np.float32)
    h, w = frame.shape[:2]
    x0 = max(int(np.floor(xy[:, 0].min() - 1.5)), 0)
    y0 = max(int(np.floor(xy[:, 1].min() - 1.5)), 0)
    x1 = min(int(np.ceil(xy[:, 0].max() + 1.5)), w)
    y1 = min(int(np.ceil(xy[:, 1].max() + 1.5)), h)
    crop = srgb8_to_linear(frame[y0:y1, x0:x1])
    return remap_points(crop, xy[:, 0] - 0.5 - x0, xy[:, 1] - 0.5 - y0, cv2.BORDER_REPLICATE)


def _fill_unseen(colour: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(S, S, 3) texture with the unseen texels set to their nearest seen texel's value."""
    if seen.all() or not seen.any():
        return colour
    _, (rows, cols) = ndimage.distance_transform_edt(~seen, return_indices=True)
    return colour[rows, cols]


_FrameSamples = tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""One frame's samples: (frame k, texel indices (n,) int32, linear colours (n, 3) float32, view
weights (n,) float32, interior flags (n,) bool)."""


@dataclass(frozen=True)
class _SampleBatch:
    """Consecutive frames' samples, concatenated: the merge's unit of work (its numpy calls'
    fixed costs are paid per batch of ~9 frames of the real clip, not per frame).

    Attributes:
        frames: (f,) int64 frame indices, ascending.
        counts: (f,) int64 samples of each frame.
        idx: (n,) int32 texel indices (a frame's are ascending and distinct).
        rgb: (n, 3) float32 linear colours.
        view_weight: (n,) float32 cos(view angle)^view_weight_power.
        interior: (n,) bool, the sample lies `gain_interior_px` or more inside the walker mask
            (where a pose a little off still shows the walker, not the background).
    """

    frames: np.ndarray
    counts: np.ndarray
    idx: np.ndarray
    rgb: np.ndarray
    view_weight: np.ndarray
    interior: np.ndarray

    @classmethod
    def of(cls, frames: list[_FrameSamples]) -> _SampleBatch:
        return cls(np.array([k for k, *_ in frames], np.int64), np.array([len(i) for _, i, *_ in frames], np.int64),
                   *(np.concatenate([f[j] for f in frames]) for j in (1, 2, 3, 4)))


_BATCH_SAMPLES = 1 << 18
"""Samples per merge batch (~5 MB): numpy's per-call overhead vanishes, memory stays flat."""


def _batches(frames: Iterable[_FrameSamples]) -> Iterator[_SampleBatch]:
    """The frames' samples grouped into batches of about _BATCH_SAMPLES."""
    pending: list[_FrameSamples] = []
    size = 0
    for frame in frames:
        pending.append(frame)
        size += len(frame[1])
        if size >= _BATCH_SAMPLES:
            yield _SampleBatch.of(pending)
            pending, size = [], 0
    if pending:
        yield _SampleBatch.of(pending)


class _SampleSpill:
    """The shot's sample batches in a temporary file, written by the first merge pass and read
    back, in order, by the others: memory stays flat in the shot's length and the file is gone
    when the spill is closed."""

    def __init__(self) -> None:
        self._file = tempfile.TemporaryFile(prefix="walkcap-texture-")  # noqa: SIM115 (closed by close/__exit__)
        self.batches = 0

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def write(self, batch: _SampleBatch) -> None:
        for a in (batch.frames, batch.counts, batch.idx, batch.rgb, batch.view_weight, batch.interior):
            np.save(self._file, a, allow_pickle=False)
        self.batches += 1

    def read(self) -> Iterator[_SampleBatch]:
        self._file.seek(0)
        for _ in range(self.batches):
            yield _SampleBatch(*(np.load(self._file, allow_pickle=False) for _ in range(6)))

    def close(self) -> None:
        self._file.close()


def recover_textures(
    frames: Iterable[np.ndarray],
    masks: Iterable[np.ndarray] | None,
    inputs: TextureInputs,
    cfg: TextureConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> TextureResult:
    """Recover every part's texture from the shot.

    Args:
        frames: T uint8 sRGB (H, W, 3) frames at the processing size, in order (read once,
            streamed).
        masks: T bool (H, W) walker masks, in step with `frames` (None: sample wherever the
            model is; a wrong pose then paints the background onto the walker).
        inputs: the tracked walker and camera (TextureInputs).
        cfg: the stage's settings (None: the defaults).
        progress: called as progress(done, total) after each frame of each pass.
    """
    cfg = cfg or TextureConfig()
    n = inputs.frame_count
    texels = _Texels(inputs.atlases)
    passes = 1 + (cfg.reweight_passes if cfg.frame_weight_power > 0 else 0)
    frames_used = np.zeros(len(inputs.atlases), dtype=np.int64)
    samples = np.zeros(n, dtype=np.int64)

    def first_pass(spill: _SampleSpill | None) -> Iterator[_SampleBatch]:
        observed = _frame_samples_of_shot(iter(frames), None if masks is None else iter(masks), inputs, cfg, texels,
                                          (lambda k, _t: progress(k, passes * n)) if progress else None)
        for batch in _batches(observed):
            if spill is not None:
                spill.write(batch)
            # A frame's idx is ascending and the parts' texels are contiguous: a part has
            # samples in a frame where its slice of that frame's idx is not empty.
            for idx in np.split(batch.idx, np.cumsum(batch.counts)[:-1]):
                frames_used[:] += np.diff(np.searchsorted(idx, texels.offsets)) > 0
            samples[batch.frames] = batch.counts
            yield batch

    gains = np.ones((n, 3))
    # The samples are read again by the reweighted passes and by the gain fit.
    with _SampleSpill() if passes > 1 or cfg.frame_gain else contextlib.nullcontext() as spill:
        mean = None
        for j in range(passes):
            sums = _merge(first_pass(spill) if j == 0 else spill.read(), inputs, cfg, texels, mean)
            mean = sums[1:].T / np.maximum(sums[0], 1e-300)[:, None]
            if progress and j > 0:
                progress((j + 1) * n, passes * n)
        if cfg.frame_gain:
            _fit_frame_gains(spill.read(), mean, cfg, gains)
    weight, colour = sums[0], np.ascontiguousarray(sums[1:].T)
    walker_mean = colour.sum(axis=0) / weight.sum() if weight.sum() > 0 else None
    return _finish(inputs, cfg, texels, weight, colour, frames_used, samples, walker_mean, _fill_gains(gains, samples))


def _frame_samples_of_shot(
    frames: Iterator[np.ndarray], masks: Iterator[np.ndarray] | None, inputs: TextureInputs, cfg: TextureConfig,
    texels: _Texels, progress: Callable[[int, int], None] | None,
) -> Iterator[_FrameSamples]:
    """The samples of every frame that has some (`_FrameSamples`), in order; the frames and
    masks checked."""
    n = inputs.frame_count
    w, h = inputs.image_size
    cos_min = float(np.cos(np.radians(cfg.max_view_angle_deg)))
    erode = np.ones((2 * cfg.mask_erosion_px + 1,) * 2, np.uint8) if cfg.mask_erosion_px else None
    inset = np.ones((2 * cfg.gain_interior_px + 1,) * 2, np.uint8) if cfg.gain_interior_px else None
    k = -1
    for k, frame in enumerate(frames):
        if k >= n:
            raise ValueError(f"more frames than the {n} the stage describes")
        if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame {k}: expected uint8 ({h}, {w}, 3), got {frame.dtype} {frame.shape}")
        mask = None
        if masks is not None:
            mask = next(masks, None)
            if mask is None:
                raise ValueError(f"the walker masks end at frame {k}, before the {n} frames")
            if mask.shape != (h, w):
                raise ValueError(f"mask {k}: expected ({h}, {w}), got {mask.shape}")
            if erode is not None:
                mask = cv2.erode(mask.astype(np.uint8), erode).astype(bool)
        if mask is None or mask.any():  # an empty mask: the walker absent or hidden, nothing to take
            idx, xy, cos = _frame_samples(inputs, texels, k, cfg, cos_min, mask)
            if len(idx):
                view = (cos.astype(np.float64) ** cfg.view_weight_power).astype(np.float32)
                interior = np.ones(len(idx), dtype=bool)
                if mask is not None and inset is not None:
                    core = cv2.erode(np.ascontiguousarray(mask, dtype=np.uint8), inset)
                    interior = core[xy[:, 1].astype(np.int64), xy[:, 0].astype(np.int64)] > 0
                yield k, idx.astype(np.int32), _bilinear_linear(frame, xy), view, interior
        if progress:
            progress(k + 1, n)
    if k + 1 != n:
        raise ValueError(f"got {k + 1} frames, the stage describes {n}")


def _merge(batches: Iterable[_SampleBatch], inputs: TextureInputs, cfg: TextureConfig, texels: _Texels,
           mean: np.ndarray | None) -> np.ndarray:
    """One merge pass over the shot's sample batches: sums (4, texels) of the weights, then
    weight × R, G, B. Given the previous pass's (texels, 3) linear `mean`, each frame's samples
    also weigh (RMS residual against it)^−frame_weight_power."""
    sums = np.zeros((4, texels.count))
    anchors = np.fromiter(inputs.anchor_frames, np.int64, len(inputs.anchor_frames))
    for b in batches:
        rgb = b.rgb.astype(np.float64)
        boost = np.where(np.isin(b.frames, anchors), cfg.anchor_weight, 1.0)
        if mean is not None:
            # A frame whose walker departs from the merged texture as a whole (its pose
            # misregistered, the light on her changed) counts less: the texture then fits
            # the frames that agree with each other instead of smearing towards the odd ones.
            d = np.take(mean, b.idx, axis=0)  # take: several times faster than mean[b.idx]
            d -= rgb
            d *= d
            sq = d[:, 0] + d[:, 1] + d[:, 2]  # faster than d.sum(axis=1) over 3 columns
            starts = np.concatenate([[0], np.cumsum(b.counts)[:-1]])
            rms = np.sqrt(np.add.reduceat(sq, starts) / b.counts)
            boost /= (rms + _RMS_FLOOR) ** cfg.frame_weight_power
        wgt = np.repeat(boost, b.counts) * b.view_weight
        # A frame gives a texel at most one sample, so each sum grows by one term per frame
        # that sees the texel, in frame order.
        sums[0] += np.bincount(b.idx, wgt, minlength=texels.count)
        for c in range(3):
            sums[1 + c] += np.bincount(b.idx, wgt * rgb[:, c], minlength=texels.count)
    return sums


def _fit_frame_gains(batches: Iterable[_SampleBatch], texture: np.ndarray, cfg: TextureConfig,
                     gains: np.ndarray) -> None:
    """Each frame's light on the walker as a gain per channel on the merged (texels, 3) linear
    `texture`, written into `gains` (T, 3).

    A frame's gain is the median over its samples of sample / texel, per channel, over the
    texels brighter than a fifth of the texture's median (a darker texel's ratio is mostly
    noise), shrunk towards 1 as if `gain_prior_samples` more samples had given 1 exactly, and
    clamped to [1/_GAIN_RANGE, _GAIN_RANGE]. The median, not a least-squares factor: where the
    pose is off, the samples show the background, and a least-squares gain follows its colour
    (on the synthetic shot, in constant light, least-squares gains spread 0.90–1.08 and cost
    0.06 dB of walker box; the medians' do not)."""
    lit = texture[np.any(texture > 0, axis=1)]
    if not len(lit):
        return  # no frame saw the walker: the gains stay 1
    dark = 0.2 * np.median(lit, axis=0)
    for b in batches:
        d = np.take(texture, b.idx, axis=0)
        usable = (d > dark) & b.interior[:, None]
        ratio = b.rgb / np.maximum(d, 1e-12)
        start = 0
        for k, count in zip(b.frames, b.counts):
            end = start + count
            for c in range(3):
                r = ratio[start:end, c][usable[start:end, c]]
                if len(r) >= _GAIN_MIN_SAMPLES:
                    trust = len(r) / (len(r) + cfg.gain_prior_samples)
                    gains[k, c] = trust * float(np.median(r)) + (1.0 - trust)
            start = end
    np.clip(gains, 1.0 / _GAIN_RANGE, _GAIN_RANGE, out=gains)


def _fill_gains(gains: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """(T, 3) gains with the frames that gave no samples (walker hidden or absent) taking the
    gain interpolated between their nearest frames that did (held at the ends)."""
    seen = np.flatnonzero(samples > 0)
    if not len(seen) or len(seen) == len(gains):
        return gains
    t = np.arange(len(gains))
    return np.stack([np.interp(t, seen, gains[seen, c]) for c in range(3)], axis=1)


def _finish(inputs: TextureInputs, cfg: TextureConfig, texels: _Texels, weight: np.ndarray, colour_sum: np.ndarray,
            frames_used: np.ndarray, samples: np.ndarray, walker_mean: np.ndarray | None,
            gains: np.ndarray) -> TextureResult:
    size = cfg.size
    linear: dict[int, np.ndarray] = {}
    observed: dict[str, float] = {}
    source: dict[str, str] = {}
    notes: list[str] = []
    for p, (name, atlas) in enumerate(zip(inputs.part_names, inputs.atlases)):
        sl = slice(texels.offsets[p], texels.offsets[p + 1])
        part_weight, part_colour = weight[sl], colour_sum[sl]
        seen_texels = part_weight > 0
        observed[name] = float(seen_texels.sum()) / (size * size)
        if observed[name] < max(cfg.min_observed_fraction, 1e-12):
            continue
        colour = np.zeros((size * size, 3))
        seen = np.zeros(size * size, dtype=bool)
        colour[atlas.texel[seen_texels]] = part_colour[seen_texels] / part_weight[seen_texels, None]
        seen[atlas.texel[seen_texels]] = True
        linear[p] = _fill_unseen(colour.reshape(size, size, 3), seen.reshape(size, size))
        source[name] = "video"
    fallback = walker_mean if walker_mean is not None else np.full(3, 0.18)
    for p, name in enumerate(inputs.part_names):
        if p in linear:
            continue
        twin = inputs.mirror[p] if inputs.mirror else p
        if twin != p and twin in linear and source[inputs.part_names[twin]] == "video":
            linear[p] = linear[twin]
            source[name] = f"mirrored from {inputs.part_names[twin]}"
        else:
            linear[p] = np.broadcast_to(fallback, (size, size, 3)).copy()
            source[name] = "walker mean colour"
        seen_how = "no frame shows" if observed[name] == 0 else f"frames show {observed[name]:.1%} of"
        notes.append(f"texture: {seen_how} {name}; its texture is {source[name]}")
    textures = {name: linear_to_srgb8(linear[p]) for p, name in enumerate(inputs.part_names)}
    return TextureResult(
        textures=textures,
        observed_fraction=observed,
        frames_used={name: int(v) for name, v in zip(inputs.part_names, frames_used)},
        source=source,
        samples_per_frame=samples,
        frame_gain=gains.astype(np.float32),
        notes=tuple(notes),
    )
