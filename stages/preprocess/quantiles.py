"""np.median and np.percentile (its default 'linear' method, axis=None) of a float array, the same
values without numpy's per-call overhead.

np.median and np.percentile cost 50-150 µs a call whatever the size (argument handling,
`np.unique` of the partition indices, a mean): the per-frame fits (registration's direct
refinement, every Gauss-Newton iteration) call them thousands of times on a few thousand
values, where one `np.partition` does the work in a few µs. Both give exactly numpy's result,
NaN included (tests/test_preprocess_quantiles.py compares them on random arrays).
"""

from __future__ import annotations

import numpy as np


def median(x: np.ndarray) -> float:
    """np.median(x) of a float array, flattened as numpy's default axis=None does (NaN when
    empty, without numpy's warning)."""
    x = np.ravel(x)
    n = len(x)
    if n == 0:
        return float("nan")
    h = n // 2
    if n % 2:
        part = np.partition(x, (h, n - 1))
        value = part[h]
    else:
        part = np.partition(x, (h - 1, h, n - 1))
        value = (part[h - 1] + part[h]) / 2.0  # np.median's mean of the two middle values
    return float("nan") if np.isnan(part[-1]) else float(value)


def percentile(x: np.ndarray, q: float) -> float:
    """np.percentile(x, q) (method 'linear') of a non-empty float array, flattened, q in [0, 100]."""
    x = np.ravel(x)
    n = len(x)
    virtual = (n - 1) * (q / 100)
    if virtual >= n - 1:
        part = np.partition(x, n - 1)
        return float(part[-1])
    i = int(np.floor(virtual))
    part = np.partition(x, (i, i + 1, n - 1))
    if np.isnan(part[-1]):
        return float("nan")
    a, b = part[i], part[i + 1]
    t = virtual - i
    d = b - a
    # numpy's _lerp: from the nearer end, so that t = 1 gives b exactly.
    return float(b - d * (1 - t) if t >= 0.5 else a + d * t)
