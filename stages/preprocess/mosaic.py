"""Background mosaic (paper §IV): a robust temporal statistic of the registered frames, movers
excluded, over the union of all views, in frame 0's pixel coordinates (scaled by
`MosaicConfig.scale`).

Cheng & Moura build the background as a temporal median of the registered frames. A median over
every frame needs every frame at once; we keep memory bounded with a RESERVOIR of frames chosen
in advance from the geometry alone (the registration is known before this pass):

1. Geometry: the footprint of every frame in the mosaic (its corners through
   reference_to_mosaic · H_k), their union (clipped to `max_extent_frames` around frame 0),
   and the scale (reduced if the mosaic would exceed `max_pixels`).
2. Schedule: the mosaic is cut into `selection_cell_px` cells; for each cell the frames that
   see it are split into K equal runs in time and the middle frame of each run is chosen. The
   union of the chosen frames is the reservoir; K (≤ `samples_per_pixel`) is the largest for
   which the reservoir stays within `reservoir_frames` / `reservoir_bytes`. So every part of
   the background gets up to K samples spread EVENLY over the time it is in view, whether
   the camera is static (K evenly spaced frames of the shot) or pans (the frames a region is
   seen in differ from region to region). A per-pixel streaming estimate (running median
   approximations such as McFarlane & Schofield's ±1 update) was rejected: it converges slowly,
   has no exact answer to test against, and costs a warp per frame; the reservoir costs one
   warp per kept frame and gives the exact median of its samples.
3. Pass over the frames: a chosen frame (and its mover mask, dilated) is copied into the
   reservoir; the others are skipped at no cost.
4. Robust statistic, tile by tile (bounded working set): each kept frame is warped into the
   tile in LINEAR light (pipeline.colourspace's sRGB decode; interpolation is an average, so
   it is done on linear values), samples on a mover or near the frame border are dropped, the
   per-channel median of the remaining samples is taken, and the samples within
   `inlier_tolerance` sRGB code values of it in every channel are averaged (in linear light).
   The median rejects a walker that covers a pixel less than half of the time it is seen even
   without masks; the average of the inliers then brings the noise down to the mean's.
   The result is encoded back to sRGB uint8.

`mosaic_in_frame` warps the mosaic back into a frame (for mover detection).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from functools import cache, lru_cache

import cv2
import numpy as np

from stages.preprocess.config import MosaicConfig
from stages.preprocess.pixels import homography_ours_to_cv
from stages.preprocess.types import CameraMotion, Mosaic

ProgressFn = Callable[[int, int], None]


@lru_cache(maxsize=1)
def _colour_tables() -> tuple[np.ndarray, np.ndarray]:
    """(linear × 65535 → sRGB8 (65536,) uint8, sRGB8 → linear × 65535 (256,) uint16), from
    pipeline.colourspace's tables (colour-science's encode and decode, stored: no import)."""
    from pipeline.colourspace import linear16_to_srgb8_table, srgb8_to_linear

    decode = np.rint(srgb8_to_linear(np.arange(256, dtype=np.uint8)).astype(np.float64) * 65535.0).astype(np.uint16)
    return linear16_to_srgb8_table(), decode


def _encode_lut() -> np.ndarray:
    """Linear × 65535 (uint16 index) → sRGB8, pipeline.colourspace's encode: exact for linear
    values on that grid, at the cost of one gather."""
    return _colour_tables()[0]


def _frame_rect(width: int, height: int) -> np.ndarray:
    return np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])


def _map(h: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ph = pts @ h[:, :2].T + h[:, 2]
    return ph[:, :2] / np.where(np.abs(ph[:, 2:3]) < 1e-12, 1e-12, ph[:, 2:3]), ph[:, 2]


def mosaic_geometry(motion: CameraMotion, width: int, height: int, config: MosaicConfig = MosaicConfig()) -> tuple[np.ndarray, int, int]:
    """(reference_to_mosaic (3, 3), mosaic width, mosaic height) covering every frame's view.

    Frame-0 pixels map to mosaic pixels by a scale and a shift. Footprints that cross the
    horizon of frame 0's image plane (a corner behind it) or run off towards it are clipped to
    `max_extent_frames` frame sizes around frame 0.
    """
    rect = _frame_rect(width, height)
    half = config.max_extent_frames / 2.0
    lim = np.array([[width / 2 - half * width, height / 2 - half * height],
                    [width / 2 + half * width, height / 2 + half * height]])
    pts = [rect]
    for h in np.asarray(motion.to_reference):
        p, w = _map(h, rect)
        if np.all(w > 0) and np.isfinite(p).all():
            pts.append(np.clip(p, lim[0], lim[1]))
        else:
            # Part of this view is beyond frame 0's horizon: keep what maps in front of it.
            pts.append(np.clip(np.where(w[:, None] > 0, p, np.nan), lim[0], lim[1])[w > 0])
    allp = np.concatenate(pts)
    lo = np.floor(np.nanmin(allp, axis=0))
    hi = np.ceil(np.nanmax(allp, axis=0))
    if config.scale is None:
        # Finest sampling seen: frame-0 pixels per frame pixel at each frame's centre, inverted.
        finest = 1.0
        for h in np.asarray(motion.to_reference):
            q = h @ np.array([width / 2.0, height / 2.0, 1.0])
            if q[2] <= 0:
                continue
            jac = (h[:2, :2] - np.outer(q[:2] / q[2], h[2, :2])) / q[2]
            det = abs(np.linalg.det(jac))
            if det > 1e-12:
                finest = max(finest, 1.0 / np.sqrt(det))
        scale = float(min(finest, config.max_scale))
    else:
        scale = float(config.scale)
    area = float(np.prod(hi - lo))
    if area * scale * scale > config.max_pixels:
        scale = float(np.sqrt(config.max_pixels / area))
    wm = int(np.ceil((hi[0] - lo[0]) * scale))
    hm = int(np.ceil((hi[1] - lo[1]) * scale))
    r2m = np.array([[scale, 0.0, -scale * lo[0]], [0.0, scale, -scale * lo[1]], [0.0, 0.0, 1.0]])
    return r2m, max(wm, 1), max(hm, 1)


def _footprints(motion: CameraMotion, r2m: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(T, 4, 2) footprint polygons in mosaic pixels and (T,) bool: usable (no corner behind
    frame 0's horizon: such a view cannot be put on frame 0's image plane)."""
    rect = _frame_rect(width, height)
    h = r2m @ np.asarray(motion.to_reference, dtype=np.float64)
    ph = np.einsum("tij,nj->tni", h[:, :, :2], rect) + h[:, None, :, 2]
    ok = np.all(ph[..., 2] > 0, axis=1)
    polys = ph[..., :2] / np.where(ok[:, None, None], ph[..., 2:3], 1.0)
    ok &= np.isfinite(polys).all(axis=(1, 2))
    return np.where(ok[:, None, None], polys, 0.0), ok


class _Cells:
    """Coverage cells of the mosaic: which cells a footprint covers, rasterised on demand (one
    small polygon fill per frame), so nothing per frame is kept beyond its 4 corners."""

    def __init__(self, wm: int, hm: int, cell: int):
        self.cell = cell
        self.wc, self.hc = max(1, -(-wm // cell)), max(1, -(-hm // cell))
        self.canvas = np.zeros((self.hc, self.wc), np.uint8)

    @property
    def count(self) -> int:
        return self.wc * self.hc

    def covered(self, poly: np.ndarray) -> np.ndarray:
        self.canvas[:] = 0
        # Cell (i, j) spans [j·cell, (j+1)·cell); a cell counts when its centre is inside.
        pc = np.rint(np.clip(poly / self.cell - 0.5, -1e6, 1e6) * 16).astype(np.int32)
        cv2.fillConvexPoly(self.canvas, pc, 1, lineType=cv2.LINE_8, shift=4)
        return np.flatnonzero(self.canvas)


def _schedule(cells: _Cells, polys: np.ndarray, ok: np.ndarray, counts: np.ndarray, k_samples: int) -> np.ndarray:
    """(T,) bool: frames chosen so that every cell gets the middle frame of each of K equal
    runs of the frames that see it (all of them when K or fewer see it)."""
    seen = np.zeros(cells.count, np.int64)
    chosen = np.zeros(len(polys), bool)
    for k in np.flatnonzero(ok):
        c = cells.covered(polys[k])
        if c.size == 0:
            continue
        j = seen[c]
        n = counts[c]
        b = (j * k_samples) // np.maximum(n, 1)
        mid = ((2 * b + 1) * n) // (2 * k_samples)
        if np.any(n <= k_samples) or np.any(j == mid):
            chosen[k] = True
        seen[c] += 1
    return chosen


def _check_frame(frame: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.dtype != np.uint8 or frame.shape != shape + (3,):
        raise ValueError(f"frames must be uint8 {shape + (3,)}, got {frame.dtype} {frame.shape}")
    return frame


def build_mosaic(
    frames: Iterable[np.ndarray],
    motion: CameraMotion,
    config: MosaicConfig = MosaicConfig(),
    masks: Iterable[np.ndarray] | None = None,
    progress: ProgressFn | None = None,
    frame_size: tuple[int, int] | None = None,
    workers: int = 2,
) -> Mosaic:
    """The background mosaic of a registered shot.

    Args:
        frames: iterable of uint8 (H, W, 3) sRGB frames (the processing raster the motion was
            measured on), in order; consumed once.
        motion: CameraMotion of those frames (frame k → frame 0, walkcap pixels).
        config: MosaicConfig.
        masks: optional iterable of (H, W) bool mover masks (True = mover), one per frame.
        progress: optional progress(done, total) over the frames (total = motion.frame_count).
        frame_size: (width, height) of the frames; default: taken from the first frame (the
            geometry is then computed when it arrives).
        workers: threads sharing the statistic's tiles (1 where the caller keeps the other
            core busy).

    Returns:
        Mosaic: image (Hm, Wm, 3) uint8 sRGB, covered (Hm, Wm) bool, reference_to_mosaic (3, 3).
    """
    it = iter(frames)
    mit = iter(masks) if masks is not None else None
    first = None
    if frame_size is None:
        try:
            first = np.asarray(next(it))
        except StopIteration:
            raise ValueError("build_mosaic: no frames") from None
        frame_size = (first.shape[1], first.shape[0])
    builder = MosaicBuilder(motion, frame_size, config)

    def frames_all():
        if first is not None:
            yield first
        yield from it

    for frame in frames_all():
        mask = None
        if mit is not None:
            try:
                mask = next(mit)
            except StopIteration:
                raise ValueError(f"masks ended at frame {builder.offered}, before the frames") from None
        builder.offer(frame, mask)
        if progress is not None:
            progress(builder.offered, motion.frame_count)
    return builder.finish(workers)


class MosaicBuilder:
    """A mosaic built from frames offered one at a time, in order (`build_mosaic`'s steps 1–4).

    `offer(frame, mask)` for every frame of the shot, then `finish(workers)`. Only the frames of
    the reservoir are kept, so a pass that has the frames and their mover masks at hand anyway
    (preprocess's mover detection) collects the final mosaic's samples without a pass of its
    own; the mosaic is the same as `build_mosaic`'s over the same frames and masks.
    """

    def __init__(self, motion: CameraMotion, frame_size: tuple[int, int], config: MosaicConfig | None = None):
        cfg = config or MosaicConfig()
        self.motion, self.config = motion, cfg
        self.width, self.height = width, height = frame_size
        self.r2m, self.wm, self.hm = mosaic_geometry(motion, width, height, cfg)
        self.polys, self.usable = _footprints(motion, self.r2m, width, height)
        cells = _Cells(self.wm, self.hm, max(1, int(cfg.selection_cell_px)))
        counts = np.zeros(cells.count, np.int64)
        for k in np.flatnonzero(self.usable):
            counts[cells.covered(self.polys[k])] += 1
        budget = max(1, min(cfg.reservoir_frames, cfg.reservoir_bytes // max(1, width * height * 4)))
        k_samples = max(1, cfg.samples_per_pixel)
        chosen = _schedule(cells, self.polys, self.usable, counts, k_samples)
        while chosen.sum() > budget and k_samples > 1:
            k_samples -= 1 if k_samples <= 8 else max(1, k_samples // 6)
            chosen = _schedule(cells, self.polys, self.usable, counts, k_samples)
        if chosen.sum() > budget:  # even one run per cell is too much: thin evenly
            idx = np.flatnonzero(chosen)
            keep = idx[np.linspace(0, len(idx) - 1, budget).round().astype(int)]
            chosen[:] = False
            chosen[keep] = True
        self.chosen = chosen
        self._kernel = None
        if cfg.mask_dilation_px > 0:
            r = int(cfg.mask_dilation_px)
            self._kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        # Validity: inside the frame by `border_px` (resampling there reads outside it), no mover.
        self._inside = np.zeros((height, width), np.uint8)
        b = int(np.ceil(cfg.border_px))
        self._inside[b:height - b, b:width - b] = 255
        self._reservoir: list[tuple[int, np.ndarray, np.ndarray]] = []
        self.offered = 0

    def wants(self, k: int) -> bool:
        """Whether frame k goes into the reservoir (the others are only counted)."""
        return bool(self.chosen[k] and self.usable[k])

    def offer(self, frame: np.ndarray, mask: np.ndarray | None = None) -> None:
        """The next frame (uint8 (H, W, 3)) and its bool (H, W) mover mask, or None."""
        k = self.offered
        if k >= self.motion.frame_count:
            raise ValueError(f"more frames than the motion's {self.motion.frame_count}")
        shape = (self.height, self.width)
        frame = _check_frame(frame, shape)
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != shape:
                raise ValueError(f"mask {k} is {mask.shape}, frames are {shape}")
        if self.wants(k):
            valid = self._inside
            if mask is not None and mask.any():
                m8 = mask.astype(np.uint8)
                if self._kernel is not None:
                    m8 = cv2.dilate(m8, self._kernel)
                valid = np.where(m8 > 0, 0, self._inside).astype(np.uint8)
            self._reservoir.append((k, frame.copy(), valid))
        self.offered = k + 1

    def finish(self, workers: int = 2) -> Mosaic:
        """The mosaic of the frames offered (all of the motion's); the reservoir is released."""
        if self.offered != self.motion.frame_count:
            raise ValueError(f"got {self.offered} frames, the motion has {self.motion.frame_count}")
        reservoir, self._reservoir = self._reservoir, []
        image, covered = _robust_statistic(reservoir, self.motion, self.r2m, self.polys, self.wm, self.hm,
                                           self.width, self.height, self.config, workers)
        return Mosaic(_extend_edges(image, covered, self.config.edge_fill_px), covered, self.r2m)


def _extend_edges(image: np.ndarray, covered: np.ndarray, radius: float) -> np.ndarray:
    """`image` with uncovered pixels within `radius` of a covered one set to the nearest covered
    value. The frames' outer ring (`border_px`) is never sampled, yet the plane still shows it
    in every frame: a grey fill there cost a static real plate 3.5 dB of PSNR. `covered` stays
    as it is (those pixels were not seen)."""
    if radius <= 0 or covered.all() or not covered.any():
        return image
    dist, labels = cv2.distanceTransformWithLabels((~covered).astype(np.uint8), cv2.DIST_L2, 5,
                                                   labelType=cv2.DIST_LABEL_PIXEL)
    # labels number the covered (zero) pixels in raster order; map them back to coordinates.
    ys, xs = np.nonzero(covered)
    lut_y = np.zeros(labels.max() + 1, np.int64)
    lut_x = np.zeros(labels.max() + 1, np.int64)
    lut_y[labels[ys, xs]] = ys
    lut_x[labels[ys, xs]] = xs
    fill = ~covered & (dist <= radius)
    out = image.copy()
    fy, fx = np.nonzero(fill)
    lab = labels[fy, fx]
    out[fy, fx] = image[lut_y[lab], lut_x[lab]]
    return out


def _robust_statistic(reservoir, motion, r2m, polys, wm, hm, width, height, cfg: MosaicConfig, workers: int = 1):
    """Per-pixel median + inlier mean of the reservoir, tile by tile, in linear light held as
    uint16 (value × 65535: steps far below one 8-bit code value anywhere on the sRGB curve,
    half the memory of float32, and cheaper to warp and sort). The tiles are independent
    (OpenCV and numpy release the GIL): `workers` threads take them in turn."""
    out = np.zeros((hm, wm, 3), np.uint8)
    covered = np.zeros((hm, wm), bool)
    tile = max(16, int(cfg.tile))
    flag = _interpolation(cfg.interpolation)
    bboxes = {k: (polys[k].min(0), polys[k].max(0)) for k, _, _ in reservoir}

    def one_tile(ty: int, tx: int) -> None:
        th, tw = min(tile, hm - ty), min(tile, wm - tx)
        tile_corners = np.array([[tx, ty], [tx + tw, ty], [tx + tw, ty + th], [tx, ty + th]], float)
        cols, valids = [], []
        for k, frame, valid in reservoir:
            lo, hi = bboxes[k]
            if hi[0] < tx or lo[0] > tx + tw or hi[1] < ty or lo[1] > ty + th:
                continue
            frame_to_tile = np.array([[1.0, 0, -tx], [0, 1.0, -ty], [0, 0, 1.0]]) @ r2m @ motion.to_reference[k]
            # Decode only the part of the frame that lands in the tile (plus a margin for
            # the interpolation), so the decode costs what the warp does.
            src, w_src = _map(np.linalg.inv(r2m @ motion.to_reference[k]), tile_corners)
            x0, y0, x1, y1 = 0, 0, width, height
            if np.all(w_src > 0):
                x0 = int(np.clip(np.floor(src[:, 0].min()) - 2, 0, width))
                y0 = int(np.clip(np.floor(src[:, 1].min()) - 2, 0, height))
                x1 = int(np.clip(np.ceil(src[:, 0].max()) + 2, 0, width))
                y1 = int(np.clip(np.ceil(src[:, 1].max()) + 2, 0, height))
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            h_cv = homography_ours_to_cv(frame_to_tile @ np.array([[1.0, 0, x0], [0, 1.0, y0], [0, 0, 1.0]]))
            shift = _integer_shift(h_cv)
            if shift is not None:
                # A whole-pixel shift (a static camera): the warps would copy pixels exactly
                # (every interpolation weighs the sample itself by one); copy them directly.
                col, val = _shifted(cv2.LUT(np.ascontiguousarray(frame[y0:y1, x0:x1]), _linear16_lut()),
                                    valid[y0:y1, x0:x1], shift, tw, th)
            else:
                col = cv2.warpPerspective(cv2.LUT(np.ascontiguousarray(frame[y0:y1, x0:x1]), _linear16_lut()), h_cv,
                                          (tw, th), flags=flag, borderMode=cv2.BORDER_REPLICATE)
                val = cv2.warpPerspective(valid[y0:y1, x0:x1], h_cv, (tw, th), flags=cv2.INTER_NEAREST,
                                          borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
            if not val.any():
                continue
            cols.append(col)
            valids.append(val)
        if not cols:
            out[ty:ty + th, tx:tx + tw] = cfg.fill_value
            return
        img, cov = _median_inlier_mean(np.stack(cols), np.stack(valids), cfg.inlier_tolerance)
        enc = np.take(_encode_lut(), img)
        enc[~cov] = cfg.fill_value
        out[ty:ty + th, tx:tx + tw] = enc
        covered[ty:ty + th, tx:tx + tw] = cov

    tiles = [(ty, tx) for ty in range(0, hm, tile) for tx in range(0, wm, tile)]
    if workers <= 1 or len(tiles) < 2:
        for ty, tx in tiles:
            one_tile(ty, tx)
    else:
        with ThreadPoolExecutor(min(workers, len(tiles))) as pool:
            list(pool.map(lambda t: one_tile(*t), tiles))  # each tile writes its own window
    return out, covered


def _median_inlier_mean(cols: np.ndarray, valid: np.ndarray, tol_codes: float) -> tuple[np.ndarray, np.ndarray]:
    """cols (n, h, w, 3) uint16 linear, valid (n, h, w) → ((h, w, 3) uint16 linear, (h, w) covered).

    Per channel: the median of the valid samples (invalid ones carry 65535 and sort last, so
    the median of the first `count` sorted entries is that of the valid ones), then the mean
    of the samples within ± `tol_codes` sRGB code values of it in every channel.
    """
    n, h, w, _ = cols.shape
    count = valid.sum(axis=0).reshape(-1)
    out = np.zeros((h * w, 3), np.uint16)
    idx = np.flatnonzero(count)
    if idx.size == 0:
        return out.reshape(h, w, 3), count.reshape(h, w) > 0
    dense = idx.size > 0.7 * h * w  # gathering the covered pixels costs more than it saves
    c = cols.reshape(n, h * w, 3) if dense else cols.reshape(n, h * w, 3)[:, idx]
    v = valid.reshape(n, h * w) if dense else valid.reshape(n, h * w)[:, idx]
    cnt = count if dense else count[idx]
    p = len(cnt)
    # Invalid samples carry 65535 (they sort last): an OR with an all-ones word where invalid,
    # its three channels interleaved by OpenCV (numpy's broadcast over the axis of 3 took 3x as long).
    ones = (~v).view(np.uint8).astype(np.uint16) * np.uint16(65535)
    q = c | cv2.merge([ones, ones, ones]).reshape(c.shape)
    lo = (np.maximum(cnt, 1) - 1) // 2
    hi = np.maximum(cnt, 1) // 2
    med_lo, med_hi = _order_statistics(q, lo, hi)
    med = ((med_lo.astype(np.uint32) + med_hi) // 2).astype(np.uint16)
    # Inlier band: ± tol sRGB code values around the median, as linear uint16 bounds.
    code = _encode_lut()[med].astype(np.int16)
    tol = int(round(tol_codes))
    lut = _linear16_lut()
    band_lo = lut[np.clip(code - tol, 0, 255)].reshape(p, 1, 3)
    band_hi = lut[np.clip(code + tol, 0, 255)].reshape(p, 1, 3)
    # Frame by frame in OpenCV (inRange: all three channels inside the band; accumulate: masked
    # sum, exact for integers in float64): three times the speed of the numpy broadcast.
    summ = np.zeros((p, 1, 3), np.float64)
    ninl = np.zeros(p, np.int64)
    for i in range(n):
        ci = c[i].reshape(p, 1, 3)
        inl = cv2.inRange(ci, band_lo, band_hi)
        inl &= v[i].view(np.uint8).reshape(p, 1)
        cv2.accumulate(ci, summ, mask=inl)
        ninl += inl[:, 0] > 0
    summ = summ.reshape(p, 3)
    # (Divided along the transposed, contiguous axis: numpy broadcasts over an axis of 3 slowly.)
    mean = (summ.T / np.maximum(ninl, 1)).T
    none = ninl == 0
    mean[none] = med[none]
    res = np.clip(np.rint(mean), 0, 65535).astype(np.uint16)
    if dense:
        out = res
    else:
        out[idx] = res
    return out.reshape(h, w, 3), count.reshape(h, w) > 0


_SORT_CHUNK = 16_384
"""Values per sample row sorted at a time by `_order_statistics` (the rows then stay in cache)."""


@cache
def _sorting_network(n: int) -> tuple[tuple[int, int], ...]:
    """Compare-exchange pairs (i < j: min to i) that sort n values: Batcher's odd-even merge
    sort for the next power of two, without the pairs that reach past n (those entries would
    be +inf, which no comparator moves)."""
    m = 1 << max(0, (n - 1).bit_length())
    pairs = []
    p = 1
    while p < m:
        k = p
        while k >= 1:
            for j in range(k % p, m - k, 2 * k):
                for i in range(min(k, m - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p):
                        pairs.append((i + j, i + j + k))
            k //= 2
        p *= 2
    return tuple((i, j) for i, j in pairs if j < n)


def _order_statistics(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lo[p]-th and hi[p]-th smallest (0-based) of q (n, P, 3) along its first axis, per
    pixel p and channel: ((P, 3), (P, 3)). `q` is overwritten.

    A sorting network of whole-row minima and maxima (the same sorted values as np.sort, in a
    fraction of its time: np.sort over 25 samples sorts 700 000 tiny rows one by one), over
    chunks of pixels that fit in cache.
    """
    n, p, _ = q.shape
    pairs = _sorting_network(n)
    step = max(1, _SORT_CHUNK // 3)
    out_lo = np.empty((p, 3), q.dtype)
    out_hi = np.empty((p, 3), q.dtype)
    tmp = np.empty((min(step, p), 3), q.dtype)
    for s in range(0, p, step):
        e = min(p, s + step)
        rows = [q[i, s:e] for i in range(n)]
        spare = tmp[: e - s]
        for i, j in pairs:
            np.minimum(rows[i], rows[j], out=spare)
            np.maximum(rows[i], rows[j], out=rows[j])
            rows[i], spare = spare, rows[i]
        srt = np.stack(rows)
        tmp = spare if len(spare) == len(tmp) else tmp
        out_lo[s:e] = np.take_along_axis(srt, lo[None, s:e, None], axis=0)[0]
        out_hi[s:e] = np.take_along_axis(srt, hi[None, s:e, None], axis=0)[0]
    return out_lo, out_hi


def _linear16_lut() -> np.ndarray:
    """sRGB code value → linear × 65535 (uint16), from pipeline.colourspace's decode."""
    return _colour_tables()[1]


_INTERPOLATION = {"nearest": cv2.INTER_NEAREST, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC}


def _interpolation(name: str) -> int:
    try:
        return _INTERPOLATION[name]
    except KeyError:
        raise ValueError(f"interpolation {name!r}; valid: {', '.join(_INTERPOLATION)}") from None


def _integer_shift(h: np.ndarray) -> tuple[int, int] | None:
    """(dx, dy) if `h` is exactly a translation by whole pixels, else None."""
    h = h / h[2, 2]
    t = np.round(h[:2, 2])
    if np.abs(h[:2, :2] - np.eye(2)).max() < 1e-12 and np.abs(h[2, :2]).max() < 1e-15 and np.abs(h[:2, 2] - t).max() < 1e-9:
        return int(t[0]), int(t[1])
    return None


def _shifted(image: np.ndarray, valid: np.ndarray, shift: tuple[int, int], width: int, height: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """What `_robust_statistic`'s two warps give for a translation by whole pixels (dx, dy):
    (image[y - dy, x - dx] with its border replicated, valid[y - dy, x - dx] > 0 and False
    outside), over a width × height tile."""
    dx, dy = shift
    h, w = valid.shape
    # The part of the tile that the image covers, in image rows and columns.
    r0, r1 = max(0, -dy), min(h, height - dy)
    c0, c1 = max(0, -dx), min(w, width - dx)
    if r0 < r1 and c0 < c1:
        # The rest is the border: padding (C code) instead of index arrays, which cost 10x as
        # much; a static camera's mosaic has a margin, so every edge tile comes this way.
        pads = (r0 + dy, height - (r1 + dy), c0 + dx, width - (c1 + dx))
        if not any(pads):
            return image[r0:r1, c0:c1], valid[r0:r1, c0:c1] > 0
        col = cv2.copyMakeBorder(image[r0:r1, c0:c1], *pads, cv2.BORDER_REPLICATE)
        val = cv2.copyMakeBorder((valid[r0:r1, c0:c1] > 0).view(np.uint8), *pads, cv2.BORDER_CONSTANT, value=0)
        return col, val.view(bool)
    ys, xs = np.arange(height) - dy, np.arange(width) - dx
    col = image[np.ix_(np.clip(ys, 0, h - 1), np.clip(xs, 0, w - 1))]
    inside = ((ys >= 0) & (ys < h))[:, None] & ((xs >= 0) & (xs < w))[None, :]
    val = (valid[np.ix_(np.clip(ys, 0, h - 1), np.clip(xs, 0, w - 1))] > 0) & inside
    return col, val


def _window(mosaic: Mosaic, shift: tuple[int, int], width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The mosaic's pixels [dy, dy + height) × [dx, dx + width), replicated beyond its border."""
    dx, dy = shift
    hm, wm = mosaic.covered.shape
    ys = np.clip(np.arange(dy, dy + height), 0, hm - 1)
    xs = np.clip(np.arange(dx, dx + width), 0, wm - 1)
    if dx >= 0 and dy >= 0 and dx + width <= wm and dy + height <= hm:
        return mosaic.image[dy:dy + height, dx:dx + width].copy(), mosaic.covered[dy:dy + height, dx:dx + width].copy()
    inside = ((np.arange(dy, dy + height) >= 0) & (np.arange(dy, dy + height) < hm))[:, None] & \
             ((np.arange(dx, dx + width) >= 0) & (np.arange(dx, dx + width) < wm))[None, :]
    return mosaic.image[np.ix_(ys, xs)], mosaic.covered[np.ix_(ys, xs)] & inside


def mosaic_in_frame(
    mosaic: Mosaic, motion: CameraMotion, k: int, shape: tuple[int, int], interpolation: str = "linear"
) -> tuple[np.ndarray, np.ndarray]:
    """The mosaic warped into frame k.

    Args:
        mosaic: the Mosaic.
        motion: the CameraMotion it was built with.
        k: frame index.
        shape: (H, W) of the frame.
        interpolation: 'linear' (bilinear, about 4 ms at 640×360 on one core: the per-frame
            cost of mover detection) or 'cubic' (sharper, about 10 ms) or 'nearest'.

    Returns:
        (image (H, W, 3) uint8 sRGB, valid (H, W) bool): the background as frame k should see
        it, and where the mosaic knows it (covered, inside the mosaic). Interpolation is done
        on linear values (decode by table, warp on linear uint16, encode by table).
    """
    flag = _interpolation(interpolation)
    height, width = shape
    f2m = mosaic.frame_to_mosaic(motion, k)
    hm, wm = mosaic.covered.shape
    shift = _integer_shift(f2m)
    if shift is not None:  # a static camera: the frame is a window of the mosaic, no resampling
        return _window(mosaic, shift, width, height)
    # Decode only the part of the mosaic the frame sees (the mosaic can be many frames wide).
    pts, w = _map(f2m, _frame_rect(width, height))
    x0, y0, x1, y1 = 0, 0, wm, hm
    if np.all(w > 0) and np.isfinite(pts).all():
        x0 = int(np.clip(np.floor(pts[:, 0].min()) - 2, 0, wm))
        y0 = int(np.clip(np.floor(pts[:, 1].min()) - 2, 0, hm))
        x1 = int(np.clip(np.ceil(pts[:, 0].max()) + 2, 0, wm))
        y1 = int(np.clip(np.ceil(pts[:, 1].max()) + 2, 0, hm))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return np.zeros((height, width, 3), np.uint8), np.zeros((height, width), bool)
    m = homography_ours_to_cv(np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]]) @ f2m)
    lin = cv2.LUT(np.ascontiguousarray(mosaic.image[y0:y1, x0:x1]), _linear16_lut())
    warped = cv2.warpPerspective(lin, m, (width, height), flags=flag | cv2.WARP_INVERSE_MAP,
                                 borderMode=cv2.BORDER_REPLICATE)
    cov = cv2.warpPerspective(mosaic.covered[y0:y1, x0:x1].astype(np.uint8), m, (width, height),
                              flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.take(_encode_lut(), warped), cov > 0
