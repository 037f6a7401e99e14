"""Distance, phase and edge maps (stages.recognize.maps) on fixed patterns with known answers."""

import math

import kornia
import numpy as np
import pytest
import torch

from stages.recognize.maps import (
    canny,
    data_edges,
    dilate,
    distance_map,
    gaussian_blur,
    gradient,
    model_phase_map,
    orientation,
    region_quantile,
)


def pattern(n: int = 3, h: int = 31, w: int = 27) -> torch.Tensor:
    g = torch.Generator().manual_seed(3)
    return torch.rand((n, h, w), generator=g)


def square(h: int = 40, w: int = 40, lo: int = 10, hi: int = 30, value: float = 1.0) -> torch.Tensor:
    img = torch.zeros((1, h, w))
    img[0, lo:hi, lo:hi] = value
    return img


def test_filters_match_kornia():
    x = pattern()
    ours = gaussian_blur(x, 1.2)
    ref = kornia.filters.gaussian_blur2d(x[:, None], (9, 9), (1.2, 1.2), border_type="replicate")[:, 0]
    assert torch.allclose(ours, ref, atol=1e-5)
    for normalized in (True, False):
        gx, gy = gradient(x, normalized)
        g = kornia.filters.spatial_gradient(x[:, None], mode="sobel", normalized=normalized)[:, 0]
        assert torch.allclose(gx, g[:, 0], atol=1e-5) and torch.allclose(gy, g[:, 1], atol=1e-5)


def test_distance_map_is_exp_of_euclidean_distance_truncated():
    edges = torch.zeros((1, 21, 21), dtype=torch.bool)
    edges[0, 10, 10] = True
    gamma = distance_map(edges, alpha=1.5, delta_gamma=4.0)[0].numpy()
    assert gamma[10, 10] == pytest.approx(1.0)
    assert gamma[10, 13] == pytest.approx(math.exp(-3 / 1.5), rel=1e-3)
    assert gamma[13, 14] == 0.0  # distance 5 > δΓ
    assert gamma[10, 14] == pytest.approx(math.exp(-4 / 1.5), rel=1e-3)  # distance 4 = δΓ: still in
    assert gamma[12, 12] == pytest.approx(math.exp(-math.sqrt(8) / 1.5), rel=1e-3)
    assert gamma[0, 0] == 0.0
    # An empty template has Γ = 0 everywhere.
    assert float(distance_map(torch.zeros((1, 5, 5), dtype=torch.bool), 1.5, 4.0).sum()) == 0.0


def test_model_phase_is_the_contour_normal_modulo_pi():
    cov = square()[None]  # (1 pose, 1 chain, H, W)
    phi = model_phase_map(cov, beta=1.2)[0].numpy()
    # Left and right sides: horizontal gradient (0 mod π); top and bottom: vertical (π/2).
    for y, x, want in ((20, 10, 0.0), (20, 29, 0.0), (10, 20, math.pi / 2), (29, 20, math.pi / 2)):
        d = abs((phi[y, x] - want + math.pi / 2) % math.pi - math.pi / 2)
        assert d < math.radians(3), (y, x, phi[y, x])


def test_model_phase_takes_the_steepest_layer():
    # Two layers: a square and a vertical bar inside it; on the bar's left edge the bar's own
    # boundary (horizontal gradient) wins over the square's faint blur far away.
    sq = square()[0]
    bar = torch.zeros_like(sq)
    bar[12:28, 18:22] = 1.0
    phi = model_phase_map(torch.stack([sq - bar, bar])[None], beta=1.0)[0].numpy()
    assert abs((phi[20, 18] + math.pi / 2) % math.pi - math.pi / 2) < math.radians(5)


def test_orientation_of_a_vertical_step_is_zero_and_of_a_horizontal_step_half_pi():
    img = torch.zeros((2, 20, 20))
    img[0, :, 10:] = 1.0
    img[1, 10:, :] = 1.0
    phi, mag = orientation(img, 1.0)
    assert abs(float(phi[0, 10, 10])) < 1e-4 or abs(float(phi[0, 10, 10]) - math.pi) < 1e-4
    assert float(phi[1, 10, 10]) == pytest.approx(math.pi / 2, abs=1e-4)
    assert float(mag[0, 10, 2]) < 1e-6


def test_canny_traces_a_square_outline():
    img = square()
    ref = torch.tensor([1.0])
    edges = canny(img, 0.3 * ref, 0.6 * ref)[0].numpy()
    ys, xs = np.nonzero(edges)
    assert len(ys) > 60
    # Every edge pixel lies within a pixel of the square's boundary (rows/cols 10 and 29/30).
    near = (np.minimum.reduce([np.abs(ys - 9.5), np.abs(ys - 29.5), np.abs(xs - 9.5), np.abs(xs - 29.5)]) <= 1.0)
    assert near.all()
    assert not canny(torch.full((1, 20, 20), 0.5), ref * 0.1, ref * 0.2).any()


def test_data_edges_are_contrast_invariant_and_stay_in_the_region():
    g = torch.Generator().manual_seed(1)
    img = square(value=0.8) + 0.02 * torch.rand((1, 40, 40), generator=g)
    region = torch.zeros((1, 40, 40), dtype=torch.bool)
    region[0, 5:35, 5:25] = True
    e1, phi1 = data_edges(img, region, 0.35, 0.7, 1.2)
    e2, _ = data_edges(img * 0.1, region, 0.35, 0.7, 1.2)
    assert torch.equal(e1, e2)
    assert e1.sum() > 30 and not (e1 & ~region).any()
    assert phi1.shape == (1, 40, 40) and float(phi1.min()) >= 0.0 and float(phi1.max()) < math.pi


def test_region_quantile_matches_torch_quantile():
    x = pattern(2, 60, 50) ** 2
    region = pattern(2, 60, 50) > 0.3
    approx = region_quantile(x, region, 0.9)
    for i in range(2):
        exact = torch.quantile(x[i][region[i]], 0.9)
        assert float(approx[i]) == pytest.approx(float(exact), rel=0.02)
    assert float(region_quantile(x, torch.zeros_like(region), 0.9).abs().sum()) == 0.0


def test_dilate_is_a_square_max_filter():
    m = pattern(2, 25, 23) > 0.97
    ref = torch.nn.functional.max_pool2d(m[:, None].float(), 5, stride=1, padding=2)[:, 0] > 0.5
    assert torch.equal(dilate(m, 2), ref)
    assert torch.equal(dilate(m, 0), m)
