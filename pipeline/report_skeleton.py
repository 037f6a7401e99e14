"""The report's figures from the walker and the camera, as pure numpy (+ cv2 for drawing).

- Part axes: each of the 12 rigid parts is drawn as the axis of its cone, from `PartSpec.start`
  to `PartSpec.end` in its joint's local frame (`schemas.body`), moved to world space by the
  joint's world transform and projected through the shot camera (`CameraTrack.project`,
  pixel convention of DESIGN §4: x right, y down, origin at the top-left corner).
- In-image joint angles: the angle at a joint between the parent's and the child's projected
  axes, in degrees, signed so that the same motion reads the same whichever way the walker
  goes across the image: hip and shoulder are the thigh's / upper arm's angle ahead of the
  torso's downward axis (flexion +), knee the shank's angle behind the thigh (flexion +),
  elbow the forearm's angle ahead of the upper arm (flexion +). "Ahead" is the walker's
  facing direction in the image (the sign of the projected torso +X axis, the walker's
  forward at rest). These are what the overlay video shows, not the 3-D joint rotations: for
  a front-parallel walk they are the same angles, for an oblique one foreshortened.
- Gait cycles: a new cycle starts where the per-frame pose p(k) ∈ [0, 1) wraps from near 1 to
  near 0 (pose 0 is the anchor posture, paper §VI).
- Camera: pan (yaw about world +Y, 0 looking down -Z, positive turning left), tilt (pitch,
  positive looking up) and roll of the viewing direction, in degrees, from the camera-to-world
  matrices (USD camera frame: looks along -Z, +Y up).
"""

from __future__ import annotations

import numpy as np

from pipeline.camera_model import CameraTrack
from schemas.body import JOINT_INDEX, JOINT_NAMES, PARTS, Body

JOINT_ANGLES: dict[str, tuple[str, str, float]] = {
    "l_hip": ("torso_down", "l_thigh", 1.0),
    "r_hip": ("torso_down", "r_thigh", 1.0),
    "l_knee": ("l_thigh", "l_shank", -1.0),
    "r_knee": ("r_thigh", "r_shank", -1.0),
    "l_shoulder": ("torso_down", "l_upper_arm", 1.0),
    "r_shoulder": ("torso_down", "r_upper_arm", 1.0),
    "l_elbow": ("l_upper_arm", "l_forearm", 1.0),
    "r_elbow": ("r_upper_arm", "r_forearm", 1.0),
}
"""Angle name → (parent axis, child axis, sign): the child's angle ahead of the parent, times sign."""

def part_axes_local(body: Body) -> np.ndarray:
    """(12, 2, 3) float64 metres: each part's axis (start, end) in its joint's local frame."""
    out = np.zeros((len(PARTS), 2, 3))
    for i in range(len(PARTS)):
        p = body.part(i)
        out[i, 0, :2] = p.start
        out[i, 1, :2] = p.end
    return out


def part_axes_world(joint_to_world: np.ndarray, body: Body) -> np.ndarray:
    """(T, 12, 2, 3) world part axes from (T, 12, 4, 4) joint-to-world matrices (column vectors)."""
    m = np.asarray(joint_to_world, dtype=np.float64)
    if m.ndim != 4 or m.shape[1:] != (len(PARTS), 4, 4):
        raise ValueError(f"joint_to_world must be (T, 12, 4, 4), got {m.shape}")
    local = part_axes_local(body)
    return np.einsum("tjab,jeb->tjea", m[:, :, :3, :3], local) + m[:, :, None, :3, 3]


def project_points(camera: CameraTrack, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (T, ..., 3) world points frame by frame; returns (pixels (T, ..., 2), depth (T, ...))."""
    pts = np.asarray(points_world, dtype=np.float64)
    t = pts.shape[0]
    if t != camera.frame_count:
        raise ValueError(f"{t} frames of points for a camera of {camera.frame_count} frames")
    flat = pts.reshape(t, -1, 3)
    px = np.empty(flat.shape[:2] + (2,))
    depth = np.empty(flat.shape[:2])
    for k in range(t):
        px[k], depth[k] = camera.project(flat[k], k)
    return px.reshape(pts.shape[:-1] + (2,)), depth.reshape(pts.shape[:-1])


def facing_sign(joint_to_world: np.ndarray, camera: CameraTrack) -> float:
    """+1 when the walker faces image-right over most of the shot, -1 when image-left.

    The walker's forward is its torso joint's local +X (schemas.body: at rest the walker faces
    +X); its image direction is the projection of a 10 cm step along it.
    """
    m = np.asarray(joint_to_world, dtype=np.float64)[:, JOINT_INDEX["torso"]]
    base = m[:, :3, 3]
    ahead = base + 0.1 * m[:, :3, 0]
    px, _ = project_points(camera, np.stack([base, ahead], axis=1))
    dx = px[:, 1, 0] - px[:, 0, 0]
    return 1.0 if float(np.median(dx)) >= 0.0 else -1.0


def _axis_angle_image(d: np.ndarray) -> np.ndarray:
    """Angle (radians) of image vectors (..., 2) measured from straight down, towards +x."""
    return np.arctan2(d[..., 0], d[..., 1])


def joint_angles_image(axes_px: np.ndarray, facing: float) -> dict[str, np.ndarray]:
    """In-image joint angles (module doc) from (T, 12, 2, 2) projected part axes.

    Returns name → (T,) float64 degrees in (-180, 180]; NaN where a segment has no length.
    """
    a = np.asarray(axes_px, dtype=np.float64)
    d = a[:, :, 1] - a[:, :, 0]  # (T, 12, 2) start → end of each part in the image
    seg = {name: d[:, i] for i, name in enumerate(JOINT_NAMES)}
    # The torso's axis points up (pelvis → chest); the reference for hips and shoulders is its
    # downward direction, the way a hanging limb points at rest.
    seg["torso_down"] = -seg["torso"]
    out: dict[str, np.ndarray] = {}
    for name, (parent, child, sign) in JOINT_ANGLES.items():
        ang = _axis_angle_image(seg[child]) - _axis_angle_image(seg[parent])
        ang = (ang + np.pi) % (2 * np.pi) - np.pi  # wrap to [-π, π)
        deg = np.degrees(ang) * sign * facing
        bad = (np.linalg.norm(seg[child], axis=-1) < 1e-9) | (np.linalg.norm(seg[parent], axis=-1) < 1e-9)
        deg[bad] = np.nan
        out[name] = deg
    return out


def cycle_starts(pose: np.ndarray, start: int = 0) -> list[int]:
    """Frames where a gait cycle starts: p(k) wraps from near 1 to near 0 between k-1 and k.

    `pose` is (T,) in [0, 1); `start` is the frame number of pose[0].
    """
    p = np.asarray(pose, dtype=np.float64)
    if p.size < 2:
        return []
    jumps = np.flatnonzero(np.diff(p) < -0.5) + 1
    return [int(start + j) for j in jumps]


def cycle_starts_from_line(period_frames: float, phase: float, frames: range) -> list[int]:
    """Cycle starts of the gait line p(k) = k / T + φ (eq. 9) within `frames` (for a stage
    that carries only period and phase)."""
    if not period_frames or period_frames <= 0:
        return []
    p = np.mod(np.asarray(list(frames), dtype=np.float64) / period_frames + phase, 1.0)
    return cycle_starts(p, frames.start if len(frames) else 0)


def camera_angles(cam_to_world: np.ndarray) -> dict[str, np.ndarray]:
    """Pan, tilt and roll in degrees, (T,) each, from (T, 4, 4) camera-to-world matrices."""
    m = np.asarray(cam_to_world, dtype=np.float64)
    r = m[:, :3, :3]
    r = r / np.linalg.norm(r, axis=1, keepdims=True)  # drop any scale in the columns
    fwd = -r[:, :, 2]
    up = r[:, :, 1]
    pan = np.degrees(np.arctan2(-fwd[:, 0], -fwd[:, 2]))
    tilt = np.degrees(np.arcsin(np.clip(fwd[:, 1], -1.0, 1.0)))
    # Roll: the camera's up against the up it would have without roll (world +Y made
    # perpendicular to the viewing direction).
    ref = np.array([0.0, 1.0, 0.0]) - fwd * fwd[:, 1:2]
    ref /= np.maximum(np.linalg.norm(ref, axis=1, keepdims=True), 1e-12)
    roll = np.degrees(np.arctan2(np.einsum("ta,ta->t", np.cross(ref, up), fwd), np.einsum("ta,ta->t", ref, up)))
    return {"pan_deg": pan, "tilt_deg": tilt, "roll_deg": roll}


_LEFT_RGB = (255, 140, 0)
_RIGHT_RGB = (0, 200, 255)
_CENTRE_RGB = (255, 255, 255)
_JOINT_RGB = (255, 40, 40)


def _side_colour(name: str) -> tuple[int, int, int]:
    return _LEFT_RGB if name.startswith("l_") else _RIGHT_RGB if name.startswith("r_") else _CENTRE_RGB


def draw_skeleton(rgb8: np.ndarray, axes_px: np.ndarray, joints_px: np.ndarray, visible: bool = True,
                  label: str | None = None) -> np.ndarray:
    """The frame with the projected skeleton drawn over it (a new uint8 (H, W, 3) RGB image).

    Args:
        rgb8: uint8 (H, W, 3) sRGB-encoded RGB frame.
        axes_px: (12, 2, 2) part axes (start, end) in pixels at this frame's size.
        joints_px: (12, 2) joint origins in pixels.
        visible: False draws the bones thinner (the walker is not fully in view there, so its
            pose is partly interpolated).
        label: text drawn in the top-left corner (frame number), or None.

    Left parts are orange, right parts cyan, torso and head white, joints red.
    """
    import cv2

    img = np.ascontiguousarray(rgb8, dtype=np.uint8).copy()
    h = img.shape[0]
    thick = max(1, round(h / 180)) + (1 if visible else 0)
    shift = 4  # sub-pixel drawing: coordinates in 1/16 px
    scale = 1 << shift

    def pt(p: np.ndarray) -> tuple[int, int]:
        # Clipped: a point far off screen (behind the camera) must not overflow cv2's int32.
        x, y = np.clip(np.asarray(p, dtype=np.float64), -1e5, 1e5)
        return round(float(x) * scale), round(float(y) * scale)

    finite = np.isfinite(axes_px).all(axis=(1, 2))
    # Torso and head first, so the limbs stay visible over them.
    order = [JOINT_INDEX["torso"], JOINT_INDEX["head"]] + [i for i, n in enumerate(JOINT_NAMES)
                                                           if n not in ("torso", "head")]
    for i in order:
        if not finite[i]:
            continue
        a, b = axes_px[i]
        cv2.line(img, pt(a), pt(b), _side_colour(JOINT_NAMES[i]), thick, cv2.LINE_AA, shift)
    # Joints that are pivots (every joint but the torso centre) as dots.
    r = thick * scale
    for i, name in enumerate(JOINT_NAMES):
        if name == "torso" or not np.isfinite(joints_px[i]).all():
            continue
        cv2.circle(img, pt(joints_px[i]), r, _JOINT_RGB, -1, cv2.LINE_AA, shift)
    if label:
        # White on a dark outline: readable over sky and over shadow alike.
        org, size, weight = (6, 6 + max(12, h // 24)), max(0.4, h / 720), max(1, h // 360)
        cv2.putText(img, label, org, cv2.FONT_HERSHEY_SIMPLEX, size, (0, 0, 0), weight + 2, cv2.LINE_AA)
        cv2.putText(img, label, org, cv2.FONT_HERSHEY_SIMPLEX, size, (255, 255, 255), weight, cv2.LINE_AA)
    return img


__all__ = [
    "JOINT_ANGLES", "camera_angles", "cycle_starts", "cycle_starts_from_line", "draw_skeleton", "facing_sign",
    "joint_angles_image", "part_axes_local", "part_axes_world", "project_points",
]
