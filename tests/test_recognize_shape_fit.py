"""The recognize stage's shape fit: part widths and model translations from walker masks
(stages.recognize.shape_fit), on masks drawn by the model itself with known widths and shifts."""

import numpy as np
import pytest

from schemas.body import Body
from schemas.gait import load_gait_prior
from stages.recognize.model_walker import (
    ViewGeometry,
    canonical_frame,
    render_model_walkers,
    render_silhouettes,
)
from stages.recognize.shape_fit import (
    PART_GROUP,
    WIDTH_GROUPS,
    best_shifts,
    fit_widths,
    shift_masks,
)

BODY = Body(1.70)
FRAME = canonical_frame(BODY, 80.0)
VIEW = ViewGeometry(near_side=-1, distance_m=6.0, height_m=0.3)
PRIOR = load_gait_prior()


def test_silhouettes_are_the_model_walkers_silhouettes():
    theta = PRIOR.theta(np.linspace(0.0, 1.0, 16, endpoint=False))
    fast = render_silhouettes(theta, BODY, FRAME, VIEW)
    full = render_model_walkers(theta, BODY, FRAME, VIEW).silhouette.numpy()
    assert fast.shape == full.shape == (16, FRAME.height, FRAME.width)
    np.testing.assert_array_equal(fast, full)


def test_width_scales_widen_only_their_parts():
    theta = PRIOR.theta(np.array([0.1]))
    base = render_silhouettes(theta, BODY, FRAME, VIEW)[0]
    scales = np.ones(12)
    scales[PART_GROUP == WIDTH_GROUPS.index("torso")] = 1.5
    wide = render_silhouettes(theta, BODY, FRAME, VIEW, scales)[0]
    assert (wide & ~base).sum() > 60 and not (base & ~wide).any()  # a superset, by a torso's flanks
    # The torso is about 0.12 H wide: half as much again adds ~0.06 H = 5 px per row over its length.
    rows = np.flatnonzero((wide & ~base).any(axis=1))
    assert 0.2 * FRAME.px_per_m * 1.7 < len(rows) < 0.45 * FRAME.px_per_m * 1.7
    with pytest.raises(ValueError, match="width_scales"):
        render_silhouettes(theta, BODY, FRAME, VIEW, np.ones(7))


def test_shift_masks_moves_a_mask_against_the_model():
    masks = np.zeros((1, 10, 12), bool)
    masks[0, 4, 5] = True
    moved = shift_masks(masks, np.array([[2, -1]]))
    # Comparing with a model moved by (dx, dy) = (+2, -1) is comparing the model's own pixel
    # (x, y) with the mask's (x + 2, y - 1): the mask's pixel (x 5, y 4) lands at (x 3, y 5).
    assert moved[0, 5, 3] and moved.sum() == 1
    model = np.zeros((1, 10, 12), bool)
    model[0, 5, 3] = True
    shifts, iou = best_shifts(model, masks, np.zeros((1, 2), np.int64), 3)
    assert shifts.tolist() == [[2, -1]] and iou[0] == 1.0


def test_fit_recovers_known_widths_and_shifts():
    poses = np.linspace(0.0, 1.0, 24, endpoint=False)
    theta = PRIOR.theta(poses)
    truth = {"torso": 1.45, "head": 1.2, "upper_arm": 1.35, "thigh": 1.15}
    group_scale = np.array([truth.get(g, 1.0) for g in WIDTH_GROUPS])
    rng = np.random.default_rng(3)
    true_shift = rng.integers(-2, 3, size=(len(poses), 2))
    model = render_silhouettes(theta, BODY, FRAME, VIEW, group_scale[PART_GROUP])
    # The mask shows the walker where a model moved by true_shift is.
    masks = shift_masks(model, -true_shift)
    fit = fit_widths(theta, BODY, FRAME, VIEW, masks, np.zeros_like(true_shift), radius=3)
    for g, s in truth.items():
        assert fit.width_scales[WIDTH_GROUPS.index(g)] == pytest.approx(s, rel=0.06), g
    assert (fit.shifts == true_shift).mean() >= 0.9
    assert np.median(fit.iou) >= 0.97 and np.median(fit.iou_before) < 0.8
    np.testing.assert_array_equal(fit.part_scales, fit.width_scales[PART_GROUP])


def test_fit_refuses_masks_of_another_raster():
    theta = PRIOR.theta(np.array([0.0, 0.5]))
    with pytest.raises(ValueError, match="masks"):
        fit_widths(theta, BODY, FRAME, VIEW, np.zeros((2, 5, 5), bool), np.zeros((2, 2), np.int64), 1)
