"""Per-frame poses to gait period and phase (stages.recognize.posture_fit): sub-pose peaks, the
wrap-aware robust line of eq. 9, outliers, excluded frames and the left/right choice."""

import numpy as np
import pytest

from pipeline.synth import anchor_frames as synth_anchor_frames
from stages.recognize.posture_fit import (
    anchor_frames,
    fit_circular_line,
    fit_gait,
    peak_poses,
    peak_prominence,
    resolve_left_right,
    sample_circular,
    wrap_half,
)

P = 64


def bump_curves(centres: np.ndarray, width: float = 0.06, mirror_gain: float = 0.0) -> np.ndarray:
    """(N, P) similarity curves: a circular Gaussian bump at each centre, plus an optional
    bump of relative height `mirror_gain` half a cycle away (the left/right twin)."""
    p = np.arange(P) / P
    d = wrap_half(p[None, :] - np.asarray(centres)[:, None])
    s = np.exp(-0.5 * (d / width) ** 2)
    if mirror_gain:
        dm = wrap_half(p[None, :] - np.asarray(centres)[:, None] - 0.5)
        s = s + mirror_gain * np.exp(-0.5 * (dm / width) ** 2)
    return s


def test_wrap_half_and_sampling():
    assert np.allclose(wrap_half([0.49, 0.51, -0.51, 1.2]), [0.49, -0.49, 0.49, 0.2])
    s = np.tile(np.arange(P, dtype=float), (2, 1))
    assert np.allclose(sample_circular(s, np.array([10.5 / P, (P - 0.5) / P])), [10.5, (P - 1) / 2])


def test_peak_poses_interpolate_between_grid_poses():
    centres = np.array([0.1234, 0.5, 0.9961, 0.0007])
    p_sim, peak = peak_poses(bump_curves(centres))
    assert np.abs(wrap_half(p_sim - centres)).max() < 0.002
    assert np.allclose(peak, 1.0, atol=0.01)
    assert peak_prominence(np.ones((1, P)))[0] == 0.0
    assert peak_prominence(bump_curves(centres[:1]))[0] > 2.0


def test_circular_line_fit_handles_wrap_and_outliers():
    rng = np.random.default_rng(4)
    n, f, c = 150, 1.0 / 31.3, 0.97
    k = np.arange(n)
    x = np.mod(c + f * k + rng.normal(0, 0.01, n), 1.0)
    bad = rng.random(n) < 0.25
    x[bad] = rng.random(bad.sum())
    fit = fit_circular_line(x, np.ones(n), (1 / 80, 1 / 15), tolerance=0.06)
    assert fit.frequency == pytest.approx(f, rel=0.003)
    assert abs(wrap_half(fit.offset - c)) < 0.01
    assert (fit.weight[bad] == 0).mean() > 0.85
    assert (fit.weight[~bad] > 0).mean() > 0.95


def test_excluded_frames_do_not_count():
    n, f, c = 120, 1 / 28.0, 0.3
    k = np.arange(n)
    x = np.mod(c + f * k, 1.0)
    w = np.ones(n)
    x[:50] = np.mod(0.1 + k[:50] / 45.0, 1.0)  # a different, consistent line in hidden frames
    w[:50] = 0.0
    fit = fit_circular_line(x, w, (1 / 60, 1 / 12), 0.06)
    assert fit.frequency == pytest.approx(f, rel=1e-6) and abs(wrap_half(fit.offset - c)) < 1e-6
    with pytest.raises(ValueError, match="at least 3"):
        fit_circular_line(x, np.zeros(n), (1 / 60, 1 / 12), 0.06)


@pytest.mark.parametrize("true_phase", [0.05, 0.62])
def test_gait_fit_survives_per_frame_left_right_flips(true_phase):
    rng = np.random.default_rng(7)
    n, period = 130, 33.0
    k = np.arange(n)
    truth = np.mod(true_phase + k / period, 1.0)
    # Every frame's curve peaks at the true pose and, 6 % lower, at its mirror; the argmax of
    # 40 % of the frames picks the mirror (noise), as silhouettes alone would.
    s = bump_curves(truth, mirror_gain=0.94) + rng.normal(0, 0.004, (n, P))
    flips = rng.random(n) < 0.4
    p_sim = np.mod(truth + 0.5 * flips + rng.normal(0, 0.008, n), 1.0)
    fit = fit_gait(s, p_sim, np.ones(n), (21.0, 60.0), 0.06)
    assert fit.period_frames == pytest.approx(period, rel=0.005)
    assert abs(wrap_half(fit.phase - true_phase)) < 0.01
    assert fit.lr_confidence > 0.99 and fit.lr_agreement > 0.9
    assert np.abs(wrap_half(fit.p_fit - truth)).max() < 0.01
    assert fit.inlier_fraction > 0.95 and fit.residual_rms < 0.015


def test_left_right_choice_follows_the_evidence():
    n = 60
    line = np.mod(0.2 + np.arange(n) / 30.0, 1.0)
    s_true = bump_curves(line, mirror_gain=0.9)
    s_mirror = bump_curves(np.mod(line + 0.5, 1.0), mirror_gain=0.9)
    keep, conf, margin, agree = resolve_left_right(s_true, line, np.ones(n))
    assert keep and conf > 0.99 and margin > 0.05 and agree == 1.0
    keep, conf, _, agree = resolve_left_right(s_mirror, line, np.ones(n))
    assert not keep and conf > 0.99 and agree == 1.0
    # Pure silhouettes (twin peaks of equal height): no evidence either way.
    _, conf, margin, _ = resolve_left_right(bump_curves(line, mirror_gain=1.0), line, np.ones(n))
    assert margin < 1e-9


def test_anchor_frames_match_synth_convention():
    for phase, period, frames, target in ((0.0, 30.0, 100, 0.0), (0.25, 30.0, 100, 0.0), (0.9, 27.5, 90, 0.5)):
        assert anchor_frames(period, phase, frames, target) == synth_anchor_frames(phase, period, frames, target)
