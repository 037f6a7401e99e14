"""Movers: per-frame foreground mask and its connected regions (paper §IV, walker detection).

Cheng & Moura detect the walker from the difference between each frame and the background
mosaic warped into that frame, plus the frame-to-frame motion, cleaned up by morphology; they
omit the details. What this module does, and why:

1. Difference: per-channel absolute difference of 8-bit R'G'B' code values, the largest of the
   three channels. Gamma-encoded values keep sensor and compression noise roughly uniform
   across brightness, which one threshold needs (in linear light a dark-trousers-on-grass
   difference would be tiny and a sky difference huge); taking the largest channel finds a
   walker that matches the background's brightness but not its colour. (Y'CrCb with weighted
   chroma scored the same on the synthetic shots and costs three colour conversions.)
2. Slow lighting change / auto exposure: the background is scaled by the frame's global gain
   (median frame/background ratio over a sparse sample of background pixels) first.
3. Small misregistration: each channel's difference is reduced by `tolerance_px` times the
   background's local range (its 3×3 morphological gradient: what a one-pixel shift can change
   across a sharp edge), so a pixel whose value the background reaches by a fraction of a
   pixel's shift is not foreground: the
   "small-displacement tolerance" of classical background subtraction, absorbing the
   registration's sub-pixel error and resampling at background edges.
4. Adaptive threshold: the robust noise level σ = 1.4826·median of the difference over a
   sparse sample of background pixels (most pixels are background), with hysteresis: regions above
   max(low_floor, k_lo·σ) are kept when they hold a seed above max(high_floor, k_hi·σ), so faint
   parts of the silhouette count only when joined to a confident part.
5. Motion: the difference to the previous frame (registered into this frame by the caller,
   `previous_in_frame`) also seeds the hysteresis, and alone marks movers where no
   background is known (mosaic not covered there).
6. Edge by coverage: a pixel within one pixel of the silhouette's edge is kept when its
   difference reaches half of the local foreground contrast (the mean difference of the
   silhouette's interior nearby): an antialiased or blurred edge pixel then counts as walker
   when the walker covers about half of it, instead of wherever the contrast is high enough
   to clear a fixed threshold (which inflates high-contrast edges and erodes faint ones).
   This lifted the median IoU against the true silhouette on synthetic shots from 0.82 to 0.91.
7. Morphology: a small closing joins the silhouette's pieces, small holes are filled (larger
   enclosed regions, e.g. between the legs, are real background), specks are dropped.
8. Cast shadows (optional, off by default): candidate pixels darker than the background by a
   luma ratio in a band, with the background's chromaticity (a shadow dims, it does not
   recolour), are dropped (after Cucchiara et al., "Detecting moving objects, ghosts and
   shadows in video streams", PAMI 2003). On the Sports2D clip it removed the walker's grey
   trousers along with her shadow, and on the synthetic shots her dark clothes; off, only a
   short shadow at the feet remains.

Steps 6–7 run on windows around the movers (a few % of the frame), which keeps the whole mask
near 3 ms at 640×360. Thresholds scale with the raster (fractions of its height or area), so the
defaults hold from 240 to 720 lines. Pure numpy/OpenCV; one frame at a time; no state.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from stages.preprocess.pixels import homography_ours_to_cv
from stages.preprocess.quantiles import median
from stages.preprocess.types import Blob
from stages.preprocess.walker_config import MoverConfig

_MAD_TO_SIGMA = 1.4826
_ONES3 = np.ones((3, 3), np.uint8)
_ONES_1X3 = np.ones((1, 3), np.uint8)
_COARSE = 4
"""Block size of the coarse pass that finds the regions worth processing at full resolution."""
_EDGE_WINDOW = 7
"""Window (px) over which the local foreground contrast of an edge pixel is averaged."""


@dataclass(frozen=True)
class MoverBlob(Blob):
    """A Blob with the one shape measure walker selection needs beyond the shared fields.

    (Proposed for `Blob` itself; a subclass here so that `types.py` stays unchanged.)
    """

    lower_width: float = float("nan")
    """Horizontal extent (px) of the region's lowest third of rows: the legs' spread, which
    oscillates at the step frequency in a walking silhouette."""


def _check_image(name: str, image: np.ndarray, shape: tuple[int, int] | None = None) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{name}: expected uint8 (H, W, 3) R'G'B' code values, got {image.dtype} {image.shape}")
    if shape is not None and image.shape[:2] != shape:
        raise ValueError(f"{name}: expected shape {shape + (3,)}, got {image.shape}")
    return image


def _check_mask(name: str, mask: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray | None:
    if mask is None:
        return None
    mask = np.asarray(mask)
    if mask.shape != shape:
        raise ValueError(f"{name}: expected bool {shape}, got {mask.dtype} {mask.shape}")
    return mask.astype(bool, copy=False)


def _channel_max(e: np.ndarray) -> np.ndarray:
    """uint8 (H, W): the largest of the three channels of uint8 (H, W, 3) `e`."""
    h, w = e.shape[:2]
    # A 1×3 dilation along the interleaved row puts max(R, G, B) of each pixel on its G
    # sample: one pass over the data instead of a split into planes (15× faster).
    row_max = cv2.dilate(np.ascontiguousarray(e).reshape(h, w * 3), _ONES_1X3)
    return np.ascontiguousarray(row_max[:, 1::3])


def _spread(b: np.ndarray, tolerance: float) -> np.ndarray | None:
    """uint8 (H, W, 3): `tolerance` × b's local range (3×3 morphological gradient), or None."""
    if tolerance <= 0:
        return None
    return cv2.convertScaleAbs(cv2.morphologyEx(b, cv2.MORPH_GRADIENT, _ONES3), alpha=float(tolerance))


def background_spread(background: np.ndarray, config: MoverConfig) -> np.ndarray | None:
    """The misregistration allowance of step 3 for `background` (uint8 (H, W, 3), or None when
    `tolerance_px` is 0), for a caller that hands the same background to `mover_mask` for many
    frames (a static camera): computed once, it saves a third of the mask's cost."""
    return _spread(_check_image("background", background), float(config.tolerance_px))


def _difference(f: np.ndarray, b: np.ndarray, tolerance: float, spread: np.ndarray | None = None) -> np.ndarray:
    """uint8 (H, W): the largest channel difference, less `tolerance` × b's local range
    (`spread`, when the caller has it already)."""
    e = cv2.absdiff(f, b)
    if tolerance > 0:
        e = cv2.subtract(e, _spread(b, tolerance) if spread is None else spread)
    return _channel_max(e)


def _shadow(f: np.ndarray, b: np.ndarray, idx: tuple[np.ndarray, np.ndarray], cfg: MoverConfig) -> np.ndarray:
    """bool per candidate pixel `idx`: darker than the background, with its chromaticity."""
    fv = f[idx].astype(np.float32)
    bv = b[idx].astype(np.float32) + 1.0
    ratio = fv / bv
    mean = ratio.mean(axis=1)
    dimmed = (mean >= cfg.shadow_min_ratio) & (mean <= cfg.shadow_max_ratio)
    same_hue = np.max(np.abs(fv - bv * mean[:, None]), axis=1) <= cfg.shadow_chroma_tolerance
    return dimmed & same_hue


def _refine_edge(mask: np.ndarray, diff: np.ndarray, floor: float) -> np.ndarray:
    """Decide the pixels within one pixel of the silhouette's edge by coverage (step 6)."""
    m8 = mask.view(np.uint8)
    inner = cv2.erode(m8, _ONES3)
    band = cv2.dilate(m8, _ONES3).astype(bool) & ~inner.astype(bool)
    if not band.any():
        return mask
    k = (_EDGE_WINDOW, _EDGE_WINDOW)
    d = diff.astype(np.float32)
    inner_f = inner.astype(np.float32)
    mask_f = m8.astype(np.float32)
    num_i = cv2.boxFilter(d * inner_f, -1, k, normalize=False)
    den_i = cv2.boxFilter(inner_f, -1, k, normalize=False)
    num_m = cv2.boxFilter(d * mask_f, -1, k, normalize=False)
    den_m = cv2.boxFilter(mask_f, -1, k, normalize=False)
    # Parts too thin to have an interior (an arm, a foot) use all their pixels nearby.
    contrast = np.where(den_i >= 3, num_i / np.maximum(den_i, 1), num_m / np.maximum(den_m, 1))
    keep = band & (d >= np.maximum(0.5 * contrast, floor)) & (den_m > 0)
    return inner.astype(bool) | keep


def _fill_small_holes(mask: np.ndarray, max_area: int) -> np.ndarray:
    """Fill background regions enclosed by foreground (not reaching the window's border) that
    are smaller than `max_area` pixels."""
    if max_area <= 0:
        return mask
    _, labels, stats, _ = cv2.connectedComponentsWithStats((~mask).view(np.uint8), connectivity=4)
    h, w = mask.shape
    x, y, bw, bh, area = (stats[:, i] for i in range(5))
    hole = (x > 0) & (y > 0) & (x + bw < w) & (y + bh < h) & (area < max_area)
    hole[0] = False  # label 0 is the foreground itself
    return mask | hole[labels]


def _drop_specks(mask: np.ndarray, min_area: int, origin: tuple[int, int], full_shape: tuple[int, int],
                 frame_index: int) -> tuple[np.ndarray, list[MoverBlob]]:
    """The regions of `mask` (a window at `origin` (x0, y0) of a `full_shape` raster) with at
    least `min_area` pixels, and their records (`blobs`, from the same labelling)."""
    _, labels, stats, cents = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_area
    keep[0] = False
    records = _region_records(labels, stats, cents, np.flatnonzero(keep), origin, full_shape, frame_index)
    return keep[labels], records


def _region_records(labels: np.ndarray, stats: np.ndarray, cents: np.ndarray, wanted: np.ndarray,
                    origin: tuple[int, int], full_shape: tuple[int, int], frame_index: int) -> list[MoverBlob]:
    """MoverBlobs of the `wanted` labels of one labelling (connectedComponentsWithStats) of a
    window at `origin` (x0, y0) of a raster of `full_shape` (H, W)."""
    x0, y0 = origin
    h, w = full_shape
    out = []
    for i in wanted.tolist():
        x, y, bw, bh, area = (int(v) for v in stats[i])
        y_low = y + (2 * bh) // 3
        cols = np.flatnonzero(np.any(labels[y_low:y + bh, x:x + bw] == i, axis=0))
        gx, gy = x0 + x, y0 + y
        # The centroid from the region's exact coordinate sums in the raster (OpenCV's is their
        # quotient in the window, exact to an ulp): the same wherever the window starts.
        sx, sy = (round(float(c) * area) for c in cents[i])
        out.append(MoverBlob(
            frame=int(frame_index),
            bbox=(float(gx), float(gy), float(gx + bw), float(gy + bh)),
            area=float(area),
            centroid=((sx + area * x0) / area + 0.5, (sy + area * y0) / area + 0.5),
            touches_edge=bool(gx == 0 or gy == 0 or gx + bw == w or gy + bh == h),
            lower_width=float(cols[-1] - cols[0] + 1) if cols.size else 0.0,
        ))
    return out


def _largest_first(found: list[MoverBlob]) -> list[MoverBlob]:
    """Blobs by decreasing area; equal areas top to bottom, then left to right (an order that
    does not depend on how the mask was split into windows)."""
    return sorted(found, key=lambda b: (-b.area, b.bbox[1], b.bbox[0], b.centroid))


def _merge_boxes(boxes: list[tuple[int, int, int, int]], margin: int, w: int, h: int) -> list[tuple[int, int, int, int]]:
    """Grow (x0, y0, x1, y1) boxes by `margin`, clip them to the raster, merge those that
    overlap until none do (a merged box can reach one already passed)."""
    grown = [[max(0, x0 - margin), max(0, y0 - margin), min(w, x1 + margin), min(h, y1 + margin)]
             for x0, y0, x1, y1 in boxes]
    i = 0
    while i < len(grown):
        a = grown[i]
        for j in range(len(grown)):
            b = grown[j]
            if j != i and a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                grown[min(i, j)] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                del grown[max(i, j)]
                i = min(i, j)
                break
        else:
            i += 1
    return [(a[0], a[1], a[2], a[3]) for a in grown]


def _block_counts(mask: np.ndarray) -> np.ndarray:
    """uint8 (ceil(H / _COARSE), ceil(W / _COARSE)): the pixels of `mask` in each block."""
    h, w = mask.shape
    f = _COARSE
    hc, wc = -(-h // f), -(-w // f)
    # f² per pixel: the block's average (INTER_AREA, an exact integer factor) is its count.
    m8 = mask.view(np.uint8) * np.uint8(f * f)
    if (hc * f, wc * f) != (h, w):
        padded = np.zeros((hc * f, wc * f), np.uint8)
        padded[:h, :w] = m8
        m8 = padded
    return cv2.resize(m8, (wc, hc), interpolation=cv2.INTER_AREA)


def _max_pool(mask: np.ndarray) -> np.ndarray:
    """uint8 (ceil(H / _COARSE), ceil(W / _COARSE)): 1 where a block holds a pixel of `mask`."""
    return (_block_counts(mask) > 0).view(np.uint8)


def _coarse_regions(mask: np.ndarray, min_area: int = 1, seeds: np.ndarray | None = None
                    ) -> list[tuple[int, int, int, int, np.ndarray]]:
    """Split a sparse mask into its coarse regions: [(x0, y0, x1, y1, bool sub-mask)].

    Coarse regions with fewer than `min_area` pixels of the mask are left out (no region of
    the mask in them can have that area), and so are those without a pixel of `seeds` & `mask`
    when `seeds` (bool, the mask's shape) is given.

    The mask is max-pooled by `_COARSE` and labelled there (8-connected), which costs a
    sixteenth of labelling the raster; every 8-connected region of the mask lies inside one
    coarse region, and each sub-mask holds exactly the mask's pixels of its coarse region.
    """
    h, w = mask.shape
    f = _COARSE
    counts = _block_counts(mask)
    n, labels, stats, _ = cv2.connectedComponentsWithStats((counts > 0).view(np.uint8), connectivity=8)
    # Selected in vectorised tests: a noisy low-threshold mask has a hundred coarse regions a
    # frame, a quarter of them with a seed and most of those a few pixels of noise, and a
    # Python step each was half of the mask's cost.
    wanted = np.bincount(labels.ravel(), counts.ravel(), minlength=n) >= min_area
    wanted[0] = False
    if seeds is not None:
        seeded = np.zeros(n, bool)
        seeded[labels[_max_pool(seeds & mask) > 0]] = True
        wanted &= seeded
    out = []
    for j, (cx, cy, cw, ch) in zip(np.flatnonzero(wanted).tolist(), stats[wanted, :4].tolist()):
        x0, y0, x1, y1 = cx * f, cy * f, min(w, (cx + cw) * f), min(h, (cy + ch) * f)
        block = labels[cy:cy + ch, cx:cx + cw]
        sub = mask[y0:y1, x0:x1]
        # Blocks of label 0 hold no mask pixel: only another region's blocks need masking out.
        if np.any((block != j) & (block != 0)):
            own = np.repeat(np.repeat(block == j, f, axis=0), f, axis=1)
            sub = sub & own[: y1 - y0, : x1 - x0]
        else:
            sub = sub.copy()
        out.append((x0, y0, x1, y1, sub))
    return out


@dataclass(frozen=True)
class _FrameStats:
    gain: float
    t_low: float
    t_high: float
    t_motion: float


def _frame_stats(frame, background, valid, previous, pvalid, cfg: MoverConfig) -> _FrameStats:
    """Gain and thresholds from a sparse sample of the whole frame (so that a window of it,
    `roi`, is thresholded exactly as the whole frame would be)."""
    step = max(1, int(cfg.sample_step))
    f8 = np.ascontiguousarray(frame[::step, ::step])
    b8 = np.ascontiguousarray(background[::step, ::step])
    vs = None if valid is None else valid[::step, ::step]
    gain = 1.0
    if cfg.gain_compensation:
        fs, bs = f8.astype(np.float32), b8.astype(np.float32)
        # Sums of three code values are exact in float32, in any order.
        fsum, bsum = fs[..., 0] + fs[..., 1] + fs[..., 2], bs[..., 0] + bs[..., 1] + bs[..., 2]
        use = (bsum > 48) & (bsum < 720) & (fsum < 750)
        if vs is not None:
            use &= vs
        if use.sum() >= 64:
            gain = float(np.clip(median(fsum[use] / bsum[use]), 0.5, 2.0))
        if abs(gain - 1.0) <= 0.005:
            gain = 1.0
    # Without a gain the differences are whole code values: OpenCV's on uint8 are the same.
    if gain == 1.0:
        d = _channel_max(cv2.absdiff(f8, b8)).astype(np.float32)
    else:
        a = np.abs(f8.astype(np.float32) - gain * b8.astype(np.float32))
        d = np.maximum(np.maximum(a[..., 0], a[..., 1]), a[..., 2])  # (numpy's max over 3 is 20x slower)
    d = d if vs is None else d[vs]
    sigma = _MAD_TO_SIGMA * median(d) if d.size else 0.0
    t_motion = float("inf")
    if previous is not None:
        ms = _channel_max(cv2.absdiff(f8, np.ascontiguousarray(previous[::step, ::step]))).astype(np.float32)
        if pvalid is not None:
            ms = ms[pvalid[::step, ::step]]
        m_sigma = _MAD_TO_SIGMA * median(ms) if ms.size else 0.0
        t_motion = max(cfg.motion_floor, cfg.motion_sigmas * m_sigma)
    return _FrameStats(gain, max(cfg.low_floor, cfg.low_sigmas * sigma), max(cfg.high_floor, cfg.high_sigmas * sigma), t_motion)


def mover_mask(
    frame: np.ndarray,
    background: np.ndarray,
    valid: np.ndarray | None = None,
    previous_frame: np.ndarray | None = None,
    config: MoverConfig = MoverConfig(),
    previous_valid: np.ndarray | None = None,
    roi: tuple[float, float, float, float] | None = None,
    spread: np.ndarray | None = None,
) -> np.ndarray:
    """Foreground (mover) mask of one frame.

    Args:
        frame: uint8 (H, W, 3) R'G'B' code values, the processing raster of frame k.
        background: uint8 (H, W, 3), the background (mosaic) warped into frame k.
        valid: bool (H, W), where `background` is known (None: everywhere).
        previous_frame: uint8 (H, W, 3), frame k-1 already registered into frame k's pixels
            (`previous_in_frame`), or None (no motion cue, e.g. at k = 0).
        config: thresholds and morphology (`MoverConfig`).
        previous_valid: bool (H, W), where `previous_frame` is defined (None: everywhere).
        roi: (x0, y0, x1, y1) walkcap pixels, or None. When given, only this window (grown by
            a quarter of its size on each side) is computed; thresholds still come from the
            whole frame, so inside the window the mask equals the whole-frame one except for
            regions that reach beyond the grown window. For a second pass that only needs the
            walker (its box from `WalkerTrack.bbox`): about a fifth of the cost.
        spread: `background_spread(background, config)` of this very background, or None
            (computed here). Used only where the background is taken as it is (no gain
            compensation or blur applies to it in this frame); the mask is the same either way.

    Returns:
        bool (H, W): True on movers (the walker and any other moving thing).
    """
    frame, background, valid, previous_frame, pvalid, stats, spread = _inputs(
        frame, background, valid, previous_frame, previous_valid, spread, config)
    shape = frame.shape[:2]
    if roi is None:
        return _mask(frame, background, valid, previous_frame, pvalid, config, stats, shape, spread)[0]
    h, w = shape
    rx0, ry0, rx1, ry1 = (float(v) for v in roi)
    gx, gy = 0.25 * (rx1 - rx0) + 8, 0.25 * (ry1 - ry0) + 8
    x0, y0 = int(np.clip(np.floor(rx0 - gx), 0, w)), int(np.clip(np.floor(ry0 - gy), 0, h))
    x1, y1 = int(np.clip(np.ceil(rx1 + gx), 0, w)), int(np.clip(np.ceil(ry1 + gy), 0, h))
    out = np.zeros(shape, bool)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return out
    win = (slice(y0, y1), slice(x0, x1))
    crop = lambda a: None if a is None else np.ascontiguousarray(a[win])
    out[win] = _mask(crop(frame), crop(background), crop(valid), crop(previous_frame), crop(pvalid), config, stats,
                     shape, crop(spread))[0]
    return out


def mover_mask_and_blobs(
    frame: np.ndarray,
    background: np.ndarray,
    frame_index: int,
    valid: np.ndarray | None = None,
    previous_frame: np.ndarray | None = None,
    config: MoverConfig = MoverConfig(),
    previous_valid: np.ndarray | None = None,
    spread: np.ndarray | None = None,
) -> tuple[np.ndarray, list[MoverBlob]]:
    """`mover_mask` of the whole frame (the same arguments) and `blobs(mask, frame_index)`,
    the records taken from the labelling that drops the mask's specks instead of a labelling
    of their own (a tenth of the mask's cost)."""
    frame, background, valid, previous_frame, pvalid, stats, spread = _inputs(
        frame, background, valid, previous_frame, previous_valid, spread, config)
    return _mask(frame, background, valid, previous_frame, pvalid, config, stats, frame.shape[:2], spread, frame_index)


def _inputs(frame, background, valid, previous_frame, previous_valid, spread, config: MoverConfig):
    """`mover_mask`'s arguments checked, all-True masks as None, and the frame's statistics:
    (frame, background, valid, previous_frame, previous_valid, _FrameStats, spread)."""
    frame = _check_image("frame", frame)
    shape = frame.shape[:2]
    background = _check_image("background", background, shape)
    valid = _check_mask("valid", valid, shape)
    if valid is not None and valid.all():
        valid = None
    pvalid = None
    if previous_frame is not None:
        previous_frame = _check_image("previous_frame", previous_frame, shape)
        pvalid = _check_mask("previous_valid", previous_valid, shape)
        if pvalid is not None and pvalid.all():  # (a static camera's previous frame)
            pvalid = None
    stats = _frame_stats(frame, background, valid, previous_frame, pvalid, config)
    if spread is not None and (stats.gain != 1.0 or config.blur_sigma_px > 0 or config.tolerance_px <= 0):
        spread = None  # the background changes before the difference: its spread with it
    if spread is not None:
        spread = _check_image("spread", spread, shape)
    return frame, background, valid, previous_frame, pvalid, stats, spread


def _mask(f, b, valid, p, pvalid, cfg: MoverConfig, stats: _FrameStats, full_shape: tuple[int, int],
          spread: np.ndarray | None = None, frame_index: int = 0) -> tuple[np.ndarray, list[MoverBlob]]:
    """The mask of (a window of) a frame, and its regions' records (`blobs`; window
    coordinates); sizes scale with the whole raster `full_shape`."""
    h, w = full_shape
    shape = f.shape[:2]
    if cfg.blur_sigma_px > 0:
        f = cv2.GaussianBlur(f, (0, 0), cfg.blur_sigma_px)
        b = cv2.GaussianBlur(b, (0, 0), cfg.blur_sigma_px)
    if stats.gain != 1.0:
        b = cv2.convertScaleAbs(b, alpha=stats.gain)
    diff = _difference(f, b, float(cfg.tolerance_px), spread)
    if valid is not None:
        diff[~valid] = 0
    t_low, t_high = stats.t_low, stats.t_high
    low = diff > t_low
    seeds = diff > t_high

    if p is not None:
        if cfg.blur_sigma_px > 0:
            p = cv2.GaussianBlur(p, (0, 0), cfg.blur_sigma_px)
        motion = _channel_max(cv2.absdiff(f, p))
        if pvalid is not None:
            motion[~pvalid] = 0
        moving = motion > stats.t_motion
        seeds |= moving
        if valid is not None:
            # No background here: the motion alone says where the movers are.
            low |= moving & ~valid

    if cfg.shadow_suppression:
        idx = np.nonzero(low)
        if idx[0].size:
            shadow = _shadow(f, b, idx, cfg)
            low[idx[0][shadow], idx[1][shadow]] = False

    min_area = max(1, int(cfg.min_blob_frac * h * w))
    kept = np.zeros(shape, bool)
    boxes = []
    for x0, y0, x1, y1, sub_low in _coarse_regions(low, max(1, min_area // 2), seeds):
        sub_seeds = seeds[y0:y1, x0:x1] & sub_low
        n, labels, cc_stats, _ = cv2.connectedComponentsWithStats(sub_low.view(np.uint8), connectivity=8)
        keep = np.zeros(n, bool)
        keep[labels[sub_seeds]] = True  # hysteresis: regions holding a seed
        keep[0] = False
        keep &= cc_stats[:, cv2.CC_STAT_AREA] >= max(1, min_area // 2)
        if keep.any():
            kept[y0:y1, x0:x1] |= keep[labels]
            boxes += [(x0 + int(x), y0 + int(y), x0 + int(x + bw), y0 + int(y + bh)) for x, y, bw, bh, _ in cc_stats[keep]]

    radius = max(1, round(cfg.close_radius_frac * h))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    max_hole = int(cfg.max_hole_frac * h * w)
    edge_floor = cfg.edge_floor_fraction * t_low
    out = np.zeros(shape, bool)
    # Steps 6–7 are local, so on windows with this margin they give the whole-frame result.
    margin = _EDGE_WINDOW // 2 + radius + 2
    found: list[MoverBlob] = []
    for x0, y0, x1, y1 in _merge_boxes(boxes, margin, shape[1], shape[0]):
        sub = kept[y0:y1, x0:x1]
        sub = _refine_edge(sub, diff[y0:y1, x0:x1], edge_floor)
        sub = cv2.morphologyEx(sub.view(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
        sub = _fill_small_holes(sub, max_hole)
        # The windows are apart by more than the closing's reach: each region of the mask lies
        # in one window, and its record comes from that window's labelling.
        regions, records = _drop_specks(sub, min_area, (x0, y0), shape, frame_index)
        out[y0:y1, x0:x1] |= regions
        found += records
    return out, _largest_first(found)


def previous_in_frame(
    previous_frame: np.ndarray, previous_to_current: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Register frame k-1 into frame k's pixels for `mover_mask`'s motion cue.

    Args:
        previous_frame: uint8 (H, W, 3) frame k-1.
        previous_to_current: (3, 3) homography from frame k-1 to frame k pixels (walkcap
            convention), e.g. inv(motion.to_reference[k]) @ motion.to_reference[k-1].

    Returns:
        (uint8 (H, W, 3) warped frame, bool (H, W) where it is defined).
    """
    previous_frame = _check_image("previous_frame", previous_frame)
    h, w = previous_frame.shape[:2]
    if np.array_equal(previous_to_current / previous_to_current[2, 2], np.eye(3)):  # static camera
        return previous_frame, np.ones((h, w), bool)
    hcv = homography_ours_to_cv(previous_to_current)
    warped = cv2.warpPerspective(previous_frame, hcv, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    ones = np.full((h, w), 255, np.uint8)
    defined = cv2.warpPerspective(ones, hcv, (w, h), flags=cv2.INTER_NEAREST, borderValue=0) > 0
    return warped, defined


def blobs(mask: np.ndarray, frame_index: int, min_area: int = 1) -> list[MoverBlob]:
    """Connected regions (8-connected) of a mover mask, largest first.

    Args:
        mask: bool (H, W) from `mover_mask`.
        frame_index: k, stored in each Blob.
        min_area: regions with fewer pixels are skipped.

    Returns:
        MoverBlobs (Blobs) with bbox (x0, y0, x1, y1) in walkcap pixels (corner origin: pixel
        i spans [i, i+1)), area in px, centroid (walkcap pixels), touches_edge when the region
        reaches the raster's border, and lower_width: the horizontal extent (px) of the
        region's lowest third of rows, the leg-spread cue of walker selection.
    """
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"mask: expected bool (H, W), got {mask.dtype} {mask.shape}")
    out: list[MoverBlob] = []
    for x0, y0, _, _, sub in _coarse_regions(mask.astype(bool, copy=False), min_area):
        _, labels, stats, cents = cv2.connectedComponentsWithStats(sub.view(np.uint8), connectivity=8)
        wanted = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= min_area)
        out += _region_records(labels, stats, cents, wanted[wanted > 0], (x0, y0), mask.shape, frame_index)
    return _largest_first(out)
