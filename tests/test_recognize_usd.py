"""The recognize stage's USD edge: what it reads from the composed stage and what its layer holds
(in-memory layers over a small valid stage from tests/support/stages)."""

from dataclasses import replace

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from pipeline.errors import BadInputError
from pipeline.usd import prims
from pipeline.usd.camera import read_camera
from pipeline.usd.shot_info import read_gait
from pipeline.usd.stage import set_layer_metadata, set_root_metadata
from pipeline.usd.walker import joint_world_positions, read_motion, root_track_world
from schemas.body import Body
from schemas.gait import load_gait_prior
from stages.preprocess.usd import root_track_motion
from stages.recognize.core import RecognizeResult
from stages.recognize.model_walker import ViewGeometry
from stages.recognize.posture_fit import GaitFit
from stages.recognize.usd import (
    author_recognize_layer,
    fitted_motion,
    read_inputs,
    recognize_quality,
    root_heading,
)
from tests.support.stages import make_stage

FRAMES = 24


@pytest.fixture()
def shot(tmp_path):
    return make_stage(tmp_path / "shot", frames=FRAMES, pan=True)


def over(root_path):
    """A composed stage: a new anonymous layer (the edit target) over the stage at `root_path`."""
    layer = Sdf.Layer.CreateAnonymous("recognize.usda")
    set_layer_metadata(layer, 30.0)
    root = Sdf.Layer.CreateAnonymous("compose.usda")
    set_root_metadata(root, 30.0, FRAMES)
    root.subLayerPaths = [layer.identifier, str(root_path)]
    stage = Usd.Stage.Open(root)
    stage.SetEditTarget(layer)
    return stage, layer


def fake_result(n: int, period: float = 30.0, phase: float = 0.25) -> RecognizeResult:
    k = np.arange(n)
    p_fit = np.mod(phase + k / period, 1.0)
    fit = GaitFit(period, phase, p_fit, np.zeros(n), np.ones(n), 0.01, 0.9, 0.98, 0.1, 0.95)
    prior = load_gait_prior()
    return RecognizeResult(
        poses=np.arange(8) / 8, similarity=np.zeros((n, 8), np.float32), p_sim=p_fit, peak=np.ones(n),
        prominence=np.ones(n), edge_count=np.full(n, 100), shift=np.zeros((n, 2)), weight=np.ones(n), fit=fit,
        theta_fit=prior.theta(p_fit), anchors=[22], complement_anchors=[7], view=ViewGeometry(),
    )


def test_read_inputs_projects_the_root_track(shot):
    stage = Usd.Stage.Open(str(shot))
    inputs = read_inputs(stage, range(FRAMES), (0.5, 0.5))
    cam = read_camera(stage, 160, 120, range(FRAMES))
    torso = joint_world_positions(stage, range(FRAMES))[:, 0]
    for k in (0, 11, 23):
        px, _ = cam.project(torso[k][None], k)
        np.testing.assert_allclose(inputs.geometry.root_px[k], px[0] * 0.5, atol=1e-4)
    g = inputs.geometry
    assert g.view.near_side == 1  # walks towards +X, camera at +Z: its right side is near
    assert (g.axes[:, 0, 0] > 0).all() and (g.axes[:, 1, 1] < 0).all()
    assert g.usable.all()  # make_stage authors no fullyVisible: every frame may be used
    assert inputs.body.height_m == pytest.approx(1.70) and inputs.direction == "right"


def test_read_inputs_honours_fully_visible_and_refuses_a_bare_stage(shot, tmp_path):
    stage, _ = over(shot)
    vis = np.ones(FRAMES, bool)
    vis[:5] = False
    attr = stage.OverridePrim(prims.WALKER).GetAttribute("walkcap:walker:fullyVisible")
    for k, v in enumerate(vis):
        attr.Set(bool(v), Usd.TimeCode(k))
    assert np.array_equal(read_inputs(stage, range(FRAMES), (1, 1)).geometry.usable, vis)
    bare = Usd.Stage.CreateInMemory()
    with pytest.raises(BadInputError):
        read_inputs(bare, range(3), (1, 1))


def test_fitted_motion_keeps_the_root_track_and_its_heading():
    prior = load_gait_prior()
    n = 10

    root = np.stack([np.linspace(0, 1, n), np.full(n, 1.1), np.zeros(n)], axis=1)
    track = root_track_motion(root, np.pi, Body(), 30.0)
    theta = prior.theta(np.linspace(0, 0.3, n))
    m = fitted_motion(track, theta)
    np.testing.assert_allclose(m.translations, track.translations)
    np.testing.assert_allclose(root_heading(m.rotations[:, 0]), root_heading(track.rotations[:, 0]), atol=1e-9)
    # Applying it twice does not tilt the torso twice.
    m2 = fitted_motion(m, theta)
    np.testing.assert_allclose(m2.rotations, m.rotations, atol=1e-12)


def test_recognize_layer_holds_gait_and_a_full_animation(shot):
    stage, layer = over(shot)
    inputs = read_inputs(stage, range(FRAMES), (1, 1))
    result = fake_result(FRAMES)
    author_recognize_layer(stage, inputs, result)
    gait = read_gait(stage, range(FRAMES))
    assert gait["period_frames"] == pytest.approx(30.0)
    assert gait["phase"] == pytest.approx(0.25)
    np.testing.assert_allclose(gait["pose"], result.fit.p_fit, atol=1e-6)
    assert gait["anchors"] == [22] and gait["complement_anchors"] == [7]
    assert gait["fit"]["recognize"] == pytest.approx(recognize_quality(result))
    # The animation in THIS layer has T, R and S at every frame.
    anim = UsdSkel.Animation(stage.GetPrimAtPath(prims.ANIMATION))
    for attr in (anim.GetTranslationsAttr(), anim.GetRotationsAttr(), anim.GetScalesAttr()):
        spec = layer.GetAttributeAtPath(attr.GetPath())
        assert spec is not None and len(layer.ListTimeSamplesForPath(attr.GetPath())) == FRAMES
    before = read_motion(Usd.Stage.Open(str(shot)), range(FRAMES))
    after = read_motion(stage, range(FRAMES))
    np.testing.assert_allclose(after.translations, before.translations, atol=1e-6)
    np.testing.assert_allclose(root_heading(after.rotations[:, 0]), root_heading(before.rotations[:, 0]), atol=1e-5)
    # The layer holds only what this stage owns: no camera, no background, no meshes.
    assert not layer.GetPrimAtPath(prims.CAMERA) and not layer.GetPrimAtPath(prims.BACKGROUND)
    assert not layer.GetPrimAtPath(prims.GEOM)


def test_recognize_quality_is_a_fraction():
    r = fake_result(12)
    assert 0.0 <= recognize_quality(r) <= 1.0
    assert recognize_quality(r) == pytest.approx(0.9 * (0.5 + 0.5 * 0.98))


def test_widths_and_root_offset_reach_the_composed_stage(shot):
    """A result with part widths and a torso-centre correction: the part meshes in this layer
    are as much wider, and the root moves by the offset along the walker's forward axis and up."""
    stage, layer = over(shot)
    inputs = read_inputs(stage, range(FRAMES), (1, 1))
    _, root_before, forward = root_track_world(stage, range(FRAMES), inputs.motion)
    scales = np.ones(12)
    scales[0] = 1.5  # the torso
    offset = np.stack([np.linspace(0.0, 0.04, FRAMES), np.full(FRAMES, -0.02)], axis=1)
    result = replace(fake_result(FRAMES), width_scales=scales, root_offset=offset)
    author_recognize_layer(stage, inputs, result)
    torso = UsdGeom.Mesh(stage.GetPrimAtPath(prims.part_mesh_path("torso")))
    arm = UsdGeom.Mesh(stage.GetPrimAtPath(prims.part_mesh_path("l_upper_arm")))
    assert layer.GetAttributeAtPath(torso.GetPointsAttr().GetPath()) is not None
    model = Usd.Stage.Open(str(shot))
    def x_extent(mesh_path, s):  # the torso's in-plane semi-axis is along the skeleton's X
        pts = np.asarray(UsdGeom.Mesh(s.GetPrimAtPath(mesh_path)).GetPointsAttr().Get())
        return np.ptp(pts[:, 0])
    torso_path, arm_path = prims.part_mesh_path("torso"), prims.part_mesh_path("l_upper_arm")
    assert x_extent(torso_path, stage) == pytest.approx(1.5 * x_extent(torso_path, model), rel=0.02)
    np.testing.assert_allclose(np.asarray(arm.GetPointsAttr().Get()),
                               np.asarray(UsdGeom.Mesh(model.GetPrimAtPath(arm_path)).GetPointsAttr().Get()), atol=1e-6)
    _, root_after, _ = root_track_world(stage, range(FRAMES), read_motion(stage, range(FRAMES)))
    fwd = forward - forward[:, 1:2] * np.array([0.0, 1.0, 0.0])
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    moved = root_after - root_before
    np.testing.assert_allclose(np.einsum("ta,ta->t", moved, fwd), offset[:, 0], atol=1e-5)
    np.testing.assert_allclose(moved[:, 1], offset[:, 1], atol=1e-5)
    # The SkelRoot's extent covers the wider torso at every frame.
    ext = UsdGeom.Boundable(stage.GetPrimAtPath(prims.WALKER)).GetExtentAttr()
    assert len(layer.ListTimeSamplesForPath(ext.GetPath())) == FRAMES
