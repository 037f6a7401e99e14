"""The texture stage's USD edge: reads the composed stage, authors `layers/texture.usda`.

Reads (from the layers below: track over recognize over preprocess over model):
- /Shot's raster (WalkcapShotAPI resolution) and /Shot/Camera at every frame;
- the bound SkelAnimation and the Skeleton's transform (each part's world matrix per frame,
  evaluated by our forward kinematics, which the tests hold equal to UsdSkel's);
- each part mesh as composed (points, triangles, `st`), taken to its joint's frame through the
  Skeleton's bind transforms: a layer above the model may have reshaped a part;
- WalkcapGaitAPI: anchor and complement-anchor frames.

Writes (into the stage's edit target, this stage's own layer): one UsdPreviewSurface material
per part under /Shot/Walker/Looks with its texture `../textures/<part>.png` (sRGB, authored),
bound to the part mesh; the light on the walker per frame (`TextureResult.frame_gain`) as
walkcap:walker:lightGain; and walkcap:fit:texture. This module is the only one in the stage
that imports pxr.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from pipeline.errors import BadInputError
from pipeline.usd import prims
from pipeline.usd.camera import read_shot_camera
from pipeline.usd.shot_info import author_gait, read_gait
from pipeline.usd.walker import author_part_materials, read_motion, root_track_world
from schemas.body import JOINT_INDEX, JOINT_NAMES
from schemas.geometry import PartMesh
from schemas.kinematics import local_to_world_matrices
from stages.texture.atlas import part_atlas
from stages.texture.config import TextureConfig
from stages.texture.core import TextureInputs, TextureResult

GAIN_AUTHORED_ABOVE = 1e-3
"""The per-frame gains are authored only if some frame's departs from 1 by more than this (a
shot in steady light, or `frame_gain` off, keeps the attribute's fallback (1, 1, 1))."""


def texture_file(part: str) -> str:
    """A part's texture, relative to the run directory."""
    return f"{prims.TEXTURES_DIR}/{part}.png"


def _mirror() -> tuple[int, ...]:
    def twin(name: str) -> int:
        if name.startswith("l_"):
            return JOINT_INDEX["r_" + name[2:]]
        if name.startswith("r_"):
            return JOINT_INDEX["l_" + name[2:]]
        return JOINT_INDEX[name]

    return tuple(twin(n) for n in JOINT_NAMES)


def read_part_meshes(stage: Usd.Stage) -> list[PartMesh]:
    """Every part's composed mesh in its joint's frame (joint order), checked for what the
    texture stage needs: triangles and one `st` per point."""
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(prims.SKELETON))
    bind = skel.GetBindTransformsAttr().Get() if skel else None
    if not bind or len(bind) != len(JOINT_NAMES):
        raise BadInputError(f"{prims.SKELETON} has no bind transforms for the {len(JOINT_NAMES)} joints; "
                            "the model layer is missing or broken (rerun the capture)")
    meshes = []
    for j, name in enumerate(JOINT_NAMES):
        where = prims.part_mesh_path(name)
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(where))
        if not mesh:
            raise BadInputError(f"no part mesh at {where}; the model layer is missing or broken (rerun the capture)")
        points = np.asarray(mesh.GetPointsAttr().Get() or [], dtype=np.float64).reshape(-1, 3)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int64)
        indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int64)
        st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
        uv = np.asarray(st.Get() if st else [], dtype=np.float64).reshape(-1, 2)
        if (not len(points) or not len(counts) or (counts != 3).any() or indices.size != 3 * len(counts)
                or indices.min() < 0 or indices.max() >= len(points)):
            raise BadInputError(f"{where}: the texture stage needs a triangle mesh (faceVertexCounts all 3)")
        if len(uv) != len(points) or st.GetInterpolation() != UsdGeom.Tokens.vertex:
            raise BadInputError(f"{where}: the texture stage needs vertex-interpolated st, one per point")
        to_local = np.linalg.inv(np.array(bind[j]).T)
        local = points @ to_local[:3, :3].T + to_local[:3, 3]
        meshes.append(PartMesh(points=local, triangles=indices.reshape(-1, 3).astype(np.int32), uv=uv))
    return meshes


def read_inputs(stage: Usd.Stage, frames: range, scale_xy: tuple[float, float], image_size: tuple[int, int],
                cfg: TextureConfig) -> TextureInputs:
    """The tracked walker and the camera at `frames`, in the processing raster's pixels."""
    camera = read_shot_camera(stage, frames)
    try:
        motion = read_motion(stage, frames)
    except ValueError as exc:
        raise BadInputError(f"no walker animation to texture ({exc}); run recognize and track first") from None
    gait = read_gait(stage, frames)
    to_world, _, _ = root_track_world(stage, frames, motion)
    joints = local_to_world_matrices(motion.rotations, motion.translations)  # (T, 12, 4, 4) skeleton space
    sx, sy = scale_xy
    start = frames.start if len(frames) else 0
    anchors = [a - start for a in (gait.get("anchors") or []) + (gait.get("complement_anchors") or [])]
    return TextureInputs(
        part_names=JOINT_NAMES,
        atlases=tuple(part_atlas(mesh, cfg.size) for mesh in read_part_meshes(stage)),
        part_to_world=np.einsum("tab,tjbc->tjac", to_world, joints),
        world_to_camera=np.linalg.inv(camera.cam_to_world),
        focal_px=np.stack([camera.focal_px * sx, camera.focal_px * sy], axis=1),
        principal_px=(camera.cx * sx, camera.cy * sy),
        image_size=image_size,
        anchor_frames=frozenset(a for a in anchors if 0 <= a < len(frames)),
        mirror=_mirror(),
    )


def texture_quality(result: TextureResult) -> float:
    """walkcap:fit:texture in [0, 1]: the fraction of the parts that the video textured (not
    mirrored or filled with a mean colour)."""
    names = list(result.source)
    return float(sum(result.source[n] == "video" for n in names) / len(names)) if names else 0.0


def author_texture_layer(stage: Usd.Stage, result: TextureResult) -> None:
    """Bind each part's recovered texture (the files are written by the caller), the light on
    the walker per frame (walkcap:walker:lightGain, only where it departs from the textures'
    own), and the fit."""
    author_part_materials(stage, {n: f"../{texture_file(n)}" for n in result.textures})
    gain = result.frame_gain
    lit = len(gain) and np.abs(gain - 1.0).max() > GAIN_AUTHORED_ABOVE
    author_gait(stage, fit={"texture": texture_quality(result)}, light_gain=gain if lit else None)
