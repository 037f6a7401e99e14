"""renders.srgb8: the fast 8-bit sRGB encode gives exactly colour-science's codes."""

from __future__ import annotations

import numpy as np

from pipeline.colourspace import linear_to_srgb8
from renders.srgb8 import code_thresholds, encode_srgb8


def _bisected_thresholds(encode) -> np.ndarray:
    """(255,) float32: the smallest float32 in [0, 1] that `encode` maps to each code ≥ c, by
    bisection over float32 bit patterns (the reference the module's rounding must meet)."""
    codes = np.arange(1, 256)
    lo = np.zeros(255, np.int64)  # encode(lo) < c <= encode(hi)
    hi = np.full(255, int(np.float32(1.0).view(np.int32)), np.int64)
    while (hi - lo > 1).any():
        mid = (lo + hi) // 2
        up = encode(mid.astype(np.int32).view(np.float32)).astype(np.int64) >= codes
        hi, lo = np.where(up, mid, hi), np.where(up, lo, mid)
    return hi.astype(np.int32).view(np.float32)


def _standard_encode(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1's encode evaluated the way colour-science does (float64, then float32,
    ×255, round half to even), written out independently of pipeline.colourspace."""
    x = np.clip(np.asarray(linear, dtype=np.float32), 0.0, 1.0).astype(np.float64)
    v = np.where(x <= 0.0031308, x * 12.92, 1.055 * x ** (1 / 2.4) - 0.055).astype(np.float32)
    return np.clip(np.rint(v * 255.0), 0, 255).astype(np.uint8)


def test_thresholds_are_colour_sciences():
    # The float32 thresholds rounded up from the stored float64 ones are those a bisection of
    # the encode itself finds, and those of the standard's formula.
    ours = code_thresholds()
    assert ours.dtype == np.float32
    np.testing.assert_array_equal(ours, _bisected_thresholds(linear_to_srgb8))
    np.testing.assert_array_equal(ours, _bisected_thresholds(_standard_encode))
    assert np.all(np.diff(ours) > 0) and 0.0 < ours[0] < 0.001 and 0.99 < ours[-1] < 1.0


def test_encode_equals_linear_to_srgb8_everywhere_it_steps():
    t = _bisected_thresholds(linear_to_srgb8)
    # Both are monotone step functions: equal at every step and just below it means equal everywhere.
    probes = np.concatenate([t, np.nextafter(t, np.float32(0)), np.nextafter(t, np.float32(2)),
                             np.float32([0.0, -0.0, 1.0, -1.0, 2.0, 1e-30, 1e-45, np.inf, -np.inf])]).astype(np.float32)
    np.testing.assert_array_equal(encode_srgb8(probes), linear_to_srgb8(probes))
    assert encode_srgb8(np.float32([0.5]))[0] == 188  # sRGB encode of mid-grey linear 0.5


def test_encode_of_a_frame():
    rng = np.random.default_rng(0)
    frame = (rng.random((90, 160, 3), dtype=np.float32) ** 2.4 * 1.2 - 0.05).astype(np.float32)
    out = encode_srgb8(frame)
    assert out.dtype == np.uint8 and out.shape == frame.shape
    np.testing.assert_array_equal(out, linear_to_srgb8(frame))
