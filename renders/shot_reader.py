"""The composed stage → plain numpy data for rendering (pxr only; no mitsuba here).

What is read, for a range of frames (time code k = frame k, DESIGN §4):
- the camera `/Shot/Camera` per frame, as a `CameraTrack` at the render size
  (`pipeline.usd.camera.read_camera`);
- every renderable Mesh of the stage (default or render purpose, visible): the background
  plane, the walker's parts, and whatever else an override layer added. Each becomes a
  `Surface`: points in the mesh's own space, triangles (polygons fanned, winding made
  counter-clockwise seen from the front whatever the mesh's `orientation`), per-corner `st`
  (vertex, varying, faceVarying, uniform or constant primvars all become one value per
  triangle corner, in USD's convention: origin bottom-left, v up), its colour texture, and one
  local-to-world matrix per frame.
- For meshes skinned by UsdSkel the per-frame matrix is evaluated by UsdSkel itself
  (`UsdSkel.Cache` → `ComputeSkelBindings` → the skeleton's skinning transforms): walker parts
  are rigidly bound (one joint per mesh, `vertex` interpolation, weight 1), so a part's points
  move by one matrix, geomBindTransform · skinning transform[joint] · skeleton local-to-world.
  Skinning with per-point weights is refused (BadInputError): rendering it would need points
  per frame, which walkcap's contract never authors.
- Other meshes move with their transform hierarchy (`UsdGeom.XformCache`). Visibility is
  read per frame (`Surface.visible`); a mesh invisible on every frame is left out.

Textures are bound UsdPreviewSurface `diffuseColor` ← UsdUVTexture `file` inputs
(`pipeline.usd.materials.texture_of`), with the UsdUVTexture's `scale` and `bias` per frame,
times the light on the walker (`walkcap:walker:lightGain` on /Shot/Walker, per frame) for the
meshes below it. Each asset path is resolved by
`pipeline.usd.assets.resolve_asset`, anchored at the directory of the layer that authored it
and confined to the run directory (the root layer's directory), then read through
`pipeline.images` (header-checked size caps). A mesh without a texture gets flat grey.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from pipeline import images
from pipeline.camera_model import CameraTrack
from pipeline.errors import BadInputError
from pipeline.usd.assets import resolve_asset
from pipeline.usd.camera import read_camera
from pipeline.usd.materials import texture_of, texture_scale_bias_of

MAX_MESH_POINTS = 5_000_000
"""Largest point or face-vertex count accepted per mesh (untrusted input: refuse before allocating)."""

MAX_COORDINATE_M = 1e6
"""Largest translation (metres) a rendered mesh may have: 1000 km is beyond any shot; float32
rendering loses the mesh long before 1e30."""

FLAT_GREY_SRGB8 = 128
"""Code value of the flat grey given to a mesh with no texture (sRGB-encoded, ≈ 21.6 % linear)."""


@dataclass(frozen=True)
class Texture:
    """A surface's colour.

    Attributes:
        pixels: (H, W, 3) image, row 0 at the top of the image file. uint8 code values
            when `srgb` (8-bit sRGB-encoded: Mitsuba linearises them) or when 8-bit and linear;
            float32 linear values for EXR.
        srgb: True when `pixels` are sRGB-encoded code values, False when they are linear.
        source: the file it came from, or a description.
    """

    pixels: np.ndarray
    srgb: bool
    source: str


def flat_texture(rgb8: tuple[int, int, int] = (FLAT_GREY_SRGB8,) * 3, source: str = "flat colour") -> Texture:
    """A 1×1 sRGB texture of one code value per channel."""
    return Texture(np.array(rgb8, dtype=np.uint8).reshape(1, 1, 3), True, source)


@dataclass(frozen=True)
class Surface:
    """One mesh to render.

    Attributes:
        path: the USD prim path (or any unique name).
        points: (N, 3) float64 points in the mesh's own space, metres (for skinned parts: the
            bind-pose points in skeleton space, as authored).
        triangles: (F, 3) int32 point indices, counter-clockwise seen from the front (the
            outward side of a closed part).
        st: (F, 3, 2) float32 texture coordinates per triangle corner, USD convention (v up).
        texture: its colour.
        to_world: (T, 4, 4) float64 local-to-world matrices, one per frame read, column
            vectors (the transpose of USD's Gf matrices).
        double_sided: the mesh's `doubleSided` attribute.
        joint: the skeleton joint that moves a rigidly skinned mesh, or None.
        visible: (T,) bool, whether the mesh is visible at each frame read (None: always).
        colour_scale_bias: ((T, 3) scale, (T, 3) bias) float32 applied to the texture's linear
            values at each frame read (its UsdUVTexture's `inputs:scale` and `inputs:bias`:
            value · scale + bias, times the light on the walker for her parts), or None for
            the identity.
    """

    path: str
    points: np.ndarray
    triangles: np.ndarray
    st: np.ndarray
    texture: Texture
    to_world: np.ndarray
    double_sided: bool = False
    joint: str | None = None
    visible: np.ndarray | None = None
    colour_scale_bias: tuple[np.ndarray, np.ndarray] | None = None

    def world_points(self, index: int) -> np.ndarray:
        """(N, 3) float64 world positions of the points at frame number `index` of the read range."""
        m = self.to_world[index]
        return self.points @ m[:3, :3].T + m[:3, 3]

    @property
    def animated(self) -> bool:
        """True if the mesh moves, appears or disappears during the frames read."""
        moves = len(self.to_world) > 1 and not np.all(self.to_world == self.to_world[:1])
        blinks = self.visible is not None and not np.all(self.visible == self.visible[0])
        return bool(moves or blinks)

    def visible_at(self, index: int) -> bool:
        return True if self.visible is None else bool(self.visible[index])


@dataclass(frozen=True)
class ShotData:
    """Everything the renderer needs from a stage, for `frames`.

    Attributes:
        stage_path: the root layer's file.
        frames: the time codes read (frame k = time code k).
        camera: the camera at those frames, at the render size (`camera.width` × `camera.height`).
        surfaces: every mesh to render, in stage traversal order.
    """

    stage_path: str
    frames: range
    camera: CameraTrack
    surfaces: tuple[Surface, ...] = field(default_factory=tuple)

    def surface(self, path: str) -> Surface:
        for s in self.surfaces:
            if s.path == path:
                return s
        raise KeyError(f"no surface {path!r}; surfaces: {', '.join(s.path for s in self.surfaces)}")


# -- geometry -------------------------------------------------------------------------------


def _np_matrix(gf) -> np.ndarray:
    """Gf.Matrix4d (row vectors) → numpy (4, 4) acting on column vectors."""
    return np.array(gf, dtype=np.float64).T


def _topology(mesh: UsdGeom.Mesh, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(points (N, 3), triangles (F, 3), corners (F, 3) face-vertex indices, face of each triangle (F,))."""
    pts_attr = mesh.GetPointsAttr()
    if pts_attr.ValueMightBeTimeVarying():
        raise BadInputError(
            f"{where}: points are animated; walkcap renders rigid meshes moved by transforms or UsdSkel "
            "(bake the deformation into joint or xform animation)"
        )
    raw_pts = pts_attr.Get(Usd.TimeCode.EarliestTime())
    counts = mesh.GetFaceVertexCountsAttr().Get(Usd.TimeCode.EarliestTime())
    indices = mesh.GetFaceVertexIndicesAttr().Get(Usd.TimeCode.EarliestTime())
    if raw_pts is None or counts is None or indices is None:
        raise BadInputError(
            f"{where}: the mesh has no points or faces; author points, faceVertexCounts and faceVertexIndices"
        )
    if len(raw_pts) > MAX_MESH_POINTS or len(indices) > MAX_MESH_POINTS:
        raise BadInputError(f"{where}: more than {MAX_MESH_POINTS} points or face vertices; decimate the mesh")
    try:  # a hand-edited or damaged stage can hold values of another type (a string, a float array)
        points = np.asarray(raw_pts, dtype=np.float64).reshape(-1, 3)
        counts = np.asarray(counts, dtype=np.int64).reshape(-1)
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
    except (TypeError, ValueError):
        raise BadInputError(
            f"{where}: points, faceVertexCounts or faceVertexIndices is not an array of the right type "
            "(point3f[], int[], int[])"
        ) from None
    if counts.size == 0 or (counts < 3).any() or counts.sum() != indices.size:
        raise BadInputError(f"{where}: faceVertexCounts and faceVertexIndices do not describe polygons of ≥ 3 points")
    if indices.size and (indices.min() < 0 or indices.max() >= len(points)):
        raise BadInputError(f"{where}: a face index is outside the {len(points)} points")
    if not np.isfinite(points).all():
        raise BadInputError(f"{where}: points contain NaN or infinity")
    # Fan each polygon (exact for the convex quads and triangles walkcap writes).
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n_tri = counts - 2
    face_of_tri = np.repeat(np.arange(counts.size), n_tri)
    first = np.repeat(starts, n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    corners = np.stack([first, first + k + 1, first + k + 2], axis=1)
    if mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
        corners = corners[:, [0, 2, 1]]  # clockwise in USD terms: flip so the front stays the front
    triangles = indices[corners]
    return points, triangles.astype(np.int32), corners, face_of_tri


def _corner_st(
    mesh: UsdGeom.Mesh, n_points: int, triangles, corners, face_of_tri, n_faces: int, where: str
) -> np.ndarray:
    """(F, 3, 2) float32 st per triangle corner (zeros when the mesh has no `st`)."""
    pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    if not pv or not pv.HasValue():
        return np.zeros(triangles.shape + (2,), np.float32)
    values = pv.ComputeFlattened(Usd.TimeCode.EarliestTime())
    if values is None:
        return np.zeros(triangles.shape + (2,), np.float32)
    st = np.asarray(values, dtype=np.float32).reshape(-1, 2)
    interp = pv.GetInterpolation()
    expected = {
        UsdGeom.Tokens.vertex: n_points,
        UsdGeom.Tokens.varying: n_points,
        UsdGeom.Tokens.faceVarying: int(corners.max()) + 1 if corners.size else 0,
        UsdGeom.Tokens.uniform: n_faces,
        UsdGeom.Tokens.constant: 1,
    }.get(interp)
    if expected is None:
        raise BadInputError(f"{where}: primvars:st has unknown interpolation {interp!r}")
    if len(st) < expected:
        raise BadInputError(f"{where}: primvars:st has {len(st)} values; {interp} interpolation needs {expected}")
    if interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        out = st[triangles]
    elif interp == UsdGeom.Tokens.faceVarying:
        out = st[corners]
    elif interp == UsdGeom.Tokens.uniform:
        out = np.repeat(st[face_of_tri][:, None, :], 3, axis=1)
    else:
        out = np.broadcast_to(st[0], triangles.shape + (2,)).copy()
    if not np.isfinite(out).all():
        raise BadInputError(f"{where}: primvars:st contains NaN or infinity")
    return np.ascontiguousarray(out, dtype=np.float32)


# -- textures -------------------------------------------------------------------------------


class _TextureReader:
    """Reads each texture file once, confined to the run directory."""

    def __init__(self, run_dir: Path, max_pixels: int):
        self.run_dir = run_dir
        self.max_pixels = max_pixels
        self._cache: dict[tuple[Path, bool], Texture] = {}

    def for_prim(self, prim: Usd.Prim) -> Texture:
        found = texture_of(prim)
        if found is None:
            return flat_texture(source=f"flat grey ({prim.GetPath()} has no bound texture)")
        asset, colour_space, layer = found
        if asset is not None and not isinstance(asset, Sdf.AssetPath):
            raise BadInputError(f"{prim.GetPath()}: its texture's inputs:file is a {type(asset).__name__}, not an "
                                "asset path; author it as `asset inputs:file = @./textures/x.png@`")
        authored = asset.path if asset is not None else ""
        if not authored:
            return flat_texture(source=f"flat grey ({prim.GetPath()} has an empty texture path)")
        anchor = Path(layer.realPath).parent if layer is not None and layer.realPath else self.run_dir
        path = resolve_asset(authored, anchor, self.run_dir)
        srgb = colour_space != "raw"
        key = (path, srgb)
        if key not in self._cache:
            self._cache[key] = self._read(path, srgb, prim)
        return self._cache[key]

    def _read(self, path: Path, srgb: bool, prim: Usd.Prim) -> Texture:
        suffix = path.suffix.lower()
        if suffix in images.COLOUR_FORMATS:
            return Texture(images.read_rgb8(path, self.max_pixels), srgb, str(path))
        if suffix in images.LINEAR_FORMATS:
            data = images.read_linear(path, self.max_pixels)
            if data.shape[2] < 3:
                data = np.repeat(data[:, :, :1], 3, axis=2)
            data = np.ascontiguousarray(data[:, :, :3], dtype=np.float32)
            if not np.isfinite(data).all():
                raise BadInputError(f"{path}: texture contains NaN or infinity; re-export it")
            return Texture(data, False, str(path))
        raise BadInputError(
            f"{path}: texture format {suffix or '(none)'} of {prim.GetPath()} is not supported; "
            f"use {', '.join(images.COLOUR_FORMATS + images.LINEAR_FORMATS)}"
        )


# -- transforms -----------------------------------------------------------------------------


LIGHT_GAIN = "walkcap:walker:lightGain"
"""The per-frame light on the walker (WalkcapGaitAPI on /Shot/Walker): a gain on the textures of
every mesh below it."""


def _light_gain(prim: Usd.Prim, frames: range, cache: dict[str, np.ndarray | None]) -> np.ndarray | None:
    """(T, 3) the authored LIGHT_GAIN of the nearest ancestor of `prim` that has one, or None."""
    parent = prim.GetParent()
    if not parent or parent.IsPseudoRoot():
        return None
    key = str(parent.GetPath())
    if key not in cache:
        attr = parent.GetAttribute(LIGHT_GAIN)
        if attr and attr.HasAuthoredValue():
            gain = np.ones((len(frames), 3))
            for i, k in enumerate(frames):
                v = attr.Get(Usd.TimeCode(k))
                if v is not None:
                    gain[i] = np.asarray(v, dtype=np.float64)[:3]
            cache[key] = gain
        else:
            cache[key] = _light_gain(parent, frames, cache)
    return cache[key]


def _colour_scale_bias(prim: Usd.Prim, frames: range,
                       lights: dict[str, np.ndarray | None]) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-frame (scale, bias) of a mesh's texture values: its UsdUVTexture's own, times the
    light on the walker above it; None for the identity."""
    own = texture_scale_bias_of(prim, frames)
    gain = _light_gain(prim, frames, lights)
    if gain is None:
        return own
    scale, bias = own if own is not None else (np.ones((len(frames), 3)), np.zeros((len(frames), 3)))
    return scale * gain, bias * gain


def _renderable(prim: Usd.Prim) -> bool:
    purpose = UsdGeom.Imageable(prim).ComputePurpose()
    return purpose in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render)


def _visibility_mask(prim: Usd.Prim, frames: range) -> np.ndarray:
    img = UsdGeom.Imageable(prim)
    return np.array([img.ComputeVisibility(Usd.TimeCode(k)) != UsdGeom.Tokens.invisible for k in frames], bool)


def _rigid_joint(query: UsdSkel.SkinningQuery, n_joints: int, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(joint indices (J,), weights (J,)) shared by every point of a rigidly skinned mesh."""
    influences = query.ComputeJointInfluences(Usd.TimeCode.EarliestTime())
    if not influences:
        raise BadInputError(
            f"{where}: UsdSkel found no joint influences; author skel:jointIndices and skel:jointWeights"
        )
    idx, wts = influences
    es = max(int(query.GetNumInfluencesPerComponent()), 1)
    idx = np.asarray(idx, dtype=np.int64).reshape(-1, es)
    wts = np.asarray(wts, dtype=np.float64).reshape(-1, es)
    if idx.shape != wts.shape or len(idx) == 0:
        raise BadInputError(f"{where}: skel:jointIndices and skel:jointWeights do not match")
    if not (np.all(idx == idx[:1]) and np.all(wts == wts[:1])):
        raise BadInputError(
            f"{where}: skinned with per-point joint weights; walkcap renders rigid parts "
            "(one joint per mesh, weight 1, vertex or constant interpolation)"
        )
    joints, weights = idx[0], wts[0]
    if (joints < 0).any() or (joints >= n_joints).any():
        raise BadInputError(f"{where}: a joint index is outside the skeleton's {n_joints} joints")
    if len(joints) > 1 and np.count_nonzero(weights) > 1 and query.GetSkinningMethod() != UsdSkel.Tokens.classicLinear:
        raise BadInputError(
            f"{where}: blended {query.GetSkinningMethod()} skinning is not supported; use one joint per mesh"
        )
    return joints, weights


def _skinned_surfaces(stage: Usd.Stage, frames: range) -> dict[str, tuple[np.ndarray, str]]:
    """Mesh path → ((T, 4, 4) local-to-world matrices, joint name) for every skinned mesh."""
    out: dict[str, tuple[np.ndarray, str]] = {}
    cache = UsdSkel.Cache()
    for prim in stage.Traverse():
        if not prim.IsA(UsdSkel.Root):
            continue
        root = UsdSkel.Root(prim)
        cache.Populate(root, Usd.PrimDefaultPredicate)
        for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
            skel = binding.GetSkeleton()
            skel_query = cache.GetSkelQuery(skel)
            if not skel_query:
                raise BadInputError(
                    f"{skel.GetPath()}: UsdSkel cannot evaluate this skeleton (check joints and rest/bind transforms)"
                )
            joint_order = [str(j) for j in skel_query.GetJointOrder()]
            targets = list(binding.GetSkinningTargets())
            # Skinning transforms in the skeleton's joint order, then each mesh's matrix per frame.
            skin = []
            xf_cache = UsdGeom.XformCache()
            for k in frames:
                t = Usd.TimeCode(k)
                xf_cache.SetTime(t)
                xforms = skel_query.ComputeSkinningTransforms(t)
                if xforms is None or len(xforms) != len(joint_order):
                    raise BadInputError(f"{skel.GetPath()}: UsdSkel returned no skinning transforms at frame {k}")
                skel_to_world = np.array(xf_cache.GetLocalToWorldTransform(skel.GetPrim()), dtype=np.float64)
                skin.append((xforms, skel_to_world))
            for query in targets:
                mesh_prim = query.GetPrim()
                where = str(mesh_prim.GetPath())
                # A mesh may author its own joint order (skel:joints): map its indices to the skeleton's.
                mesh_order = query.GetJointOrder()
                if mesh_order:
                    missing = [str(j) for j in mesh_order if str(j) not in joint_order]
                    if missing:
                        raise BadInputError(
                            f"{where}: skel:joints names {missing[0]!r}, which is not a joint of {skel.GetPath()}"
                        )
                    to_skel = [joint_order.index(str(j)) for j in mesh_order]
                else:
                    to_skel = list(range(len(joint_order)))
                local, weights = _rigid_joint(query, len(to_skel), where)
                joints = [to_skel[int(j)] for j in local]
                mats = np.empty((len(frames), 4, 4))
                for i, (xforms, skel_to_world) in enumerate(skin):
                    geom_bind = np.array(query.GetGeomBindTransform(Usd.TimeCode(frames[i])), dtype=np.float64)
                    blend = sum(float(w) * np.array(xforms[j], dtype=np.float64) for j, w in zip(joints, weights))
                    mats[i] = (geom_bind @ blend @ skel_to_world).T  # row-vector product → column matrix
                names = [joint_order[j].rsplit("/", 1)[-1] for j in joints]
                out[where] = (mats, "+".join(names))
    return out


def _xform_matrices(prim: Usd.Prim, frames: range) -> np.ndarray:
    xf_cache = UsdGeom.XformCache()
    mats = np.empty((len(frames), 4, 4))
    for i, k in enumerate(frames):
        xf_cache.SetTime(Usd.TimeCode(k))
        mats[i] = _np_matrix(xf_cache.GetLocalToWorldTransform(prim))
    return mats


def _has_skel_binding(prim: Usd.Prim) -> bool:
    return prim.HasAPI(UsdSkel.BindingAPI) or bool(prim.GetRelationship("skel:skeleton"))


# -- the reader -----------------------------------------------------------------------------


def read_shot(
    stage: Usd.Stage,
    frames: range,
    width: int,
    height: int,
    max_texture_pixels: int = images.DEFAULT_MAX_IMAGE_PIXELS,
) -> ShotData:
    """Read the camera, meshes, textures and per-frame transforms of `stage` at `frames`.

    Args:
        stage: the composed stage (opened from a file: its root layer's directory is the run
            directory that texture paths must stay in).
        frames: time codes to read (frame k = time code k).
        width, height: the render raster in pixels (the camera's principal point is in pixels).
        max_texture_pixels: per-texture size cap (width × height).

    Raises:
        BadInputError: no camera, a malformed mesh, unsafe or unreadable textures, non-rigid
            skinning, or skinned-looking meshes UsdSkel does not find (an untyped parent prim).
    """
    if len(frames) == 0:
        raise ValueError("read_shot needs at least one frame")
    root_layer = stage.GetRootLayer()
    stage_path = root_layer.realPath or root_layer.identifier
    run_dir = Path(root_layer.realPath).parent if root_layer.realPath else Path(os.getcwd())
    camera = read_camera(stage, width, height, frames)
    textures = _TextureReader(run_dir, max_texture_pixels)
    skinned = _skinned_surfaces(stage, frames)
    lights: dict[str, np.ndarray | None] = {}

    surfaces: list[Surface] = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh) or not _renderable(prim):
            continue
        where = f"{stage_path}: {prim.GetPath()}"
        path = str(prim.GetPath())
        if path in skinned:
            to_world, joint = skinned[path]
        elif _has_skel_binding(prim):
            raise BadInputError(
                f"{where}: the mesh is bound to a skeleton but UsdSkel finds no binding for it; every prim "
                "between the SkelRoot and the mesh must be typed (Scope or Xform), and the mesh must be "
                "under a SkelRoot"
            )
        else:
            to_world, joint = _xform_matrices(prim, frames), None
        visible = _visibility_mask(prim, frames)
        if not visible.any():
            continue
        mesh = UsdGeom.Mesh(prim)
        points, triangles, corners, face_of_tri = _topology(mesh, where)
        p = points[triangles]
        if not np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).any():
            continue  # no area: nothing to see (and JIT variants refuse a zero-area emitter)
        st = _corner_st(mesh, len(points), triangles, corners, face_of_tri, int(face_of_tri.max()) + 1, where)
        if not np.isfinite(to_world).all():
            raise BadInputError(f"{where}: its transform contains NaN or infinity")
        # A transform that collapses the mesh (a zero scale, a zero bind matrix) or throws it
        # beyond any shot (1e30 m) leaves nothing a renderer can sample: say so here.
        det = np.linalg.det(to_world[:, :3, :3])
        if not (np.abs(det) > 1e-12).all() or np.abs(to_world[:, :3, 3]).max() > MAX_COORDINATE_M:
            bad = int(np.flatnonzero((np.abs(det) <= 1e-12) | (np.abs(to_world[:, :3, 3]) > MAX_COORDINATE_M).any(1))[0])
            raise BadInputError(
                f"{where}: its transform at frame {frames[bad]} is degenerate (zero scale) or more than "
                f"{MAX_COORDINATE_M:g} m away; fix the joint animation or the xforms"
            )
        texture = textures.for_prim(prim)
        scale_bias = _colour_scale_bias(prim, frames, lights)
        if scale_bias is not None and not all(np.isfinite(a).all() for a in scale_bias):
            raise BadInputError(f"{where}: its texture's inputs:scale or inputs:bias contains NaN or infinity")
        surfaces.append(Surface(
            path=path, points=points, triangles=triangles, st=st, texture=texture,
            to_world=to_world, double_sided=bool(mesh.GetDoubleSidedAttr().Get()), joint=joint,
            visible=None if visible.all() else visible,
            colour_scale_bias=None if scale_bias is None else tuple(a.astype(np.float32) for a in scale_bias),
        ))
    return ShotData(stage_path=str(stage_path), frames=frames, camera=camera, surfaces=tuple(surfaces))
