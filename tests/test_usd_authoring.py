"""Authoring the shot contract: layers, metadata, UsdSkel walker, schema attributes."""

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel, UsdValidation

from pipeline.usd import prims
from pipeline.usd.shot_info import read_gait, read_resolution
from pipeline.usd.walker import joint_world_positions, read_motion
from schemas.body import JOINT_NAMES, JOINT_PATHS, Body
from tests.support.stages import make_stage, swing_motion


@pytest.fixture(scope="module")
def stage_path(tmp_path_factory):
    return make_stage(tmp_path_factory.mktemp("stage"), frames=10)


def test_every_layer_carries_the_metadata(stage_path):
    stage = Usd.Stage.Open(str(stage_path))
    root = stage.GetRootLayer()
    assert root.defaultPrim == "Shot" and root.startTimeCode == 0 and root.endTimeCode == 9
    assert root.subLayerPaths == ["./layers/shot.usda", "./layers/model.usda"]
    for layer in stage.GetLayerStack(includeSessionLayers=False):
        assert layer.timeCodesPerSecond == 30 and layer.framesPerSecond == 30
        assert layer.pseudoRoot.GetInfo("upAxis") == "Y"
        assert layer.pseudoRoot.GetInfo("metersPerUnit") == 1.0


def test_stock_validators_are_clean(stage_path):
    stage = Usd.Stage.Open(str(stage_path))
    reg = UsdValidation.ValidationRegistry()
    errors = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators()).Validate(stage)
    assert [e.GetName() for e in errors] == []


def test_usdskel_finds_all_parts_and_agrees_with_our_kinematics(stage_path):
    stage = Usd.Stage.Open(str(stage_path))
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath(prims.WALKER))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    bindings = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    assert len(bindings) == 1 and len(bindings[0].GetSkinningTargets()) == 12
    body = Body()
    expected = swing_motion(10, 30.0, body).joint_world()[1]
    np.testing.assert_allclose(joint_world_positions(stage, range(10)), expected, atol=1e-5)
    motion = read_motion(stage, range(10))
    assert motion.frame_count == 10


def test_skeleton_topology_and_binding(stage_path):
    stage = Usd.Stage.Open(str(stage_path))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(prims.SKELETON))
    assert list(skel.GetJointsAttr().Get()) == list(JOINT_PATHS)
    assert list(skel.GetJointNamesAttr().Get()) == list(JOINT_NAMES)
    anim = UsdSkel.Animation(stage.GetPrimAtPath(prims.ANIMATION))
    for attr in (anim.GetTranslationsAttr(), anim.GetRotationsAttr(), anim.GetScalesAttr()):
        assert attr.GetTimeSamples() == list(range(10))
    mesh = stage.GetPrimAtPath(prims.part_mesh_path("l_shank"))
    ji = UsdSkel.BindingAPI(mesh).GetJointIndicesPrimvar()
    assert ji.GetInterpolation() == "vertex" and ji.GetElementSize() == 1
    assert set(ji.Get()) == {JOINT_NAMES.index("l_shank")}
    assert stage.GetPrimAtPath(prims.GEOM).GetTypeName() == "Scope"


def test_walkcap_schema_attributes(stage_path):
    stage = Usd.Stage.Open(str(stage_path))
    assert read_resolution(stage) == (160, 120)
    gait = read_gait(stage, range(10))
    assert gait["period_frames"] == 30 and gait["direction"] == "right"
    np.testing.assert_allclose(gait["pose"], np.arange(10) / 30.0)
    assert stage.GetPrimAtPath(prims.WALKER).HasAPI("WalkcapGaitAPI")
    assert stage.GetPrimAtPath(prims.SHOT).HasAPI("WalkcapShotAPI")


def test_layers_are_byte_stable(tmp_path):
    a = make_stage(tmp_path / "a", frames=5)
    b = make_stage(tmp_path / "b", frames=5)
    for rel in ("walker.usda", "layers/shot.usda", "layers/model.usda", "textures/torso.png"):
        assert (a.parent / rel).read_bytes() == (b.parent / rel).read_bytes(), rel


def test_save_layer_is_atomic_and_leaves_no_temporaries(tmp_path):
    from pipeline.usd.stage import save_layer

    layer = Sdf.Layer.CreateAnonymous(".usda")
    Sdf.CreatePrimInLayer(layer, "/X")
    target = tmp_path / "x.usda"
    target.write_text("old")
    save_layer(layer, target)
    assert "def" in target.read_text() or "over" in target.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["x.usda"]


def test_generated_schema_files_are_up_to_date():
    from schemas.gen_usd_schema import main

    assert main(["--check"]) == 0, "run `python -m schemas.gen_usd_schema` and commit the result"
