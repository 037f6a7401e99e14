"""The shot reader: composed stage → plain numpy data (no Mitsuba involved)."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, UsdSkel, Vt

from pipeline.camera_model import CameraTrack, look_at
from pipeline.errors import BadInputError, UnsafePathError
from pipeline.images import write_rgb8
from pipeline.usd import prims
from pipeline.usd.materials import author_texture_material, bind_material
from pipeline.usd.stage import open_stage, set_layer_metadata
from renders.shot_reader import FLAT_GREY_SRGB8, read_shot
from schemas.body import JOINT_NAMES
from tests.support.stages import make_stage
from tests.test_render_helpers import new_stage, quad, save


@pytest.fixture()
def stage_path(tmp_path):
    return make_stage(tmp_path, frames=4)


def _override(path, name="over"):
    """Insert a strongest sublayer `layers/<name>.usda`; returns (stage, layer) editing it."""
    root = Sdf.Layer.FindOrOpen(str(path))
    layer = Sdf.Layer.CreateNew(str(path.parent / "layers" / f"{name}.usda"))
    set_layer_metadata(layer, root.timeCodesPerSecond)
    layer.Save()
    root.subLayerPaths.insert(0, f"./layers/{name}.usda")
    root.Save()
    stage = Usd.Stage.Open(str(path))
    stage.SetEditTarget(layer)
    return stage, layer


def _usdskel_world_points(stage, mesh_path, frame):
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath(prims.WALKER))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    t = Usd.TimeCode(frame)
    for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
        xf = cache.GetSkelQuery(binding.GetSkeleton()).ComputeSkinningTransforms(t)
        l2w = np.array(UsdGeom.XformCache(t).GetLocalToWorldTransform(binding.GetSkeleton().GetPrim()))
        for q in binding.GetSkinningTargets():
            if str(q.GetPrim().GetPath()) == mesh_path:
                pts = Vt.Vec3fArray(UsdGeom.Mesh(q.GetPrim()).GetPointsAttr().Get(t))
                assert q.ComputeSkinnedPoints(xf, pts, t)
                return (np.c_[np.array(pts, float), np.ones(len(pts))] @ l2w)[:, :3]
    raise AssertionError(mesh_path)


def test_reads_camera_background_and_every_part(stage_path):
    shot = read_shot(open_stage(stage_path), range(4), 160, 120)
    assert shot.frames == range(4) and shot.camera.frame_count == 4
    assert (shot.camera.width, shot.camera.height) == (160, 120)
    np.testing.assert_allclose(shot.camera.focal_px, 192.0, rtol=1e-6)
    parts = {s.path.rsplit("/", 1)[-1]: s for s in shot.surfaces if s.joint is not None}
    assert sorted(parts) == sorted(JOINT_NAMES)
    assert all(parts[n].joint == n for n in JOINT_NAMES)
    bg = shot.surface(prims.BACKGROUND)
    assert bg.joint is None and bg.triangles.shape == (2, 3) and not bg.animated
    for s in shot.surfaces:
        assert s.st.shape == s.triangles.shape + (2,) and s.to_world.shape == (4, 4, 4)
        assert s.texture.pixels.dtype == np.uint8 and s.texture.srgb
        assert s.texture.source.startswith(str(stage_path.parent / "textures"))
    assert parts["l_thigh"].animated
    # The background's quad is fanned into two triangles that keep its winding (normal +Z, to the camera).
    p = bg.points[bg.triangles]
    assert (np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2] > 0).all()


def test_part_transforms_match_usdskel_with_a_moved_skelroot_and_geom_bind(stage_path):
    stage, layer = _override(stage_path)
    xf = UsdGeom.Xformable(stage.GetPrimAtPath(prims.WALKER))
    xf.AddTranslateOp().Set(Gf.Vec3d(0.4, 0.1, -0.3))
    xf.AddRotateYOp().Set(25.0)
    bind = Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(1, 0, 0), 10.0))
    bind *= Gf.Matrix4d().SetTranslate(Gf.Vec3d(0.02, 0, 0))
    UsdSkel.BindingAPI(stage.GetPrimAtPath(prims.part_mesh_path("l_shank"))).CreateGeomBindTransformAttr().Set(bind)
    layer.Save()
    stage = open_stage(stage_path)
    shot = read_shot(stage, range(4), 160, 120)
    for name in ("l_shank", "torso", "r_forearm"):
        surface = shot.surface(prims.part_mesh_path(name))
        for frame in range(4):
            want = _usdskel_world_points(stage, surface.path, frame)
            np.testing.assert_allclose(surface.world_points(frame), want, atol=2e-6)


def test_a_texture_outside_the_run_directory_is_refused(stage_path, tmp_path_factory):
    outside = tmp_path_factory.mktemp("outside")
    write_rgb8(outside / "evil.png", np.zeros((2, 2, 3), np.uint8))
    stage, layer = _override(stage_path)
    rel = "../../" + outside.name + "/evil.png"
    # The override layer lives in RUN/layers/, so ../../<outside>/evil.png leaves RUN.
    tex = UsdShade.Shader(stage.GetPrimAtPath(prims.BACKGROUND_MATERIAL + "/Texture"))
    tex.GetInput("file").Set(Sdf.AssetPath(rel))
    layer.Save()
    with pytest.raises(UnsafePathError, match="outside the run directory"):
        read_shot(open_stage(stage_path), range(1), 160, 120)


def test_texture_paths_anchor_at_the_layer_that_authored_them(tmp_path):
    """Authored in the root layer, './textures/x.png' resolves next to the root layer."""
    track = CameraTrack(64, 48, look_at(np.array([0.0, 0, 4]), np.zeros(3))[None], np.array([60.0]), 32.0, 24.0)
    stage, layer = new_stage(tmp_path, track)
    stage.SetEditTarget(stage.GetRootLayer())
    mesh = quad(stage, "/Shot/Card", np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]))
    (tmp_path / "textures").mkdir()
    write_rgb8(tmp_path / "textures" / "x.png", np.full((2, 2, 3), 7, np.uint8))
    UsdGeom.Scope.Define(stage, "/Shot/Looks")
    bind_material(mesh.GetPrim(), author_texture_material(stage, "/Shot/Looks/x", "./textures/x.png"))
    path = save(stage, layer)
    shot = read_shot(open_stage(path), range(1), 64, 48)
    assert shot.surface("/Shot/Card").texture.source == str((tmp_path / "textures" / "x.png").resolve())


def test_missing_texture_file_is_bad_input_and_untextured_mesh_is_flat_grey(stage_path):
    stage, layer = _override(stage_path)
    quad(stage, "/Shot/Plain", np.array([[-1.0, -1, -3], [1, -1, -3], [1, 1, -3], [-1, 1, -3]]))
    layer.Save()
    shot = read_shot(open_stage(stage_path), range(1), 160, 120)
    assert shot.surface("/Shot/Plain").texture.pixels.tolist() == [[[FLAT_GREY_SRGB8] * 3]]
    (stage_path.parent / "textures" / "head.png").unlink()
    with pytest.raises(BadInputError, match="head.png"):
        read_shot(open_stage(stage_path), range(1), 160, 120)


def test_oversize_texture_is_refused_before_decoding(stage_path):
    with pytest.raises(BadInputError, match="pixel limit"):
        read_shot(open_stage(stage_path), range(1), 160, 120, max_texture_pixels=64 * 64 - 1)


def test_untyped_parent_of_a_skinned_mesh_is_reported(tmp_path):
    path = make_stage(tmp_path, frames=2)
    layer = Sdf.Layer.FindOrOpen(str(tmp_path / "layers" / "model.usda"))
    layer.GetPrimAtPath(prims.GEOM).ClearInfo("typeName")  # the pitfall: an untyped `def "Geom"`
    layer.Save()
    with pytest.raises(BadInputError, match="typed"):
        read_shot(open_stage(path), range(1), 160, 120)


def test_per_point_weights_are_refused(stage_path):
    stage, layer = _override(stage_path)
    mesh = stage.GetPrimAtPath(prims.part_mesh_path("l_thigh"))
    n = len(UsdGeom.Mesh(mesh).GetPointsAttr().Get())
    binding = UsdSkel.BindingAPI(mesh)
    binding.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray([6] * (n - 1) + [7]))
    layer.Save()
    with pytest.raises(BadInputError, match="rigid parts"):
        read_shot(open_stage(stage_path), range(1), 160, 120)


def test_face_varying_st_and_left_handed_winding(tmp_path):
    track = CameraTrack(64, 48, look_at(np.array([0.0, 0, 4]), np.zeros(3))[None], np.array([60.0]), 32.0, 24.0)
    stage, layer = new_stage(tmp_path, track)
    corners = np.array([[-1.0, -1, 0], [-1, 1, 0], [1, 1, 0], [1, -1, 0]])  # clockwise from +Z
    mesh = quad(stage, "/Shot/Card", corners, orientation="leftHanded")
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
    pv.Set(Vt.Vec2fArray([Gf.Vec2f(0, 0), Gf.Vec2f(0, 1), Gf.Vec2f(1, 1), Gf.Vec2f(1, 0)]))
    shot = read_shot(open_stage(save(stage, layer)), range(1), 64, 48)
    s = shot.surface("/Shot/Card")
    p = s.points[s.triangles]
    assert (np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2] > 0).all()  # front towards +Z after the flip
    # Each corner keeps its own st: st == (x + 1) / 2, (y + 1) / 2 at every triangle corner.
    np.testing.assert_allclose(s.st, (p[:, :, :2] + 1) / 2, atol=1e-6)


def test_animated_points_are_refused(tmp_path):
    track = CameraTrack(64, 48, look_at(np.array([0.0, 0, 4]), np.zeros(3))[None], np.array([60.0]), 32.0, 24.0)
    stage, layer = new_stage(tmp_path, track)
    mesh = quad(stage, "/Shot/Card", np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]))
    mesh.GetPointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0)] * 4), Usd.TimeCode(0))
    mesh.GetPointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(1, 0, 0)] * 4), Usd.TimeCode(1))
    with pytest.raises(BadInputError, match="animated"):
        read_shot(open_stage(save(stage, layer)), range(1), 64, 48)


def test_a_mesh_with_its_own_joint_order_maps_to_the_skeleton(stage_path):
    stage, layer = _override(stage_path)
    prim = stage.GetPrimAtPath(prims.part_mesh_path("l_shank"))
    n = len(UsdGeom.Mesh(prim).GetPointsAttr().Get())
    binding = UsdSkel.BindingAPI(prim)
    binding.CreateJointsAttr().Set(Vt.TokenArray(["torso", "torso/l_thigh/l_shank"]))
    binding.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray([1] * n))
    layer.Save()
    stage = open_stage(stage_path)
    surface = read_shot(stage, range(4), 160, 120).surface(prims.part_mesh_path("l_shank"))
    assert surface.joint == "l_shank"
    for frame in range(4):
        want = _usdskel_world_points(stage, surface.path, frame)
        np.testing.assert_allclose(surface.world_points(frame), want, atol=2e-6)
