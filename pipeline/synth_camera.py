"""Camera paths of synthetic shots: static, pan, zoom, panzoom, handheld (pure numpy).

The camera looks at the walking plane (z = 0) from z = +distance, at roughly torso height.
`pan` yaws about the camera centre to follow the walker with an operator's lag, `zoom` varies
the focal length smoothly, `panzoom` does both plus a slow tilt, and `handheld` adds a small
seeded shake (rotation and a few centimetres of translation) to a gentle pan. Every mode but
`handheld` keeps the camera centre fixed, so the background maps between frames by an exact
homography; `handheld` moves the centre a little, which a planar background still maps by a
homography (the plane-induced one).
"""

from __future__ import annotations

import numpy as np

from pipeline.camera_model import CameraTrack, rotation_yaw_pitch_roll

CAMERA_MODES = ("static", "pan", "zoom", "panzoom", "handheld")


def _smooth_follow(target: np.ndarray, lag_frames: float) -> np.ndarray:
    """A camera operator following `target`: two cascaded exponential smoothers (critically
    damped, no jerk), lagging by about `lag_frames`."""
    out = np.asarray(target, dtype=np.float64).copy()
    if lag_frames <= 0:
        return out
    a = 1.0 / (1.0 + lag_frames / 2.0)
    for _ in range(2):
        acc = out[0]
        for k in range(len(out)):
            acc += a * (out[k] - acc)
            out[k] = acc
    return out


def _smooth_shake(rng: np.random.Generator, frames: int, amplitude: float, periods: tuple[float, ...]) -> np.ndarray:
    """Sum of sinusoids with random phases: smooth, seeded, zero-mean shake of (frames,)."""
    k = np.arange(frames)
    out = np.zeros(frames)
    for p in periods:
        out += np.sin(2 * np.pi * k / p + rng.uniform(0, 2 * np.pi)) * rng.uniform(0.5, 1.0)
    return amplitude * out / max(len(periods), 1)


def camera_path(
    mode: str,
    frames: int,
    width: int,
    height: int,
    focal_px: float,
    eye: np.ndarray,
    follow_x: np.ndarray,
    rng: np.random.Generator,
) -> CameraTrack:
    """A camera track for `mode`.

    Args:
        mode: one of CAMERA_MODES.
        frames: number of frames.
        width, height: raster.
        focal_px: base focal length in pixels.
        eye: (3,) camera centre, metres (looking towards -Z).
        follow_x: (frames,) world x of what a panning operator keeps in frame (the walker).
        rng: seeded generator (handheld shake).
    """
    if mode not in CAMERA_MODES:
        raise ValueError(f"camera mode {mode!r}; valid: {', '.join(CAMERA_MODES)}")
    eye = np.asarray(eye, dtype=np.float64)
    k = np.arange(frames, dtype=np.float64)
    t = k / max(frames - 1, 1)
    distance = eye[2]
    yaw = np.zeros(frames)
    pitch = np.zeros(frames)
    roll = np.zeros(frames)
    focal = np.full(frames, float(focal_px))
    centres = np.repeat(eye[None, :], frames, axis=0)
    if mode in ("pan", "panzoom", "handheld"):
        target = np.arctan2(-(np.asarray(follow_x) - eye[0]), distance)  # yaw > 0 turns left
        yaw = _smooth_follow(target, lag_frames=6.0)
    if mode in ("zoom", "panzoom"):
        # Zoom in by up to 35 % and back out: one smooth bump over the shot.
        focal = focal_px * (1.0 + 0.35 * np.sin(np.pi * t) ** 2)
    if mode == "panzoom":
        pitch = np.radians(2.0) * np.sin(2 * np.pi * t)
    if mode == "handheld":
        yaw = yaw + np.radians(_smooth_shake(rng, frames, 0.6, (23.0, 41.0, 67.0)))
        pitch = np.radians(_smooth_shake(rng, frames, 0.5, (19.0, 37.0, 71.0)))
        roll = np.radians(_smooth_shake(rng, frames, 0.4, (29.0, 53.0)))
        for axis, amp in ((0, 0.02), (1, 0.015), (2, 0.02)):
            centres[:, axis] += _smooth_shake(rng, frames, amp, (31.0, 47.0))
    mats = np.zeros((frames, 4, 4))
    for i in range(frames):
        mats[i, :3, :3] = rotation_yaw_pitch_roll(yaw[i], pitch[i], roll[i])
        mats[i, :3, 3] = centres[i]
        mats[i, 3, 3] = 1.0
    return CameraTrack(width, height, mats, focal, width / 2.0, height / 2.0)


def background_plane_corners(track: CameraTrack, plane_z: float, image_aspect: float, margin: float = 0.1) -> np.ndarray:
    """(4, 3) corners (BL, BR, TR, TL) of a plane at z = plane_z that covers every frame's view.

    The plane has the background image's aspect (`image_aspect` = width / height) so the
    photograph is not stretched, and a `margin` (fraction) beyond the union of all views.
    """
    xs, ys = [], []
    corners_px = np.array([[0, 0], [track.width, 0], [track.width, track.height], [0, track.height]], dtype=np.float64)
    for k in range(track.frame_count):
        m = track.cam_to_world[k]
        f = track.focal_px[k]
        rays_cam = np.stack(
            [(corners_px[:, 0] - track.cx) / f, -(corners_px[:, 1] - track.cy) / f, -np.ones(4)], axis=1
        )
        rays = rays_cam @ m[:3, :3].T
        origin = m[:3, 3]
        s = (plane_z - origin[2]) / rays[:, 2]
        if np.any(s <= 0):
            raise ValueError("a camera corner ray never reaches the background plane")
        hits = origin + s[:, None] * rays
        xs.extend(hits[:, 0])
        ys.extend(hits[:, 1])
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    w, h = (x1 - x0) * (1 + 2 * margin), (y1 - y0) * (1 + 2 * margin)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    if w / h < image_aspect:
        w = h * image_aspect
    else:
        h = w / image_aspect
    return np.array(
        [[cx - w / 2, cy - h / 2, plane_z], [cx + w / 2, cy - h / 2, plane_z],
         [cx + w / 2, cy + h / 2, plane_z], [cx - w / 2, cy + h / 2, plane_z]]
    )
