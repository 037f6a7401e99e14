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

    `renders.silhouette.render_silhouettes` (a throw-away root over the stage that hides the
    background and makes every part flat white, so dark texels still count); its temporary
    files go under `work_dir` and are gone once the scene is loaded.
    """
    from renders.silhouette import render_silhouettes

    yield from render_silhouettes(truth_root, frames=frames, size=size, spp=4, work_dir=work_dir)
