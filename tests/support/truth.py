"""Ground truth derived from a (synthetic) truth stage, for checking capture cores.

Everything is measured from the written USD, not from internal arrays: the background plane's
authored corners projected through the authored camera.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from pxr import Usd, UsdGeom

from pipeline.usd import prims
from pipeline.usd.camera import read_camera
from pipeline.usd.shot_info import read_resolution


def background_corners(stage: Usd.Stage) -> np.ndarray:
    """(4, 3) world points of the background plane (its authored points)."""
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(prims.BACKGROUND))
    return np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)


def background_homographies(stage_path: str | Path, scale: float = 1.0) -> np.ndarray:
    """(T, 3, 3) homographies taking frame-k pixels to frame-0 pixels for background points.

    Computed from the background plane's four corners projected through /Shot/Camera at each
    frame (a plane's image is exactly a homography of its points). `scale` gives them on a raster
    resized by that factor (walkcap pixel convention, corner origin).
    """
    stage = Usd.Stage.Open(str(stage_path))
    w, h = read_resolution(stage)
    n = int(stage.GetEndTimeCode()) + 1
    cam = read_camera(stage, w, h, range(n))
    corners = background_corners(stage)
    proj0, _ = cam.project(corners, 0)
    out = np.empty((n, 3, 3))
    s = np.diag([scale, scale, 1.0])
    for k in range(n):
        pk, _ = cam.project(corners, k)
        hk, _ = cv2.findHomography(pk, proj0, 0)  # exact through 4 points, float64
        out[k] = s @ hk @ np.linalg.inv(s)
    return out


def walker_masks(truth_root: str | Path, work_dir: str | Path, frames: range | None = None,
                 size: tuple[int, int] | None = None):
    """Yield (frame, bool (H, W)) silhouettes of the truth walker, rendered by the Mitsuba bridge.

    The truth directory is copied into `work_dir` and a strongest sublayer added there that hides
    the background and makes every part flat white (so dark texels still count), then rendered.
    """
    import shutil

    from pxr import Sdf

    from pipeline.images import write_rgb8
    from pipeline.usd.stage import set_layer_metadata
    from pipeline.usd.walker import author_part_materials
    from renders.render import render_frames
    from schemas.body import JOINT_NAMES

    src = Path(truth_root)
    dst_dir = Path(work_dir) / "masks_stage"
    if dst_dir.exists():
        shutil.rmtree(dst_dir)
    shutil.copytree(src.parent, dst_dir, ignore=shutil.ignore_patterns("*.mp4"))
    root_path = dst_dir / src.name
    root = Sdf.Layer.FindOrOpen(str(root_path))
    layer = Sdf.Layer.CreateNew(str(dst_dir / "layers" / "silhouette.usda"))
    set_layer_metadata(layer, root.timeCodesPerSecond)
    layer.Save()
    root.subLayerPaths.insert(0, "./layers/silhouette.usda")
    root.Save()
    stage = Usd.Stage.Open(str(root_path))
    stage.SetEditTarget(layer)
    write_rgb8(dst_dir / "textures" / "white.png", np.full((1, 1, 3), 255, np.uint8))
    author_part_materials(stage, {n: "../textures/white.png" for n in JOINT_NAMES})
    UsdGeom.Imageable(stage.GetPrimAtPath(prims.BACKGROUND)).CreateVisibilityAttr().Set(UsdGeom.Tokens.invisible)
    layer.Save()
    for k, image in render_frames(root_path, frames=frames, size=size, spp=4):
        yield k, image.max(axis=2) > 0.5
