"""`/Shot/Camera`: time-sampled transform and focal length (pan, tilt, zoom), constant filmback."""

from __future__ import annotations

import numpy as np
from pxr import Gf, Usd, UsdGeom

from pipeline.camera_model import CameraTrack, camera_from_usd
from pipeline.errors import BadInputError
from pipeline.usd import prims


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


def read_camera(stage: Usd.Stage, width: int, height: int, frames: range) -> CameraTrack:
    """Read /Shot/Camera at `frames` back into a CameraTrack for a `width`×`height` raster."""
    prim = stage.GetPrimAtPath(prims.CAMERA)
    if not prim or not prim.IsA(UsdGeom.Camera):
        raise BadInputError(f"{stage.GetRootLayer().identifier}: no Camera at {prims.CAMERA}")
    cam = UsdGeom.Camera(prim)
    xf_cache = UsdGeom.XformCache()
    mats, focals = [], []
    for k in frames:
        t = Usd.TimeCode(k)
        xf_cache.SetTime(t)
        mats.append(np.array(xf_cache.GetLocalToWorldTransform(prim)).T)
        focals.append(cam.GetFocalLengthAttr().Get(t))
    gc = cam.GetCamera(Usd.TimeCode(frames[0] if len(frames) else 0))
    clip = (float(gc.clippingRange.min), float(gc.clippingRange.max))
    return camera_from_usd(
        width, height, np.stack(mats), np.asarray(focals, dtype=np.float64),
        float(gc.horizontalAperture), float(gc.horizontalApertureOffset), float(gc.verticalApertureOffset), clip,
    )
