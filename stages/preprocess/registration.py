"""Camera motion (paper §IV): an 8-parameter homography per frame, frame k → frame 0, for the
background, robust to the walker and other movers, with drift bounded by a keyframe mosaic.

Cheng & Moura register each frame to the background with a planar projective model but omit the
method. Chosen here (a careful engineer's choice in 2020s practice, and fast enough for a 2-core
laptop at 60 frames/s at 640×360):

1. Working mosaic = keyframes. The background seen so far is represented by a bounded set of
   registered frames (keyframes: frame 0, then a frame each time the camera has moved on so far
   that the current keyframe covers less than `keyframe_overlap` of the view, or zoomed by more
   than `keyframe_scale_change`, or its corners stopped matching). Every frame is registered
   against a keyframe, never only against the previous frame, so the error does not grow with
   the number of frames: a static camera stays on frame 0 for the whole shot, and a pan
   accumulates one hand-off error per keyframe (one per quarter frame width of new view), not
   one per frame. A camera that comes back re-uses the old keyframe (loop closure). Memory is
   `max_keyframes` grey images (least recently used dropped; never frame 0), independent of T.
2. Prediction: constant velocity in homography space, H_k ≈ H_{k-1} (H_{k-2}^{-1} H_{k-1}),
   reset to zero velocity after a jump.
3. Features: Shi-Tomasi corners of the keyframe, bucketed over a 4 × 3 grid (a textured patch or
   a mover cannot own them), tracked by pyramidal Lucas-Kanade (KLT, Bouguet's implementation
   in OpenCV) into the frame from the keyframe pre-warped into the predicted view when the
   prediction deforms patches (zoom, roll, perspective), so only a small residual motion is
   left. Fallback for a lost track (a jump, a cut): ORB matches, a RANSAC similarity, KLT again.
4. Robust fit: corners landing near their predicted place are fitted first (the background
   moves smoothly; a large rigid mover has a consensus of its own), by MAGSAC++ (Barath et al.
   2020, cv2.USAC_MAGSAC), then least squares on its inliers (MAGSAC++'s own model can sit a few
   tenths of a pixel off at the corners).
5. Direct refinement on intensities: a robust forward-compositional Gauss-Newton (Lucas-Kanade,
   Baker & Matthews 2004) of the 8 homography parameters over a few thousand high-gradient
   pixels of the keyframe (near a hand-off: of the other keyframes that see the frame too),
   with a gain and a bias per keyframe (exposure change, flare) and Tukey biweights whose scale
   comes from the smaller residuals (movers are outliers even when they own most strong
   pixels). It fits the image signal jointly instead of a few hundred independent patch
   translations (on a static real clip the corner jitter drops from 0.29 to 0.11 px). A
   refinement that moves a corner by more than `direct_max_change_px` (the frame's own pixels)
   or pulls the feature inliers off is rejected and the feature estimate kept. A frame far
   along a pan (one of its pixels spans more than `far_magnification` of frame 0's) is refined
   over the keyframe's dense pixel set (`dense_pixels`): its error is magnified as much in its
   mapping to frame 0.
6. Keyframe adjustment (after the pass): every overlapping pair of kept keyframes is
   registered again (features + direct over the dense pixel set), pairs that disagree with the
   chain by more than `adjust_max_change_px` are dropped, and all keyframes move together to
   agree with the pairwise measurements (least squares, soft-L1, each pair weighted by the
   fraction of the view it shares); each frame then follows its keyframe. A pan's keyframe is
   thereby tied to its second and third neighbours, not only to the one it was handed off
   from. On the synthetic 150-frame 56° pan-zoom the worst frame-0 corner error drops from
   2.6 px to 0.6 px this way (dense pairs, overlap weights, dense far frames).

Per frame it reports the residual (robust RMS reprojection distance of the inlier
correspondences under the final homography, px) and the inlier fraction; `poor_frames` flags
frames whose registration is not to be trusted. All internal geometry is in OpenCV's pixel
convention (centres at integers); the result is converted once to walkcap's (corner origin,
stages.preprocess.pixels). The core is pure: frames come in through an iterable, one at a time.

Two workers keep the second core busy (OpenCV releases the GIL): one prepares the next frames'
luma and gradients, the other tracks the next frame's corners (step 3) while this frame is
refined (step 5), from the prediction that this frame's refinement start gives; the next
frame uses that flow only if its own prediction, from the refined estimate, lies within
`SPECULATION_PX` of it (otherwise it tracks again): the tracked corners then differ only
within KLT's own tolerance (the gate and the fit always use the frame's own prediction).
That worker also fits the corners its prediction's gate keeps (step 4); the frame takes
that fit when its own gate keeps the very same corners (nearly always), and fits them
itself otherwise.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from pipeline.bilinear import remap_points
from stages.preprocess.config import RegistrationConfig
from stages.preprocess.pixels import homography_cv_to_ours
from stages.preprocess.quantiles import median, percentile
from stages.preprocess.types import CameraMotion

ProgressFn = Callable[[int, int], None]

_TUKEY_C = 4.685


@dataclass
class _Keyframe:
    """One registered frame of the working mosaic (OpenCV pixel convention)."""

    frame: int
    to_reference: np.ndarray
    """(3, 3) keyframe pixels → frame-0 pixels."""
    gray: np.ndarray
    """(H, W) uint8 luma, for the tracker."""
    corners: np.ndarray
    """(N, 2) float32 Shi-Tomasi corners."""
    pix: np.ndarray
    """(M, 2) float64 positions of the direct-refinement pixels (integers: pixel centres)."""
    pix_values: np.ndarray
    """(M,) float64 intensities of those pixels (blurred luma)."""
    last_used: int = 0
    orb: tuple | None = field(default=None, repr=False)
    dense: tuple | None = field(default=None, repr=False)
    """(pix, pix_values) of the dense pixel set (`dense_pixels`), made when first needed."""


@dataclass
class _Result:
    to_keyframe: np.ndarray
    """(3, 3) frame → keyframe."""
    inlier_fraction: float
    residual: float
    inliers: int
    src: np.ndarray = field(repr=False)
    dst: np.ndarray = field(repr=False)
    """inlier correspondences: frame points (src) and keyframe points (dst)."""


@dataclass(frozen=True)
class _Flow:
    """`_Registrar.klt`'s answer: the keyframe's corners in view, and where KLT tracked them;
    with `_Registrar.klt_and_fit`, also the fit of the corners its prediction's gate kept."""

    inside: np.ndarray
    """(N,) bool over the keyframe's corners: those in view under the prediction."""
    tracked: np.ndarray
    """(inside.sum(), 1, 2) float32 positions in the frame."""
    status: np.ndarray
    """(inside.sum(), 1) uint8, 1 where KLT found the corner."""
    near: np.ndarray | None = None
    """(found,) bool over the corners KLT found: those within the gate of the prediction the
    flow was tracked from, when `gated` was fitted to them; else None."""
    gated: _Result | None = None
    """`_Registrar._fit` of the `near` corners (None: it failed)."""


SPECULATION_PX = 1.0
"""A frame's corners are tracked while the previous frame is still being refined, from the
prediction that frame's refinement start gives; that flow is used when the refined
prediction moves the frame corners by at most this (px), else they are tracked again. From
starts up to this far apart, pyramidal KLT lands within 0.0002 px (p90) of the same answer,
all but the odd corner that MAGSAC rejects either way (`bench/bench_klt_start.py`, real clip)."""


def _gray(frame: np.ndarray, shape: tuple[int, int] | None) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"frames must be uint8 (H, W, 3) RGB, got {frame.dtype} {frame.shape}")
    if shape is not None and frame.shape[:2] != shape:
        raise ValueError(f"frame is {frame.shape[1]}x{frame.shape[0]}, the first frame was {shape[1]}x{shape[0]}")
    return cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)


_BLUR_SIGMA = 0.8
"""Gaussian blur (px) of the luma the direct refinement works on (noise, aliasing)."""


def _blur(gray: np.ndarray) -> np.ndarray:
    return cv2.GaussianBlur(gray.astype(np.float32), (0, 0), _BLUR_SIGMA)


def _gradient_stack(blurred: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 [blurred luma, d/dx, d/dy] for the direct refinement."""
    return cv2.merge([blurred, cv2.Scharr(blurred, cv2.CV_32F, 1, 0, scale=1 / 32.0),
                      cv2.Scharr(blurred, cv2.CV_32F, 0, 1, scale=1 / 32.0)])


def _prepared(frames: Iterable[np.ndarray], direct: bool) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
    """(gray, blurred, gradient stack or None) of each frame, in order, computed by a worker
    thread two frames ahead of the registration (OpenCV releases the GIL: on a second core the
    image preparation, a fifth of the registration's time, costs no wall time)."""
    it = iter(frames)
    first = next(it, None)
    if first is None:
        return
    shape = _gray(first, None).shape

    def prepare(frame: np.ndarray):
        gray = _gray(frame, shape)
        blurred = _blur(gray)
        return gray, blurred, _gradient_stack(blurred) if direct else None

    ahead: deque = deque()
    with ThreadPoolExecutor(1) as pool:
        ahead.append(pool.submit(prepare, first))
        for frame in it:
            ahead.append(pool.submit(prepare, frame))
            if len(ahead) > 2:
                yield ahead.popleft().result()
        while ahead:
            yield ahead.popleft().result()


def _frame_corners(width: int, height: int) -> np.ndarray:
    # Corner-pixel centres in OpenCV coordinates span the raster's extent minus half a pixel;
    # the exact raster edge (±0.5) is what an area overlap needs.
    return np.array([[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5], [-0.5, height - 0.5]])


def _apply(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    ph = pts @ h[:, :2].T + h[:, 2]
    return ph[:, :2] / ph[:, 2:3]


def _normalise(h: np.ndarray) -> np.ndarray:
    return h / h[2, 2]


def _overlap(to_keyframe: np.ndarray, width: int, height: int) -> float:
    """Fraction of the frame's area that the keyframe sees (frame → keyframe homography)."""
    rect = _frame_corners(width, height)
    ph = rect @ to_keyframe[:, :2].T + to_keyframe[:, 2]
    if np.any(ph[:, 2] <= 1e-9):
        return 0.0
    poly = (ph[:, :2] / ph[:, 2:3]).astype(np.float32)
    area_poly = abs(cv2.contourArea(poly))
    if not np.isfinite(area_poly) or area_poly <= 1e-9:
        return 0.0
    inter, _ = cv2.intersectConvexConvex(poly, rect.astype(np.float32))
    # Intersection area as a fraction of the frame's footprint, i.e. of the frame's own area.
    return float(max(inter, 0.0) / area_poly)


def _scale_at_centre(h: np.ndarray, width: int, height: int) -> float:
    """Linear scale factor of a homography at the raster centre (sqrt of the Jacobian's det)."""
    p = np.array([(width - 1) / 2.0, (height - 1) / 2.0, 1.0])
    q = h @ p
    jac = (h[:2, :2] - np.outer(q[:2] / q[2], h[2, :2])) / q[2]
    return float(np.sqrt(abs(np.linalg.det(jac))))


def _magnification(h: np.ndarray, width: int, height: int) -> float:
    """Largest stretch (Jacobian singular value) of a homography at the raster's corners: how
    many target pixels one source pixel spans there at most."""
    corners = _frame_corners(width, height)
    q = corners @ h[:, :2].T + h[:, 2]  # (4, 3)
    # Each corner's Jacobian (2, 2), then its largest singular value in closed form (four
    # SVD calls cost more than the rest of the frame's bookkeeping).
    jac = (h[None, :2, :2] - (q[:, :2] / q[:, 2:3])[:, :, None] * h[None, 2, :2][:, None, :]) / q[:, 2, None, None]
    frob = np.einsum("kij,kij->k", jac, jac)
    det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
    top = 0.5 * (frob + np.sqrt(np.maximum(frob * frob - 4.0 * det * det, 0.0)))
    return float(np.sqrt(top.max()))


def corner_motion(h_a: np.ndarray, h_b: np.ndarray, width: int, height: int) -> float:
    """Largest distance (px) between the raster corners mapped by two homographies."""
    rect = _frame_corners(width, height)
    return float(np.max(np.linalg.norm(_apply(h_a, rect) - _apply(h_b, rect), axis=1)))


class _Direct:
    """Robust forward-compositional Gauss-Newton of one homography over several keyframes.

    Unknowns: 8 homography increments in normalised coordinates ((x - c) / s, conditioning)
    composed on the image side, y ← W(Δ)(y), plus a gain and bias per keyframe. Residual of
    keyframe pixel j: I(y_j) − (1 + α) T_j − β, with I the frame (blurred luma), y_j its
    position under the current estimate.
    """

    def __init__(self, width: int, height: int):
        self.w, self.h = width, height
        self.c = np.array([(width - 1) / 2.0, (height - 1) / 2.0])
        self.s = max(width, height) / 2.0
        self.norm = np.array([[1 / self.s, 0, -self.c[0] / self.s], [0, 1 / self.s, -self.c[1] / self.s], [0, 0, 1]])
        self.denorm = np.linalg.inv(self.norm)

    def sample(self, stack: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear samples (N, 3) of an (H, W, 3) float32 stack at (N, 2) points inside it
        (`pipeline.bilinear.remap_points`: ten times faster than a numpy gather)."""
        return remap_points(stack, y[:, 0], y[:, 1]).astype(np.float64)

    def refine(
        self, stack: np.ndarray, ref_to_frame: np.ndarray, keyframes: list[_Keyframe], iterations: int,
        converged_px: float,
    ) -> tuple[np.ndarray, float, int] | None:
        """Refine ref→frame; returns (ref→frame, robust residual sigma, pixels used) or None.
        It stops when an iteration moves the frame's corners by less than `converged_px`.

        `stack` is the frame's (H, W, 3) float32 [blurred luma, d/dx, d/dy]. The normal
        equations are assembled per keyframe in blocks (8 shared geometric unknowns, 2
        photometric ones per keyframe), so the cost is linear in the pixels used.
        """
        b = ref_to_frame.copy()
        nk = len(keyframes)
        photometric = np.zeros((nk, 2))  # (α, β) per keyframe
        rect = _frame_corners(self.w, self.h)
        sigma = np.inf
        used = 0
        lo, hi_x, hi_y = 0.0, self.w - 1.001, self.h - 1.001
        seen = _apply(np.linalg.inv(b), rect)  # the frame's corners under the estimate, in the reference
        for _ in range(iterations):
            parts = []
            for ki, kf in enumerate(keyframes):
                y = _apply(b @ kf.to_reference, kf.pix)
                ok = (y[:, 0] >= lo) & (y[:, 0] < hi_x) & (y[:, 1] >= lo) & (y[:, 1] < hi_y)
                n_ok = np.count_nonzero(ok)
                if n_ok < 50:
                    continue
                t = kf.pix_values
                if n_ok < len(ok):  # (a static or slow camera keeps them all: no copies)
                    y, t = y[ok], t[ok]
                smp = self.sample(stack, y)
                e0 = smp[:, 0] - (1.0 + photometric[ki, 0]) * t - photometric[ki, 1]
                parts.append((ki, y, smp, t, e0))
            if not parts:
                return None
            e_all = np.concatenate([p[4] for p in parts])
            used = len(e_all)
            # Noise scale from the smaller residuals (|e|'s 30th percentile is 0.385 σ for a
            # Gaussian): unlike the MAD it still holds when movers own most strong pixels.
            med = median(e_all)
            sigma = max(percentile(np.abs(e_all - med), 30) / 0.385, 0.3)
            c = _TUKEY_C * sigma
            hgg = np.zeros((8, 8))
            bg = np.zeros(8)
            cross = {}
            nonzero = 0
            for ki, y, smp, t, e0 in parts:
                u = e0 / c
                w = np.clip(1.0 - u * u, 0.0, None) ** 2
                nonzero += np.count_nonzero(w)
                xn = (y[:, 0] - self.c[0]) / self.s
                yn = (y[:, 1] - self.c[1]) / self.s
                gx = smp[:, 1] * self.s
                gy = smp[:, 2] * self.s
                r = gx * xn + gy * yn
                g = np.stack([gx * xn, gx * yn, gx, gy * xn, gy * yn, gy, -r * xn, -r * yn], axis=1)
                p = np.stack([-t, -np.ones_like(t)], axis=1)
                rhs = t - smp[:, 0]
                gw = g * w[:, None]
                pw = p * w[:, None]
                hgg += gw.T @ g
                bg += gw.T @ rhs
                cross[ki] = (gw.T @ p, pw.T @ p, pw.T @ rhs)
            if nonzero < 100:
                return None
            n = 8 + 2 * nk
            lhs = np.zeros((n, n))
            vec = np.zeros(n)
            lhs[:8, :8] = hgg
            vec[:8] = bg
            for ki in range(nk):
                j = 8 + 2 * ki
                if ki in cross:
                    gp, pp, pr = cross[ki]
                    lhs[:8, j:j + 2] = gp
                    lhs[j:j + 2, :8] = gp.T
                    lhs[j:j + 2, j:j + 2] = pp
                    vec[j:j + 2] = pr
                else:  # a keyframe that contributed no pixel this time: pin its unknowns
                    lhs[j:j + 2, j:j + 2] = np.eye(2)
            try:
                theta = np.linalg.solve(lhs, vec)
            except np.linalg.LinAlgError:
                return None
            photometric = theta[8:].reshape(nk, 2)
            d = theta[:8]
            step = np.array([[1 + d[0], d[1], d[2]], [d[3], 1 + d[4], d[5]], [d[6], d[7], 1.0]])
            b_new = _normalise(self.denorm @ step @ self.norm @ b)
            if not np.isfinite(b_new).all():
                return None
            seen_new = _apply(np.linalg.inv(b_new), rect)
            move = float(np.max(np.linalg.norm(seen_new - seen, axis=1)))
            b, seen = b_new, seen_new
            if move < converged_px:
                break
        return b, float(sigma), used


class _Registrar:
    """Streaming state of `register_frames` (bounded: keyframes + a few matrices)."""

    def __init__(self, cfg: RegistrationConfig, gray0: np.ndarray):
        self.cfg = cfg
        self.h, self.w = gray0.shape
        self.direct = _Direct(self.w, self.h)
        self.keyframes: list[_Keyframe] = []
        self.poses: dict[int, np.ndarray] = {}
        """Keyframe → reference homography of every keyframe ever made (also dropped ones)."""
        self.current: _Keyframe | None = None
        self.reacquired = False
        """The last frame was re-acquired by ORB (its motion was a jump, not a velocity)."""
        self.last_inlier_fraction = 0.0
        self.orb = cv2.ORB_create(nfeatures=1000, fastThreshold=10)

    # -- keyframes ---------------------------------------------------------------------------
    def _blurred(self, gray: np.ndarray) -> np.ndarray:
        return _blur(gray)

    def make_keyframe(self, k: int, gray: np.ndarray, blurred: np.ndarray, to_ref: np.ndarray) -> _Keyframe:
        cfg = self.cfg
        spacing = max(3.0, cfg.corner_spacing_frac * max(self.w, self.h))
        margin = cfg.klt_window // 2 + 2
        mask = np.zeros_like(gray)
        mask[margin:self.h - margin, margin:self.w - margin] = 255
        cand = cv2.goodFeaturesToTrack(gray, 4 * cfg.max_corners, cfg.corner_quality, spacing, mask=mask, blockSize=5)
        cand = np.zeros((0, 2), np.float32) if cand is None else cand.reshape(-1, 2).astype(np.float32)
        corners = self._bucket(cand, cfg.max_corners)
        pix, vals = self._direct_pixels(blurred)
        kf = _Keyframe(k, to_ref.copy(), gray.copy(), corners, pix, vals, last_used=k)
        self.keyframes.append(kf)
        self.poses[k] = kf.to_reference
        if len(self.keyframes) > max(cfg.max_keyframes, 2):
            # Drop the least recently used keyframe, never the one just made nor frame 0 (the
            # reference: it anchors the final keyframe adjustment).
            victim = min(self.keyframes[1:-1], key=lambda q: q.last_used)
            self.keyframes.remove(victim)
        return kf

    def _bucket(self, cand: np.ndarray, count: int) -> np.ndarray:
        """At most `count` corners, spread over a grid of about 12 cells (strongest first in
        each): a strongly textured patch (foliage, a poster, a mover) cannot own the keyframe's
        corners, and the homography is pinned all over the frame, not extrapolated."""
        nx = 4
        ny = max(2, int(round(nx * self.h / self.w)))
        quota = int(np.ceil(count / (nx * ny)))
        cell = (np.minimum((cand[:, 0] * nx / self.w).astype(int), nx - 1)
                + nx * np.minimum((cand[:, 1] * ny / self.h).astype(int), ny - 1))
        taken = np.zeros(nx * ny, int)
        keep = np.zeros(len(cand), bool)
        for i, c in enumerate(cell):  # candidates come strongest first
            if taken[c] < quota:
                taken[c] += 1
                keep[i] = True
        out = cand[keep]
        if len(out) < count:  # textureless cells: fill with the strongest of the rest
            out = np.concatenate([out, cand[~keep][:count - len(out)]])
        return out[:count]

    def _direct_pixels(self, blurred: np.ndarray, count: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The strongest-gradient pixel of each grid cell (cells sized for `count` pixels,
        default `direct_pixels`; at most one in four pixels)."""
        gx = cv2.Scharr(blurred, cv2.CV_32F, 1, 0) / 32.0
        gy = cv2.Scharr(blurred, cv2.CV_32F, 0, 1) / 32.0
        mag = gx * gx + gy * gy
        border = 3
        mag[:border] = 0
        mag[-border:] = 0
        mag[:, :border] = 0
        mag[:, -border:] = 0
        count = self.cfg.direct_pixels if count is None else count
        cell = max(2, int(round(np.sqrt(self.w * self.h / max(count, 1)))))
        hc, wc = self.h // cell, self.w // cell
        blocks = mag[:hc * cell, :wc * cell].reshape(hc, cell, wc, cell).transpose(0, 2, 1, 3).reshape(hc, wc, cell * cell)
        arg = blocks.argmax(axis=2)
        best = np.take_along_axis(blocks, arg[..., None], axis=2)[..., 0]
        # Flat cells carry no geometric information, only noise: keep cells with a real edge.
        keep = best > max(1.0, float(np.percentile(best, 25)))
        cy, cx = np.nonzero(keep)
        a = arg[keep]
        ys = cy * cell + a // cell
        xs = cx * cell + a % cell
        pix = np.stack([xs, ys], axis=1).astype(np.float64)
        return pix, blurred[ys, xs].astype(np.float64)

    def dense_view(self, kf: _Keyframe) -> _Keyframe:
        """`kf` with its dense pixel set (`dense_pixels`) for the direct refinement."""
        if kf.dense is None:
            kf.dense = self._direct_pixels(self._blurred(kf.gray), self.cfg.dense_pixels)
        return replace(kf, pix=kf.dense[0], pix_values=kf.dense[1])

    def best_keyframes(self, to_ref: np.ndarray, count: int, exclude: _Keyframe | None = None) -> list[tuple[float, _Keyframe]]:
        scored = []
        for kf in self.keyframes:
            if kf is exclude:
                continue
            ov = _overlap(np.linalg.solve(kf.to_reference, to_ref), self.w, self.h)
            scored.append((ov, kf))
        scored.sort(key=lambda t: -t[0])
        return scored[:count]

    # -- one registration ----------------------------------------------------------------------
    def track(self, gray: np.ndarray, kf: _Keyframe, to_kf_pred: np.ndarray,
              flow: _Flow | None = None) -> _Result | None:
        """KLT from the keyframe (pre-warped into the predicted view) + MAGSAC++.

        `flow`: `klt`'s (or `klt_and_fit`'s) answer for this very frame and keyframe from a
        prediction within `SPECULATION_PX` of `to_kf_pred` (tracked ahead while the last frame
        was refined), or None. It is used only if the same corners are in view under
        `to_kf_pred`; the gate by the prediction always uses `to_kf_pred`, and the flow's fit
        is taken only for the same gated corners."""
        view = self._in_view(kf, to_kf_pred)
        if view is None:
            return None
        if flow is None or not np.array_equal(flow.inside, view[0]):
            flow = self.klt(gray, kf, to_kf_pred, view)
        found = self._gated(kf, view, flow)
        if found is None:
            return None
        p, c, near, attempted = found
        if near is not None:
            # A flow tracked ahead carries the fit of the corners its own gate kept: the same
            # corners give the same fit (MAGSAC++ is deterministic), so it is not fitted again.
            same = flow.near is not None and np.array_equal(flow.near, near)
            gated = flow.gated if same else self._fit(p[near], c[near], attempted)
            if gated is not None:
                return gated
        return self._fit(p, c, attempted)

    def _gated(self, kf: _Keyframe, view: tuple[np.ndarray, np.ndarray], flow: _Flow
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, int] | None:
        """The corners KLT found, as (frame points, keyframe points, the gate: bool of those near
        their predicted positions (`view`'s) or None when too few are, corners attempted); None
        when too few were found."""
        cfg = self.cfg
        inside, q = view
        ok = flow.status.reshape(-1) == 1
        if ok.sum() < cfg.min_inliers:
            return None
        p = flow.tracked.reshape(-1, 2)[ok].astype(np.float64)
        c = kf.corners[inside][ok].astype(np.float64)
        # Gate by the prediction: the background moves smoothly, so its corners land near where
        # the prediction puts them, while a large rigid mover (a car, a bus, a person close to
        # the camera) has a consensus of its own that MAGSAC alone might prefer.
        near = np.linalg.norm(p - q[ok], axis=1) <= cfg.prediction_gate_px
        if near.sum() < max(cfg.min_inliers, 0.3 * len(p)):
            near = None
        return p, c, near, int(inside.sum())

    def _in_view(self, kf: _Keyframe, to_kf_pred: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(bool mask of the keyframe's corners in view under the prediction, their predicted
        positions (float32)), or None when too few are."""
        if len(kf.corners) < self.cfg.min_inliers:
            return None
        try:
            from_kf = np.linalg.inv(to_kf_pred)
        except np.linalg.LinAlgError:
            return None
        q = _apply(from_kf, kf.corners.astype(np.float64))
        margin = self.cfg.klt_window // 2 + 1
        inside = (q[:, 0] >= margin) & (q[:, 0] < self.w - margin) & (q[:, 1] >= margin) & (q[:, 1] < self.h - margin)
        if inside.sum() < self.cfg.min_inliers:
            return None
        return inside, q[inside].astype(np.float32)

    def klt(self, gray: np.ndarray, kf: _Keyframe, to_kf_pred: np.ndarray,
            view: tuple[np.ndarray, np.ndarray] | None = None) -> _Flow | None:
        """The keyframe's corners in view (`_in_view`, unless given) tracked into `gray` by
        pyramidal KLT from the prediction. Reads `kf` and the configuration only: safe on
        another thread while the registration goes on (OpenCV releases the GIL)."""
        cfg = self.cfg
        if view is None:
            view = self._in_view(kf, to_kf_pred)
        if view is None:
            return None
        inside, q = view
        c = kf.corners[inside]
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, cfg.klt_iterations, 0.01)
        win = (cfg.klt_window, cfg.klt_window)
        # Pre-warp the keyframe into the predicted view only when its patches would be
        # visibly deformed there (zoom, roll, perspective): with a near-translation a tracker
        # window sees no difference, and the warp is a fifth of the frame's cost.
        jac = (to_kf_pred[:2, :2] - np.outer(to_kf_pred[:2, 2], to_kf_pred[2, :2])) / to_kf_pred[2, 2]
        deform = np.abs(jac - np.eye(2)).max() + np.abs(to_kf_pred[2, :2]).max() * max(self.w, self.h)
        if deform * cfg.klt_window < cfg.prewarp_tolerance_px:
            p, st, _ = cv2.calcOpticalFlowPyrLK(kf.gray, gray, c, q.copy(), winSize=win, maxLevel=cfg.klt_levels,
                                                criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        else:
            view_img = cv2.warpPerspective(kf.gray, to_kf_pred, (self.w, self.h),
                                           flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
            p, st, _ = cv2.calcOpticalFlowPyrLK(view_img, gray, q, None, winSize=win, maxLevel=cfg.klt_levels, criteria=crit)
        return _Flow(inside, p, st)

    def klt_and_fit(self, gray: np.ndarray, kf: _Keyframe, to_kf_pred: np.ndarray) -> _Flow | None:
        """`klt`, with the fit of the corners that this prediction's gate keeps attached: the
        frame's own call (`track`) takes that fit when its own gate keeps the same corners.
        Pure like `klt` (findHomography's MAGSAC++ is deterministic, on any thread)."""
        view = self._in_view(kf, to_kf_pred)
        if view is None:
            return None
        flow = self.klt(gray, kf, to_kf_pred, view)
        found = self._gated(kf, view, flow)
        if found is None or found[2] is None:
            return flow
        p, c, near, attempted = found
        return replace(flow, near=near, gated=self._fit(p[near], c[near], attempted))

    def _fit(self, src: np.ndarray, dst: np.ndarray, attempted: int) -> _Result | None:
        cfg = self.cfg
        h, mask = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, cfg.ransac_threshold_px, maxIters=2000, confidence=0.999)
        if h is None or mask is None:
            return None
        inl = mask.reshape(-1).astype(bool)
        if inl.sum() < cfg.min_inliers:
            return None
        # MAGSAC++'s model is a sigma-consensus compromise that can sit tenths of a pixel off
        # at the frame corners; the least-squares (DLT + Levenberg-Marquardt) fit to its
        # inliers is what the accuracy needs (inliers then re-selected under it).
        h = _normalise(h)
        h_ls, _ = cv2.findHomography(src[inl], dst[inl], 0)
        if h_ls is not None:
            h_ls = _normalise(h_ls)
            inl_ls = np.linalg.norm(_apply(h_ls, src) - dst, axis=1) <= cfg.ransac_threshold_px
            # Only if it keeps the consensus: a least-squares fit dragged by a few gross
            # outliers that slipped into the inlier set would shed inliers instead.
            if inl_ls.sum() >= max(cfg.min_inliers, 0.95 * inl.sum()):
                h, inl = h_ls, inl_ls
        return _Result(h, float(inl.sum() / max(attempted, 1)), _rms(h, src[inl], dst[inl]), int(inl.sum()), src[inl], dst[inl])

    def orb_fallback(self, gray: np.ndarray, kf: _Keyframe) -> _Result | None:
        if kf.orb is None:
            kf.orb = self.orb.detectAndCompute(kf.gray, None)
        kp0, des0 = kf.orb
        kp1, des1 = self.orb.detectAndCompute(gray, None)
        if des0 is None or des1 is None or len(kp0) < 8 or len(kp1) < 8:
            return None
        matches = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(des1, des0, k=2)
        good = [m[0] for m in matches if len(m) == 2 and m[0].distance < 0.8 * m[1].distance]
        if len(good) < self.cfg.min_inliers:
            return None
        src = np.array([kp1[m.queryIdx].pt for m in good], dtype=np.float64)
        dst = np.array([kp0[m.trainIdx].pt for m in good], dtype=np.float64)
        # Coarse model: a similarity (4 dof) by RANSAC. ORB keypoints are ~1 px noisy and, after
        # a jump, cluster in the part of the view the keyframe shares; an 8-dof fit to them can
        # extrapolate tens of pixels off at the frame corners, a similarity cannot.
        sim, mask = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=3.0,
                                                maxIters=2000, confidence=0.999)
        if sim is None or mask is None or mask.sum() < self.cfg.min_inliers:
            return None
        coarse = np.vstack([sim, [0.0, 0.0, 1.0]])
        # Re-track with KLT from the coarse estimate: sub-pixel correspondences, the full model.
        return self.track(gray, kf, coarse)


def _weak(res: _Result | None, cfg: RegistrationConfig) -> bool:
    """A registration not to build on: none, few inliers among the corners in view (a wrong
    model that a handful of matches happen to fit), or a residual of a poor frame."""
    return res is None or res.inlier_fraction < 0.2 or res.residual > cfg.poor_residual_px


def _better(a: _Result | None, b: _Result | None) -> _Result | None:
    if a is None or b is None:
        return a if b is None else b
    return b if b.inliers > a.inliers else a


def _rms(h: np.ndarray, src: np.ndarray, dst: np.ndarray) -> float:
    """Robust RMS (px) of |h(src) − dst|: the RMS a 2-D Gaussian error with the same median
    squared distance would have (median of χ²₂ is 2 ln 2, so RMS² = median(d²) / ln 2)."""
    if len(src) == 0:
        return float("nan")
    d2 = np.sum((_apply(h, src) - dst) ** 2, axis=1)
    return float(np.sqrt(median(d2) / np.log(2.0)))


def register_frames(
    frames: Iterable[np.ndarray],
    config: RegistrationConfig = RegistrationConfig(),
    progress: ProgressFn | None = None,
    frame_count: int | None = None,
) -> CameraMotion:
    """Register every frame's background to frame 0.

    Args:
        frames: iterable of uint8 (H, W, 3) sRGB frames of the processing raster, in order
            (consumed once, one at a time).
        config: RegistrationConfig.
        progress: optional callback progress(done, total); total is `frame_count`, else
            len(frames) when it has one, else 0 (unknown).
        frame_count: number of frames expected (for progress only).

    Returns:
        CameraMotion: to_reference (T, 3, 3) float64 frame-k → frame-0 homographies in walkcap
        pixels (corner origin), residual_px (T,) robust RMS inlier reprojection distance (px),
        inlier_fraction (T,), refined (T,) True where the direct intensity refinement was
        applied and accepted.

    Raises:
        ValueError: no frames, frames that are not uint8 RGB, or frames of changing size.
    """
    cfg = config
    total = frame_count if frame_count is not None else (len(frames) if hasattr(frames, "__len__") else 0)
    out_h: list[np.ndarray] = []
    resid: list[float] = []
    inlf: list[float] = []
    refined: list[bool] = []
    reg: _Registrar | None = None
    anchors: list[int] = []
    h_prev = h_prev2 = None
    speculated = None
    prepared = _prepared(frames, cfg.direct_refinement)
    # One frame of look-ahead: its corners are tracked on a worker while this frame is refined
    # (SPECULATION_PX).
    with ThreadPoolExecutor(1) as pool:
        upcoming = next(prepared, None)
        k = 0
        while upcoming is not None:
            gray, blurred, stack = upcoming
            upcoming = next(prepared, None)
            if reg is None:
                reg = _Registrar(cfg, gray)
                reg.current = reg.make_keyframe(0, gray, blurred, np.eye(3))
                h_k, r_k, f_k, ref_k = np.eye(3), 0.0, 1.0, True
                anchors.append(0)
            else:
                ahead = None if upcoming is None else (pool, upcoming[0])
                h_k, r_k, f_k, ref_k, anchor, speculated = _register_one(reg, k, gray, blurred, stack, h_prev, h_prev2,
                                                                         speculated, ahead)
                anchors.append(anchor)
            out_h.append(h_k)
            resid.append(r_k)
            inlf.append(f_k)
            refined.append(ref_k)
            h_prev2, h_prev = h_prev, h_k
            k += 1
            if progress is not None:
                progress(k, total)
    if not out_h:
        raise ValueError("register_frames: no frames")
    if cfg.adjust_keyframes:
        # Each frame keeps its pose relative to its keyframe; the keyframes move together.
        old = {f: reg.poses[f].copy() for f in reg.poses}
        new = _adjust_keyframes(reg)
        if new:
            for k, a in enumerate(anchors):
                if a in new:
                    out_h[k] = _normalise(new[a] @ np.linalg.solve(old[a], out_h[k]))
    to_ref = np.stack([_normalise(homography_cv_to_ours(h)) for h in out_h])
    return CameraMotion(to_ref, np.asarray(resid, np.float64), np.asarray(inlf, np.float64), np.asarray(refined, bool))


def _register_one(reg: _Registrar, k: int, gray: np.ndarray, blurred: np.ndarray, stack: np.ndarray | None,
                  h_prev: np.ndarray, h_prev2: np.ndarray | None, speculated: tuple | None = None,
                  ahead: tuple[ThreadPoolExecutor, np.ndarray] | None = None):
    """Register frame k (its luma, blurred luma and `_gradient_stack`); updates the keyframes.

    `speculated`: what the last call returned for this frame, (keyframe, prediction, future
    `_Flow`), or None. `ahead`: (a one-thread pool, the next frame's luma), to track the next
    frame's corners there while this one is refined. Returns (H_k cv, residual, inlier
    fraction, refined, anchor keyframe, speculation for the next frame or None)."""
    cfg = reg.cfg
    w, h = reg.w, reg.h
    pred = h_prev if h_prev2 is None else _normalise(h_prev @ np.linalg.solve(h_prev2, h_prev))
    if reg.reacquired:
        # The last frame jumped (re-acquired by ORB): its velocity is not a motion to go on with.
        pred = h_prev
    kf = reg.current
    flow = None
    if speculated is not None:
        kf_spec, pred_spec, job = speculated
        tracked = job.result()
        if kf_spec is kf and tracked is not None and corner_motion(pred_spec, pred, w, h) <= SPECULATION_PX:
            flow = tracked
    res = reg.track(gray, kf, np.linalg.solve(kf.to_reference, pred), flow)
    # Suspicious: weak, or far fewer inliers than the frame before (a wrong prediction that a
    # fraction of the corners happened to fit): try the other prediction too.
    suspicious = _weak(res, cfg) or res.inlier_fraction < 0.6 * reg.last_inlier_fraction
    if suspicious and h_prev2 is not None and not reg.reacquired:
        res = _better(res, reg.track(gray, kf, np.linalg.solve(kf.to_reference, h_prev)))
        suspicious = _weak(res, cfg) or res.inlier_fraction < 0.6 * reg.last_inlier_fraction
    reg.reacquired = False
    if _weak(res, cfg):
        # The tracker lost the view (a jump, a cut, a blur): re-acquire by ORB, against the
        # keyframes that saw the last view best (bounded: this is the expensive path).
        for _, cand in reg.best_keyframes(h_prev, cfg.fallback_keyframes):
            alt = reg.orb_fallback(gray, cand)
            if alt is not None and _better(res, alt) is alt:
                res, kf = alt, cand
                reg.current = cand
                reg.reacquired = True
                if not _weak(res, cfg):
                    break
    if res is None:
        return pred, float("nan"), 0.0, False, kf.frame, None
    h_k = _normalise(kf.to_reference @ res.to_keyframe)

    # Keyframe hand-off: the frame has moved off its keyframe; a stored keyframe that sees it
    # better (the camera came back) is taken, else this frame becomes a keyframe below.
    ov = _overlap(res.to_keyframe, w, h)
    sc = _scale_at_centre(res.to_keyframe, w, h)
    off = ov < cfg.keyframe_overlap or not (1 / cfg.keyframe_scale_change <= sc <= cfg.keyframe_scale_change)
    if off:
        best = reg.best_keyframes(h_k, 1, exclude=kf)
        if best and best[0][0] > ov + 0.1:
            cand = best[0][1]
            alt = reg.track(gray, cand, np.linalg.solve(cand.to_reference, h_k))
            if alt is not None:
                kf, res = cand, alt
                h_k = _normalise(kf.to_reference @ res.to_keyframe)
                reg.current = kf
                ov = _overlap(res.to_keyframe, w, h)
                sc = _scale_at_centre(res.to_keyframe, w, h)
                off = ov < cfg.keyframe_overlap or not (1 / cfg.keyframe_scale_change <= sc <= cfg.keyframe_scale_change)
    kf.last_used = k

    refined = False
    following = None
    if cfg.direct_refinement:
        kfs = [kf]
        if ov < cfg.direct_secondary_overlap:
            # Near a hand-off the frame also sees other keyframes: tie it to them as well.
            kfs += [q for ovq, q in reg.best_keyframes(h_k, cfg.direct_keyframes - 1, exclude=kf) if ovq > 0.3]
        iterations, converged = cfg.direct_iterations, cfg.direct_converge_px
        if _magnification(h_k, w, h) > cfg.far_magnification:
            # Far along a pan one of this frame's pixels spans several of frame 0's: its error
            # is magnified as much in the mapping to frame 0, so it gets the dense pixel set.
            kfs = [reg.dense_view(q) for q in kfs]
            iterations, converged = cfg.dense_iterations, cfg.dense_converge_px
        # Start from the motion prediction where the features agree with it: it carries the
        # last frames' refined estimates, while the features' jitter by tenths of a pixel, so
        # fewer iterations are left to do (a static real clip: 2.7 a frame instead of 3.6).
        start = pred if corner_motion(pred, h_k, w, h) < cfg.direct_start_agreement_px else h_k
        if ahead is not None:
            # The next frame's corners are tracked meanwhile, from the prediction its own call
            # will make if the refinement stays near its start (after an ORB re-acquisition
            # the velocity is not used); that call checks it (SPECULATION_PX).
            pred_next = start if reg.reacquired else _normalise(start @ np.linalg.solve(h_prev, start))
            pool, gray_next = ahead
            nkf = reg.current
            following = (nkf, pred_next, pool.submit(reg.klt_and_fit, gray_next, nkf, np.linalg.solve(nkf.to_reference, pred_next)))
        out = reg.direct.refine(stack, np.linalg.inv(start), kfs, iterations, converged)
        if out is not None:
            h_d = _normalise(np.linalg.inv(out[0]))
            # The intensity fit must stay consistent with the robust feature inliers: a
            # refinement pulled by a mover (or diverged) moves them off; keep the features' then.
            to_kf_d = np.linalg.solve(kf.to_reference, h_d)
            # The change is measured in this frame's own pixels: in frame 0's, far along a pan,
            # a tenth of a pixel here is several there, and a sound refinement was refused.
            if (corner_motion(np.linalg.solve(h_d, h_k), np.eye(3), w, h) <= cfg.direct_max_change_px
                    and _rms(to_kf_d, res.src, res.dst) <= 1.5 * res.residual + 0.1):
                h_k, refined = h_d, True
    to_kf = np.linalg.solve(kf.to_reference, h_k)
    residual = _rms(to_kf, res.src, res.dst)
    inl = float(np.mean(np.linalg.norm(_apply(to_kf, res.src) - res.dst, axis=1) <= cfg.ransac_threshold_px)) * res.inlier_fraction
    reg.last_inlier_fraction = res.inlier_fraction
    anchor = kf.frame
    # A keyframe whose corners mostly fail (a mover has settled in front of the background it
    # showed, or the scene changed) is refreshed too, from a frame that registered well.
    worn = res.inliers < cfg.keyframe_min_inliers
    if (off or worn) and residual <= cfg.poor_residual_px and res.inliers >= 2 * cfg.min_inliers:
        reg.current = reg.make_keyframe(k, gray, blurred, h_k)
        anchor = k
    return h_k, residual, inl, refined, anchor, following

def _adjust_keyframes(reg: _Registrar) -> dict[int, np.ndarray]:
    """Re-register every pair of kept keyframes that overlap, then move the keyframes (frame 0
    and dropped ones fixed) to agree with all those pairwise measurements at once.

    During the pass a keyframe is tied only to the keyframe it was handed off from; here it is
    also tied to the older and newer ones it overlaps (a pan: the second and third neighbours;
    a camera that came back: the keyframes of the first visit), which spreads each hand-off's
    error over the chain instead of passing it on whole. Least squares (scipy, soft-L1 loss at
    half a pixel) over 8 parameters per keyframe; residuals are transfer distances in the
    second keyframe's pixels on a 4×4 grid of its overlap, times the pair's overlap fraction.
    Returns {keyframe: new pose}.
    """
    cfg = reg.cfg
    kfs = sorted(reg.keyframes, key=lambda q: q.frame)
    if len(kfs) < 3:
        return {}
    # Imported only when needed (a static shot never needs it).
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    w, h = reg.w, reg.h
    gx, gy = np.meshgrid(np.linspace(0.1, 0.9, 4) * (w - 1), np.linspace(0.1, 0.9, 4) * (h - 1))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    pairs = []
    stacks: dict[int, np.ndarray] = {}
    for jj, kj in enumerate(kfs):
        for ki in kfs[:jj]:
            pred = np.linalg.solve(ki.to_reference, kj.to_reference)  # kj → ki
            if _overlap(pred, w, h) < cfg.adjust_min_overlap:
                continue
            res = reg.track(kj.gray, ki, pred)
            if res is None or _weak(res, cfg) or res.inliers < cfg.keyframe_min_inliers:
                continue
            m = res.to_keyframe
            if cfg.direct_refinement:
                if kj.frame not in stacks:
                    stacks[kj.frame] = _gradient_stack(_blur(kj.gray))
                # Treat kj as the frame and ki as its keyframe, in ki's own coordinates. The
                # chain's accuracy is these few pair measurements: they get the dense pixel set.
                local = replace(reg.dense_view(ki), to_reference=np.eye(3))
                out = reg.direct.refine(stacks[kj.frame], np.linalg.inv(m), [local], cfg.dense_iterations,
                                        cfg.dense_converge_px)
                if out is not None:
                    md = _normalise(np.linalg.inv(out[0]))
                    if corner_motion(md, m, w, h) <= cfg.direct_max_change_px:
                        m = md
            # The chain already places kj to about a pixel; a pair measurement far from that is
            # a false consensus (a large mover, repeated texture), not a correction.
            if corner_motion(m, pred, w, h) > cfg.adjust_max_change_px:
                continue
            tgt = _apply(m, grid)
            inside = (tgt[:, 0] >= 0) & (tgt[:, 0] <= w - 1) & (tgt[:, 1] >= 0) & (tgt[:, 1] <= h - 1)
            if inside.sum() < 4:
                continue
            # Weighted by the shared fraction of the view: a pair that shares a sliver rests on
            # few pixels and its transfer is an extrapolation (on the synthetic pans the
            # unweighted adjustment made the far keyframes worse than the pass's chain).
            pairs.append((ki.frame, kj.frame, grid[inside], tgt[inside], _overlap(m, w, h)))
    free = [q.frame for q in kfs if q.frame != 0]
    index = {f: i for i, f in enumerate(free)}
    if not pairs or not free:
        return {}
    base = {q.frame: q.to_reference.copy() for q in kfs}
    base.update({f: p for f, p in reg.poses.items() if f not in base})
    norm, denorm = reg.direct.norm, reg.direct.denorm

    order = [q.frame for q in kfs] + [f for f in base if f not in {q.frame for q in kfs}]
    slot = {f: i for i, f in enumerate(order)}
    base_stack = np.stack([base[f] for f in order])
    free_slots = np.array([slot[f] for f in free])
    # Every pair's points in one array, with the slots of its two keyframes (vectorised).
    pi = np.concatenate([np.full(len(p[2]), slot[p[0]]) for p in pairs])
    pj = np.concatenate([np.full(len(p[2]), slot[p[1]]) for p in pairs])
    all_pts = np.concatenate([p[2] for p in pairs])
    all_tgt = np.concatenate([p[3] for p in pairs])
    all_w = np.repeat(np.concatenate([np.full(len(p[2]), p[4]) for p in pairs]), 2)
    tgt_h = np.concatenate([all_tgt, np.ones((len(all_tgt), 1))], axis=1)

    def poses(x: np.ndarray) -> np.ndarray:
        d = x.reshape(-1, 8)
        step = np.tile(np.eye(3), (len(d), 1, 1))
        step[:, 0, :] += d[:, 0:3]
        step[:, 1, :] += d[:, 3:6]
        step[:, 2, :2] += d[:, 6:8]
        out = base_stack.copy()
        out[free_slots] = base_stack[free_slots] @ denorm @ step @ norm
        return out

    def pose(f: int, x: np.ndarray) -> np.ndarray:
        return poses(x)[slot[f]]

    def residuals(x: np.ndarray) -> np.ndarray:
        ps = poses(x)
        # kj pixel = H_j^{-1} H_i (ki pixel): compare with where the measurement says.
        tr = np.linalg.solve(ps[pj], ps[pi])
        q = np.einsum("nij,nj->ni", tr, tgt_h)
        return (q[:, :2] / q[:, 2:3] - all_pts).ravel() * all_w

    n_res = sum(2 * len(p[2]) for p in pairs)
    sparsity = lil_matrix((n_res, 8 * len(free)), dtype=int)
    row = 0
    for fi, fj, pts_j, *_ in pairs:
        rows = slice(row, row + 2 * len(pts_j))
        for f in (fi, fj):
            if f in index:
                sparsity[rows, 8 * index[f]:8 * index[f] + 8] = 1
        row += 2 * len(pts_j)
    sol = least_squares(residuals, np.zeros(8 * len(free)), jac_sparsity=sparsity, loss="soft_l1",
                        f_scale=0.5, x_scale=1e-3, max_nfev=50)
    if not np.isfinite(sol.x).all():
        return {}
    out = {f: _normalise(pose(f, sol.x)) for f in free}
    for f, p in out.items():
        reg.poses[f] = p
    return out


def poor_frames(motion: CameraMotion, config: RegistrationConfig = RegistrationConfig()) -> np.ndarray:
    """(T,) bool: frames whose registration is not to be trusted (residual above
    `poor_residual_px`, inlier fraction below `poor_inlier_fraction`, or no registration)."""
    r = np.asarray(motion.residual_px)
    f = np.asarray(motion.inlier_fraction)
    return ~np.isfinite(r) | (r > config.poor_residual_px) | (f < config.poor_inlier_fraction)
