"""pipeline.bilinear.remap_points: bilinear samples at scattered points (registration, track)."""

from __future__ import annotations

import cv2
import numpy as np

from pipeline.bilinear import remap_points


def _exact(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear interpolation in float64, for points inside the image."""
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    ax, ay = (x - x0)[:, None], (y - y0)[:, None]
    img = image.reshape(image.shape[0], image.shape[1], -1).astype(np.float64)
    x1, y1 = np.minimum(x0 + 1, image.shape[1] - 1), np.minimum(y0 + 1, image.shape[0] - 1)
    return ((1 - ax) * (1 - ay) * img[y0, x0] + ax * (1 - ay) * img[y0, x1]
            + (1 - ax) * ay * img[y1, x0] + ax * ay * img[y1, x1])


def test_samples_are_bilinear_with_float_weights():
    rng = np.random.default_rng(3)
    image = rng.random((40, 60, 3)).astype(np.float32)
    x, y = rng.uniform(0, 58.99, 500), rng.uniform(0, 38.99, 500)
    got = remap_points(image, x, y)
    assert got.shape == (500, 3) and got.dtype == np.float32
    # Float weights: no 1/32-pixel quantisation of the coordinates (that would be ~1e-2 here).
    np.testing.assert_allclose(got, _exact(image, x, y), atol=2e-5)
    one = remap_points(image[..., 0].copy(), x, y)
    assert one.shape == (500, 1)
    np.testing.assert_allclose(one[:, 0], got[:, 0], atol=1e-6)


def test_many_points_fold_into_rows_and_borders_apply():
    rng = np.random.default_rng(4)
    image = rng.random((30, 30, 2)).astype(np.float32)
    n = 70_001  # past remap's limit of SHRT_MAX map columns: folded
    x, y = rng.uniform(0, 28.9, n), rng.uniform(0, 28.9, n)
    folded = remap_points(image, x, y)
    assert folded.shape == (n, 2)
    np.testing.assert_array_equal(folded[:1000], remap_points(image, x[:1000], y[:1000]))
    outside = np.array([-5.0, 40.0])
    assert np.all(remap_points(image, outside, np.array([3.0, 3.0])) == 0.0)  # constant 0
    edge = remap_points(image, outside, np.array([3.0, 3.0]), cv2.BORDER_REPLICATE)
    np.testing.assert_array_equal(edge, image[3, [0, 29]])
    assert remap_points(image, np.zeros(0), np.zeros(0)).shape == (0, 2)  # no points, no error


def test_a_row_of_points_samples_as_a_column_would():
    """The points are laid out as one row (the fast layout): the same samples as a column."""
    rng = np.random.default_rng(5)
    image = rng.random((50, 70, 3)).astype(np.float32)
    x, y = rng.uniform(-2, 71, 3000).astype(np.float32), rng.uniform(-2, 51, 3000).astype(np.float32)
    column = cv2.remap(image, x.reshape(-1, 1), y.reshape(-1, 1), cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=0.0).reshape(-1, 3)
    np.testing.assert_array_equal(remap_points(image, x, y), column)
