"""Fast tests of the track stage's hypothesis search and part-width estimation (issue 5).

Masks are the model's own silhouettes (raster.rasterise) at a known pose and known part widths,
so every answer is known: the limb search must find an arm the start pose hides in the torso,
the phase search a known phase offset, the width estimator the widths the mask was drawn with.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from pipeline.camera_model import CameraTrack, look_at
from schemas.body import JOINT_INDEX, JOINT_NAMES, Body
from schemas.gait import load_gait_prior
from stages.track.config import TrackConfig
from stages.track.core import (
    _visibility,
    build_model,
    frame_px_per_m,
    signed_distance_px,
)
from stages.track.images import frame_maps, sample
from stages.track.manipulator import (
    chain_homographies,
    image_points,
    image_points_batch,
)
from stages.track.parts import PART_CHAIN, chain_lateral_offsets, part_signed_distance
from stages.track.raster import iou, part_coverage, rasterise
from stages.track.search import limb_search, phase_search
from stages.track.shape import (
    PART_GROUP,
    WIDTH_GROUPS,
    WidthEstimator,
    scale_samples,
    scale_shape,
    width_residuals,
)

BODY = Body(1.7)
SIZE = (320, 240)
PX_PER_M = 100.0


def _h_parts(distance: float = 3.0) -> np.ndarray:
    m = look_at(np.array([0.3, 1.3, distance]), np.array([0.0, 1.0, 0.0]))
    cam = CameraTrack(SIZE[0], SIZE[1], m[None], np.full(1, 300.0), SIZE[0] / 2, SIZE[1] / 2)
    h = chain_homographies(cam, np.array([[0.0, 0.674 * 1.7, 0.0]]), np.array([[1.0, 0.0, 0.0]]),
                           chain_lateral_offsets(BODY))
    return h[0][PART_CHAIN]


def _full_box() -> tuple[int, int, int, int]:
    return (0, 0, SIZE[0], SIZE[1])


def test_scaled_samples_lie_on_the_scaled_outline_with_outward_normals():
    model = build_model(BODY, 1, PX_PER_M, TrackConfig())
    scales = np.linspace(0.8, 1.6, 12)
    shape = scale_shape(model.base_shape, scales)
    out = scale_samples(model.base_outline, model.base_shape, scales)
    loc = np.broadcast_to(out.points[:, None, :], (len(out), 12, 2))
    sd = part_signed_distance(shape, loc)[np.arange(len(out)), out.part]
    assert np.abs(sd).max() < 2e-3  # metres: on the outline (the cap formula is an approximation)
    assert np.allclose(np.linalg.norm(out.normal, axis=1), 1.0)
    pushed = np.broadcast_to((out.points + 5e-3 * out.normal)[:, None, :], (len(out), 12, 2))
    assert np.all(part_signed_distance(shape, pushed)[np.arange(len(out)), out.part] > sd)
    inner = scale_samples(model.base_interior, model.base_shape, scales)
    loc = np.broadcast_to(inner.points[:, None, :], (len(inner), 12, 2))
    assert np.all(part_signed_distance(shape, loc)[np.arange(len(inner)), inner.part] < 0)
    # Scale 1 is the identity.
    same = scale_samples(model.base_outline, model.base_shape, np.ones(12))
    assert np.allclose(same.points, model.base_outline.points) and np.allclose(same.normal, model.base_outline.normal)


def test_batched_image_points_match_the_single_pose_ones():
    model = build_model(BODY, 1, PX_PER_M, TrackConfig())
    h = _h_parts()
    rng = np.random.default_rng(3)
    qs = np.concatenate([rng.normal(0, 0.02, (6, 2)), rng.normal(0, 0.3, (6, 12))], axis=1)
    pts = model.outline
    got = image_points_batch(qs, BODY, pts.points, pts.part, h)
    want = np.stack([image_points(q, BODY, pts.points, pts.part, h, jacobian=False)[0] for q in qs])
    assert np.abs(got - want).max() < 1e-9


def test_visibility_with_part_boxes_equals_testing_every_part():
    model = build_model(BODY, 1, PX_PER_M, TrackConfig())
    h = _h_parts()
    q = np.concatenate([[0.0, 0.0], load_gait_prior().theta(np.array([0.2]))[0]])
    x_i, _ = image_points(q, BODY, model.interior.points, model.interior.part, h, jacobian=False)
    x_o, _ = image_points(q, BODY, model.outline.points, model.outline.part, h, jacobian=False)
    vis, boundary = _visibility(model, q, h, x_i, x_o, 1.0)
    sd_i = signed_distance_px(model, q, h, x_i)
    nearer = model.part_rank[None, :] > model.part_rank[model.interior.part][:, None] + 1e-9
    assert np.array_equal(vis, ~np.any(nearer & (sd_i < 1.0), axis=1))
    sd_o = signed_distance_px(model, q, h, x_o)
    sd_o[np.arange(len(x_o)), model.outline.part] = np.inf
    assert np.array_equal(boundary, ~np.any(sd_o < -0.25, axis=1))
    assert 0 < vis.mean() < 1 and 0 < boundary.mean() < 1  # the test pose has occlusions


def test_part_coverage_unions_to_the_silhouette():
    model = build_model(BODY, 1, PX_PER_M, TrackConfig())
    h = _h_parts()
    q = np.concatenate([[0.0, 0.0], load_gait_prior().theta(np.array([0.4]))[0]])
    cov = part_coverage(model, q, h, _full_box(), range(12))
    assert cov.shape == (12, SIZE[1], SIZE[0]) and all(c.any() for c in cov)
    assert iou(cov.any(axis=0), rasterise(model, q, h, _full_box(), supersample=1)) == 1.0
    assert iou(cov.any(axis=0), rasterise(model, q, h, _full_box())) > 0.95


@pytest.mark.parametrize("arm", ["r_upper_arm", "l_upper_arm"])
def test_limb_search_pulls_an_arm_out_of_the_torso(arm):
    """The mask shows the arm swung 32° forward with the elbow bent 30° (the prior expects a
    smaller swing: 12° and 20°); the start pose hangs it straight down, inside the torso's
    silhouette, where no outline of it is on the union boundary. The search puts it back
    within one grid step."""
    cfg = TrackConfig()
    model = build_model(BODY, 1, PX_PER_M, cfg)
    h = _h_parts()
    truth = np.zeros(14)
    j, f = JOINT_INDEX[arm], JOINT_INDEX[arm.replace("upper_arm", "forearm")]
    truth[2 + j], truth[2 + f] = math.radians(32.0), math.radians(30.0)
    mask = rasterise(model, truth, h, _full_box())
    start = np.zeros(14)
    assert iou(rasterise(model, start, h, _full_box()), mask) < 0.92
    mu = np.zeros(12)
    mu[j], mu[f] = math.radians(12.0), math.radians(20.0)
    q = limb_search(model, start, mu, mask, _full_box(), h, cfg)
    assert abs(math.degrees(q[2 + j] - truth[2 + j])) <= 8.0 + 1e-9
    assert abs(math.degrees(q[2 + f] - truth[2 + f])) <= 15.0 + 1e-9
    assert iou(rasterise(model, q, h, _full_box()), mask) > 0.95
    # A pose that already fits stays.
    assert np.array_equal(limb_search(model, truth, truth[2:], mask, _full_box(), h, cfg), truth)


def test_phase_search_finds_the_walkers_own_phase():
    prior = load_gait_prior()
    model = build_model(BODY, 1, PX_PER_M, TrackConfig())
    h = _h_parts()
    p, offset = 0.3, 0.08
    truth = np.concatenate([[0.0, 0.0], prior.theta(np.array(p + offset))])
    mask = rasterise(model, truth, h, _full_box())
    deltas = np.arange(-6, 7) * 0.02
    thetas = prior.theta(p + deltas)
    best = phase_search(model, np.zeros(14), np.zeros(12), thetas, np.zeros(len(deltas)), mask, _full_box(), h)
    assert deltas[best] == pytest.approx(offset)
    # A prior cost steep enough overrides the image.
    steep = 10.0 * (deltas / 0.02) ** 2
    best = phase_search(model, np.zeros(14), np.zeros(12), thetas, steep, mask, _full_box(), h)
    assert deltas[best] == 0.0


def test_part_widths_are_recovered_from_a_mask_drawn_wider():
    """The mask is the model with the torso 1.3x, the thighs 1.15x and the shanks 0.9x as wide;
    measured from the body model at the true pose over a few frames, the estimator's scales
    come out within 4 % (the other groups stay near 1)."""
    cfg = TrackConfig()
    prior = load_gait_prior()
    base = build_model(BODY, 1, PX_PER_M, cfg)
    truth_scales = np.ones(len(WIDTH_GROUPS))
    truth_scales[WIDTH_GROUPS.index("torso")] = 1.3
    truth_scales[WIDTH_GROUPS.index("thigh")] = 1.15
    truth_scales[WIDTH_GROUPS.index("shank")] = 0.9
    wide = base.with_widths(truth_scales[PART_GROUP])
    h = _h_parts(2.5)
    est = WidthEstimator(base.base_shape.radius.mean(axis=1), cfg.width_limits, 60, 3)
    model = base
    for p in (0.05, 0.2, 0.35, 0.5, 0.65, 0.8):
        q = np.concatenate([[0.0, 0.0], prior.theta(np.array(p))])
        # Drawn 16x supersampled: cv2's fill covers about half a fine pixel beyond the polygon,
        # a bias of ~0.2 px at 4x that would read as 5 % of a forearm's width.
        mask = rasterise(wide, q, h, _full_box(), supersample=16)
        maps = frame_maps(np.zeros(mask.shape, np.float32), mask, _full_box(), 1, 10)
        x, _ = image_points(q, BODY, model.outline.points, model.outline.part, h, jacobian=False)
        x_i, _ = image_points(q, BODY, model.interior.points, model.interior.part, h, jacobian=False)
        _, boundary = _visibility(model, q, h, x_i, x, 1.0)
        d, ok = sample(maps.sdf, x, maps.origin)
        res = width_residuals(d[0], model.outline.part, boundary & ok & model.flank, model.side, frame_px_per_m(h[0]), 3)
        assert np.isfinite(res).sum() >= 6
        est.add(res, model.widths)
        model = base.with_widths(est.scales())  # as the tracker does: measure at the current widths
    got = est.scales()
    for g, want in zip(WIDTH_GROUPS, truth_scales):
        if est.samples[WIDTH_GROUPS.index(g)]:
            assert got[PART_GROUP == WIDTH_GROUPS.index(g)][0] == pytest.approx(want, abs=0.04), g
    assert len(est.samples[WIDTH_GROUPS.index("torso")]) >= 3


def test_width_estimator_waits_for_evidence_and_stops_growing():
    est = WidthEstimator(np.full(12, 0.05), (0.7, 1.8), frames=4, min_frames=2)
    res = np.full(12, np.nan)
    res[0] = 0.01  # torso 20 % wider
    assert est.add(res, np.ones(12))
    assert est.scales()[0] == 1.0  # one measurement is not enough
    for _ in range(5):
        est.add(res, np.ones(12))
    assert est.scales()[0] == pytest.approx(1.2)
    assert len(est.samples[0]) == 4  # bounded memory
    res[0] = 1.0  # absurd: clipped
    est2 = WidthEstimator(np.full(12, 0.05), (0.7, 1.8), frames=4, min_frames=1)
    est2.add(res, np.ones(12))
    assert est2.scales()[0] == 1.8
    assert np.all(est2.scales()[1:] == 1.0)


def test_track_layer_authors_the_measured_part_widths(tmp_path):
    """Over the model layer, the track layer's part meshes are the model's with the in-plane
    semi-axis scaled (topology untouched), and the SkelRoot extent covers them."""
    from pipeline.usd.stage import set_layer_metadata
    from pipeline.usd.walker import (
        author_part_widths,
        author_walker_animation,
        author_walker_model,
    )
    from schemas.kinematics import rest_pose
    from schemas.motion import Motion

    stage = Usd.Stage.CreateInMemory()
    model_layer = Sdf.Layer.CreateAnonymous("model.usda")
    set_layer_metadata(model_layer, 30.0)
    track_layer = Sdf.Layer.CreateAnonymous("track.usda")
    set_layer_metadata(track_layer, 30.0)
    stage.GetRootLayer().subLayerPaths = [track_layer.identifier, model_layer.identifier]
    stage.SetEditTarget(model_layer)
    UsdGeom.Xform.Define(stage, "/Shot")
    author_walker_model(stage, BODY)
    before = {n: np.array(UsdGeom.Mesh(stage.GetPrimAtPath(f"/Shot/Walker/Geom/{n}")).GetPointsAttr().Get())
              for n in JOINT_NAMES}
    stage.SetEditTarget(track_layer)
    r, t = rest_pose(BODY)
    motion = Motion(30.0, np.repeat(r[None], 3, 0), np.repeat(t[None], 3, 0))
    author_walker_animation(stage, motion, BODY)
    scales = np.ones(12)
    scales[JOINT_INDEX["torso"]] = 1.4
    author_part_widths(stage, BODY, motion, scales)
    torso = UsdGeom.Mesh(stage.GetPrimAtPath("/Shot/Walker/Geom/torso"))
    pts = np.array(torso.GetPointsAttr().Get())
    assert pts.shape == before["torso"].shape
    # The torso's sagittal (x) extent grows 1.4x, its lateral (z) and vertical (y) ones do not.
    span = lambda p, a: p[:, a].max() - p[:, a].min()
    assert span(pts, 0) == pytest.approx(1.4 * span(before["torso"], 0), rel=1e-5)
    assert span(pts, 2) == pytest.approx(span(before["torso"], 2), rel=1e-5)
    assert span(pts, 1) == pytest.approx(span(before["torso"], 1), rel=1e-5)
    head = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/Shot/Walker/Geom/head")).GetPointsAttr().Get())
    assert np.allclose(head, before["head"], atol=1e-6)
    ext = np.array(torso.GetExtentAttr().Get())
    assert np.allclose(ext, [pts.min(0), pts.max(0)], atol=1e-6)
    walker_ext = np.array(UsdGeom.Boundable(stage.GetPrimAtPath("/Shot/Walker")).GetExtentAttr().Get(Usd.TimeCode(1)))
    assert np.all(walker_ext[0] <= pts.min(0) + 1e-5) and np.all(walker_ext[1] >= pts.max(0) - 1e-5)
    # The model layer is untouched (layer per department).
    assert model_layer.GetPrimAtPath("/Shot/Walker/Geom/torso").GetAttributeAtPath(".points").default is not None
    assert np.allclose(np.array(model_layer.GetAttributeAtPath("/Shot/Walker/Geom/torso.points").default),
                       before["torso"])
