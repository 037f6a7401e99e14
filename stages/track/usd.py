"""The track stage's USD edge: reads the composed stage, authors `layers/track.usda`.

Reads (from the layers below: recognize over preprocess over model, or over a truth stage):
- /Shot's raster (WalkcapShotAPI resolution) and /Shot/Camera at every frame (full raster);
- the SkelAnimation: the torso's translation and heading (the root track, taken to world space
  through the Skeleton's transform) and every joint's in-plane angle, Θ_fit(k) (recognize's
  posture: rest ⊗ Rz(θ_j) per joint, Ry(heading) ⊗ Rz(θ_0) at the root);
- WalkcapGaitAPI: heightM, periodFrames, pose p(k), anchors and complement anchors; the gait
  prior (schemas.gait) gives Θ_M(p) for the local phase search when Θ_fit = Θ_M(p(k)).

Writes (into the stage's edit target, this stage's own layer):
- /Shot/Walker/Geom/<part>: when the measured part widths differ from the body model's
  (stages.track.shape), each part mesh's points (bind pose, skeleton space) and extent,
  rebuilt from the model's part spec with the in-plane semi-axis scaled (topology and `st`
  are the model layer's, untouched), and the SkelRoot's per-frame extent over them;
- /Shot/Walker/Skel/Anim: Θ_D(k), the tracked posture, on the root track moved by the
  torso-centre correction; translations, rotations and scales at every frame
  (pipeline.usd.walker.author_walker_animation, as recognize authors Θ_fit);
- WalkcapGaitAPI: the refined anchor and complement-anchor frames and fit:track (the median
  silhouette IoU of the tracked frames);
- per-frame residuals as custom attributes on /Shot/Walker, time-sampled at every tracked
  frame: walkcap:track:residualPx (RMS model-outline to mask-contour distance, processing
  pixels) and walkcap:track:iou (model silhouette vs walker mask).
This module is the only one in the stage that imports pxr.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd

from pipeline.errors import BadInputError
from pipeline.usd import prims
from pipeline.usd.camera import read_shot_camera
from pipeline.usd.shot_info import author_gait, read_gait
from pipeline.usd.walker import (
    author_walker_animation,
    read_motion,
    root_track_world,
)
from schemas.body import DEFAULT_HEIGHT_M, REST_Z_ANGLES, Body
from schemas.gait import load_gait_prior
from schemas.kinematics import (
    quat_about_y,
    quat_multiply,
    quat_to_matrix,
    root_heading,
    sagittal_to_local_rotations,
)
from schemas.motion import Motion
from stages.track.core import TrackInputs, TrackResult
from stages.track.manipulator import chain_homographies
from stages.track.parts import chain_lateral_offsets

WORLD_UP = np.array([0.0, 1.0, 0.0])
POSE_TOLERANCE_RAD = 1e-3
"""Θ_fit must equal Θ_M(p(k)) within this (float32 quaternions round-trip to ~1e-6) for the
layer below to count as recognize's, and the local phase search to run."""


@dataclass(frozen=True)
class TrackStageInputs:
    """TrackInputs plus what authoring needs back.

    Attributes:
        core: the pure inputs.
        motion: the animation below (skeleton space).
        to_world: (N, 4, 4) skeleton-to-world matrices.
        heading: (N,) radians, the root's yaw.
        forward: (N, 3) world walking direction; fps: the stage's frame rate.
    """

    core: TrackInputs
    motion: Motion
    to_world: np.ndarray
    heading: np.ndarray
    forward: np.ndarray
    fps: float


def planar_angles(rotations: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """(T, 12) in-plane angles θ of local rotations (T, 12, 4) (the inverse of
    schemas.kinematics.sagittal_to_local_rotations; any out-of-plane part is dropped)."""
    rot = np.array(rotations, dtype=np.float64)
    rot[:, 0] = quat_multiply(quat_about_y(-heading), rot[:, 0])
    m = quat_to_matrix(rot)
    theta = np.arctan2(m[..., 1, 0], m[..., 0, 0]) - np.asarray(REST_Z_ANGLES)
    return (theta + np.pi) % (2 * np.pi) - np.pi


def read_inputs(stage: Usd.Stage, frames: range, scale_xy: tuple[float, float], image_size: tuple[int, int]) -> TrackStageInputs:
    """Read the camera, root track, posture and gait at `frames` (time codes)."""
    camera = read_shot_camera(stage, frames)
    try:
        motion = read_motion(stage, frames)
    except ValueError as exc:
        raise BadInputError(f"no walker animation to track from ({exc}); run recognize first") from None
    gait = read_gait(stage, frames)
    to_world, root, forward = root_track_world(stage, frames, motion)
    heading = root_heading(motion.rotations[:, 0])
    theta = planar_angles(motion.rotations, heading)
    body = Body(float(gait.get("height_m") or DEFAULT_HEIGHT_M))
    prior = load_gait_prior()
    pose = np.asarray(gait.get("pose"), dtype=np.float64) if gait.get("pose") is not None else None
    if pose is not None and (len(pose) != len(theta) or len(pose) == 0
                             or np.max(np.abs(_wrap(prior.theta(pose) - theta))) > POSE_TOLERANCE_RAD):
        pose = None  # the posture below is not the gait model's at p(k) (a truth layer, a remix)
    h = chain_homographies(camera, root, forward, chain_lateral_offsets(body), scale_xy)
    # Which side faces the camera: the median lateral position of the eye (the walker's right is
    # forward × up).
    fwd = forward - (forward @ WORLD_UP)[:, None] * WORLD_UP
    right = np.cross(fwd, WORLD_UP)
    lateral = np.einsum("ta,ta->t", camera.cam_to_world[:, :3, 3] - root, right)
    core = TrackInputs(
        homographies=h,
        theta_fit=theta,
        usable=np.ones(len(frames), dtype=bool),
        near_side=1 if float(np.median(lateral)) >= 0 else -1,
        body=body,
        image_size=image_size,
        period_frames=float(gait.get("period_frames") or 0.0),
        anchors=tuple(gait.get("anchors") or ()),
        complement_anchors=tuple(gait.get("complement_anchors") or ()),
        pose=pose,
        prior=prior if pose is not None else None,
    )
    return TrackStageInputs(core, motion, to_world, heading, forward, float(stage.GetTimeCodesPerSecond()))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def tracked_motion(inputs: TrackStageInputs, result: TrackResult) -> Motion:
    """Θ_D on the root track moved by the torso-centre correction (skeleton space)."""
    # Rounded (1e-6 rad, 1e-6 m: far below any accuracy figure): the solve's last bits vary from
    # run to run (numpy's reductions depend on memory alignment, ~1e-14, and the iterations
    # amplify that to ~1e-9 in a few values), and a rerun must author the same bytes.
    theta = np.round(result.theta, 6)
    offset = np.round(result.root_offset, 6)
    rot = sagittal_to_local_rotations(theta, inputs.heading)
    tr = inputs.motion.translations.copy()
    fwd = inputs.forward - (inputs.forward @ WORLD_UP)[:, None] * WORLD_UP
    fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-12)
    delta_world = offset[:, :1] * fwd + offset[:, 1:] * WORLD_UP
    delta_skel = np.einsum("tab,tb->ta", np.linalg.inv(inputs.to_world[:, :3, :3]), delta_world)
    tr[:, 0] += delta_skel
    return Motion(inputs.motion.fps, rot, tr)


def track_quality(result: TrackResult) -> float:
    """walkcap:fit:track in [0, 1]: the median silhouette IoU over the tracked frames."""
    iou = result.iou[result.tracked & np.isfinite(result.iou)]
    return float(np.clip(np.median(iou), 0.0, 1.0)) if len(iou) else 0.0


def author_track_layer(stage: Usd.Stage, inputs: TrackStageInputs, result: TrackResult, start_frame: int = 0) -> None:
    """Author the tracked animation, anchors, fit quality and per-frame residuals."""
    motion = tracked_motion(inputs, result)
    # The measured widths go with the animation: the extent (every vertex at every frame) once.
    author_walker_animation(stage, motion, inputs.core.body, start_frame, width_scales=result.width_scales)
    author_gait(
        stage,
        anchors=[start_frame + a for a in result.anchors],
        complement_anchors=[start_frame + a for a in result.complement_anchors],
        fit={"track": track_quality(result)},
    )
    walker = stage.OverridePrim(prims.WALKER)
    for name, values in (("walkcap:track:residualPx", result.residual_px), ("walkcap:track:iou", result.iou)):
        attr = walker.CreateAttribute(name, Sdf.ValueTypeNames.Double, custom=True)
        # Rounded: the solve's last bits vary from run to run (~1e-14, summation order), and a
        # rerun must give a byte-identical layer.
        for k in np.flatnonzero(result.tracked & np.isfinite(values)):
            attr.Set(round(float(values[k]), 6), Usd.TimeCode(start_frame + int(k)))


__all__ = ["TrackStageInputs", "author_track_layer", "planar_angles", "read_inputs", "root_heading", "track_quality",
           "tracked_motion"]
