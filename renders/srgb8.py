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

The thresholds are `pipeline.colourspace`'s stored float64 decision thresholds (colour-science's,
found once by bisection) rounded up to float32: a float32 value is at or above a float64
threshold exactly when it is at or above the smallest float32 that is, so this module imports
neither colour-science nor anything heavy.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from pipeline.colourspace import srgb8_thresholds


def code_thresholds() -> np.ndarray:
    """(255,) float32: entry c-1 is the smallest float32 that `pipeline.colourspace.linear_to_srgb8`
    maps to a code ≥ c."""
    t64 = srgb8_thresholds()
    t32 = t64.astype(np.float32)
    return np.where(t32 < t64, np.nextafter(t32, np.float32(np.inf)), t32)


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
