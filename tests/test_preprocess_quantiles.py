"""stages.preprocess.quantiles gives exactly np.median's and np.percentile's values."""

import numpy as np

from stages.preprocess.quantiles import median, percentile


def test_same_values_as_numpy():
    rng = np.random.default_rng(0)
    for trial in range(3000):
        n = int(rng.integers(1, 3000))
        x = rng.standard_normal(n) * rng.choice([1e-3, 1.0, 1e3])
        if trial % 3 == 0:
            x = np.round(x, 1)  # ties
        if trial % 7 == 0:
            x = x.astype(np.float32)
        if trial % 5 == 0 and n % 4 == 0:
            x = x.reshape(4, -1)  # flattened, as numpy's axis=None
        assert median(x) == np.median(x)
        for q in (0.0, 12.5, 30.0, 50.0, 99.0, 100.0):
            assert percentile(x, q) == np.percentile(x, q), (n, q)


def test_nan_like_numpy():
    x = np.array([3.0, np.nan, 1.0, 2.0])
    assert np.isnan(median(x)) and np.isnan(np.median(x))
    assert np.isnan(percentile(x, 30)) and np.isnan(np.percentile(x, 30))
    assert np.isnan(median(np.zeros(0)))
