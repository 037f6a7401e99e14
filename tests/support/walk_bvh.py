"""Write a walkcap Motion as a BVH file, so tests can feed `--motion FILE.bvh` a walk they know.

The BVH skeleton is walkcap's own (one BVH joint per walkcap joint, offsets = the body's rest
offsets, local rotations = the Motion's), named the way `schemas.mocap.retarget` looks joints
up (LeftUpLeg, LeftLeg, LeftFoot, …), plus zero-rotation joints at the distal landmarks the
retargeter needs (Head top, LeftHand at the wrist, LeftToeBase at the toes). Metres, Y up.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from schemas.body import JOINT_INDEX, Body
from schemas.kinematics import quat_to_matrix
from schemas.motion import Motion

ORDER = "ZYX"
"""Euler channel order of every joint (scipy intrinsic order, as tests/test_retarget.py)."""

# (BVH name, parent BVH name, walkcap joint or None for a zero-rotation landmark joint)
_JOINTS = (
    ("Torso", None, "torso"),
    ("Neck", "Torso", "head"),
    ("Head", "Neck", None),
    ("LeftArm", "Torso", "l_upper_arm"),
    ("LeftForeArm", "LeftArm", "l_forearm"),
    ("LeftHand", "LeftForeArm", None),
    ("RightArm", "Torso", "r_upper_arm"),
    ("RightForeArm", "RightArm", "r_forearm"),
    ("RightHand", "RightForeArm", None),
    ("LeftUpLeg", "Torso", "l_thigh"),
    ("LeftLeg", "LeftUpLeg", "l_shank"),
    ("LeftFoot", "LeftLeg", "l_foot"),
    ("LeftToeBase", "LeftFoot", None),
    ("RightUpLeg", "Torso", "r_thigh"),
    ("RightLeg", "RightUpLeg", "r_shank"),
    ("RightFoot", "RightLeg", "r_foot"),
    ("RightToeBase", "RightFoot", None),
)

_LANDMARK_OFFSETS = {"Head": 0.125, "LeftHand": 0.200, "RightHand": 0.200, "LeftToeBase": 0.090, "RightToeBase": 0.090}
"""Distance (× height) of each landmark joint along its parent part's +Y axis."""


def motion_to_bvh(motion: Motion, body: Body) -> str:
    """BVH text of `motion` (joint-local rotations and root translation of walkcap's skeleton)."""
    offsets: dict[str, np.ndarray] = {}
    for name, parent, joint in _JOINTS:
        if joint is not None:
            offsets[name] = np.zeros(3) if parent is None else body.rest_offsets[JOINT_INDEX[joint]]
        else:
            offsets[name] = np.array([0.0, _LANDMARK_OFFSETS[name] * body.height_m, 0.0])
    children = {n: [c for c, p, _ in _JOINTS if p == n] for n, _, _ in _JOINTS}
    channels = " ".join(f"{a}rotation" for a in ORDER)
    lines = ["HIERARCHY"]

    def emit(name: str, depth: int) -> None:
        pad = "  " * depth
        parent = next(p for n, p, _ in _JOINTS if n == name)
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {' '.join(f'{v:.8f}' for v in offsets[name])}")
        lines.append(f"{pad}  CHANNELS {'6 Xposition Yposition Zposition ' if parent is None else '3 '}{channels}")
        for c in children[name]:
            emit(c, depth + 1)
        if not children[name]:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0.0 0.02 0.0", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit("Torso", 0)
    rot = quat_to_matrix(motion.rotations)  # (T, 12, 3, 3)
    euler = {joint: Rotation.from_matrix(rot[:, JOINT_INDEX[joint]]).as_euler(ORDER, degrees=True)
             for _, _, joint in _JOINTS if joint is not None}
    lines += ["MOTION", f"Frames: {motion.frame_count}", f"Frame Time: {1.0 / motion.fps:.8f}"]
    # BVH values follow the hierarchy's depth-first order.
    dfs: list[str] = []

    def walk(name: str) -> None:
        dfs.append(name)
        for c in children[name]:
            walk(c)

    walk("Torso")
    joint_of = {n: j for n, _, j in _JOINTS}
    for k in range(motion.frame_count):
        values = list(motion.translations[k, JOINT_INDEX["torso"]])
        for name in dfs:
            j = joint_of[name]
            values += list(euler[j][k]) if j is not None else [0.0, 0.0, 0.0]
        lines.append(" ".join(f"{v:.6f}" for v in values))
    return "\n".join(lines) + "\n"


def prior_walk_bvh(path, fps: float = 60.0, seconds: float = 3.0, period_s: float = 1.1,
                   height_m: float = 1.70) -> str:
    """Write a gait-prior walk (towards +X, grounded) as a BVH file at `path`; returns the path."""
    from schemas.gait import load_gait_prior
    from schemas.motion import prior_motion

    body = Body(height_m)
    frames = round(seconds * fps) + 1
    motion, _ = prior_motion(load_gait_prior(), body, frames, fps, period_s * fps, phase=0.3)
    with open(path, "w") as fh:
        fh.write(motion_to_bvh(motion, body))
    return str(path)
