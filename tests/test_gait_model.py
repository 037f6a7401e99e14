"""The gait prior at run time and the stochastic gait model (paper eq. 1-3)."""

import numpy as np
import pytest

from schemas.body import JOINT_INDEX
from schemas.gait import (
    StochasticGaitConfig,
    load_gait_prior,
    perturb_posture,
    posture_log_prior,
    predict_next_anchor,
    prior_from_dict,
    prior_to_dict,
    sample_cycle_durations,
)


def test_committed_prior_round_trips_and_is_left_right_symmetric():
    prior = load_gait_prior()
    again = prior_from_dict(prior_to_dict(prior))
    for k in prior.curves_deg:
        np.testing.assert_allclose(again.curves_deg[k], prior.curves_deg[k], atol=1e-4)
    p = np.linspace(0, 1, 37, endpoint=False)
    theta = prior.theta(p)
    shifted = prior.theta(p + 0.5)
    for side_l, side_r in (("l_thigh", "r_thigh"), ("l_shank", "r_shank"), ("l_upper_arm", "r_upper_arm")):
        np.testing.assert_allclose(theta[:, JOINT_INDEX[side_r]], shifted[:, JOINT_INDEX[side_l]], atol=1e-9)
    # Knee flexion (shank θ = -knee) is never hyperextended and peaks in swing.
    knee = -np.degrees(theta[:, JOINT_INDEX["l_shank"]])
    assert knee.min() > -2 and 55 < knee.max() < 80
    assert 0.6 < p[np.argmax(knee)] < 0.85


def test_curve_is_periodic_and_rejects_unknown_names():
    prior = load_gait_prior()
    np.testing.assert_allclose(prior.curve("hip", np.array([0.25])), prior.curve("hip", np.array([1.25])))
    with pytest.raises(KeyError, match="valid"):
        prior.curve("wrist", np.array([0.0]))


def test_ar1_cycle_durations_stay_within_the_increment_bound():
    rng = np.random.default_rng(0)
    cfg = StochasticGaitConfig(alpha0_frames=1.5)
    d = sample_cycle_durations(32.0, 200, cfg.alpha0_frames, rng)
    assert d[0] == 32.0 and len(d) == 200
    assert np.abs(np.diff(d)).max() <= cfg.alpha0_frames
    assert np.abs(np.diff(d)).mean() > 0.3 * cfg.alpha0_frames  # it does move
    assert predict_next_anchor(10.0, 32.0) == 42.0


def test_posture_random_walk_and_its_log_prior():
    rng = np.random.default_rng(1)
    theta = np.zeros((100, 12))
    moved = perturb_posture(theta, np.radians(2.0), rng)
    assert np.std(moved) == pytest.approx(np.radians(2.0), rel=0.1)
    assert posture_log_prior(theta, theta, 0.1) == 0.0
    assert posture_log_prior(moved, theta, np.radians(2.0)) < 0.0
