"""The preprocess stage's USD edge: authors `layers/preprocess.usda` (DESIGN §1, §4).

It writes /Shot/Camera (per-frame transform and focal length, lifted from the processing raster
to the full video raster), /Shot/Background (the plane the mosaic texture sits on), the
walker's root track as a SkelAnimation (rest pose, the torso at the placed position, facing the
walking direction), /Shot's WalkcapShotAPI (the video's raster, fps, frames, source) and the
walker's direction, height, per-frame visibility and preprocess fit quality (WalkcapGaitAPI).
Cores hand over plain arrays; this module is the only one in the stage that imports pxr.
"""

from __future__ import annotations

import numpy as np

from pipeline.camera_model import CameraTrack
from pipeline.usd.background import author_background
from pipeline.usd.camera import author_camera
from pipeline.usd.shot_info import author_gait, author_shot_info
from pipeline.usd.walker import author_walker_animation
from schemas.body import Body
from schemas.kinematics import sagittal_to_local_rotations
from schemas.motion import Motion

BACKGROUND_ASSET = "../textures/background.png"


def full_raster_camera(camera: CameraTrack, width: int, height: int, reference_to_world: np.ndarray) -> CameraTrack:
    """The processing-raster camera as the same camera on the full `width`×`height` raster,
    in world coordinates. Focal lengths scale with the raster; the principal point stays at
    the centre."""
    s = camera.width / width
    mats = np.einsum("ab,tbc->tac", reference_to_world, camera.cam_to_world)
    return CameraTrack(width, height, mats, np.asarray(camera.focal_px) / s, width / 2.0, height / 2.0,
                       camera.h_aperture, camera.clipping)


def root_track_motion(root: np.ndarray, heading_rad: float, body: Body, fps: float) -> Motion:
    """A rest-pose walker whose torso follows `root` (T, 3) facing `heading_rad` about +Y."""
    n = len(root)
    rotations = sagittal_to_local_rotations(np.zeros((n, 12)), np.full(n, heading_rad))
    translations = np.broadcast_to(body.rest_offsets, (n, 12, 3)).copy()
    translations[:, 0] = root
    return Motion(fps, rotations, translations)


def author_preprocess_layer(
    stage,
    *,
    camera: CameraTrack,
    background_corners: np.ndarray,
    root: np.ndarray,
    heading_rad: float,
    direction: int,
    fully_visible: np.ndarray,
    body: Body,
    fps: float,
    source_name: str,
    source_digest: str,
    fit_quality: float,
) -> None:
    """Author everything the preprocess layer owns into `stage`'s edit target.

    `camera` is already on the full raster and in world coordinates; `background_corners` (4, 3)
    are world points (bottom-left, bottom-right, top-right, top-left of the mosaic image).
    """
    author_camera(stage, camera)
    author_background(stage, background_corners, BACKGROUND_ASSET)
    author_walker_animation(stage, root_track_motion(root, heading_rad, body, fps), body)
    author_shot_info(stage, camera.width, camera.height, fps, camera.frame_count, source_name, source_digest)
    author_gait(
        stage,
        direction="right" if direction > 0 else "left",
        height_m=body.height_m,
        fully_visible=fully_visible,
        fit={"preprocess": float(np.clip(fit_quality, 0.0, 1.0))},
    )
