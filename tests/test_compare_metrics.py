"""renders.compare: the render-vs-video metrics on arrays with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renders import compare


def _grey(value: float, h: int = 40, w: int = 50) -> np.ndarray:
    return np.full((h, w, 3), value, np.float32)


def _textured(seed: int = 0, h: int = 48, w: int = 64) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(0.05, 0.95, (h, w, 3)).astype(np.float32)


def test_identical_images_give_infinite_psnr_and_unit_ssim():
    a = _textured()
    assert compare.psnr(a, a) == math.inf
    assert compare.ssim(a, a) == pytest.approx(1.0, abs=1e-12)
    assert compare.ssim_map(a, a) == pytest.approx(np.ones(a.shape[:2]), abs=1e-9)


def test_psnr_of_a_known_error_level():
    a = _grey(0.5)
    sign = np.where((np.indices(a.shape[:2]).sum(axis=0) % 2) == 0, 1.0, -1.0)[..., None]
    b = (a + 0.01 * sign).astype(np.float64)  # every value off by exactly 0.01: MSE 1e-4
    assert compare.psnr(a, b) == pytest.approx(40.0, abs=1e-6)
    rng = np.random.default_rng(3)
    noisy = a + rng.normal(0.0, 0.02, a.shape)  # sigma 0.02 → 20·log10(1/0.02) = 33.98 dB
    assert compare.psnr(a, noisy) == pytest.approx(33.98, abs=0.15)


def test_psnr_over_a_region_ignores_the_rest():
    a = _grey(0.5)
    b = a.copy()
    b[:, :25] += 0.1  # left half off by 0.1 (20 dB), right half exact
    left = np.zeros(a.shape[:2], bool)
    left[:, :25] = True
    assert compare.psnr(a, b, left) == pytest.approx(20.0, abs=1e-4)
    assert compare.psnr(a, b, ~left) == math.inf
    assert compare.psnr(a, b) == pytest.approx(20.0 + 10 * math.log10(2), abs=1e-4)
    assert math.isnan(compare.psnr(a, b, np.zeros_like(left)))


def test_ssim_of_flat_images_is_the_luminance_term():
    # Constant images: no variance, so SSIM = (2·μx·μy + C1) / (μx² + μy² + C1) everywhere.
    x, y = 0.375, 0.625  # exact in float32
    c1 = 0.01**2
    expected = (2 * x * y + c1) / (x * x + y * y + c1)
    assert compare.ssim(_grey(x), _grey(y)) == pytest.approx(expected, rel=1e-9)


def test_ssim_is_on_luma_and_falls_with_noise():
    a = _textured(1)
    # A colour change that keeps Y' (moves R' against B' in the luma weights' ratio) keeps SSIM at 1.
    shift = np.zeros_like(a)
    shift[..., 0] = 0.0722 * 0.1
    shift[..., 2] = -0.2126 * 0.1
    assert compare.ssim(a, a + shift) == pytest.approx(1.0, abs=1e-6)
    rng = np.random.default_rng(2)
    mild = compare.ssim(a, a + rng.normal(0, 0.02, a.shape))
    strong = compare.ssim(a, a + rng.normal(0, 0.2, a.shape))
    assert 0.9 < mild < 1.0
    assert strong < mild - 0.2


def test_iou_of_known_boxes():
    a = np.zeros((30, 40), bool)
    b = np.zeros((30, 40), bool)
    a[5:15, 0:10] = True
    b[5:15, 5:15] = True  # 50 shared pixels of 150
    assert compare.mask_iou(a, b) == pytest.approx(1 / 3)
    assert compare.mask_iou(a, a) == 1.0
    assert compare.mask_iou(a, np.zeros_like(a)) == 0.0
    assert math.isnan(compare.mask_iou(np.zeros_like(a), np.zeros_like(a)))


def test_delta_e2000_of_sharma_pairs():
    # Sharma, Wu & Dalal (2005), test data pairs 1 and 17.
    lab1 = np.array([[50.0, 2.6772, -79.7751], [50.0, 2.5, 0.0]])
    lab2 = np.array([[50.0, 0.0, -82.7485], [73.0, 25.0, -18.0]])
    np.testing.assert_allclose(compare.delta_e2000(lab1, lab2), [2.0425, 27.1492], atol=1e-4)


def test_delta_e_goes_through_linear_rgb_to_lab():
    white = _grey(1.0, 4, 4)
    # a*, b* within 0.01: IEC 61966-2-1 rounds its RGB→XYZ matrix to 4 decimals.
    assert compare.linear_to_lab(white[0, 0]) == pytest.approx([100.0, 0.0, 0.0], abs=1e-2)
    # Mid grey at 18 % linear is L* = 49.5 (116·0.18^(1/3) − 16), a* = b* = 0.
    assert compare.linear_to_lab(np.array([0.18, 0.18, 0.18])) == pytest.approx([49.496, 0, 0], abs=1e-2)
    # Two greys: ΔE2000 of pure lightness differences has a closed form (SL weighting).
    l1, l2 = compare.linear_to_lab(np.array([0.18] * 3))[0], compare.linear_to_lab(np.array([0.3] * 3))[0]
    lbar = (l1 + l2) / 2
    sl = 1 + 0.015 * (lbar - 50) ** 2 / math.sqrt(20 + (lbar - 50) ** 2)
    mask = np.ones((4, 4), bool)
    assert compare.mean_delta_e(_grey(0.18, 4, 4), _grey(0.3, 4, 4), mask) == pytest.approx(abs(l2 - l1) / sl, rel=1e-6)
    assert math.isnan(compare.mean_delta_e(white, white, np.zeros((4, 4), bool)))


def test_box_and_background_regions():
    m = np.zeros((40, 50), bool)
    m[10:20, 30:35] = True
    assert compare.mask_box(m, pad_px=0) == (30, 10, 35, 20)
    assert compare.mask_box(m, pad_px=4) == (26, 6, 39, 24)
    assert compare.mask_box(m, pad_px=40) == (0, 0, 50, 40)  # clipped to the frame
    assert compare.mask_box(np.zeros_like(m)) is None
    bg = compare.background_region(m.shape, m, None, margin_px=2)
    assert not bg[10:20, 30:35].any() and not bg[8, 32] and not bg[15, 28]
    assert bg[7, 32] and bg[15, 27] and bg[0, 0]
    assert compare.background_region(m.shape, None, margin_px=3).all()


def test_frame_metrics_regions_separate_walker_and_background_errors():
    video = _textured(4)
    render = video.copy()
    walker = np.zeros(video.shape[:2], bool)
    walker[10:30, 20:30] = True
    render[walker] = 0.5  # the walker rendered flat grey; the background exact
    m = compare.frame_metrics(video, render, walker, detected_walker=walker)
    assert m.psnr_background == math.inf
    assert m.psnr_walker_box < m.psnr < 40
    assert m.iou == 1.0
    assert m.walker_box == (16, 6, 34, 34)
    assert m.walker_px == 18 * 8  # eroded by one pixel
    assert m.delta_e > 5
    assert m.ssim_background > m.ssim_walker_box
    no_mask = compare.frame_metrics(video, video, walker)
    assert math.isnan(no_mask.iou) and no_mask.detected_px == -1 and no_mask.delta_e == 0.0
    assert no_mask.psnr == math.inf and no_mask.ssim == pytest.approx(1.0)


def test_frame_metrics_movers_stay_out_of_the_background():
    video = _textured(5)
    render = video.copy()
    movers = np.zeros(video.shape[:2], bool)
    movers[0:10, 0:10] = True
    render[movers] = 0.0  # someone else in the video, not in the render
    walker = np.zeros_like(movers)
    walker[20:30, 40:50] = True
    assert compare.frame_metrics(video, render, walker, walker, movers).psnr_background == math.inf
    assert compare.frame_metrics(video, render, walker, walker, None).psnr_background < 30


def test_summaries_skip_undefined_values_and_keep_exact_matches():
    s = compare.summarize([30.0, float("nan"), 40.0, 20.0, 10.0, 50.0])
    assert s["count"] == 5 and s["median"] == 30.0 and s["min"] == 10.0 and s["max"] == 50.0
    assert s["p10"] == pytest.approx(14.0)
    sel = compare.summarize([30.0, 40.0, 20.0], select=[True, False, True])
    assert sel["median"] == 25.0 and sel["count"] == 2
    with_inf = compare.summarize([30.0, math.inf, math.inf])
    assert with_inf["median"] == math.inf and with_inf["min"] == 30.0 and with_inf["mean"] == 30.0
    assert compare.summarize([float("nan")])["median"] is None


@pytest.mark.parametrize("bad", [np.zeros((4, 4)), np.zeros((4, 4, 4))])
def test_shapes_are_checked(bad):
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        compare.psnr(bad, bad)
    with pytest.raises(ValueError, match="differ in shape"):
        compare.ssim_map(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))
