"""Gait events from kinematics, cycle cutting and time normalisation.

Heel strike and toe-off follow Zeni, Richards & Higginson, "Two simple methods for determining
gait events during treadmill and overground walking using kinematic data", Gait & Posture
27(4):710–714, 2008 (the "coordinate" method): along the walking direction,

- heel strike = a local maximum of (heel − pelvis): the foot is furthest ahead of the body;
- toe-off = a local minimum of (toe − pelvis): the foot is furthest behind.

Zeni used the heel and toe markers and the sacrum; with joint-centre data we use the ankle
joint centre (or heel where the data has one) and the midpoint of the hip joint centres. The
ankle reaches its forward extreme within a frame or two of the heel; the 2-4 % of a cycle by
which Zeni's events differ from force-plate events is the same order.

Events are refined to sub-frame time with a parabola through the extreme frame and its two
neighbours, which matters at 30 Hz where a frame is ~3 % of a cycle. Times are in (fractional)
frames throughout: frame k is sample k of the input.

A gait cycle runs from one heel strike to the next of the same foot; `time_normalise` resamples
a signal over a cycle to S samples at p = i / S (i = 0..S-1, p = 0 at the first strike; p = 1
is the next cycle's p = 0 and is not repeated), interpolating with a cubic spline.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import find_peaks


def forward_offset(point: np.ndarray, pelvis: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(T,) signed distance of `point` ahead of `pelvis` along `direction`.

    Args:
        point, pelvis: (T, 3) positions.
        direction: (3,) or (T, 3) unit horizontal walking direction.
    """
    d = np.broadcast_to(np.asarray(direction, dtype=np.float64), np.shape(point))
    return np.einsum("ta,ta->t", np.asarray(point, dtype=np.float64) - np.asarray(pelvis, dtype=np.float64), d)


def _refine_peak(y: np.ndarray, k: int) -> float:
    """Sub-frame location of the maximum at index k (parabola through k-1, k, k+1)."""
    a, b, c = y[k - 1], y[k], y[k + 1]
    denom = a - 2.0 * b + c
    if denom >= 0:  # flat or not a maximum: keep the sample
        return float(k)
    return float(k + np.clip(0.5 * (a - c) / denom, -0.5, 0.5))


def local_maxima(
    signal: np.ndarray, fps: float, min_separation_s: float = 0.4, min_height: float = 0.5, guard_s: float = 0.1
) -> np.ndarray:
    """Sub-frame times (frames, float64 (K,)) of the clear interior maxima of a 1-D signal.

    A maximum must (a) be the largest sample within ±`guard_s` of itself, with that whole window
    inside the signal (a peak cut off by the start or end of the recording cannot be located),
    (b) rise above `min_height` of the way from the signal's 5th to its 95th percentile (rejects
    the ripples of the swing-phase plateau), and (c) be at least `min_separation_s` from a
    higher maximum (walking strides are ≥ 0.8 s per foot, jogging strides ≥ 0.5 s).

    Args:
        signal: (T,) samples.
        fps: frame rate, Hz.
        min_separation_s, min_height, guard_s: as above (seconds, fraction, seconds).
    """
    y = np.asarray(signal, dtype=np.float64)
    if y.ndim != 1:
        raise ValueError(f"signal must be 1-D, got shape {y.shape}")
    guard = max(1, int(round(guard_s * fps)))
    if len(y) < 2 * guard + 1:
        return np.zeros(0)
    lo, hi = np.percentile(y, [5.0, 95.0])
    peaks, _ = find_peaks(y, height=lo + min_height * (hi - lo), distance=max(1, int(round(min_separation_s * fps))))
    keep = [
        int(k) for k in peaks
        if guard <= k < len(y) - guard and y[k] >= y[k - guard:k + guard + 1].max()
    ]
    return np.array([_refine_peak(y, k) for k in keep], dtype=np.float64)


def heel_strikes(heel: np.ndarray, pelvis: np.ndarray, direction: np.ndarray, fps: float, **kw) -> np.ndarray:
    """Zeni heel strikes of one foot: maxima of (heel − pelvis)·direction. Frames, (K,)."""
    return local_maxima(forward_offset(heel, pelvis, direction), fps, **kw)


def toe_offs(toe: np.ndarray, pelvis: np.ndarray, direction: np.ndarray, fps: float, **kw) -> np.ndarray:
    """Zeni toe-offs of one foot: minima of (toe − pelvis)·direction. Frames, (K,)."""
    return local_maxima(-forward_offset(toe, pelvis, direction), fps, **kw)


def cycles(strikes: np.ndarray) -> list[tuple[float, float]]:
    """Consecutive (start, end) pairs of sorted same-foot strike times: one per gait cycle."""
    s = np.sort(np.asarray(strikes, dtype=np.float64))
    return [(float(a), float(b)) for a, b in zip(s[:-1], s[1:])]


def cycle_phase(events: np.ndarray, start: float, end: float) -> np.ndarray:
    """Phase (event − start) / (end − start) of the events that fall inside [start, end)."""
    e = np.asarray(events, dtype=np.float64)
    e = e[(e >= start) & (e < end)]
    return (e - start) / (end - start)


def time_normalise(values: np.ndarray, start: float, end: float, samples: int = 100) -> np.ndarray:
    """A signal over one cycle, resampled at p = i / `samples`, i = 0..samples-1.

    Args:
        values: (T,) or (T, K) samples at frames 0..T-1.
        start, end: cycle bounds in (fractional) frames, 0 ≤ start < end ≤ T-1.
        samples: S, samples per cycle.

    Returns:
        (S,) or (S, K): the cubic-spline interpolant at frames start + (end − start)·i/S.
    """
    v = np.asarray(values, dtype=np.float64)
    if not (0.0 <= start < end <= len(v) - 1):
        raise ValueError(f"cycle [{start}, {end}] is not inside frames 0..{len(v) - 1}")
    if samples < 2:
        raise ValueError(f"samples must be at least 2, got {samples}")
    # Fit only around the cycle so the result does not depend on distant frames (and is cheap).
    lo = max(0, int(np.floor(start)) - 3)
    hi = min(len(v), int(np.ceil(end)) + 4)
    frames = np.arange(lo, hi, dtype=np.float64)
    spline = CubicSpline(frames, v[lo:hi], axis=0)
    return spline(start + (end - start) * np.arange(samples) / samples)
