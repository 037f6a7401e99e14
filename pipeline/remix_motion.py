"""The numerical core of `walkcap remix --motion/--period`: a walk placed on a capture's ground.

Pure numpy over `schemas.motion.Motion`; no USD (pipeline.remix reads the stages and authors the
layer). A remixed walk is built in four steps:

1. **A canonical walk.** The new motion (a retargeted BVH, another stage's animation, or the
   capture's own for a retime) on the capture's body: bone offsets are the capture body's, the
   root's path is scaled by the ratio of leg lengths (so strides fit the new legs), and the walk
   is turned to travel along +X from x = z = 0 (`schemas.mocap.retarget.align_walk`).
2. **Retimed and extended by whole gait cycles.** Frame k of the capture shows the walk at time
   (k - anchor) / fps · rate; rate = 1 keeps the motion's own timing, and `--period P` sets
   rate = (the walk's own period in capture frames) / P. Rotations are slerped between the
   walk's frames (`Motion.sample`) and the root's path is scaled by the same rate, so a cycle
   still covers the same ground: the stride length is kept and the speed follows the period.
   Times outside the walk are mapped into its span of whole cycles (first to last left heel
   strike) with the root advanced by that span's displacement per repetition, backwards as well
   as forwards (a walker that has to be on screen before the capture's walker appears walks in).
3. **On the ground.** Every frame is grounded on its own (`place_on_ground(per_frame=True)`):
   in walking there is always a foot on the ground, so the lowest sole point is the stance foot
   and it is put exactly on y = 0. Mocap's own vertical bob comes out of the leg geometry again.
4. **In the capture.** The capture's walking line (`capture_line`): the direction of the
   captured root track over the frames where the walker is seen, and its position at the first
   such frame (the anchor). The canonical walk is turned about +Y onto that direction and moved
   so that at the anchor frame its root is where the captured walker's root is (in plan view;
   height comes from the grounding), on the capture's ground (world y = 0: preprocess puts the
   ground there, and a synthetic truth stage has it there too).

The gait of the result (`GaitTrack`): p(k) from the walk's left heel strikes (p = 0 at each, the
walkcap schema's convention), the period and phase of the least-squares line through the
unwrapped p(k), and anchor / complement-anchor frames nearest to p = 0 / ½.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.body import JOINT_INDEX, Body
from schemas.kinematics import (
    matrix_to_quat,
    quat_about_y,
    quat_multiply,
    quat_slerp,
    quat_to_matrix,
)
from schemas.mocap.retarget import align_walk, gait_pose_track, left_heel_strikes
from schemas.motion import Motion, place_on_ground

ROOT = JOINT_INDEX["torso"]

MIN_TRAVEL_M = 0.2
"""A captured root that moves less than this (plan view) over its visible frames gives no
walking direction of its own; the walker's facing direction is used instead."""


@dataclass(frozen=True)
class CaptureLine:
    """Where the captured walker walks (world space, metres).

    Attributes:
        start: (3,) the captured root at `anchor` (its y is not used: the walk is grounded).
        direction: (3,) unit horizontal walking direction (y = 0).
        anchor: the frame at which the new walker is put at `start` (the first frame where the
            captured walker is seen).
        ground_y: world height of the ground.
    """

    start: np.ndarray
    direction: np.ndarray
    anchor: int
    ground_y: float = 0.0

    @property
    def heading(self) -> float:
        """Radians about +Y taking +X onto `direction` (0: +X, π: -X)."""
        return float(np.arctan2(-self.direction[2], self.direction[0]))


@dataclass(frozen=True)
class GaitTrack:
    """The gait of a walk over the capture's frames.

    Attributes:
        pose: (T,) p(k) in [0, 1).
        period_frames: gait cycle in frames (slope of the line through the unwrapped p).
        phase: p at frame 0 of that line, in [0, 1).
        anchors: frames nearest to each p = 0 crossing.
        complement_anchors: frames nearest to each p = ½ crossing.
    """

    pose: np.ndarray
    period_frames: float
    phase: float
    anchors: list[int]
    complement_anchors: list[int]


def _horizontal_unit(v: np.ndarray) -> np.ndarray | None:
    h = np.array([v[0], 0.0, v[2]], dtype=np.float64)
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else None


def capture_line(root: np.ndarray, forward: np.ndarray, visible: np.ndarray | None = None) -> CaptureLine:
    """The captured walker's line from its root track.

    Args:
        root: (T, 3) world root (torso centre) positions, metres.
        forward: (T, 3) world facing direction of the root per frame (the root's local +X).
        visible: (T,) bool, frames where the captured walker is seen; None or none true: all.

    Returns:
        The walking line: direction of the principal axis of the visible root positions in
        plan view, signed by their first → last displacement (the facing direction when the
        root moves less than MIN_TRAVEL_M), anchored at the first visible frame.
    """
    root = np.asarray(root, dtype=np.float64)
    forward = np.asarray(forward, dtype=np.float64)
    if root.ndim != 2 or root.shape[1] != 3 or forward.shape != root.shape:
        raise ValueError(f"root and forward must both be (T, 3), got {root.shape} and {forward.shape}")
    idx = np.arange(len(root))
    if visible is not None and np.asarray(visible, dtype=bool).any():
        idx = idx[np.asarray(visible, dtype=bool)]
    plan = root[idx][:, [0, 2]]
    travel = plan[-1] - plan[0]
    direction = None
    if np.linalg.norm(travel) >= MIN_TRAVEL_M and len(plan) >= 2:
        centred = plan - plan.mean(axis=0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        axis = axis if axis @ travel >= 0 else -axis
        direction = np.array([axis[0], 0.0, axis[1]])
    if direction is None:
        direction = _horizontal_unit(forward[idx].mean(axis=0))
    if direction is None:
        raise ValueError("the captured walker neither moves nor faces a horizontal direction")
    return CaptureLine(start=root[idx[0]].copy(), direction=direction, anchor=int(idx[0]))


def motion_in_world(motion: Motion, skel_to_world: np.ndarray) -> Motion:
    """`motion` (skeleton space) with its root taken to world space by (T, 4, 4) rigid matrices."""
    m = np.asarray(skel_to_world, dtype=np.float64)
    _check_rigid(m)
    rot = motion.rotations.copy()
    tr = motion.translations.copy()
    root_r = np.einsum("tab,tbc->tac", m[:, :3, :3], quat_to_matrix(motion.rotations[:, ROOT]))
    rot[:, ROOT] = _continuous(matrix_to_quat(root_r))
    tr[:, ROOT] = np.einsum("tab,tb->ta", m[:, :3, :3], motion.translations[:, ROOT]) + m[:, :3, 3]
    return Motion(motion.fps, rot, tr)


def motion_in_skeleton(motion: Motion, skel_to_world: np.ndarray) -> Motion:
    """The inverse of `motion_in_world`: a world-space root taken back to skeleton space."""
    m = np.asarray(skel_to_world, dtype=np.float64)
    _check_rigid(m)
    inv = np.linalg.inv(m)
    return motion_in_world(motion, inv)


def _check_rigid(m: np.ndarray) -> None:
    if m.ndim != 3 or m.shape[1:] != (4, 4):
        raise ValueError(f"skeleton-to-world matrices must be (T, 4, 4), got {m.shape}")
    r = m[:, :3, :3]
    if not np.allclose(np.einsum("tba,tbc->tac", r, r), np.eye(3), atol=1e-6):
        raise ValueError("the skeleton's transform is not rigid (scaled or sheared)")


def _continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs along time so consecutive samples are in one hemisphere."""
    q = q.copy()
    for t in range(1, len(q)):
        if np.dot(q[t], q[t - 1]) < 0:
            q[t] = -q[t]
    return q


def canonical_walk(motion_world: Motion, source_body: Body, body: Body) -> Motion:
    """A walk on `body`, travelling along +X from x = z = 0 and standing on y = 0.

    Args:
        motion_world: the source walk with its root in world space (Y up), any heading.
        source_body: the body whose bone offsets and legs `motion_world` was made for.
        body: the capture's body: its bone offsets replace the source's, and the root's path
            is scaled by body / source leg length.

    Raises:
        ValueError: the walk does not travel horizontally.
    """
    scale = body.leg_length_m / source_body.leg_length_m
    tr = np.broadcast_to(body.rest_offsets, motion_world.translations.shape).copy()
    tr[:, ROOT] = motion_world.translations[:, ROOT] * scale
    return align_walk(Motion(motion_world.fps, motion_world.rotations, tr), direction=1, body=body)


def periodic_sample(walk: Motion, times_s: np.ndarray) -> tuple[Motion, np.ndarray]:
    """The walk at any times (seconds from its frame 0), extended by whole gait cycles.

    Inside [0, duration] the walk is sampled as it is (slerp between frames). Outside, a time is
    shifted by whole spans of the walk's first → last left heel strike into that span, and the
    root is advanced (or set back) by the span's horizontal displacement per shift.

    Returns:
        (motion at `times_s`, its fps inferred from their spacing; p(t) (T,) in [0, 1)).

    Raises:
        ValueError: the walk holds less than one full gait cycle.
    """
    t = np.asarray(times_s, dtype=np.float64)
    strikes = left_heel_strikes(walk)
    a, b = strikes[0] / walk.fps, strikes[-1] / walk.fps
    span = b - a
    reps = np.zeros_like(t)
    after, before = t > walk.duration_s, t < 0.0
    reps[after] = np.ceil((t[after] - b) / span)
    reps[before] = -np.ceil((a - t[before]) / span)
    local = t - reps * span
    rot, tr = _sample(walk, local)
    _, ends = _sample(walk, np.array([a, b]))
    step = ends[1, ROOT] - ends[0, ROOT]
    step[1] = 0.0
    tr[:, ROOT] += reps[:, None] * step
    pose_src, _ = gait_pose_track(walk)
    unwrapped = np.unwrap(pose_src * 2 * np.pi) / (2 * np.pi)
    frames = np.clip(local * walk.fps, 0.0, walk.frame_count - 1)
    pose = np.mod(np.interp(frames, np.arange(walk.frame_count), unwrapped), 1.0)
    fps = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 and np.median(np.diff(t)) > 0 else walk.fps
    return Motion(fps, rot, tr), pose


def _sample(walk: Motion, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rotations (T, 12, 4), translations (T, 12, 3)) of `walk` at times within its span:
    slerp between neighbouring frames, as `Motion.sample`, for times in any order."""
    x = np.clip(np.asarray(times_s, dtype=np.float64) * walk.fps, 0.0, walk.frame_count - 1)
    i0 = np.minimum(np.floor(x).astype(np.int64), walk.frame_count - 1)
    i1 = np.minimum(i0 + 1, walk.frame_count - 1)
    w = x - i0
    rot = quat_slerp(walk.rotations[i0], walk.rotations[i1], np.broadcast_to(w[:, None], (len(x), 12)))
    tr = (1.0 - w)[:, None, None] * walk.translations[i0] + w[:, None, None] * walk.translations[i1]
    return rot, tr


def walk_period_s(walk: Motion) -> float:
    """Mean gait cycle of a walk (left heel strike to left heel strike), seconds."""
    return gait_pose_track(walk)[1]


def retimed_walk(
    walk: Motion,
    body: Body,
    frame_count: int,
    fps: float,
    anchor: int = 0,
    period_frames: float | None = None,
) -> tuple[Motion, np.ndarray]:
    """The canonical walk (on `body`) over the capture's frames, retimed, extended, grounded
    per frame.

    Frame k shows the walk at (k - anchor) / fps · rate (rate = 1, or the walk's own period in
    frames at `fps` over `period_frames`); the root's path is that of the walk at those times, so
    the stride length is the walk's own whatever the rate.

    Returns:
        (Motion at `fps` with `frame_count` frames, canonical frame; p(k) (T,) in [0, 1)).
    """
    if frame_count < 1:
        raise ValueError(f"need at least one frame, got {frame_count}")
    rate = 1.0
    if period_frames is not None:
        if not period_frames > 1.0:
            raise ValueError(f"period must be more than 1 frame, got {period_frames!r}")
        rate = walk_period_s(walk) * fps / float(period_frames)
    times = (np.arange(frame_count, dtype=np.float64) - anchor) / fps * rate
    motion, pose = periodic_sample(walk, times)
    motion = place_on_ground(motion.with_fps(fps), body, per_frame=True)
    return motion, pose


def place_on_line(walk: Motion, line: CaptureLine) -> Motion:
    """The canonical, grounded walk put on the capture's line (world space root).

    Turned about +Y by the line's heading; moved so that its root at `line.anchor` is at
    `line.start` in plan view; its heights kept above `line.ground_y`.
    """
    heading = line.heading
    turn = quat_about_y(np.array(heading))
    c, s = np.cos(heading), np.sin(heading)
    ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    root = walk.translations[:, ROOT]
    anchor = int(np.clip(line.anchor, 0, walk.frame_count - 1))
    plan = root - root[anchor]
    plan[:, 1] = 0.0
    world = plan @ ry.T + np.array([line.start[0], 0.0, line.start[2]])
    world[:, 1] = root[:, 1] + line.ground_y
    rot = walk.rotations.copy()
    rot[:, ROOT] = quat_multiply(np.broadcast_to(turn, rot[:, ROOT].shape), rot[:, ROOT])
    tr = walk.translations.copy()
    tr[:, ROOT] = world
    return Motion(walk.fps, rot, tr)


def gait_track(pose: np.ndarray) -> GaitTrack:
    """Period, phase and anchors of a per-frame pose track p(k) in [0, 1)."""
    pose = np.asarray(pose, dtype=np.float64)
    k = np.arange(len(pose), dtype=np.float64)
    u = np.unwrap(pose * 2 * np.pi) / (2 * np.pi)
    if len(pose) >= 2:
        slope, intercept = np.polyfit(k, u, 1)
    else:
        slope, intercept = 0.0, float(u[0]) if len(u) else 0.0
    period = float(1.0 / slope) if slope > 1e-9 else 0.0
    return GaitTrack(
        pose=np.mod(pose, 1.0),
        period_frames=period,
        phase=float(np.mod(intercept, 1.0)),
        anchors=crossing_frames(u, 0.0),
        complement_anchors=crossing_frames(u, 0.5),
    )


def crossing_frames(unwrapped: np.ndarray, target: float) -> list[int]:
    """Frames nearest to each time the increasing unwrapped pose u(k) passes m + `target`
    (m integer), within the track; sorted, unique."""
    u = np.asarray(unwrapped, dtype=np.float64)
    if len(u) < 2:
        return []
    out = set()
    for m in range(int(np.floor(u.min() - target)), int(np.ceil(u.max() - target)) + 1):
        level = m + target
        i = np.nonzero((u[:-1] <= level) & (u[1:] > level))[0]
        for j in i:
            out.add(int(j if level - u[j] <= u[j + 1] - level else j + 1))
        if u[0] == level:
            out.add(0)
    return sorted(out)


__all__ = [
    "CaptureLine", "GaitTrack", "canonical_walk", "capture_line", "crossing_frames", "gait_track",
    "motion_in_skeleton", "motion_in_world", "periodic_sample", "place_on_line", "retimed_walk",
    "walk_period_s",
]
