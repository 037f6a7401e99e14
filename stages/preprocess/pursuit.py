"""Head-and-torso pursuit: a 4-parameter similarity per frame (paper §IV, walker pursuit).

Cheng & Moura follow the walker by the head and torso, which move rigidly while the limbs swing,
with a similarity transform (rotation, scale, translation) per frame; they give no details.
Method chosen here, and why:

- Region: the upper part of the walker's silhouette, from the top of the head down to the hip
  line (`region_bottom` = 0.47 of the silhouette height: the hip of a standing adult is at
  0.53 H), and `region_half_width` = 0.16 H either side of the torso axis (the median x of the
  silhouette's shoulder-to-waist rows), plus a margin outside the silhouette. That holds head,
  neck, shoulders, chest and back, and leaves out most of the arms' swing (hands reach
  0.2–0.3 H in front of and behind the body, below the region).
- Appearance: two channels sampled over the region: the silhouette (the walker mask, blurred
  by 1 px) and the luma inside it (luma × blurred mask, so the background, which changes as
  the walker moves over it, is suppressed). Plain clothing has little texture; the outline of
  head, neck, shoulders and back is then what fixes the fit, which is why the mask channel is
  there, and why the template keeps a margin outside the silhouette.
- Estimation: inverse-compositional Gauss–Newton (Baker & Matthews, "Lucas-Kanade 20 years on",
  IJCV 2004) for the similarity x' = s·R(θ)·x + t, coarse to fine (a blurred, subsampled level
  first, to widen the basin), with Tukey-like iteratively reweighted residuals so the parts that
  do not move rigidly (an arm crossing the region, a passing distractor) count less. Chosen
  over KLT + estimateAffinePartial2D because plain clothing gives few trackable corners, and
  over ECC because OpenCV's ECC has no similarity model (only Euclidean without scale, or a
  6-parameter affine whose shear would absorb the arms' swing).
- Template: searched from the first "clear" frame (the first of `stable_frames` consecutive
  fully visible frames whose height is within `stable_height_tolerance` of the track's median
  height, after the first `template_skip` of the visible span: a walker often enters from
  behind something, on the Sports2D clip a tree trunk hides half of her for a second) over
  the next `template_search` frames: the candidate whose head+torso silhouette is most solid
  (area / convex hull: clothing that matched the background leaves holes and bites) wins. Frames before it where the walker is present are kept (cropped, bounded by
  `backfill_frames`) and fitted backwards once the template exists, so a walker who enters cut
  by the frame edge is still pursued. The template is refreshed in place (resampled from the
  current frame at the current pose, in the ORIGINAL template's coordinates, so scale and
  angle stay relative to the first template) when a kept match scores below `refresh_score`;
  every fit with a refreshed template is then refined against the first template, and that
  answer is kept when it moves the region by at most `drift_px` (drift correction after
  Matthews, Ishikawa & Baker, PAMI 2004); when the first template fits well again it is
  taken back.
- Fallbacks: each frame starts from the previous pose extrapolated at constant velocity; if that
  prediction is more than a quarter of the walker's height away from the silhouette's own
  estimate (top of the head, torso axis, height ratio) the silhouette estimate is the start.
  A fit that scores below `min_score` (normalised correlation) is replaced by the silhouette
  estimate where the walker is fully visible, and left NaN where it is cut by the frame edge. Where the walker is fully visible, the scale is also pulled softly towards the
  silhouette's height ratio (`scale_prior`): periodic clothing texture (stripes) and the
  region's open bottom edge leave the scale weakly determined, and a fit can slide by a stripe. Frames where the walker is absent, or its region is mostly outside the frame, are
  NaN (not guessed).

Outputs (`types.Pursuit`): the translation is where the template's reference point, the torso
centre (`torso_centre` = 0.326 H below the top of the head: midway between the shoulder line at
0.18 H and the hip line at 0.47 H), lies in each frame; the scale and angle are relative to the
template; torso_height_px is the scale times the template's head+torso height (0.47 H).
Streaming: one frame at a time; the state is the template (a few thousand samples) and a
bounded window of cropped frames (walker crops, until the template is chosen).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from stages.preprocess.quantiles import median
from stages.preprocess.types import Pursuit, WalkerTrack
from stages.preprocess.walker_config import PursuitConfig

_MASK_BLUR = 1.0
"""Blur (px) of the mask channel: a smooth outline has useful gradients over ±2 px."""
_COARSE_BLUR = 2.0
"""Extra blur (px) of the coarse level."""


def choose_template_frame(track: WalkerTrack, config: PursuitConfig = PursuitConfig()) -> int | None:
    """The first clear frame of the walker: start of `stable_frames` consecutive fully visible
    frames with the box height within `stable_height_tolerance` of the median (None if none;
    then the longest fully visible frame is used if any)."""
    vis = np.asarray(track.fully_visible, bool)
    if not vis.any():
        return None
    heights = track.bbox[:, 3] - track.bbox[:, 1]
    median = float(np.nanmedian(heights[vis]))
    good = vis & (np.abs(heights - median) <= config.stable_height_tolerance * median)
    # A walker often comes into view from behind something (a tree, a doorway): skip the
    # first part of the visible span, which the backfill still covers.
    first, last = np.flatnonzero(vis)[[0, -1]]
    skip = first + int(config.template_skip * (last - first + 1))
    if good[skip:].any():
        good[:skip] = False
    n = max(1, int(config.stable_frames))
    run = 0
    for k, g in enumerate(good):
        run = run + 1 if g else 0
        if run >= n:
            return k - n + 1
    candidates = np.flatnonzero(good if good.any() else vis)
    return int(candidates[0])


@dataclass
class _Level:
    """One pyramid level of the template: samples, steepest-descent images, Hessian."""

    step: int
    blur: float
    points: np.ndarray
    """(N, 2) template coordinates relative to the reference point (template px)."""
    values: np.ndarray
    """(2, N) channel values of the template."""
    sd: np.ndarray
    """(2, N, 4) steepest-descent images for (da, db, dtx, dty)."""
    informative: np.ndarray
    """(2N,) bool, samples whose template gradient is not negligible."""
    sd_outer: np.ndarray
    """(2N, 16) each sample's sd ⊗ sd: the weighted Hessian is then one product, w @ sd_outer."""
    u: np.ndarray
    """(cols,) float32 template x of the grid (template px); points = v × u row-major."""
    v: np.ndarray
    """(rows,) float32 template y of the grid."""


def _channels(frame: np.ndarray, mask: np.ndarray, x0: int, y0: int, x1: int, y1: int, weight: float) -> np.ndarray:
    """(2, h, w) float32 channels of a crop: weighted blurred mask, luma × blurred mask."""
    crop = frame[y0:y1, x0:x1]
    gray = cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY).astype(np.float32) * (1.0 / 255.0)
    m = cv2.GaussianBlur(mask[y0:y1, x0:x1].astype(np.float32), (0, 0), _MASK_BLUR)
    return np.stack([weight * m, gray * m])


def _warp_points(m: np.ndarray, t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ m.T + t


def _sample_grid(channels: np.ndarray, ox: int, oy: int, m: np.ndarray, t: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear samples (2, len(v)·len(u)) of crop channels (origin at frame pixel (ox, oy)) at
    the template grid u × v (template px) warped by x' = m·x + t (walkcap frame coordinates).
    The maps are built by broadcasting the two axes, not by transforming every point."""
    # Both maps in one broadcast (float64, the offset rounded to float32 first), then float32.
    offset = (t - 0.5 - np.array([ox, oy])).astype(np.float32).astype(np.float64)
    maps = (m[:, 0, None, None] * u[None, None, :] + (m[:, 1, None, None] * v[None, :, None] + offset[:, None, None])
            ).astype(np.float32)
    # One row of samples: remap's cost goes with its map's rows (pipeline.bilinear).
    mx, my = maps[0].reshape(1, -1), maps[1].reshape(1, -1)
    out = np.empty((len(channels), *mx.shape), np.float32)
    for c, o in zip(channels, out):
        cv2.remap(c, mx, my, cv2.INTER_LINEAR, dst=o, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    return out.reshape(len(channels), -1)


def _grid_corners(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.array([[u[0], v[0]], [u[-1], v[0]], [u[-1], v[-1]], [u[0], v[-1]]], dtype=np.float64)


def _ncc(a: np.ndarray, b: np.ndarray) -> float:
    a = (a - a.mean(axis=1, keepdims=True)).ravel()
    b = (b - b.mean(axis=1, keepdims=True)).ravel()
    den = float(np.sqrt(np.dot(a, a) * np.dot(b, b)))
    return float(np.dot(a, b) / den) if den > 1e-12 else float("nan")


class HeadTorsoPursuit:
    """Streaming head-and-torso pursuit: `update(k, frame, walker_mask)` for k = 0, 1, …, then
    `result()`.

    Args:
        track: the walker (`walker_select`), for its clear frame and per-frame presence.
        config: `PursuitConfig`.
    """

    def __init__(self, track: WalkerTrack, config: PursuitConfig = PursuitConfig()):
        self.track = track
        self.config = config
        T = len(track.present)
        self.template_frame = choose_template_frame(track, config)
        self._angle = np.full(T, np.nan)
        self._scale = np.full(T, np.nan)
        self._trans = np.full((T, 2), np.nan)
        self._score = np.full(T, np.nan)
        self.fallback_frames = 0
        self.refreshes = 0
        self._levels: list[_Level] | None = None
        self._first: list[_Level] | None = None
        self._height0 = np.nan
        self._pending: deque = deque(maxlen=max(1, int(config.backfill_frames) + int(config.template_search)))
        present = np.flatnonzero(np.asarray(track.present, bool))
        self._last_present = int(present[-1]) if present.size else -1
        # Candidates for the template: fully visible frames of stable height, from the first
        # clear frame on, for `template_search` frames; the most solid upper body wins.
        self._candidate = np.zeros(T, bool)
        self._search_end = -1
        if self.template_frame is not None:
            vis = np.asarray(track.fully_visible, bool)
            heights = track.bbox[:, 3] - track.bbox[:, 1]
            median = float(np.nanmedian(heights[vis]))
            stable = vis & (np.abs(heights - median) <= config.stable_height_tolerance * median)
            self._search_end = self.template_frame + max(0, int(config.template_search))
            self._candidate[self.template_frame:self._search_end + 1] = stable[self.template_frame:self._search_end + 1]
            self._candidate[self.template_frame] = True
        self._last_frame = -1
        self._history: list[tuple[int, np.ndarray, np.ndarray]] = []

    # -- template ------------------------------------------------------------------------

    def _silhouette(self, mask: np.ndarray) -> tuple[float, float, float] | None:
        """(torso axis x, top y, height) of a walker mask, walkcap pixels; None if empty."""
        bx, top, bw, bh = cv2.boundingRect(mask.view(np.uint8))
        if bh < 4:
            return None
        height = float(bh)
        r0 = top + round(0.12 * height)
        r1 = max(r0 + 1, top + round(0.45 * height))
        _, xs = np.nonzero(mask[r0:r1, bx:bx + bw])
        if xs.size == 0:
            _, xs = np.nonzero(mask[top:top + bh, bx:bx + bw])
        return float(np.median(xs)) + bx + 0.5, float(top), height

    def _region(self, height: float) -> tuple[np.ndarray, np.ndarray]:
        """Template grid offsets (dx, dy) relative to the reference point, template px."""
        cfg = self.config
        half = cfg.region_half_width * height + cfg.margin_px
        y_lo = (cfg.region_top - cfg.torso_centre) * height - cfg.margin_px
        y_hi = (cfg.region_bottom - cfg.torso_centre) * height
        dx = np.arange(-np.floor(half), np.floor(half) + 1.0)
        dy = np.arange(np.floor(y_lo), np.ceil(y_hi) + 1.0)
        return dx, dy

    def _build_levels(self, frame: np.ndarray, mask: np.ndarray, m: np.ndarray, t: np.ndarray) -> None:
        """(Re)build the template by sampling `frame` at the pose (m, t) over the region."""
        dx, dy = self._region(self._height0)
        gx, gy = np.meshgrid(dx, dy)
        shape = gx.shape
        x0, y0, x1, y1 = self._crop_box(_warp_points(m, t, _grid_corners(dx, dy)), frame.shape[:2], pad=8)
        du, dv = dx.astype(np.float32), dy.astype(np.float32)
        chans = _channels(frame, mask, x0, y0, x1, y1, self.config.mask_weight)
        levels = []
        for level in range(max(1, self.config.levels) - 1, -1, -1):
            blur = _COARSE_BLUR * level
            step = 2 ** level
            c = chans if blur == 0 else np.stack([cv2.GaussianBlur(ch, (0, 0), blur) for ch in chans])
            patch = _sample_grid(c, x0, y0, m, t, du, dv).reshape(2, *shape)
            # Template-coordinate gradients: the patch is sampled on a unit grid in template px.
            gy_, gx_ = np.gradient(patch, axis=(1, 2))
            sel = (slice(None), slice(0, shape[0], step), slice(0, shape[1], step))
            p = np.stack([gx[sel[1:]].ravel(), gy[sel[1:]].ravel()], axis=1)
            gxs = gx_[sel].reshape(2, -1)
            gys = gy_[sel].reshape(2, -1)
            u, v = p[:, 0], p[:, 1]
            # dW/dp at identity for p = (da, db, dtx, dty): [[u, -v, 1, 0], [v, u, 0, 1]].
            sd = np.stack([gxs * u + gys * v, -gxs * v + gys * u, gxs, gys], axis=-1)
            grad = np.hypot(gxs, gys).ravel()
            informative = grad > 0.1 * max(float(grad.max()), 1e-9)
            flat = sd.reshape(-1, 4)
            outer = (flat[:, :, None] * flat[:, None, :]).reshape(-1, 16)
            levels.append(_Level(step, blur, p, patch[sel].reshape(2, -1), sd, informative, outer,
                                 du[::step].copy(), dv[::step].copy()))
        self._levels = levels

    @staticmethod
    def _crop_box(pts: np.ndarray, shape: tuple[int, int], pad: int) -> tuple[int, int, int, int]:
        h, w = shape
        x0 = int(np.clip(np.floor(pts[:, 0].min()) - pad, 0, w))
        y0 = int(np.clip(np.floor(pts[:, 1].min()) - pad, 0, h))
        x1 = int(np.clip(np.ceil(pts[:, 0].max()) + pad, 0, w))
        y1 = int(np.clip(np.ceil(pts[:, 1].max()) + pad, 0, h))
        return x0, y0, x1, y1

    # -- fitting -------------------------------------------------------------------------

    def _fit(
        self, frame: np.ndarray, mask: np.ndarray, m: np.ndarray, t: np.ndarray, scale_prior: float | None,
        levels: list[_Level],
    ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Gauss–Newton from pose (m, t); returns (m, t, ncc, warped fine samples).

        `scale_prior`: the silhouette's height ratio to the template's, pulled towards with
        weight `config.scale_prior` (relative to the data's own information on scale), or None.
        """
        cfg = self.config
        fine = levels[-1]
        corners = _grid_corners(fine.u, fine.v)
        span = max(float(fine.u[-1] - fine.u[0]), float(fine.v[-1] - fine.v[0]))
        x0, y0, x1, y1 = self._crop_box(_warp_points(m, t, corners), frame.shape[:2], pad=int(0.5 * span) + 8)
        if x1 - x0 < 4 or y1 - y0 < 4:
            return m, t, float("nan"), None
        chans = _channels(frame, mask, x0, y0, x1, y1, cfg.mask_weight)
        for lvl in levels:
            c = chans if lvl.blur == 0 else np.stack([cv2.GaussianBlur(ch, (0, 0), lvl.blur) for ch in chans])
            sd = lvl.sd.reshape(-1, 4)
            cut = None
            for _ in range(max(1, cfg.iterations)):
                warped = _sample_grid(c, x0, y0, m, t, lvl.u, lvl.v)
                e = (warped - lvl.values).ravel()
                if cut is None:
                    # The noise scale, once per level, from the samples that carry information
                    # (template gradient): flat samples (inside or outside the silhouette) fit
                    # exactly, and their zero residuals would make every edge an outlier.
                    sigma = max(1.4826 * median(np.abs(e[lvl.informative])), cfg.min_sigma)
                    cut = cfg.robust_c * sigma
                r = e / cut
                w = 1.0 - r * r
                np.maximum(w, 0.0, out=w)
                w *= w  # Tukey's biweight (1 - (e/c)²)², 0 beyond the cut
                hess = (w @ lvl.sd_outer).reshape(4, 4)
                rhs = sd.T @ (w * e)
                if scale_prior is not None and cfg.scale_prior > 0:
                    # Inverse composition scales the warp by 1/(1 + da) ≈ 1 - da: the prior
                    # residual s(1 - da) - s_sil is linear in da.
                    s_now = float(np.hypot(m[0, 0], m[1, 0]))
                    lam = cfg.scale_prior * hess[0, 0] / max(s_now * s_now, 1e-12)
                    hess[0, 0] += lam * s_now * s_now
                    rhs[0] += lam * s_now * (s_now - scale_prior)
                hess.flat[::5] += 1e-9
                try:
                    dp = np.linalg.solve(hess, rhs)
                except np.linalg.LinAlgError:
                    break
                # The inverse of the similarity [[a, -b], [b, a]] is [[a, b], [-b, a]] / (a² + b²).
                a, b = 1.0 + dp[0], dp[1]
                md_inv = np.array([[a, b], [-b, a]]) / (a * a + b * b)
                m_new = m @ md_inv
                t_new = t - m_new @ dp[2:]
                moved = np.abs(corners @ (m_new - m).T + (t_new - t)).max()
                m, t = m_new, t_new
                if moved < cfg.converge_px * lvl.step:
                    break
        warped = _sample_grid(chans, x0, y0, m, t, fine.u, fine.v)
        return m, t, _ncc(warped, fine.values), warped

    def _pose_from_silhouette(self, mask: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray] | None:
        sil = self._silhouette(mask)
        if sil is None:
            return None
        axis_x, top, height = sil
        s = height / self._height0
        c, sn = s * np.cos(angle), s * np.sin(angle)
        # The angle is counter-clockwise in the image (y down): R = [[c, s], [-s, c]].
        m = np.array([[c, sn], [-sn, c]])
        t = np.array([axis_x, top + self.config.torso_centre * height])
        return m, t

    def _record(self, k: int, m: np.ndarray, t: np.ndarray, score: float) -> None:
        self._scale[k] = float(np.hypot(m[0, 0], m[1, 0]))
        # m = s [[cos, sin], [-sin, cos]] for a counter-clockwise (y-down image) angle.
        self._angle[k] = float(np.arctan2(-m[1, 0], m[0, 0]))
        self._trans[k] = t
        self._score[k] = score
        self._history.append((k, m.copy(), t.copy()))

    def _track_frame(self, k: int, frame: np.ndarray, mask: np.ndarray, prev: list[tuple[int, np.ndarray, np.ndarray]]) -> None:
        cfg = self.config
        if prev:
            kp, mp, tp = prev[-1]
            m0, t0 = mp.copy(), tp.copy()
            if len(prev) >= 2 and abs(prev[-2][0] - kp) == 1 and abs(k - kp) == 1:
                t0 = tp + (tp - prev[-2][2]) * (k - kp) / (kp - prev[-2][0])
        else:
            m0, t0 = np.eye(2), np.zeros(2)
        angle_prev = float(np.arctan2(-m0[1, 0], m0[0, 0])) if prev else 0.0
        sil = self._pose_from_silhouette(mask, angle_prev)
        if sil is None:
            return
        visible = bool(self.track.fully_visible[k])
        if not prev or (visible and np.linalg.norm(t0 - sil[1]) > 0.25 * self._height0 * np.hypot(*sil[0][:, 0])):
            m0, t0 = sil
        # The region must be mostly inside the frame.
        h, w = frame.shape[:2]
        pts = _warp_points(m0, t0, self._levels[-1].points[::7])
        inside = np.mean((pts[:, 0] >= 0) & (pts[:, 0] <= w) & (pts[:, 1] >= 0) & (pts[:, 1] <= h))
        if inside < 0.7:
            return
        s_sil = float(np.hypot(*sil[0][:, 0])) if visible else None
        m, t, score, _ = self._fit(frame, mask, m0, t0, s_sil, self._levels)
        if self._levels is not self._first and np.isfinite(score):
            # Drift correction (Matthews, Ishikawa & Baker, "The template update problem",
            # PAMI 2004): refine against the first template from the refreshed one's answer.
            m1, t1, score1, _ = self._fit(frame, mask, m, t, s_sil, self._first)
            corners = _grid_corners(self._first[-1].u, self._first[-1].v)
            shift = np.abs(_warp_points(m1, t1, corners) - _warp_points(m, t, corners)).max()
            if np.isfinite(score1) and score1 >= cfg.min_score and shift <= cfg.drift_px:
                m, t = m1, t1
                if score1 >= cfg.refresh_score:
                    self._levels, score = self._first, score1  # the first template fits again
        if not np.isfinite(score) or score < cfg.min_score or not 0.5 < np.hypot(m[0, 0], m[1, 0]) / max(np.hypot(*sil[0][:, 0]), 1e-9) < 2.0:
            if not visible:
                return  # a cut silhouette's estimate would be a guess: the frame stays NaN
            self.fallback_frames += 1
            m, t = sil
            _, _, score, _ = self._fit_score_only(frame, mask, m, t)
            self._record(k, m, t, score)
            return
        self._record(k, m, t, score)
        refresh = score < cfg.refresh_score or (cfg.refresh_every > 0 and len(self._history) % cfg.refresh_every == 0)
        # Refresh only from a pose the silhouette confirms (a fully visible walker whose head top,
        # torso axis and height agree with the fit): a refresh bakes the pose's error into the
        # template for good.
        s_fit = float(np.hypot(m[0, 0], m[1, 0]))
        h_now = self._height0 * float(np.hypot(*sil[0][:, 0]))
        confirmed = (s_sil is not None and abs(s_fit / s_sil - 1.0) <= cfg.refresh_agreement
                     and np.linalg.norm(t - sil[1]) <= cfg.refresh_agreement * h_now)
        if refresh and confirmed:
            self.refreshes += 1
            self._build_levels(frame, mask, m, t)

    def _fit_score_only(
        self, frame: np.ndarray, mask: np.ndarray, m: np.ndarray, t: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray | None]:
        """The normalised correlation of the current template at pose (m, t), without fitting."""
        fine = self._levels[-1]
        x0, y0, x1, y1 = self._crop_box(_warp_points(m, t, _grid_corners(fine.u, fine.v)), frame.shape[:2], pad=4)
        if x1 - x0 < 2 or y1 - y0 < 2:
            return m, t, float("nan"), None
        chans = _channels(frame, mask, x0, y0, x1, y1, self.config.mask_weight)
        warped = _sample_grid(chans, x0, y0, m, t, fine.u, fine.v)
        return m, t, _ncc(warped, fine.values), warped

    # -- streaming -----------------------------------------------------------------------

    def update(self, k: int, frame: np.ndarray, walker_mask: np.ndarray) -> None:
        """Pursue frame k.

        Args:
            k: frame index, increasing.
            frame: uint8 (H, W, 3) R'G'B' processing raster.
            walker_mask: bool (H, W), the walker's own silhouette (`walker_select.walker_mask`).
        """
        if k <= self._last_frame:
            raise ValueError(f"frames must come in increasing order: got {k} after {self._last_frame}")
        self._last_frame = k
        if self.template_frame is None or not (0 <= k < len(self.track.present)):
            return
        mask = np.asarray(walker_mask, bool)
        if self.track.present[k] and mask.any():
            if self._levels is None:
                self._keep(k, frame, mask)
            else:
                self._track_frame(k, frame, mask, self._history)
        if self._levels is None and self._pending and (k >= self._search_end or k >= self._last_present):
            self._start()

    def _upper_solidity(self, mask: np.ndarray) -> float:
        """Area / convex-hull area of the head+torso part of a silhouette: holes and bites
        (clothing that matched the background) lower it; the template frame maximises it."""
        sil = self._silhouette(mask)
        if sil is None:
            return 0.0
        axis_x, top, height = sil
        cfg = self.config
        y0, y1 = int(top), int(top + cfg.region_bottom * height)
        x0 = max(0, int(axis_x - cfg.region_half_width * height))
        x1 = int(axis_x + cfg.region_half_width * height) + 1
        part = mask[y0:y1, x0:x1].astype(np.uint8)
        pts = cv2.findNonZero(part)
        if pts is None or len(pts) < 3:
            return 0.0
        hull = cv2.contourArea(cv2.convexHull(pts))
        return float(part.sum()) / max(hull, 1.0)

    def _keep(self, k: int, frame: np.ndarray, mask: np.ndarray) -> None:
        """Buffer frame k (cropped around the walker) until the template is chosen."""
        ys, xs = np.nonzero(mask)
        pad = int(0.3 * (ys.max() - ys.min() + 1)) + 8
        h, w = mask.shape
        x0, y0 = max(0, xs.min() - pad), max(0, ys.min() - pad)
        x1, y1 = min(w, xs.max() + 1 + pad), min(h, ys.max() + 1 + pad)
        solidity = self._upper_solidity(mask) if self._candidate[k] else -1.0
        self._pending.append((k, x0, y0, frame[y0:y1, x0:x1].copy(), mask[y0:y1, x0:x1].copy(), (h, w), solidity))

    @staticmethod
    def _uncrop(item) -> tuple[int, np.ndarray, np.ndarray]:
        k, x0, y0, crop, cmask, shape, _ = item
        full = np.zeros(shape + (3,), np.uint8)
        fmask = np.zeros(shape, bool)
        full[y0:y0 + crop.shape[0], x0:x0 + crop.shape[1]] = crop
        fmask[y0:y0 + cmask.shape[0], x0:x0 + cmask.shape[1]] = cmask
        return k, full, fmask

    def _start(self) -> None:
        """Choose the template among the buffered candidates, pursue the buffer both ways."""
        items = list(self._pending)
        self._pending.clear()
        best = max(range(len(items)), key=lambda i: (items[i][6], -items[i][0]))
        k, frame, mask = self._uncrop(items[best])
        sil = self._silhouette(mask)
        if sil is None:
            return
        axis_x, top, height = sil
        self.template_frame = k
        self._height0 = height
        t = np.array([axis_x, top + self.config.torso_centre * height])
        self._build_levels(frame, mask, np.eye(2), t)
        self._first = self._levels
        self._record(k, np.eye(2), t, 1.0)
        start = [self._history[-1]]
        # Backwards over the buffered frames before the template frame…
        back = list(start)
        for item in reversed(items[:best]):
            kb, f, m = self._uncrop(item)
            before = len(self._history)
            self._track_frame(kb, f, m, back)
            if len(self._history) > before:
                back.append(self._history[-1])
        # …then forwards from it with the first template, over the rest of the buffer.
        self._levels = self._first
        self._history = list(start)
        for item in items[best + 1:]:
            kf, f, m = self._uncrop(item)
            self._track_frame(kf, f, m, self._history)

    def result(self) -> Pursuit:
        """The per-frame similarity (NaN where not pursued)."""
        if self._levels is None and self._pending:
            self._start()  # the frames stopped before the template search ended
        height = self.config.region_bottom * self._height0 if np.isfinite(self._height0) else np.nan
        return Pursuit(
            angle_rad=self._angle.copy(), scale=self._scale.copy(), translation=self._trans.copy(),
            torso_height_px=self._scale * height, score=self._score.copy(),
        )


def pursue(
    frames_and_masks: Iterable[tuple[np.ndarray, np.ndarray]],
    track: WalkerTrack,
    config: PursuitConfig = PursuitConfig(),
    progress: Callable[[int, int], None] | None = None,
) -> Pursuit:
    """Head-and-torso pursuit over a shot (a convenience over `HeadTorsoPursuit`).

    Args:
        frames_and_masks: for k = 0, 1, …: (uint8 (H, W, 3) frame, bool (H, W) walker mask).
        track: the walker.
        config: `PursuitConfig`.
        progress: called as progress(done, total) per frame.

    Returns:
        Pursuit over the track's T frames.
    """
    p = HeadTorsoPursuit(track, config)
    total = len(track.present)
    for k, (frame, mask) in enumerate(frames_and_masks):
        p.update(k, frame, mask)
        if progress is not None:
            progress(k + 1, total)
    return p.result()
