"""`/Shot/Camera`: time-sampled transform and focal length (pan, tilt, zoom), constant filmback."""

from __future__ import annotations

import numpy as np
from pxr import Gf, Usd, UsdGeom

from pipeline.camera_model import CameraTrack, camera_from_usd
from pipeline.errors import BadInputError
from pipeline.usd import prims
from pipeline.usd.shot_info import read_resolution


def _gf(m: np.ndarray) -> Gf.Matrix4d:
    return Gf.Matrix4d(np.asarray(m, dtype=np.float64).T.tolist())  # Gf is row-vector: transpose


def author_camera(stage: Usd.Stage, track: CameraTrack, start_frame: int = 0) -> UsdGeom.Camera:
    """Define /Shot/Camera from `track` in the current edit target, one sample per frame."""
    cam = UsdGeom.Camera.Define(stage, prims.CAMERA)
    xf = cam.MakeMatrixXform()
    h_off, v_off = track.aperture_offsets_usd()
    cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
    cam.CreateHorizontalApertureAttr(float(track.h_aperture))
    cam.CreateVerticalApertureAttr(float(track.v_aperture))
    cam.CreateHorizontalApertureOffsetAttr(h_off)
    cam.CreateVerticalApertureOffsetAttr(v_off)
    cam.CreateClippingRangeAttr(Gf.Vec2f(*map(float, track.clipping)))
    focal = cam.CreateFocalLengthAttr()
    focal_usd = track.focal_length_usd()
    for k in range(track.frame_count):
        t = Usd.TimeCode(start_frame + k)
        xf.Set(_gf(track.cam_to_world[k]), t)
        focal.Set(float(focal_usd[k]), t)
    return cam


RIGID_TOL = 1e-3
"""How far a camera matrix's 3x3 part may be from a rotation (Mitsuba refuses any scale or shear)."""


def _number(value, what: str, where: str) -> float:
    """A finite float from a USD value of a scalar attribute; BadInputError for anything else."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadInputError(f"{where}: {what} is {type(value).__name__} {str(value)[:40]!r}, not a number; "
                            "fix the camera")
    value = float(value)
    if not np.isfinite(value):
        raise BadInputError(f"{where}: {what} is {value}; fix the camera")
    return value


def read_camera(stage: Usd.Stage, width: int, height: int, frames: range) -> CameraTrack:
    """Read /Shot/Camera at `frames` back into a CameraTrack for a `width`×`height` raster.

    Raises BadInputError for a camera a renderer cannot use: missing, focal lengths or apertures
    that are not positive finite numbers, a transform that is not a finite rigid motion, a
    clipping range that is not 0 < near < far.
    """
    where = f"{stage.GetRootLayer().realPath or stage.GetRootLayer().identifier}: {prims.CAMERA}"
    prim = stage.GetPrimAtPath(prims.CAMERA)
    if not prim or not prim.IsA(UsdGeom.Camera):
        raise BadInputError(f"{stage.GetRootLayer().identifier}: no Camera at {prims.CAMERA}")
    cam = UsdGeom.Camera(prim)
    xf_cache = UsdGeom.XformCache()
    mats, focals = [], []
    for k in frames:
        t = Usd.TimeCode(k)
        xf_cache.SetTime(t)
        m = np.array(xf_cache.GetLocalToWorldTransform(prim), dtype=np.float64).T
        r = m[:3, :3]
        if not np.isfinite(m).all() or np.abs(r.T @ r - np.eye(3)).max() > RIGID_TOL or np.linalg.det(r) < 0:
            raise BadInputError(f"{where}: the transform at frame {k} is not a finite rotation and translation; "
                                "fix the camera's xformOps")
        mats.append(m)
        focal = _number(cam.GetFocalLengthAttr().Get(t), f"focalLength at frame {k}", where)
        if focal <= 0:
            raise BadInputError(f"{where}: focalLength at frame {k} is {focal:g}; it must be positive")
        focals.append(focal)
    t0 = Usd.TimeCode(frames[0] if len(frames) else 0)
    h_aperture = _number(cam.GetHorizontalApertureAttr().Get(t0), "horizontalAperture", where)
    if h_aperture <= 0:
        raise BadInputError(f"{where}: horizontalAperture is {h_aperture:g}; it must be positive")
    h_offset = _number(cam.GetHorizontalApertureOffsetAttr().Get(t0) or 0.0, "horizontalApertureOffset", where)
    v_offset = _number(cam.GetVerticalApertureOffsetAttr().Get(t0) or 0.0, "verticalApertureOffset", where)
    clip_value = cam.GetClippingRangeAttr().Get(t0)
    try:
        near, far = (float(x) for x in clip_value)
    except (TypeError, ValueError):
        raise BadInputError(f"{where}: clippingRange is {str(clip_value)[:40]!r}, not (near, far)") from None
    if not (np.isfinite([near, far]).all() and 0 < near < far):
        raise BadInputError(f"{where}: clippingRange ({near:g}, {far:g}) is not 0 < near < far; fix the camera")
    return camera_from_usd(
        width, height, np.stack(mats), np.asarray(focals, dtype=np.float64), h_aperture, h_offset, v_offset,
        (near, far),
    )


def read_shot_camera(stage: Usd.Stage, frames: range) -> CameraTrack:
    """/Shot/Camera at `frames` for the shot's own raster (WalkcapShotAPI resolution); what a
    capture stage reads from preprocess. BadInputError when the stage has no resolution."""
    res = read_resolution(stage)
    if res is None:
        raise BadInputError("the stage has no walkcap:shot:resolution on /Shot; run preprocess first")
    return read_camera(stage, res[0], res[1], frames)
