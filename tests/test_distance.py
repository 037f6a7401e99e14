"""pipeline.distance.euclidean_distance: the exact distance transform, reproducibly rounded."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from pipeline.distance import euclidean_distance


def test_distances_are_the_correctly_rounded_roots_of_integers():
    """Every distance is sqrt(dx² + dy²) rounded once to float32: a value fixed by the image
    alone, not by how OpenCV's kernel rounded it in this process (it differed by an ulp from
    one process to the next)."""
    rng = np.random.default_rng(1)
    src = np.ones((211, 157), np.uint8)
    src[rng.random(src.shape) < 0.002] = 0
    src[100:110, 30:140] = 0
    got = euclidean_distance(src)
    assert got.dtype == np.float32 and got.shape == src.shape
    _, (iy, ix) = ndimage.distance_transform_edt(src, return_indices=True)
    yy, xx = np.indices(src.shape)
    squared = (yy - iy) ** 2 + (xx - ix) ** 2  # integers: the nearest zero pixel's offset
    np.testing.assert_array_equal(got, np.sqrt(squared.astype(np.float64)).astype(np.float32))
    assert got[src == 0].max() == 0.0


def test_an_image_without_a_zero_pixel_keeps_opencvs_far_value():
    far = euclidean_distance(np.ones((4, 6), np.uint8))
    assert np.all(far > 1e18)


def test_an_ulp_of_noise_in_opencvs_answer_is_removed(monkeypatch):
    """The mechanism: OpenCV's distances one float32 ulp off (as some processes got them) give
    the same answer as the correctly rounded ones."""
    from pipeline import distance

    src = np.ones((64, 48), np.uint8)
    src[10, 7] = src[50, 40] = 0
    clean = euclidean_distance(src)
    real = distance.cv2.distanceTransform

    def noisy(*args):
        d = real(*args)
        up = np.nextafter(d, np.float32(np.inf))
        down = np.nextafter(d, np.float32(0))
        return np.where(np.indices(d.shape).sum(axis=0) % 2 == 0, up, down).astype(np.float32)

    monkeypatch.setattr(distance.cv2, "distanceTransform", noisy)
    assert not np.array_equal(noisy(src, distance.cv2.DIST_L2, distance.cv2.DIST_MASK_PRECISE), clean)
    np.testing.assert_array_equal(euclidean_distance(src), clean)
