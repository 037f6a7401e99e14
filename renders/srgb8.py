"""Linear float32 → 8-bit sRGB code values, fast and exactly as `pipeline.colourspace` encodes.

`pipeline.colourspace.linear_to_srgb8` (colour-science's sRGB inverse EOTF, IEC 61966-2-1, then
×255 and rounding) costs 20–35 ms per 640×360 frame, as much as rendering the frame, and
importing colour-science costs seconds per process. An 8-bit encode is a monotone step
function of the linear value, so it is fully described by its 255 decision thresholds (the
smallest float32 that encodes to code c, c = 1 … 255). `encode_srgb8` looks a value up in a
table indexed by its float32 bits (the top 16: 128 log-spaced bins per octave, none of which
spans more than one code step) and corrects the guess by one comparison with the threshold
above it: ~5 ms per frame, and identical to `linear_to_srgb8` for every float32 input
(tests/test_render_srgb8.py checks every threshold and its neighbours against colour-science).

The thresholds are found here by bisection over float32 bit patterns of the standard's
formula evaluated the way colour-science does (float64, then float32, ×255, round half to
even), so this module imports neither colour-science nor anything heavy.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

_ONE_BITS = int(np.float32(1.0).view(np.int32))


def _encode_reference(linear: np.ndarray) -> np.ndarray:
    """The sRGB encode as `pipeline.colourspace.linear_to_srgb8` computes it (float32 in, uint8 out)."""
    x = np.clip(np.asarray(linear, dtype=np.float32), 0.0, 1.0).astype(np.float64)
    v = np.where(x <= 0.0031308, x * 12.92, 1.055 * x ** (1 / 2.4) - 0.055).astype(np.float32)
    return np.clip(np.rint(v * 255.0), 0, 255).astype(np.uint8)


def code_thresholds(encode=_encode_reference) -> np.ndarray:
    """(255,) float32: entry c-1 is the smallest float32 in [0, 1] that `encode` maps to a code ≥ c
    (`encode`: a monotone float32 → uint8 sRGB encode; by default the standard's, as colour-science
    computes it)."""
    codes = np.arange(1, 256)
    lo = np.zeros(255, np.int64)  # encode(lo) < c ≤ encode(hi), over float32 bit patterns
    hi = np.full(255, _ONE_BITS, np.int64)
    while (hi - lo > 1).any():
        mid = (lo + hi) // 2
        up = encode(mid.astype(np.int32).view(np.float32)).astype(np.int64) >= codes
        hi = np.where(up, mid, hi)
        lo = np.where(up, lo, mid)
    return hi.astype(np.int32).view(np.float32)


@lru_cache(maxsize=1)
def _tables() -> tuple[np.ndarray, np.ndarray]:
    thresholds = code_thresholds()
    lower_edges = (np.arange(1 << 15, dtype=np.int32) << 16).view(np.float32)  # non-negative floats
    guess = np.searchsorted(thresholds, lower_edges, side="right").astype(np.uint8)
    above = np.append(thresholds, np.float32(np.inf))  # above[c]: the smallest value of code c + 1
    return guess, above


def encode_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear Rec.709 values (any shape, float32; other dtypes are cast to float32 first) →
    uint8 sRGB code values, clipped to [0, 1] first; equal to
    `pipeline.colourspace.linear_to_srgb8` for every float32 value but NaN."""
    guess, above = _tables()
    x = np.asarray(linear, dtype=np.float32)
    x = np.minimum(np.maximum(x, np.float32(0.0)), np.float32(1.0))
    # -0.0 may survive the clip: its bits >> 16 are -32768, which indexes entry 0 (code 0) too.
    code = guess[x.view(np.int32) >> 16]
    code += x >= above[code]
    return code


__all__ = ["code_thresholds", "encode_srgb8"]
