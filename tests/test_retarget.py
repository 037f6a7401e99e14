"""BVH → Motion retargeting (schemas.mocap.retarget).

Synthetic BVH files written here: two files with different rest poses, channel orders and units
but the same world motion must retarget to the same Motion; name aliases; clear errors. The Xia
walk (shared_data) checks segment directions, knee range, alignment and resampling on real data.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from schemas.body import JOINT_INDEX, Body
from schemas.mocap.bvh import parse_bvh, read_bvh
from schemas.mocap.retarget import align_walk, bvh_to_motion, load_bvh_motion, resolve_bvh_landmarks
from schemas.mocap.sagittal import Landmarks, sagittal_angles
from schemas.motion import Motion, lowest_foot_height

# (name, parent, rest offset in metres) of a CMU-like skeleton in a T-pose, facing +Z, left at +X.
SKELETON = (
    ("Hips", None, (0.0, 0.0, 0.0)),
    ("LeftUpLeg", "Hips", (0.09, -0.06, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -0.42, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -0.41, 0.0)),
    ("LeftToeBase", "LeftFoot", (0.0, -0.05, 0.13)),
    ("RightUpLeg", "Hips", (-0.09, -0.06, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -0.42, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -0.41, 0.0)),
    ("RightToeBase", "RightFoot", (0.0, -0.05, 0.13)),
    ("Spine", "Hips", (0.0, 0.12, 0.0)),
    ("Spine1", "Spine", (0.0, 0.22, 0.0)),
    ("Neck", "Spine1", (0.0, 0.2, 0.0)),
    ("Head", "Neck", (0.0, 0.1, 0.02)),
    ("LeftShoulder", "Spine1", (0.04, 0.16, 0.0)),
    ("LeftArm", "LeftShoulder", (0.14, 0.0, 0.0)),
    ("LeftForeArm", "LeftArm", (0.28, 0.0, 0.0)),
    ("LeftHand", "LeftForeArm", (0.25, 0.0, 0.0)),
    ("RightShoulder", "Spine1", (-0.04, 0.16, 0.0)),
    ("RightArm", "RightShoulder", (-0.14, 0.0, 0.0)),
    ("RightForeArm", "RightArm", (-0.28, 0.0, 0.0)),
    ("RightHand", "RightForeArm", (-0.25, 0.0, 0.0)),
)
END_SITES = {"LeftToeBase": (0.0, 0.0, 0.05), "RightToeBase": (0.0, 0.0, 0.05), "Head": (0.0, 0.15, 0.0),
             "LeftHand": (0.08, 0.0, 0.0), "RightHand": (-0.08, 0.0, 0.0)}
NAMES = [s[0] for s in SKELETON]
PARENT = {n: p for n, p, _ in SKELETON}
FRAMES = 24


def _local_rotations_a() -> dict[str, np.ndarray]:
    """A walk-like motion in rest pose A: (FRAMES, 3, 3) local rotations per joint."""
    rng = np.random.default_rng(7)
    t = np.arange(FRAMES) / 12.0
    out = {}
    for name in NAMES:
        amp = rng.uniform(-25.0, 25.0, size=3)
        phase = rng.uniform(0, 2 * np.pi, size=3)
        euler = amp[None, :] * np.sin(2 * np.pi * t[:, None] + phase[None, :])
        if name.endswith("Arm") and "Fore" not in name:
            euler[:, 2] += -75.0 if name.startswith("Left") else 75.0  # arms down from the T-pose
        out[name] = Rotation.from_euler("ZYX", euler, degrees=True).as_matrix()
    return out


def _write_bvh(offsets: dict[str, np.ndarray], ends: dict[str, np.ndarray], local: dict[str, np.ndarray],
               root_pos: np.ndarray, order: str, frame_time: float = 1 / 120) -> str:
    """BVH text: every joint has rotation channels in Euler `order` (e.g. "ZYX"); root has position."""
    lines = ["HIERARCHY"]
    children = {n: [c for c in NAMES if PARENT[c] == n] for n in NAMES}
    rot_channels = " ".join(f"{a}rotation" for a in order)

    def emit(name: str, depth: int) -> None:
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if PARENT[name] is None else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {' '.join(f'{v:.10f}' for v in offsets[name])}")
        if PARENT[name] is None:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition {rot_channels}")
        else:
            lines.append(f"{pad}  CHANNELS 3 {rot_channels}")
        for c in children[name]:
            emit(c, depth + 1)
        if name in ends:
            lines.extend([f"{pad}  End Site", f"{pad}  {{",
                          f"{pad}    OFFSET {' '.join(f'{v:.10f}' for v in ends[name])}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    emit("Hips", 0)
    lines += ["MOTION", f"Frames: {FRAMES}", f"Frame Time: {frame_time:.6f}"]
    for k in range(FRAMES):
        values = list(root_pos[k])
        for name in NAMES:
            values += list(Rotation.from_matrix(local[name][k]).as_euler(order, degrees=True))
        lines.append(" ".join(f"{v:.10f}" for v in values))
    return "\n".join(lines) + "\n"


def _root_positions() -> np.ndarray:
    t = np.arange(FRAMES) / 120.0
    return np.stack([0.05 * np.sin(9 * t), 0.95 + 0.02 * np.cos(14 * t), 1.3 * t], axis=1)


def bvh_rest_a(world: np.ndarray | None = None, local: dict[str, np.ndarray] | None = None) -> str:
    """Rest pose A; `world` (3, 3) optionally turns the whole capture (root rotation and path)."""
    offsets = {n: np.asarray(o) for n, _, o in SKELETON}
    ends = {n: np.asarray(o) for n, o in END_SITES.items()}
    local = dict(_local_rotations_a() if local is None else local)
    root_pos = _root_positions()
    if world is not None:
        local["Hips"] = world @ local["Hips"]
        root_pos = root_pos @ world.T
    return _write_bvh(offsets, ends, local, root_pos, "ZYX")


def bvh_rest_b(unit: float = 100.0) -> str:
    """The same world motion from another rest pose (each joint's frame turned by a constant
    S_j), another channel order and centimetres: offsets o' = S_parent·o, local rotations
    L' = S_parent · L · S_jᵀ."""
    rng = np.random.default_rng(11)
    s = {n: Rotation.from_rotvec(rng.uniform(-1.2, 1.2, size=3)).as_matrix() for n in NAMES}
    local_a = _local_rotations_a()
    offsets, local = {}, {}
    for n, p, o in SKELETON:
        sp = np.eye(3) if p is None else s[p]
        offsets[n] = unit * (sp @ np.asarray(o))
        local[n] = sp @ local_a[n] @ s[n].T
    ends = {n: unit * (s[n] @ np.asarray(o)) for n, o in END_SITES.items()}
    return _write_bvh(offsets, ends, local, unit * _root_positions(), "YXZ")


def _same_motion(a: Motion, b: Motion) -> None:
    assert a.frame_count == b.frame_count and a.fps == b.fps
    dots = np.abs(np.sum(a.rotations * b.rotations, axis=-1))
    assert dots.min() > 1 - 1e-9, "joint rotations differ"
    np.testing.assert_allclose(a.translations, b.translations, atol=1e-7)


def test_rest_pose_channel_order_and_unit_do_not_matter() -> None:
    body = Body()
    bvh_a, bvh_b = parse_bvh(bvh_rest_a()), parse_bvh(bvh_rest_b())
    assert bvh_a.joints[1].offset != bvh_b.joints[1].offset  # genuinely different rest poses
    _same_motion(bvh_to_motion(bvh_a, body), bvh_to_motion(bvh_b, body))


def test_part_axes_follow_segments_and_lateral_axis() -> None:
    body = Body(1.8)
    bvh = parse_bvh(bvh_rest_a())
    motion = bvh_to_motion(bvh, body)
    assert motion.fps == 120.0
    rot, pos = motion.joint_world()
    from schemas.mocap.bvh import bvh_world_positions

    world = bvh_world_positions(bvh)
    w = {n: world[:, bvh.index(n)] for n in bvh.names}
    thigh = w["LeftLeg"] - w["LeftUpLeg"]
    thigh /= np.linalg.norm(thigh, axis=1, keepdims=True)
    np.testing.assert_allclose(rot[:, JOINT_INDEX["l_thigh"], :, 1], thigh, atol=1e-9)
    hips = w["RightUpLeg"] - w["LeftUpLeg"]
    # The thigh's +Z lies in the plane of the segment and the hips' left→right vector.
    z = rot[:, JOINT_INDEX["l_thigh"], :, 2]
    assert (np.einsum("ta,ta->t", z, hips) > 0).all()
    np.testing.assert_allclose(np.einsum("ta,ta->t", z, np.cross(thigh, hips)), 0.0, atol=1e-9)
    # Scale: our leg over the BVH's, applied to the torso centre.
    bvh_leg = 0.42 + 0.41
    centre = 0.25 * (w["LeftUpLeg"] + w["RightUpLeg"] + w["LeftArm"] + w["RightArm"])
    np.testing.assert_allclose(pos[:, 0], centre * body.leg_length_m / bvh_leg, atol=1e-9)
    det = np.linalg.det(rot)
    np.testing.assert_allclose(det, 1.0, atol=1e-9)


def test_z_up_files_are_turned_to_y_up() -> None:
    body = Body()
    to_z_up = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # +Y → +Z
    z_up = parse_bvh(bvh_rest_a(world=to_z_up))
    _same_motion(bvh_to_motion(parse_bvh(bvh_rest_a()), body), bvh_to_motion(z_up, body, up="Z"))
    with pytest.raises(ValueError, match="up axis"):
        bvh_to_motion(z_up, body, up="X")


def test_arms_through_a_t_pose_stay_finite_and_untwisted() -> None:
    """Frame 0 is the T-pose (arms along the lateral axis: the lateral reference is useless);
    the arms then lower steadily. The twist must come out continuous, not jump."""
    local = {n: np.broadcast_to(np.eye(3), (FRAMES, 3, 3)).copy() for n in NAMES}
    lower = np.linspace(0.0, 70.0, FRAMES)
    local["LeftArm"] = Rotation.from_euler("z", -lower[:, None], degrees=True).as_matrix()
    local["RightArm"] = Rotation.from_euler("z", lower[:, None], degrees=True).as_matrix()
    bvh = parse_bvh(bvh_rest_a(local=local))
    motion = bvh_to_motion(bvh, Body())
    rot, _ = motion.joint_world()
    from schemas.mocap.bvh import bvh_world_positions

    world = bvh_world_positions(bvh)
    for side, arm, fore in (("l", "LeftArm", "LeftForeArm"), ("r", "RightArm", "RightForeArm")):
        seg = world[:, bvh.index(fore)] - world[:, bvh.index(arm)]
        seg /= np.linalg.norm(seg, axis=1, keepdims=True)
        j = JOINT_INDEX[f"{side}_upper_arm"]
        np.testing.assert_allclose(rot[:, j, :, 1], seg, atol=1e-9)
        # The arm swings in the frontal plane: its +Z (lateral of the part) must stay in the
        # frontal plane too, i.e. keep the same forward (+Z of the BVH here) component 0 ...
        np.testing.assert_allclose(rot[:, j, 2, 2], 0.0, atol=1e-6)
        # ... and turn smoothly with the arm (no flip between frames).
        step = np.degrees(np.arccos(np.clip(np.sum(rot[1:, j, :, 2] * rot[:-1, j, :, 2], axis=-1), -1, 1)))
        assert step.max() < 10.0


def test_common_aliases_are_accepted() -> None:
    text = bvh_rest_a()
    renames = {"LeftUpLeg": "LeftHip", "LeftLeg": "LeftKnee", "LeftFoot": "LeftAnkle", "LeftToeBase": "LeftToe",
               "LeftArm": "LeftUpArm", "LeftForeArm": "LeftElbow", "LeftHand": "LeftWrist",
               "RightUpLeg": "mixamorig:RightUpLeg", "RightLeg": "R_Knee", "Head": "head"}
    aliased = text
    for old, new in renames.items():
        aliased = re.sub(rf"JOINT {old}\b", f"JOINT {new}", aliased)
    body = Body()
    resolved = resolve_bvh_landmarks(parse_bvh(aliased))
    assert parse_bvh(aliased).joints[resolved["l_knee"]].name == "LeftKnee"
    assert parse_bvh(aliased).joints[resolved["l_shoulder"]].name == "LeftUpArm"  # not the clavicle
    _same_motion(bvh_to_motion(parse_bvh(text), body), bvh_to_motion(parse_bvh(aliased), body))


def test_missing_joints_are_named() -> None:
    text = re.sub(r"JOINT LeftForeArm\b", "JOINT Gizmo", bvh_rest_a())
    text = re.sub(r"JOINT Neck\b", "JOINT Throat", text)
    with pytest.raises(ValueError) as err:
        bvh_to_motion(parse_bvh(text, source="odd.bvh"), Body())
    msg = str(err.value)
    assert "odd.bvh" in msg and "l_elbow" in msg and "LeftForeArm" in msg and "neck" in msg
    assert "r_elbow" not in msg and "l_wrist" not in msg


def test_malformed_bvh_reports_the_line() -> None:
    text = bvh_rest_a()
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if "OFFSET" in ln and i > 10)
    lines[k] = lines[k].replace("OFFSET", "OFFSET 0.1 oops")
    with pytest.raises(ValueError, match=rf"bad\.bvh:{k + 1}: expected a number, found 'oops'"):
        parse_bvh("\n".join(lines), source="bad.bvh")
    lines = text.splitlines()
    k = len(lines) - 3
    lines[k] = lines[k].rsplit(" ", 1)[0]  # one value short
    with pytest.raises(ValueError, match=rf"bad\.bvh:{k + 1}: frame {FRAMES - 2} has \d+ values, expected"):
        parse_bvh("\n".join(lines), source="bad.bvh")
    with pytest.raises(ValueError, match=r"bad\.bvh:\d+: expected 'OFFSET', found 'CHANNELS'"):
        parse_bvh(re.sub(r"OFFSET [^\n]*\n", "", text, count=1), source="bad.bvh")
    with pytest.raises(ValueError, match="no MOTION section"):
        parse_bvh(text.split("MOTION")[0], source="bad.bvh")


def test_align_walk_turns_and_grounds() -> None:
    body = Body()
    motion = bvh_to_motion(parse_bvh(bvh_rest_a()), body)  # walks along +Z
    for direction in (1, -1):
        aligned = align_walk(motion, direction, body)
        root = aligned.translations[:, 0]
        assert root[0, 0] == 0.0 and root[0, 2] == 0.0
        assert direction * (root[-1, 0] - root[0, 0]) > 0.1
        assert abs(root[-1, 2]) < 1e-9
        assert lowest_foot_height(aligned, body).min() == pytest.approx(0.0, abs=1e-12)
        # Rigid turn: joint positions relative to the root keep their distances.
        _, pos = aligned.joint_world()
        _, before = motion.joint_world()
        np.testing.assert_allclose(np.linalg.norm(pos - pos[:, :1], axis=-1),
                                   np.linalg.norm(before - before[:, :1], axis=-1), atol=1e-9)
    # The body is inferred from the bone offsets when not given.
    np.testing.assert_allclose(align_walk(motion).translations, align_walk(motion, 1, body).translations)


# ---------------------------------------------------------------------------- real data

XIA_SEGMENTS = {
    "head": ("Neck", "Head"),
    "l_upper_arm": ("LeftArm", "LeftForeArm"), "l_forearm": ("LeftForeArm", "LeftHand"),
    "r_upper_arm": ("RightArm", "RightForeArm"), "r_forearm": ("RightForeArm", "RightHand"),
    "l_thigh": ("LeftUpLeg", "LeftLeg"), "l_shank": ("LeftLeg", "LeftFoot"), "l_foot": ("LeftFoot", "LeftToeBase"),
    "r_thigh": ("RightUpLeg", "RightLeg"), "r_shank": ("RightLeg", "RightFoot"),
    "r_foot": ("RightFoot", "RightToeBase"),
}


@pytest.fixture(scope="module")
def xia(shared_data):
    path = shared_data / "mocap" / "xia" / "neutral_01_000.bvh"
    bvh = read_bvh(path)
    body = Body()
    return path, bvh, body, bvh_to_motion(bvh, body)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def test_xia_segment_directions_match(xia) -> None:
    _, bvh, _, motion = xia
    from schemas.mocap.bvh import bvh_world_positions

    world = bvh_world_positions(bvh)
    w = {n: world[:, bvh.index(n)] for n in bvh.names}
    rot, _ = motion.joint_world()
    segments = dict(XIA_SEGMENTS)
    hips = 0.5 * (w["LeftUpLeg"] + w["RightUpLeg"])
    shoulders = 0.5 * (w["LeftArm"] + w["RightArm"])
    checks = {"torso": shoulders - hips}
    checks.update({part: w[b] - w[a] for part, (a, b) in segments.items()})
    assert set(checks) == set(JOINT_INDEX)
    for part, seg in checks.items():
        err = _angle_deg(rot[:, JOINT_INDEX[part], :, 1], seg)
        assert np.median(err) < 1.0, f"{part}: median {np.median(err):.3f} deg"


def _model_landmarks(motion: Motion, body: Body) -> Landmarks:
    rot, pos = motion.joint_world()
    j = JOINT_INDEX
    tip = {"l_foot": body.part(j["l_foot"]).end, "r_foot": body.part(j["r_foot"]).end,
           "l_forearm": body.part(j["l_forearm"]).end, "r_forearm": body.part(j["r_forearm"]).end}

    def end(name: str) -> np.ndarray:
        return pos[:, j[name]] + rot[:, j[name], :, 1] * tip[name][1]

    return Landmarks(**{
        f"{s}_hip": pos[:, j[f"{s}_thigh"]] for s in "lr"} | {
        f"{s}_knee": pos[:, j[f"{s}_shank"]] for s in "lr"} | {
        f"{s}_ankle": pos[:, j[f"{s}_foot"]] for s in "lr"} | {
        f"{s}_toe": end(f"{s}_foot") for s in "lr"} | {
        f"{s}_shoulder": pos[:, j[f"{s}_upper_arm"]] for s in "lr"} | {
        f"{s}_elbow": pos[:, j[f"{s}_forearm"]] for s in "lr"} | {
        f"{s}_wrist": end(f"{s}_forearm") for s in "lr"})


def test_xia_knee_flexion_is_plausible(xia) -> None:
    _, _, body, motion = xia
    angles = sagittal_angles(_model_landmarks(motion, body), window_frames=120)
    for s in "lr":
        knee = angles[f"{s}_knee"]
        assert -8.0 < knee.min() < 8.0 and 55.0 < knee.max() < 75.0, (knee.min(), knee.max())  # README: 0–67°


def test_xia_align_walk_goes_along_x_on_the_ground(xia) -> None:
    _, _, body, motion = xia
    aligned = align_walk(motion, +1, body)
    root = aligned.translations[:, JOINT_INDEX["torso"]]
    travel = root[-1, 0] - root[0, 0]
    assert travel > 2.0  # ≈ 2.7 m in 2.7 s
    assert np.abs(root[:, 2]).max() < 0.1 * travel
    rot, _ = aligned.joint_world()
    assert np.mean(rot[:, JOINT_INDEX["torso"], 0, 0]) > 0.9  # the torso faces the way it walks
    low = lowest_foot_height(aligned, body)
    assert low.min() == pytest.approx(0.0, abs=1e-9)
    assert np.median(low) < 0.03  # a foot is on the ground most of the time
    back = align_walk(motion, -1, body).translations[:, JOINT_INDEX["torso"]]
    assert back[-1, 0] < -2.0


def test_xia_resampled_to_30_fps(xia) -> None:
    path, bvh, body, motion = xia
    assert motion.frame_count == 327 and motion.fps == 120.0
    m30 = load_bvh_motion(path, body, fps=30)
    assert m30.fps == 30.0
    assert m30.frame_count == int(np.floor((327 - 1) / 120 * 30)) + 1 == 82
    # Every 4th source frame is a 30 fps frame: identical there.
    np.testing.assert_allclose(m30.translations, motion.translations[::4], atol=1e-12)
    assert np.abs(np.sum(m30.rotations * motion.rotations[::4], axis=-1)).min() > 1 - 1e-12
