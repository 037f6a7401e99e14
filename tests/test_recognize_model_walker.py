"""Model walkers (stages.recognize.model_walker): canonical raster, rasterisation, occlusion,
perspective and obliquity — fixed poses with answers worked out from the body table."""

import math

import numpy as np
import pytest
import torch

from schemas.body import JOINT_INDEX, Body
from schemas.gait import load_gait_prior
from stages.recognize.model_walker import (
    CHAIN_NAMES,
    ViewGeometry,
    canonical_frame,
    chain_depth_rank,
    model_edges,
    part_lateral_offsets,
    prior_model_walkers,
    render_model_walkers,
)

BODY = Body(1.70)
FRAME = canonical_frame(BODY, 80.0)
LEG = {"l": CHAIN_NAMES.index("l_leg") + 1, "r": CHAIN_NAMES.index("r_leg") + 1}
ARM = {"l": CHAIN_NAMES.index("l_arm") + 1, "r": CHAIN_NAMES.index("r_arm") + 1}


def test_canonical_frame_scale_and_root():
    assert FRAME.px_per_m == pytest.approx(80.0 / 1.70)
    u, v = FRAME.plane_coords()
    assert u.shape == (FRAME.height, FRAME.width)
    # The pixel whose centre is the root has (u, v) ≈ (0, 0); one metre up is px_per_m rows up.
    x0, y0 = FRAME.root_px
    i, j = math.floor(y0), math.floor(x0)
    assert abs(u[i, j] - (j + 0.5 - x0) / FRAME.px_per_m) < 1e-12
    assert abs(v[i, j] + (i + 0.5 - y0) / FRAME.px_per_m) < 1e-12


def test_canonical_to_image_maps_root_and_axes():
    root = np.array([200.0, 120.0])
    axes = np.array([[-50.0, 0.0], [3.0, -50.0]])  # walking left, slight roll
    a = FRAME.canonical_to_image(root, axes)
    x0, y0 = FRAME.root_px
    s = FRAME.px_per_m
    np.testing.assert_allclose(a @ [x0, y0, 1.0], root)
    # One metre forward in the canonical raster is +s columns; up is −s rows.
    np.testing.assert_allclose(a @ [x0 + s, y0, 1.0], root + axes[:, 0])
    np.testing.assert_allclose(a @ [x0, y0 - s, 1.0], root + axes[:, 1])


def test_rest_pose_silhouette_is_the_body_height_and_near_leg_hides_far_leg():
    w = render_model_walkers(np.zeros((1, 12)), BODY, FRAME, ViewGeometry(near_side=1))
    sil = w.silhouette[0].numpy()
    rows = np.flatnonzero(sil.any(axis=1))
    height_px = rows[-1] - rows[0] + 1
    assert abs(height_px - 80.0) <= 2.0  # crown to sole
    lab = w.labels[0].numpy()
    # At rest the legs coincide: the near (right) leg covers the far one entirely.
    assert (lab == LEG["r"]).sum() > 200 and (lab == LEG["l"]).sum() == 0
    w2 = render_model_walkers(np.zeros((1, 12)), BODY, FRAME, ViewGeometry(near_side=-1))
    lab2 = w2.labels[0].numpy()
    assert (lab2 == LEG["l"]).sum() > 200 and (lab2 == LEG["r"]).sum() == 0


def test_depth_rank_puts_near_arm_first_and_far_arm_last():
    rank = chain_depth_rank(BODY, ViewGeometry(near_side=1))
    order = [CHAIN_NAMES[i - 1] for i in np.argsort(rank[1:])[::-1] + 1]
    assert order == ["r_arm", "r_leg", "head_torso", "l_leg", "l_arm"]
    z = part_lateral_offsets(BODY)
    assert z[JOINT_INDEX["l_forearm"]] == pytest.approx(-0.120 * 1.70)
    assert z[JOINT_INDEX["r_foot"]] == pytest.approx(0.050 * 1.70)


def swap_sides(theta: np.ndarray) -> np.ndarray:
    """The same pose with the left and right limbs exchanged (what pose p + ½ is, for the
    limbs; the prior's trunk lean is not exactly half-periodic, so it is kept)."""
    out = theta.copy()
    for name in ("upper_arm", "forearm", "thigh", "shank", "foot"):
        out[:, JOINT_INDEX[f"l_{name}"]] = theta[:, JOINT_INDEX[f"r_{name}"]]
        out[:, JOINT_INDEX[f"r_{name}"]] = theta[:, JOINT_INDEX[f"l_{name}"]]
    return out


def test_mirror_pose_has_the_same_silhouette_but_other_occlusion_contours():
    theta = load_gait_prior().theta(np.arange(8) / 16.0)
    view = ViewGeometry(near_side=1)
    w = render_model_walkers(theta, BODY, FRAME, view)
    m = render_model_walkers(swap_sides(theta), BODY, FRAME, view)
    outer_w, outer_m = model_edges(w, internal=False), model_edges(m, internal=False)
    inner_w, inner_m = model_edges(w, internal=True), model_edges(m, internal=True)
    for i in range(len(theta)):
        assert torch.equal(w.silhouette[i], m.silhouette[i])
        assert torch.equal(outer_w[i], outer_m[i])
        # Which leg and arm are in front differs: the occlusion contours do.
        assert (inner_w[i] ^ inner_m[i]).sum() >= 10
    # Internal edges add to the silhouette contour, they do not replace it.
    assert bool((outer_w <= inner_w).all())


def test_symmetric_trunk_makes_prior_poses_half_a_cycle_apart_exact_mirrors():
    prior = load_gait_prior()
    sym = prior_model_walkers(prior, BODY, FRAME, 16, ViewGeometry(near_side=1), symmetric_trunk=True)
    raw = prior_model_walkers(prior, BODY, FRAME, 16, ViewGeometry(near_side=1), symmetric_trunk=False)
    raw_diff = 0
    for i in range(8):
        assert torch.equal(sym.silhouette[i], sym.silhouette[i + 8])
        raw_diff += int((raw.silhouette[i] ^ raw.silhouette[i + 8]).sum())
    # The prior's own trunk lean differs between the two steps: its mirror poses do not match.
    assert raw_diff > 100


def test_perspective_makes_the_near_foot_reach_lower():
    theta = np.zeros((1, 12))
    ortho = render_model_walkers(theta, BODY, FRAME, ViewGeometry(near_side=1))
    near = render_model_walkers(theta, BODY, FRAME, ViewGeometry(near_side=1, distance_m=3.0, height_m=0.0))
    def lowest(w, chain):
        return np.flatnonzero((w.labels[0].numpy() == chain).any(axis=1))[-1]
    # The near leg's foot is 0.085 m nearer: scaled by 3 / (3 − 0.085) about eye height, its
    # sole (1.15 m below the eye) drops by 1.15 · 0.085 / 2.915 m ≈ 1.6 canonical px.
    assert lowest(near, LEG["r"]) - lowest(ortho, LEG["r"]) in (1, 2)


def test_obliquity_shifts_the_near_arm_against_the_torso():
    theta = np.zeros((1, 12))
    d = 4.0
    straight = render_model_walkers(theta, BODY, FRAME, ViewGeometry(1, d, 0.0, 0.0), supersample=4)
    ahead = render_model_walkers(theta, BODY, FRAME, ViewGeometry(1, d, 0.0, 1.0), supersample=4)

    def centroid_x(w, chain):
        cov = w.coverage[0, chain - 1].numpy()
        return float((cov.sum(axis=0) * (np.arange(cov.shape[1]) + 0.5)).sum() / cov.sum())

    # Camera 1 m ahead at 4 m: the near arm (0.204 m nearer) moves back by 0.25 · 0.204 /
    # (1 − 0.204 / 4) m relative to the root plane.
    z = 0.12 * BODY.height_m
    expected = -(1.0 / d) * z / (1 - z / d) * FRAME.px_per_m
    assert centroid_x(ahead, ARM["r"]) - centroid_x(straight, ARM["r"]) == pytest.approx(expected, abs=0.3)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError):
        render_model_walkers(np.zeros((3, 11)), BODY, FRAME)
    with pytest.raises(ValueError):
        ViewGeometry(near_side=0)
