"""The recognize stage's USD edge: reads the composed stage, authors `layers/recognize.usda`.

Reads (from the layers below: preprocess over model, or a synthetic truth stage):
- /Shot's raster (WalkcapShotAPI resolution) and /Shot/Camera at every frame (full raster);
- the walker's root track: the SkelAnimation's torso translation and rotation (its heading),
  taken to world space through the Skeleton's transform;
- WalkcapGaitAPI: fullyVisible per frame, heightM, direction.

Writes (into the stage's edit target, i.e. this stage's own layer):
- WalkcapGaitAPI on /Shot/Walker: periodFrames, phase, per-frame pose p_fit(k), anchors
  (frames nearest p = 0) and complement anchors (nearest p = ½), fit:recognize;
- /Shot/Walker/Skel/Anim: Θ_fit(k) = Θ_M(p_fit(k)) on the preprocess root track, moved by the
  shape fit's torso-centre correction (along the walker's forward axis and world up). The torso
  keeps the track's heading (the yaw of its rotation) and takes the prior's trunk tilt; every
  other joint gets rest ⊗ Rz(θ_j). Translations, rotations and scales at every frame
  (pipeline.usd.walker.author_walker_animation).
- /Shot/Walker/Geom/<part>: when the shape fit's part widths differ from the body model's,
  each part mesh's points (bind pose, skeleton space) and extent, rebuilt from the model's part
  spec with the in-plane semi-axis scaled (topology and `st` are the model layer's), and the
  SkelRoot's per-frame extent over them.
This module is the only one in the stage that imports pxr.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Usd

from pipeline.errors import BadInputError
from pipeline.usd import prims
from pipeline.usd.camera import read_shot_camera
from pipeline.usd.shot_info import author_gait, read_gait
from pipeline.usd.walker import (
    author_walker_animation,
    read_motion,
    root_track_world,
)
from schemas.body import DEFAULT_HEIGHT_M, Body
from schemas.kinematics import (
    root_heading,
    sagittal_to_local_rotations,
)
from schemas.motion import Motion
from stages.recognize.core import (
    WORLD_UP,
    RecognizeResult,
    WalkerGeometry,
    walker_geometry,
)


@dataclass(frozen=True)
class RecognizeInputs:
    """What recognize reads from the composed stage.

    Attributes:
        geometry: per-frame canonical mapping on the processing raster.
        body: the walker's dimensions (walkcap:walker:heightM, else the default height).
        motion: the root-track animation below (joint-local, skeleton space).
        fps: the stage's frame rate.
        direction: 'left', 'right' or 'unknown' (walkcap:gait:direction).
        to_world: (N, 4, 4) skeleton-to-world matrices.
        forward: (N, 3) the walker's facing direction, world.
    """

    geometry: WalkerGeometry
    body: Body
    motion: Motion
    fps: float
    direction: str
    to_world: np.ndarray | None = None
    forward: np.ndarray | None = None


def read_inputs(stage: Usd.Stage, frames: range, scale_xy: tuple[float, float]) -> RecognizeInputs:
    """Read the camera, the root track and the gait flags at `frames` (time codes).

    `scale_xy` takes full-raster pixels (the stage's camera) to processing-raster pixels.
    """
    camera = read_shot_camera(stage, frames)
    try:
        motion = read_motion(stage, frames)
    except ValueError as exc:
        raise BadInputError(f"no walker root track to recognize from ({exc}); run preprocess first") from None
    gait = read_gait(stage, frames)
    to_world, root, forward = root_track_world(stage, frames, motion)
    usable = None  # every frame, when preprocess did not say (read_gait reads unauthored as False)
    walker = stage.GetPrimAtPath(prims.WALKER)
    vis_attr = walker.GetAttribute("walkcap:walker:fullyVisible") if walker else None
    if vis_attr and vis_attr.GetNumTimeSamples() > 0:
        usable = np.asarray(gait["fully_visible"], dtype=bool)
    geometry = walker_geometry(camera, root, forward, scale_xy, usable)
    h = gait.get("height_m") or DEFAULT_HEIGHT_M
    return RecognizeInputs(geometry, Body(float(h)), motion, float(stage.GetTimeCodesPerSecond()),
                           gait.get("direction", "unknown"), to_world, forward)


def fitted_motion(root_track: Motion, theta: np.ndarray, offset: np.ndarray | None = None,
                  to_world: np.ndarray | None = None, forward: np.ndarray | None = None) -> Motion:
    """Θ_fit on the root track (skeleton space): the torso keeps the track's translation (moved
    by `offset`) and heading and takes the prior's trunk tilt θ_0; every other joint is
    rest ⊗ Rz(θ_j).

    The heading is re-extracted as a pure yaw, so a root track that already carries a tilt (a
    truth stage, a rerun over an earlier recognize layer) is not tilted twice.

    Args:
        offset: optional (N, 2) torso-centre correction (forward, up), metres, along the
            walker's `forward` (N, 3) world axis and world up; `to_world` (N, 4, 4) takes it
            to skeleton space.
    """
    rot = sagittal_to_local_rotations(theta, root_heading(root_track.rotations[:, 0]))
    tr = root_track.translations.copy()
    if offset is not None and np.any(offset != 0.0):
        fwd = forward - (forward @ WORLD_UP)[:, None] * WORLD_UP
        fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-12)
        delta_world = offset[:, :1] * fwd + offset[:, 1:] * WORLD_UP
        tr[:, 0] += np.einsum("tab,tb->ta", np.linalg.inv(to_world[:, :3, :3]), delta_world)
    return Motion(root_track.fps, rot, tr)


def author_recognize_layer(
    stage: Usd.Stage, inputs: RecognizeInputs, result: RecognizeResult, start_frame: int = 0
) -> None:
    """Author the gait attributes and the fitted animation into `stage`'s edit target."""
    fit = result.fit
    author_gait(
        stage,
        period_frames=fit.period_frames,
        phase=fit.phase,
        pose=fit.p_fit,
        start_frame=start_frame,
        anchors=[start_frame + a for a in result.anchors],
        complement_anchors=[start_frame + a for a in result.complement_anchors],
        fit={"recognize": recognize_quality(result)},
    )
    motion = fitted_motion(inputs.motion, result.theta_fit, result.root_offset, inputs.to_world, inputs.forward)
    author_walker_animation(stage, motion, inputs.body, start_frame, result.width_scales)


def recognize_quality(result: RecognizeResult) -> float:
    """walkcap:fit:recognize in [0, 1]: the fraction of usable frames that agree with the gait
    line (robust inliers), scaled from ½ (left/right a coin flip) to 1 (left/right certain)."""
    fit = result.fit
    return float(np.clip(fit.inlier_fraction * (0.5 + 0.5 * fit.lr_confidence), 0.0, 1.0))


__all__ = ["RecognizeInputs", "author_recognize_layer", "fitted_motion", "read_inputs", "recognize_quality", "root_heading"]
