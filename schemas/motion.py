"""Walker motion as joint-local transforms per frame: what a SkelAnimation holds.

A `Motion` is the joint-local rotation of every joint and the joint-local translation (the root
joint's is its skeleton-space position, the others are the rigid bone offsets) at a fixed
frame rate. It is what capture stages produce, what `walkcap synth` animates, what BVH import
yields and what the USD layer stores, so conversions between them are lossless.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.body import JOINT_INDEX, Body
from schemas.gait import GaitPrior
from schemas.geometry import part_mesh
from schemas.kinematics import (
    forward_kinematics,
    quat_slerp,
    sagittal_to_local_rotations,
)


@dataclass(frozen=True)
class Motion:
    """Joint-local animation of the 12-joint walker.

    Attributes:
        fps: frames per second.
        rotations: (T, 12, 4) float64 unit quaternions (w, x, y, z), joint-local.
        translations: (T, 12, 3) float64 metres, joint-local (root: skeleton space).
    """

    fps: float
    rotations: np.ndarray
    translations: np.ndarray

    def __post_init__(self) -> None:
        r, t = np.asarray(self.rotations), np.asarray(self.translations)
        if r.ndim != 3 or r.shape[1:] != (12, 4):
            raise ValueError(f"rotations must be (T, 12, 4), got {r.shape}")
        if t.shape != r.shape[:2] + (3,):
            raise ValueError(f"translations must be {r.shape[:2] + (3,)}, got {t.shape}")
        if not (np.isfinite(r).all() and np.isfinite(t).all()):
            raise ValueError("motion holds non-finite values")
        if not (self.fps > 0 and np.isfinite(self.fps)):
            raise ValueError(f"fps must be positive, got {self.fps!r}")

    @property
    def frame_count(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def duration_s(self) -> float:
        return (self.frame_count - 1) / self.fps

    def joint_world(self) -> tuple[np.ndarray, np.ndarray]:
        """Skeleton-space joint rotations (T, 12, 3, 3) and positions (T, 12, 3)."""
        return forward_kinematics(self.rotations, self.translations)

    def sample(self, times_s: np.ndarray) -> Motion:
        """The motion at arbitrary times (seconds from frame 0), clamped to its span.

        Rotations are slerped, translations linearly interpolated; the result's fps is
        inferred from the spacing of `times_s` (which must be uniform and increasing).
        """
        times_s = np.asarray(times_s, dtype=np.float64)
        if times_s.ndim != 1 or len(times_s) < 1:
            raise ValueError("times must be a non-empty 1-D array")
        x = np.clip(times_s * self.fps, 0.0, self.frame_count - 1)
        i0 = np.minimum(np.floor(x).astype(np.int64), self.frame_count - 1)
        i1 = np.minimum(i0 + 1, self.frame_count - 1)
        w = x - i0
        rot = quat_slerp(self.rotations[i0], self.rotations[i1], np.broadcast_to(w[:, None], (len(x), 12)))
        tr = (1.0 - w)[:, None, None] * self.translations[i0] + w[:, None, None] * self.translations[i1]
        fps = 1.0 / np.median(np.diff(times_s)) if len(times_s) > 1 else self.fps
        return Motion(fps=float(fps), rotations=rot, translations=tr)

    def resample(self, fps: float, frame_count: int | None = None, start_s: float = 0.0) -> Motion:
        """The motion at a new frame rate: frame k shows time start_s + k / fps."""
        if frame_count is None:
            frame_count = int(np.floor((self.duration_s - start_s) * fps + 1e-9)) + 1
        return self.sample(start_s + np.arange(frame_count) / fps).with_fps(fps)

    def with_fps(self, fps: float) -> Motion:
        return Motion(fps=float(fps), rotations=self.rotations, translations=self.translations)

    def slice(self, start: int, stop: int) -> Motion:
        return Motion(self.fps, self.rotations[start:stop], self.translations[start:stop])


def sole_points(body: Body) -> tuple[np.ndarray, np.ndarray]:
    """Points on the underside of each foot mesh, joint-local: (left (N, 3), right (N, 3))."""
    out = []
    for name in ("l_foot", "r_foot"):
        mesh = part_mesh(body.part(JOINT_INDEX[name]))
        # The foot frame's +X points down at rest: keep the lower half of the mesh.
        pts = mesh.points
        out.append(pts[pts[:, 0] >= np.median(pts[:, 0])])
    return out[0], out[1]


def lowest_foot_height(motion: Motion, body: Body) -> np.ndarray:
    """(T,) lowest height (skeleton-space y, metres) reached by either foot's sole per frame."""
    rot, pos = motion.joint_world()
    lows = []
    for name, pts in zip(("l_foot", "r_foot"), sole_points(body)):
        j = JOINT_INDEX[name]
        world = np.einsum("tab,nb->tna", rot[:, j], pts) + pos[:, j, None, :]
        lows.append(world[..., 1].min(axis=1))
    return np.minimum(lows[0], lows[1])


def place_on_ground(motion: Motion, body: Body, per_frame: bool = True) -> Motion:
    """Shift the root vertically so that the lowest sole point touches y = 0.

    `per_frame=True` grounds every frame (the stance foot carries the walker: vertical bob
    follows from the leg geometry); `False` applies one offset to the whole motion (keeps
    the source's own bob, e.g. for mocap, with its lowest point on the ground).
    """
    low = lowest_foot_height(motion, body)
    shift = low if per_frame else np.full_like(low, low.min())
    tr = motion.translations.copy()
    tr[:, JOINT_INDEX["torso"], 1] -= shift
    return Motion(motion.fps, motion.rotations, tr)


def prior_motion(
    prior: GaitPrior,
    body: Body,
    frame_count: int,
    fps: float,
    period_frames: float,
    phase: float = 0.0,
    direction: int = 1,
    start_x: float = 0.0,
    plane_z: float = 0.0,
) -> tuple[Motion, np.ndarray]:
    """A walk driven by the gait prior: Θ(k) = Θ_prior(p(k)), p(k) = phase + k / period.

    The walker walks along ±X (direction +1 or -1) in the plane z = `plane_z` at the prior's
    stride length (scaled by this body's leg length) per cycle, grounded per frame.

    Returns:
        (motion, p) with p (T,) the pose of every frame in [0, 1).
    """
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    if not period_frames > 1:
        raise ValueError(f"period must be more than 1 frame, got {period_frames!r}")
    k = np.arange(frame_count, dtype=np.float64)
    p = np.mod(phase + k / period_frames, 1.0)
    theta = prior.theta(p)
    heading = 0.0 if direction > 0 else np.pi
    rot = sagittal_to_local_rotations(theta, heading)
    tr = np.broadcast_to(body.rest_offsets, (frame_count, 12, 3)).copy()
    speed = prior.stride_per_leg * body.leg_length_m / period_frames  # metres per frame
    tr[:, 0, 0] = start_x + direction * speed * k
    tr[:, 0, 2] = plane_z
    motion = place_on_ground(Motion(fps, rot, tr), body, per_frame=True)
    return motion, p
