"""From per-frame similarities to the walker's gait period and phase (paper §V, eq. 9).

Per frame, p_sim(k) = argmax_p s(k, p) (sub-pose accuracy by a parabola through the peak and
its two neighbours on the circular pose grid). The paper then fits the line p(k) = f·k + φ
(eq. 9) to the p_sim(k): the gait frequency f = 1/T (cycles per frame) and the phase φ (the pose
at frame 0). Two things make a plain least-squares fit unusable, and the paper says nothing
about either:

1. The wrap. p lives on a circle: p_sim jumps from ~1 back to ~0 once per cycle. We fit the
   line on the circle: a periodogram (the mean resultant length of exp(2πi(p_k − f·k)) over a
   grid of f spanning `period_range_s`) gives f and φ with no unwrapping, then iteratively
   reweighted least squares on the residuals wrapped to (−½, ½] refines them (Tukey biweight,
   cut-off `fit_tolerance` cycles), so frames whose peak is wrong (occlusion, a distractor, a
   frame where the walker is absent or cut by the frame edge) get zero weight. Frames flagged
   not fully visible by preprocess, or with too few edges, enter with weight 0 from the start;
   the others with a weight that grows with the prominence of their similarity peak.

2. Left/right symmetry. The body model is left/right symmetric, so pose p + ½ is pose p with
   the limbs' sides swapped: the two silhouettes coincide and s(k, p) ≈ s(k, p + ½) up to the
   occlusion contours and the perspective. A frame's argmax may pick either, independently of
   its neighbours. We therefore fit the line to q = 2·p_sim mod 1, on which both choices agree
   (the half-cycle phase: f and φ mod ½), and decide the remaining binary choice for the whole
   shot at once: φ or φ + ½. The evidence is the similarity itself along the two candidate
   lines, d(k) = s(k, p_A(k)) − s(k, p_A(k) + ½), summed over the fitted frames. Because
   silhouette contours cancel in d(k), what remains is the part of eq. 8 that sees which limb
   is in front: the occlusion contours of the near arm and near leg (model edges across the
   torso and the far leg, stages.recognize.model_walker) and the perspective cues (near limbs
   slightly larger; near foot lower seen from above the feet; near limbs shifted against far
   ones when the camera sees the walker obliquely). The model walkers' trunk lean is made
   half-periodic (config `symmetric_trunk`) so that nothing else can decide it. Each frame's
   cue is weak (a few per cent of s); a shot's sum is not. The confidence reported is the two-sided normal probability of the
   t-statistic of the d(k) (frames treated as independent, which overstates it for
   consecutive frames; the margin, mean d over the mean peak height, is reported beside it).

Everything here is numpy on (N,) and (N, P) arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def wrap_half(x: np.ndarray) -> np.ndarray:
    """Wrap cycles to [−½, ½)."""
    return np.mod(np.asarray(x, dtype=np.float64) + 0.5, 1.0) - 0.5


def peak_poses(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """p_sim(k) = argmax_p s(k, p) with parabolic sub-pose interpolation on the circular grid.

    Args:
        s: (N, P) similarities at poses i / P.

    Returns:
        (p_sim (N,) in [0, 1), peak value (N,)).
    """
    s = np.asarray(s, dtype=np.float64)
    n, p = s.shape
    i = np.argmax(s, axis=1)
    rows = np.arange(n)
    a, b, c = s[rows, (i - 1) % p], s[rows, i], s[rows, (i + 1) % p]
    den = a - 2.0 * b + c
    delta = np.where(den < -1e-12, 0.5 * (a - c) / np.where(den < -1e-12, den, -1.0), 0.0)
    delta = np.clip(delta, -0.5, 0.5)
    peak = b - 0.25 * (a - c) * delta
    return np.mod((i + delta) / p, 1.0), peak


def sample_circular(s: np.ndarray, p: np.ndarray) -> np.ndarray:
    """s(k, p(k)) by linear interpolation on the circular pose grid: (N, P), (N,) → (N,)."""
    s = np.asarray(s, dtype=np.float64)
    n, count = s.shape
    x = np.mod(np.asarray(p, dtype=np.float64), 1.0) * count
    i0 = np.floor(x).astype(np.int64) % count
    w = x - np.floor(x)
    rows = np.arange(n)
    return (1.0 - w) * s[rows, i0] + w * s[rows, (i0 + 1) % count]


def peak_prominence(s: np.ndarray) -> np.ndarray:
    """(N,) how far each frame's best similarity stands above its median over poses, in units
    of the spread (standard deviation) over poses: 0 for a flat curve."""
    s = np.asarray(s, dtype=np.float64)
    spread = s.std(axis=1)
    return np.where(spread > 1e-12, (s.max(axis=1) - np.median(s, axis=1)) / np.maximum(spread, 1e-12), 0.0)


@dataclass(frozen=True)
class LineFit:
    """A line on the circle, x(k) = frequency·k + offset (mod 1), fitted to wrapped data.

    Attributes:
        frequency: cycles per frame.
        offset: x at frame 0, in [0, 1).
        residual: (N,) wrapped residual x_k − line(k), cycles.
        weight: (N,) final robust weight in [0, 1] (0: outlier or excluded).
        resultant: weighted mean resultant length at the fitted line, in [0, 1].
    """

    frequency: float
    offset: float
    residual: np.ndarray
    weight: np.ndarray
    resultant: float


def _resultant(x: np.ndarray, k: np.ndarray, w: np.ndarray, freqs: np.ndarray) -> np.ndarray:
    z = np.exp(2j * np.pi * (x[None, :] - freqs[:, None] * k[None, :]))
    return np.abs(z @ w) / max(float(w.sum()), 1e-12)


def fit_circular_line(
    x: np.ndarray,
    weights: np.ndarray,
    freq_range: tuple[float, float],
    tolerance: float,
    iterations: int = 30,
) -> LineFit:
    """Robust, wrap-aware fit of x_k ≈ f·k + c (mod 1).

    Args:
        x: (N,) observations in cycles (any representative mod 1).
        weights: (N,) prior weights ≥ 0 (0 excludes a frame).
        freq_range: (f_min, f_max), cycles per frame, searched by a periodogram.
        tolerance: Tukey biweight cut-off on the wrapped residual, cycles.
        iterations: IRLS iterations.
    """
    x = np.mod(np.asarray(x, dtype=np.float64), 1.0)
    w0 = np.clip(np.asarray(weights, dtype=np.float64), 0.0, None)
    n = len(x)
    k = np.arange(n, dtype=np.float64)
    used = w0 > 0
    if used.sum() < 3:
        raise ValueError(f"a line fit needs at least 3 usable frames, got {int(used.sum())}")
    span = max(k[used].max() - k[used].min(), 1.0)
    lo, hi = freq_range
    if not 0 < lo < hi:
        raise ValueError(f"bad frequency range {freq_range}")
    # Step 0.05/span: the drift across the shot between grid points is 0.05 cycles, well inside
    # the periodogram's main lobe (width ~1/span).
    freqs = np.arange(lo, hi + 0.05 / span, 0.05 / span)
    r = _resultant(x, k, w0, freqs)
    # Candidates: the strongest local maxima; each is refined and the best robust score wins
    # (a strong clutter line must not beat the walker's one on the raw periodogram alone).
    is_peak = np.r_[r[0] >= r[1], (r[1:-1] >= r[:-2]) & (r[1:-1] >= r[2:]), r[-1] >= r[-2]] if len(r) > 2 else np.ones(len(r), bool)
    cand = np.flatnonzero(is_peak)
    cand = cand[np.argsort(r[cand])[::-1][:4]]
    best: LineFit | None = None
    best_score = -1.0
    kc = k - k[used].mean()
    for ci in cand:
        f = float(freqs[ci])
        z = np.sum(w0 * np.exp(2j * np.pi * (x - f * k)))
        c = float(np.mod(np.angle(z) / (2 * np.pi), 1.0))
        weight = w0.copy()
        for _ in range(iterations):
            res = wrap_half(x - f * k - c)
            u = res / tolerance
            weight = w0 * np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
            if weight.sum() < 1e-9 or (weight > 0).sum() < 3:
                break
            # Weighted least squares on the residuals, centred abscissa for conditioning.
            sw = weight.sum()
            mk = float(np.sum(weight * kc) / sw)
            mr = float(np.sum(weight * res) / sw)
            var = float(np.sum(weight * (kc - mk) ** 2))
            df = float(np.sum(weight * (kc - mk) * (res - mr)) / var) if var > 1e-9 else 0.0
            # res ≈ dc_centre + df·kc: the line gains slope df and, at kc = 0, offset dc_centre.
            dc_centre = mr - df * mk
            f_new = f + df
            c_new = c + dc_centre - df * k[used].mean()
            converged = abs(df) * span < 1e-6 and abs(dc_centre) < 1e-6
            f, c = f_new, float(np.mod(c_new, 1.0))
            if converged:
                break
        res = wrap_half(x - f * k - c)
        u = res / tolerance
        weight = w0 * np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
        score = float(weight.sum())
        if score > best_score and lo * 0.9 <= f <= hi * 1.1:
            best_score = score
            rr = float(_resultant(x, k, w0, np.array([f]))[0])
            best = LineFit(f, c, res, weight, rr)
    if best is None:
        raise ValueError("no gait line fits the per-frame poses within the period range")
    return best


@dataclass(frozen=True)
class GaitFit:
    """The fitted gait line p(k) = k / period + phase (eq. 9) and its quality.

    Attributes:
        period_frames: T, frames per gait cycle (two steps).
        phase: p at frame 0, in [0, 1).
        p_fit: (N,) the fitted pose of every frame, in [0, 1).
        residual: (N,) p_sim − p_fit modulo the left/right ambiguity (wrapped to [−¼, ¼)), cycles.
        weight: (N,) final robust weight of each frame in the fit.
        residual_rms: weighted RMS of `residual` over the fitted frames, cycles.
        inlier_fraction: fraction of usable frames with non-zero robust weight.
        lr_confidence: in [0, 1): how surely the shot's left/right choice is right.
        lr_margin: mean of the similarity difference between the chosen and the mirrored line,
            over the mean peak similarity (a scale-free size of the evidence).
        lr_agreement: fraction of fitted frames whose own evidence agrees with the choice.
    """

    period_frames: float
    phase: float
    p_fit: np.ndarray
    residual: np.ndarray
    weight: np.ndarray
    residual_rms: float
    inlier_fraction: float
    lr_confidence: float
    lr_margin: float
    lr_agreement: float


def resolve_left_right(
    s: np.ndarray, p_line: np.ndarray, weight: np.ndarray
) -> tuple[bool, float, float, float]:
    """Choose between the line p_line(k) and its mirror p_line(k) + ½ from the similarities.

    Args:
        s: (N, P) similarities.
        p_line: (N,) candidate poses.
        weight: (N,) frame weights (0 ignores a frame).

    Returns:
        (keep, confidence, margin, agreement): keep is True if p_line is the better one.
    """
    w = np.asarray(weight, dtype=np.float64)
    d = sample_circular(s, p_line) - sample_circular(s, np.asarray(p_line) + 0.5)
    used = w > 0
    if used.sum() < 2:
        return True, 0.0, 0.0, 0.0
    sw = w[used].sum()
    mean = float(np.sum(w[used] * d[used]) / sw)
    var = float(np.sum(w[used] * (d[used] - mean) ** 2) / sw)
    n_eff = sw**2 / float(np.sum(w[used] ** 2))
    t = mean / math.sqrt(max(var, 1e-18) / n_eff)
    keep = mean >= 0
    confidence = math.erf(abs(t) / math.sqrt(2.0))
    peak = float(np.mean(np.max(s[used], axis=1)))
    margin = abs(mean) / peak if peak > 1e-12 else 0.0
    agree = float(np.sum(w[used] * ((d[used] >= 0) == keep)) / sw)
    return bool(keep), confidence, margin, agree


def fit_gait(
    s: np.ndarray,
    p_sim: np.ndarray,
    weights: np.ndarray,
    period_range_frames: tuple[float, float],
    tolerance: float,
) -> GaitFit:
    """Eq. 9: the robust, wrap-aware gait line with the left/right ambiguity resolved.

    Args:
        s: (N, P) similarities at poses i / P.
        p_sim: (N,) per-frame best poses.
        weights: (N,) prior frame weights (0 excludes).
        period_range_frames: (T_min, T_max) frames per cycle.
        tolerance: robust cut-off on p residuals, cycles.
    """
    t_min, t_max = period_range_frames
    # q = 2p (mod 1) has twice the frequency and is blind to the left/right choice.
    half = fit_circular_line(2.0 * np.asarray(p_sim), weights, (2.0 / t_max, 2.0 / t_min), 2.0 * tolerance)
    freq = half.frequency / 2.0
    n = len(p_sim)
    k = np.arange(n, dtype=np.float64)
    phase_a = half.offset / 2.0
    p_a = np.mod(phase_a + freq * k, 1.0)
    keep, conf, margin, agree = resolve_left_right(s, p_a, half.weight)
    phase = phase_a if keep else np.mod(phase_a + 0.5, 1.0)
    p_fit = np.mod(phase + freq * k, 1.0)
    residual = half.residual / 2.0
    used = half.weight > 0
    rms = float(np.sqrt(np.sum(half.weight * residual**2) / half.weight.sum())) if used.any() else float("nan")
    usable = np.asarray(weights) > 0
    return GaitFit(
        period_frames=float(1.0 / freq),
        phase=float(phase),
        p_fit=p_fit,
        residual=residual,
        weight=half.weight,
        residual_rms=rms,
        inlier_fraction=float(used.sum() / max(usable.sum(), 1)),
        lr_confidence=conf,
        lr_margin=margin,
        lr_agreement=agree,
    )


def anchor_frames(period_frames: float, phase: float, frame_count: int, target: float) -> list[int]:
    """Frames nearest to each instant where p(k) = phase + k / period crosses `target` (mod 1).

    target 0: anchors (left heel strikes); target ½: complement anchors (right heel strikes).
    """
    out = []
    m = math.floor(phase - target) - 1
    while True:
        k = (m + target - phase) * period_frames
        if k > frame_count - 1 + 0.5:
            break
        if k >= -0.5:
            out.append(int(np.clip(np.rint(k), 0, frame_count - 1)))
        m += 1
    return sorted(set(out))


__all__ = [
    "GaitFit",
    "LineFit",
    "anchor_frames",
    "fit_circular_line",
    "fit_gait",
    "peak_poses",
    "peak_prominence",
    "resolve_left_right",
    "sample_circular",
    "wrap_half",
]
