"""Skinning: the rendered walker is where UsdSkel puts it.

For 3 frames (0, 3, 7) of make_stage's walker:
- each part rendered alone has the bounding box of its points skinned by UsdSkel itself
  (`SkinningQuery.ComputeSkinnedPoints` × the skeleton's local-to-world), projected by
  CameraTrack, within 1 px;
- the joints UsdSkel computes (`ComputeJointWorldTransforms`), projected, land where parent
  and child parts meet: on the child's silhouette, and as close to the parent's as the
  skinned geometry itself comes;
- the whole walker rendered through `render_frames` (the per-frame `mi.traverse` updates),
  with a distinct flat colour per part and the background hidden by an override layer: every
  solid patch of a part's colour lies inside that part's own silhouette.
"""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from pipeline.colourspace import linear_to_srgb8
from pipeline.images import write_rgb8
from pipeline.usd import prims
from pipeline.usd.stage import open_stage, set_layer_metadata
from pipeline.usd.walker import author_part_materials, joint_world_positions
from renders import variants
from renders.render import render_frames
from renders.scene import load_scene, scene_dict
from renders.shot_reader import ShotData, read_shot
from schemas.body import JOINT_NAMES, PARENTS
from tests.support.stages import make_stage
from tests.test_render_helpers import mask_bbox

WIDTH, HEIGHT = 320, 240
FRAMES = (0, 3, 7)
PALETTE = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0), (255, 0, 255), (0, 255, 255),
           (255, 128, 0), (128, 0, 255), (0, 128, 255), (128, 255, 0), (255, 0, 128), (0, 255, 128)]


@pytest.fixture(scope="module")
def walker(tmp_path_factory):
    directory = tmp_path_factory.mktemp("walker")
    path = make_stage(directory, frames=8, width=WIDTH, height=HEIGHT)
    return path


def _usdskel_points(stage: Usd.Stage, frame: int) -> dict[str, np.ndarray]:
    """Part name → (N, 3) world points skinned by UsdSkel (independent of renders/)."""
    root = UsdSkel.Root(stage.GetPrimAtPath(prims.WALKER))
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimDefaultPredicate)
    out = {}
    t = Usd.TimeCode(frame)
    for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
        skel = binding.GetSkeleton()
        xforms = cache.GetSkelQuery(skel).ComputeSkinningTransforms(t)
        to_world = np.array(UsdGeom.XformCache(t).GetLocalToWorldTransform(skel.GetPrim()))
        for query in binding.GetSkinningTargets():
            pts = Vt.Vec3fArray(UsdGeom.Mesh(query.GetPrim()).GetPointsAttr().Get(t))
            assert query.ComputeSkinnedPoints(xforms, pts, t)
            p = np.c_[np.array(pts, dtype=np.float64), np.ones(len(pts))] @ to_world
            out[query.GetPrim().GetName()] = p[:, :3]
    return out


@pytest.fixture(scope="module")
def solo(walker):
    """(frame, part) → (lit mask of the part rendered alone, its UsdSkel points in pixels)."""
    stage = open_stage(walker)
    frames = range(0, max(FRAMES) + 1)
    shot = read_shot(stage, frames, WIDTH, HEIGHT)
    mi = variants.activate("scalar_rgb")
    out = {}
    for frame in FRAMES:
        skinned = _usdskel_points(stage, frame)
        for part in (s for s in shot.surfaces if s.joint is not None):
            name = part.path.rsplit("/", 1)[-1]
            one = ShotData(shot.stage_path, frames, shot.camera, (part,))
            image = np.asarray(mi.render(load_scene(scene_dict(one, frame)), spp=4, seed=frame))
            px, _ = shot.camera.project(skinned[name], frame)
            out[frame, name] = (image.max(axis=2) > 0, px)
    return out


def test_each_part_silhouette_matches_usdskel_skinned_points_within_1px(solo):
    worst = 0.0
    for (frame, name), (mask, px) in solo.items():
        box = mask_bbox(mask)
        assert box is not None, f"{name} not rendered at frame {frame}"
        expected = np.array([px[:, 0].min(), px[:, 1].min(), px[:, 0].max(), px[:, 1].max()])
        # The lit pixels' outer edges bracket the projected extremes: within one pixel.
        err = np.abs(np.array(box, dtype=float) - expected)
        worst = max(worst, float(err.max()))
        assert err.max() <= 1.0, f"{name} frame {frame}: bbox {box} vs projected {expected.round(2)}"
    assert len(solo) == 12 * len(FRAMES)


def _distance_to_mask(mask: np.ndarray, point: np.ndarray) -> float:
    ys, xs = np.nonzero(mask)
    return float(np.min(np.hypot(xs + 0.5 - point[0], ys + 0.5 - point[1])))


def test_usdskel_joints_land_where_parent_and_child_parts_meet(walker, solo):
    stage = open_stage(walker)
    shot = read_shot(stage, range(0, max(FRAMES) + 1), WIDTH, HEIGHT)
    joints = joint_world_positions(stage, range(0, max(FRAMES) + 1))
    for frame in FRAMES:
        for j, name in enumerate(JOINT_NAMES):
            parent = PARENTS[j]
            if parent < 0:
                continue
            (jp,), _ = shot.camera.project(joints[frame, j][None], frame)
            child_mask, _ = solo[frame, name]
            assert _distance_to_mask(child_mask, jp) <= 1.0, f"{name} joint off its own part at frame {frame}"
            # The parent's surface may stop short of the joint (the model has no neck, say): the
            # render must come as close to the joint as the skinned parent mesh does.
            parent_name = JOINT_NAMES[parent]
            parent_mask, parent_px = solo[frame, parent_name]
            geometric_gap = float(np.min(np.linalg.norm(parent_px - jp, axis=1)))
            assert _distance_to_mask(parent_mask, jp) <= geometric_gap + 1.0, (
                f"{name}: joint {jp.round(1)} is {_distance_to_mask(parent_mask, jp):.1f} px from {parent_name}, "
                f"whose skinned points come within {geometric_gap:.1f} px")


def _id_override(walker_path) -> None:
    """A strongest sublayer that gives every part a flat colour and hides the background."""
    root = Sdf.Layer.FindOrOpen(str(walker_path))
    directory = walker_path.parent
    layer_path = directory / "layers" / "ids.usda"
    layer = Sdf.Layer.CreateNew(str(layer_path))
    set_layer_metadata(layer, root.timeCodesPerSecond)
    layer.Save()
    root.subLayerPaths.insert(0, "./layers/ids.usda")
    root.Save()
    stage = Usd.Stage.Open(str(walker_path))
    stage.SetEditTarget(layer)
    for name, colour in zip(JOINT_NAMES, PALETTE):
        write_rgb8(directory / "textures" / f"id_{name}.png", np.full((1, 1, 3), colour, np.uint8))
    author_part_materials(stage, {n: f"../textures/id_{n}.png" for n in JOINT_NAMES})
    UsdGeom.Imageable(stage.GetPrimAtPath(prims.BACKGROUND)).CreateVisibilityAttr().Set(UsdGeom.Tokens.invisible)
    layer.Save()


@pytest.mark.parametrize("variant", ["scalar_rgb", "llvm_ad_rgb"])
def test_full_render_with_per_frame_updates_draws_each_part_inside_its_silhouette(tmp_path, solo, variant):
    if variant not in variants.working_variants():
        pytest.skip(f"{variant} does not work here")
    path = make_stage(tmp_path, frames=8, width=WIDTH, height=HEIGHT)
    _id_override(path)
    images = {}
    for frame, image in render_frames(path, frames=range(0, max(FRAMES) + 1), spp=4, variant=variant):
        if frame in FRAMES:
            images[frame] = image
    for frame in FRAMES:
        codes = linear_to_srgb8(images[frame]).astype(int)
        assert codes.sum(axis=2)[0].max() == 0  # background hidden: the top row is empty
        for name, colour in zip(JOINT_NAMES, PALETTE):
            match = (np.abs(codes - colour) <= 1).all(axis=2)
            # Solid: the pixel and its 4 neighbours are this colour (no edge blends).
            solid = match.copy()
            solid[1:-1, 1:-1] &= match[:-2, 1:-1] & match[2:, 1:-1] & match[1:-1, :-2] & match[1:-1, 2:]
            solid[[0, -1], :] = False
            solid[:, [0, -1]] = False
            own, _ = solo[frame, name]
            stray = solid & ~own
            assert not stray.any(), f"{name} colour outside its silhouette at frame {frame}: {np.argwhere(stray)[:3]}"
        visible_parts = sum(bool(((np.abs(codes - c) <= 1).all(axis=2)).any()) for c in PALETTE)
        assert visible_parts >= 9, f"frame {frame}: only {visible_parts} parts visible"
