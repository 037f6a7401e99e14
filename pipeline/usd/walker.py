"""`/Shot/Walker`: the UsdSkel walker (DESIGN §4).

- `/Shot/Walker` SkelRoot (kind component) carrying WalkcapGaitAPI;
- `/Shot/Walker/Skel` Skeleton with the contract's 12 joints, `jointNames`, rest and bind
  transforms (the same pose: bind = rest concatenated down the chain), SkelBindingAPI, and
  `skel:animationSource` → `/Shot/Walker/Skel/Anim`;
- `/Shot/Walker/Skel/Anim` SkelAnimation with `translations`, `rotations` and `scales` at every
  frame (a missing `scales` silently freezes the skeleton in usdview and Blender);
- `/Shot/Walker/Geom` Scope (typed: an untyped parent hides the meshes from UsdSkel) with one
  rigid Mesh per part, points in skeleton space at the bind pose, bound with `vertex`
  interpolation (one joint index per point, weight 1) and an identity geomBindTransform;
- `/Shot/Walker/Looks` Scope with a textured material per part.

The model (skeleton, meshes) and the animation go to different layers: authoring functions
write into whatever the stage's edit target is.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Kind, Sdf, Usd, UsdGeom, UsdSkel, Vt

from pipeline.usd import prims
from pipeline.usd.materials import author_texture_material, bind_material
from schemas.body import JOINT_NAMES, JOINT_PATHS, Body, scaled_part_spec
from schemas.geometry import PartMesh, part_mesh, transform_points
from schemas.kinematics import local_to_world_matrices, quat_to_matrix, rest_pose
from schemas.motion import Motion


def _gf_matrix(m: np.ndarray) -> Gf.Matrix4d:
    return Gf.Matrix4d(np.asarray(m, dtype=np.float64).T.tolist())


def _local_matrices(rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
    m = np.zeros(rotations.shape[:-1] + (4, 4))
    m[..., :3, :3] = quat_to_matrix(rotations)
    m[..., :3, 3] = translations
    m[..., 3, 3] = 1.0
    return m


def bind_matrices(body: Body) -> np.ndarray:
    """(12, 4, 4) skeleton-space joint matrices of the rest (= bind) pose."""
    r, t = rest_pose(body)
    return local_to_world_matrices(r, t)


def part_meshes(body: Body) -> list[PartMesh]:
    """Every part's mesh in its joint's local frame, in joint order."""
    return [part_mesh(body.part(j)) for j in range(len(JOINT_NAMES))]


def author_walker_model(stage: Usd.Stage, body: Body) -> UsdSkel.Skeleton:
    """Define the SkelRoot, Skeleton (topology, rest and bind pose) and the 12 part meshes."""
    root = UsdSkel.Root.Define(stage, prims.WALKER)
    Usd.ModelAPI(root.GetPrim()).SetKind(Kind.Tokens.component)
    skel = UsdSkel.Skeleton.Define(stage, prims.SKELETON)
    UsdSkel.BindingAPI.Apply(skel.GetPrim())
    skel.CreateJointsAttr(Vt.TokenArray(list(JOINT_PATHS)))
    skel.CreateJointNamesAttr(Vt.TokenArray(list(JOINT_NAMES)))
    rest_r, rest_t = rest_pose(body)
    rest_local = _local_matrices(rest_r, rest_t)
    bind = bind_matrices(body)
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([_gf_matrix(m) for m in rest_local]))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([_gf_matrix(m) for m in bind]))

    UsdGeom.Scope.Define(stage, prims.GEOM)
    for j, (name, mesh) in enumerate(zip(JOINT_NAMES, part_meshes(body))):
        pts = transform_points(bind[j], mesh.points)
        um = UsdGeom.Mesh.Define(stage, prims.part_mesh_path(name))
        um.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
        um.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(mesh.triangles)))
        um.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.triangles.reshape(-1).astype(np.int32)))
        um.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        um.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
        um.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, pts.min(0))), Gf.Vec3f(*map(float, pts.max(0)))]))
        st = UsdGeom.PrimvarsAPI(um).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
        st.Set(Vt.Vec2fArray.FromNumpy(mesh.uv.astype(np.float32)))
        binding = UsdSkel.BindingAPI.Apply(um.GetPrim())
        binding.CreateSkeletonRel().SetTargets([Sdf.Path(prims.SKELETON)])
        n = len(pts)
        binding.CreateJointIndicesPrimvar(False, 1).Set(Vt.IntArray([j] * n))
        binding.CreateJointWeightsPrimvar(False, 1).Set(Vt.FloatArray([1.0] * n))
        binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    return skel


def author_part_materials(stage: Usd.Stage, textures: dict[str, str], colour_space: str = "sRGB") -> None:
    """Bind a textured material to each part named in `textures` (part → anchored asset path)."""
    unknown = sorted(set(textures) - set(JOINT_NAMES))
    if unknown:
        raise ValueError(f"unknown parts {unknown}; valid: {', '.join(JOINT_NAMES)}")
    UsdGeom.Scope.Define(stage, prims.WALKER_LOOKS)
    for name, asset in textures.items():
        mat = author_texture_material(stage, prims.part_material_path(name), asset, colour_space)
        bind_material(stage.OverridePrim(prims.part_mesh_path(name)), mat)


def scaled_part_meshes(body: Body, scales: np.ndarray) -> list[PartMesh]:
    """Every part's mesh (joint-local, joint order) at the width scales (12,) (recognize and
    track measure the walker's own widths and author their parts widened)."""
    return [part_mesh(scaled_part_spec(body.part(j), float(scales[j]))) for j in range(len(JOINT_NAMES))]


def walker_points_world(body: Body, motion: Motion, meshes: list[PartMesh] | None = None) -> np.ndarray:
    """(T, P, 3) world positions of every part's mesh points (all parts concatenated); `meshes`
    default to the body model's own (`part_meshes(body)`)."""
    world = local_to_world_matrices(motion.rotations, motion.translations)  # (T, 12, 4, 4)
    out = []
    for j, mesh in enumerate(meshes if meshes is not None else part_meshes(body)):
        # points @ Rᵀ per frame as a batched matmul: several times faster than einsum.
        out.append(mesh.points @ np.swapaxes(world[:, j, :3, :3], 1, 2) + world[:, j, None, :3, 3])
    return np.concatenate(out, axis=1)


_EXTENT_CHUNK = 64


def author_walker_animation(stage: Usd.Stage, motion: Motion, body: Body, start_frame: int = 0,
                            width_scales: np.ndarray | None = None) -> UsdSkel.Animation:
    """Define the SkelAnimation (T, R and S at every frame), bind it, and author the SkelRoot extent.

    With `width_scales` (12,) other than all ones, the part meshes are overridden at those
    widths too (`author_part_widths`) and the extent is that of the widened parts (computed
    once: it is every vertex at every frame, the costly part of this).
    """
    anim = UsdSkel.Animation.Define(stage, prims.ANIMATION)
    anim.CreateJointsAttr(Vt.TokenArray(list(JOINT_PATHS)))
    tr_attr = anim.CreateTranslationsAttr()
    rot_attr = anim.CreateRotationsAttr()
    sc_attr = anim.CreateScalesAttr()
    ones = Vt.Vec3hArray([Gf.Vec3h(1.0, 1.0, 1.0)] * len(JOINT_PATHS))
    rot = motion.rotations.astype(np.float64)
    tr = motion.translations.astype(np.float32)
    for k in range(motion.frame_count):
        t = Usd.TimeCode(start_frame + k)
        tr_attr.Set(Vt.Vec3fArray.FromNumpy(tr[k]), t)
        rot_attr.Set(Vt.QuatfArray([Gf.Quatf(float(q[0]), float(q[1]), float(q[2]), float(q[3])) for q in rot[k]]), t)
        sc_attr.Set(ones, t)
    skel_prim = stage.OverridePrim(prims.SKELETON)
    UsdSkel.BindingAPI.Apply(skel_prim).CreateAnimationSourceRel().SetTargets([Sdf.Path(prims.ANIMATION)])
    widened = width_scales is not None and bool(np.any(np.asarray(width_scales) != 1.0))
    meshes = scaled_part_meshes(body, width_scales) if widened else part_meshes(body)
    _author_walker_extent(stage, body, motion, meshes, start_frame)
    if widened:
        _author_part_meshes(stage, body, meshes)
    return anim


def _author_walker_extent(stage: Usd.Stage, body: Body, motion: Motion, meshes: list[PartMesh],
                          start_frame: int) -> None:
    """The SkelRoot's time-sampled extent: the box of every part's vertices at every frame."""
    extent = UsdGeom.Boundable(stage.OverridePrim(prims.WALKER)).CreateExtentAttr()
    # Every part's vertices at every frame would be ~130 kB a frame: take them a chunk of frames
    # at a time, so authoring memory does not grow with the shot's length.
    for a in range(0, motion.frame_count, _EXTENT_CHUNK):
        b = min(a + _EXTENT_CHUNK, motion.frame_count)
        pts = walker_points_world(body, Motion(motion.fps, motion.rotations[a:b], motion.translations[a:b]), meshes)
        lo, hi = pts.min(axis=1), pts.max(axis=1)
        for k in range(a, b):
            extent.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo[k - a])), Gf.Vec3f(*map(float, hi[k - a]))]),
                       Usd.TimeCode(start_frame + k))


def _author_part_meshes(stage: Usd.Stage, body: Body, meshes: list[PartMesh]) -> None:
    """Override each part mesh's points and extent with `meshes` (joint-local, joint order)."""
    bind = bind_matrices(body)
    for j, (name, mesh) in enumerate(zip(JOINT_NAMES, meshes)):
        pts = transform_points(bind[j], mesh.points).astype(np.float32)
        um = UsdGeom.Mesh(stage.OverridePrim(prims.part_mesh_path(name)))
        um.CreatePointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts))
        um.CreateExtentAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, pts.min(0))), Gf.Vec3f(*map(float, pts.max(0)))]))


def author_part_widths(stage: Usd.Stage, body: Body, motion: Motion, scales: np.ndarray, start_frame: int = 0) -> None:
    """Override the part meshes' points and extents, and the SkelRoot's extent, at width `scales`.

    `scales` (12,) multiplies each part's in-plane semi-axis `a` (`scaled_part_spec`). The
    points are the bind-pose points in skeleton space, as the model layer authors them; their
    topology and `st` stay the model layer's. (A stage that authors its animation too passes
    the scales to `author_walker_animation` instead: one extent pass, not two.)
    """
    meshes = scaled_part_meshes(body, scales)
    _author_part_meshes(stage, body, meshes)
    _author_walker_extent(stage, body, motion, meshes, start_frame)


def read_motion(stage: Usd.Stage, frames: range, fps: float | None = None) -> Motion:
    """Read the bound SkelAnimation at `frames` as a Motion (joint order checked)."""
    anim = UsdSkel.Animation(stage.GetPrimAtPath(prims.ANIMATION))
    if not anim:
        raise ValueError(f"no SkelAnimation at {prims.ANIMATION}")
    joints = [str(j) for j in anim.GetJointsAttr().Get()]
    if tuple(joints) != JOINT_PATHS:
        raise ValueError("the SkelAnimation's joints are not the contract's 12 joints in order")
    rots, trs = [], []
    for k in frames:
        t = Usd.TimeCode(k)
        q = anim.GetRotationsAttr().Get(t)
        rots.append([[x.GetReal(), *x.GetImaginary()] for x in q])
        trs.append(np.array(anim.GetTranslationsAttr().Get(t), dtype=np.float64))
    return Motion(fps or float(stage.GetTimeCodesPerSecond()), np.asarray(rots, dtype=np.float64), np.stack(trs))


def skeleton_to_world(stage: Usd.Stage, frames: range) -> np.ndarray:
    """(T, 4, 4) column-vector matrices of /Shot/Walker/Skel's local-to-world transform."""
    prim = stage.GetPrimAtPath(prims.SKELETON)
    cache = UsdGeom.XformCache()
    out = []
    for k in frames:
        cache.SetTime(Usd.TimeCode(k))
        out.append(np.array(cache.GetLocalToWorldTransform(prim)).T)
    return np.stack(out)


def root_track_world(stage: Usd.Stage, frames: range, motion: Motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The root joint of `motion` (read from `stage` at `frames`) in world space.

    Returns (skeleton_to_world (T, 4, 4), root position (T, 3), forward (T, 3): the root's local
    +X, the walker's facing direction).
    """
    to_world = skeleton_to_world(stage, frames)
    root = np.einsum("tab,tb->ta", to_world[:, :3, :3], motion.translations[:, 0]) + to_world[:, :3, 3]
    forward = np.einsum("tab,tb->ta", to_world[:, :3, :3], quat_to_matrix(motion.rotations[:, 0])[:, :, 0])
    return to_world, root, forward


def joint_world_positions(stage: Usd.Stage, frames: range) -> np.ndarray:
    """(T, 12, 3) world joint positions at `frames`, evaluated by UsdSkel (not by our FK)."""
    root = UsdSkel.Root(stage.GetPrimAtPath(prims.WALKER))
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimDefaultPredicate)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(prims.SKELETON))
    query = cache.GetSkelQuery(skel)
    out = []
    xf = UsdGeom.XformCache()
    for k in frames:
        xf.SetTime(Usd.TimeCode(k))
        mats = query.ComputeJointWorldTransforms(xf, False)
        out.append([np.array(m).T[:3, 3] for m in mats])
    return np.asarray(out, dtype=np.float64)
