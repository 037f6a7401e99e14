"""Mocap readers, sagittal angles and gait events (schemas.mocap).

Synthetic tests with known answers first; the real-data tier (CMU subject 35, Xia walk) at the
end uses the `shared_data` fixture and skips visibly without ../shared/data.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from schemas.mocap.asf_amc import (
    asf_joint_positions,
    parse_amc,
    parse_asf,
    read_amc,
    read_asf,
    read_cmu35_walkjog_mat,
)
from schemas.mocap.bvh import bvh_forward_kinematics, bvh_rest_positions, parse_bvh, read_bvh
from schemas.mocap.gait_events import (
    cycle_phase,
    cycles,
    forward_offset,
    heel_strikes,
    local_maxima,
    time_normalise,
    toe_offs,
)
from schemas.mocap.sagittal import Landmarks, rest_ankle_neutral, sagittal_angles, walking_direction

# ---------------------------------------------------------------------------- BVH

TWO_JOINT_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 1 0 0
    CHANNELS 3 Yrotation Zrotation Xrotation
    End Site
    {
      OFFSET 0 -2 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.008333
0 0 0 0 0 0 0 0 0
1 2 3 30 -20 70 15 -40 25
"""


def test_bvh_parses_hierarchy_channels_and_snaps_fps() -> None:
    bvh = parse_bvh(TWO_JOINT_BVH)
    assert bvh.names == ("Hips", "Arm", "Arm_end")
    assert [j.parent for j in bvh.joints] == [-1, 0, 1]
    assert bvh.joints[0].channels == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    assert bvh.joints[2].end_site and bvh.joints[2].channels == ()
    assert bvh.frame_count == 2 and bvh.motion.shape == (2, 9)
    assert bvh.fps == 120.0  # 1 / 0.008333 = 120.005 snapped
    assert parse_bvh(TWO_JOINT_BVH.replace("0.008333", "0.04")).fps == pytest.approx(25.0)
    assert parse_bvh(TWO_JOINT_BVH.replace("0.008333", "0.0123")).fps == pytest.approx(1 / 0.0123)


def test_bvh_forward_kinematics_follows_channel_order() -> None:
    bvh = parse_bvh(TWO_JOINT_BVH)
    rot, pos = bvh_forward_kinematics(bvh)
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [1, 0, 0], [1, -2, 0]], atol=1e-12)
    # Frame 1: intrinsic rotations in the listed order (scipy's upper-case = intrinsic).
    r_root = Rotation.from_euler("ZXY", [30, -20, 70], degrees=True).as_matrix()
    r_arm = Rotation.from_euler("YZX", [15, -40, 25], degrees=True).as_matrix()
    root = np.array([1.0, 2.0, 3.0])
    arm = root + r_root @ np.array([1.0, 0, 0])
    tip = arm + r_root @ r_arm @ np.array([0, -2.0, 0])
    np.testing.assert_allclose(pos[1], [root, arm, tip], atol=1e-9)
    np.testing.assert_allclose(rot[1, 1], r_root @ r_arm, atol=1e-12)
    np.testing.assert_allclose(bvh_rest_positions(bvh), pos[0], atol=1e-12)


def test_bvh_truncated_motion_is_an_error() -> None:
    text = TWO_JOINT_BVH.replace("Frames: 2", "Frames: 3")
    with pytest.raises(ValueError, match="declares 3 frames but holds 2"):
        parse_bvh(text, source="t.bvh")


def test_bvh_unknown_channel_names_its_line() -> None:
    text = TWO_JOINT_BVH.replace("Yrotation Zrotation Xrotation", "Yrotation Zrotation Wrotation")
    with pytest.raises(ValueError, match=r"t\.bvh:9: unknown channel 'Wrotation'"):
        parse_bvh(text, source="t.bvh")


# ---------------------------------------------------------------------------- ASF / AMC

MINI_ASF = """:version 1.10
:name mini
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name up
     direction 0 1 0
     length 2
     axis 0 0 0 XYZ
    dof rx
    limits (-180.0 180.0)
  end
  begin
     id 2
     name side
     direction 1 0 0
     length 3
     axis 0 0 90 XYZ
    dof rx rz
    limits (-180.0 180.0)
           (-180.0 180.0)
  end
:hierarchy
  begin
    root up
    up side
  end
"""

MINI_AMC = """:FULLY-SPECIFIED
:DEGREES
1
root 0 0 0 0 0 0
up 0
side 0 0
2
root 1 0 0 0 0 0
up 90
side 0 0
3
side 90 0
root 0 0 0 0 0 0
up 0
"""


def test_asf_channel_layout_and_units() -> None:
    skel = parse_asf(MINI_ASF)
    assert skel.channel_names == ("root.TX", "root.TY", "root.TZ", "root.RX", "root.RY", "root.RZ",
                                  "up.rx", "side.rx", "side.rz")
    assert skel.bone("side").parent == "up"
    assert skel.metres_per_unit == pytest.approx(0.0254 / 0.45)


def test_amc_forward_kinematics_uses_the_bone_axis_frame() -> None:
    skel = parse_asf(MINI_ASF)
    motion = parse_amc(MINI_AMC, skel)
    assert motion.frame_numbers.tolist() == [1, 2, 3]
    names, pos = asf_joint_positions(skel, motion.channels)
    assert names == ("root", "up", "side")
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [0, 2, 0], [3, 2, 0]], atol=1e-12)
    # Frame 2: root moved +X; "up" turned 90° about X: it now points along +Z, and carries "side".
    np.testing.assert_allclose(pos[1], [[1, 0, 0], [1, 0, 2], [4, 0, 2]], atol=1e-12)
    # Frame 3: "side"'s rx turns about its local X, which its axis (Rz 90°) maps to global +Y:
    # G = C · Rx(90°) · C⁻¹ = Ry(90°), taking +X to -Z.
    np.testing.assert_allclose(pos[2], [[0, 0, 0], [0, 2, 0], [0, 2, -3]], atol=1e-12)


def test_amc_errors_name_the_line() -> None:
    skel = parse_asf(MINI_ASF)
    with pytest.raises(ValueError, match=r"m\.amc:5: up has 2 values, expected 1"):
        parse_amc(MINI_AMC.replace("up 0\nside 0 0\n2", "up 0 1\nside 0 0\n2"), skel, source="m.amc")
    with pytest.raises(ValueError, match=r"m\.amc:\d+: unknown or dof-less bone 'elbow'"):
        parse_amc(MINI_AMC + "elbow 3\n", skel, source="m.amc")
    with pytest.raises(ValueError, match=r"m\.amc:3: frame 1 lacks side"):
        parse_amc(MINI_AMC.replace("side 0 0\n2", "2"), skel, source="m.amc")


def test_asf_hierarchy_must_name_known_bones() -> None:
    with pytest.raises(ValueError, match="unknown bones: elbow"):
        parse_asf(MINI_ASF.replace("up side\n", "up side elbow\n"))
    with pytest.raises(ValueError, match=r"x\.asf:16: direction needs 3 numbers"):
        parse_asf(MINI_ASF.replace("direction 0 1 0", "direction 0 1"), source="x.asf")


# ---------------------------------------------------------------------------- sagittal angles

ANGLES = {  # left, right (degrees), all sagittal
    "trunk": 6.0,
    "hip": (25.0, -12.0),
    "knee": (8.0, 55.0),
    "ankle": (-14.0, 9.0),
    "shoulder": (-18.0, 21.0),
    "elbow": (30.0, 12.0),
}


def _hand_built(heading_deg: float, frames: int = 40, lateral_noise: float = 0.05, sway: float = 0.02) -> Landmarks:
    """A skeleton posed with known clinical angles, walking along `heading_deg` about +Y.

    Distal joints get extra displacement along the lateral axis (out of the sagittal plane),
    which the projection must ignore.
    """
    h = np.radians(heading_deg)
    fwd = np.array([np.cos(h), 0.0, -np.sin(h)])
    up = np.array([0.0, 1.0, 0.0])
    right = np.cross(fwd, up)

    def limb(angle_from_down: float, length: float) -> np.ndarray:
        a = np.radians(angle_from_down)
        return length * (np.sin(a) * fwd - np.cos(a) * up)

    lean = ANGLES["trunk"]
    pts: dict[str, np.ndarray] = {}
    pelvis0 = np.array([0.3, 0.95, -0.2])
    shoulder_mid = pelvis0 + 0.5 * (np.sin(np.radians(lean)) * fwd + np.cos(np.radians(lean)) * up)
    for k, s in enumerate("lr"):
        sign = -1.0 if s == "l" else 1.0
        hip = pelvis0 + sign * 0.09 * right
        thigh = ANGLES["hip"][k] - lean
        shank = thigh - ANGLES["knee"][k]
        foot = shank + 90.0 + ANGLES["ankle"][k]
        knee = hip + limb(thigh, 0.42) + sign * lateral_noise * right
        ankle = knee + limb(shank, 0.41) - sign * lateral_noise * right
        toe = ankle + limb(foot, 0.14) + sign * 2 * lateral_noise * right
        shoulder = shoulder_mid + sign * 0.19 * right
        upper = ANGLES["shoulder"][k] - lean
        elbow = shoulder + limb(upper, 0.3) + sign * lateral_noise * right
        wrist = elbow + limb(upper + ANGLES["elbow"][k], 0.27) + sign * lateral_noise * right
        pts.update({f"{s}_hip": hip, f"{s}_knee": knee, f"{s}_ankle": ankle, f"{s}_toe": toe,
                    f"{s}_shoulder": shoulder, f"{s}_elbow": elbow, f"{s}_wrist": wrist})
    travel = np.arange(frames)[:, None] * 0.04 * fwd
    sway = sway * np.sin(np.arange(frames) * 2 * np.pi / 30)[:, None] * right  # pelvis sway, 1 stride = 30 frames
    return Landmarks(**{k: v + travel + sway for k, v in pts.items()})


@pytest.mark.parametrize("heading", [0.0, 37.0, 180.0, -100.0])
def test_sagittal_angles_recover_known_pose(heading: float) -> None:
    lm = _hand_built(heading)
    # A 30-frame window spans one sway period, so frames with the full window see no sway.
    out = {k: v[15:-15] for k, v in sagittal_angles(lm, window_frames=30).items()}
    np.testing.assert_allclose(out["trunk"], ANGLES["trunk"], atol=1e-9)
    for name in ("hip", "knee", "ankle", "shoulder", "elbow"):
        for k, s in enumerate("lr"):
            np.testing.assert_allclose(out[f"{s}_{name}"], ANGLES[name][k], atol=1e-9, err_msg=f"{s}_{name}")
    # Given the direction, every frame is exact.
    h = np.radians(heading)
    exact = sagittal_angles(lm, direction=np.array([np.cos(h), 0.3, -np.sin(h)]))
    np.testing.assert_allclose(exact["l_knee"], ANGLES["knee"][0], atol=1e-9)


def test_walking_direction_cancels_sway_over_a_stride() -> None:
    lm = _hand_built(37.0)
    d = walking_direction(lm.pelvis, window_frames=30)
    h = np.radians(37.0)
    # Interior frames (full window): the sway cancels exactly; near the ends it is only damped.
    np.testing.assert_allclose(d[15:-15], np.broadcast_to([np.cos(h), 0.0, -np.sin(h)], d[15:-15].shape), atol=1e-9)
    with pytest.raises(ValueError, match="does not move"):
        walking_direction(np.zeros((10, 3)))


def test_ankle_neutral_from_rest_pose() -> None:
    lm = _hand_built(0.0, frames=1)
    neutral = rest_ankle_neutral(lm)
    assert neutral == pytest.approx(ANGLES["ankle"])
    out = sagittal_angles(_hand_built(0.0, sway=0.0), ankle_neutral_deg=neutral)
    np.testing.assert_allclose(out["l_ankle"], 0.0, atol=1e-9)
    np.testing.assert_allclose(out["r_ankle"], 0.0, atol=1e-9)


# ---------------------------------------------------------------------------- gait events


def _strike_signals(fps: float, period_s: float, first_s: float, seconds: float):
    """Pelvis walking along +X and a heel whose offset ahead of it peaks at known times."""
    t = np.arange(int(seconds * fps)) / fps
    pelvis = np.stack([1.2 * t, np.full_like(t, 0.9), 0.1 * np.sin(t)], axis=1)
    offset = 0.35 * np.cos(2 * np.pi * (t - first_s) / period_s)
    heel = pelvis + np.stack([offset, -0.85 + 0 * t, 0 * t], axis=1)
    truth = np.arange(first_s, seconds, period_s) * fps
    return heel, pelvis, truth


@pytest.mark.parametrize("fps", [30.0, 120.0])
def test_heel_strikes_found_at_known_times(fps: float) -> None:
    heel, pelvis, truth = _strike_signals(fps, period_s=1.1, first_s=0.37, seconds=4.0)
    found = heel_strikes(heel, pelvis, np.array([1.0, 0, 0]), fps)
    inside = truth[(truth > 0.1 * fps) & (truth < len(heel) - 1 - 0.1 * fps)]
    assert len(found) == len(inside) == 4
    # Sub-frame refinement: well under a frame (a frame at 30 Hz is 3 % of this cycle).
    np.testing.assert_allclose(found, inside, atol=0.05)
    # Toe-off is the same detector on the negated signal.
    offs = toe_offs(heel, pelvis, np.array([1.0, 0, 0]), fps)
    np.testing.assert_allclose(offs, inside[:-1] + 0.55 * fps, atol=0.05)


def test_local_maxima_ignores_edges_and_ripples() -> None:
    fps = 30.0
    t = np.arange(100) / fps
    y = np.cos(2 * np.pi * (t - 0.5) / 1.0)  # peaks at frames 15, 45, 75 (and just past 99 ... no)
    y = y + 0.15 * np.exp(-((t - 2.0) / 0.03) ** 2)  # a ripple at a trough region: below half height
    y[-1] = y[-2] - 1e-3  # a spurious "peak" one frame from the end
    found = local_maxima(y, fps)
    np.testing.assert_allclose(found, [15.0, 45.0, 75.0], atol=0.05)


def test_cycles_and_phases() -> None:
    assert cycles(np.array([30.0, 10.0, 20.5])) == [(10.0, 20.5), (20.5, 30.0)]
    assert cycles(np.array([3.0])) == []
    np.testing.assert_allclose(cycle_phase(np.array([5.0, 15.0, 40.0]), 10.0, 30.0), [0.25])
    off = forward_offset(np.array([[2.0, 0, 1]]), np.array([[1.0, 5, 0]]), np.array([0.6, 0, 0.8]))
    np.testing.assert_allclose(off, [1.4])


def test_time_normalise_resamples_one_cycle() -> None:
    start, end = 12.3, 45.8
    frames = np.arange(80.0)
    phase = (frames - start) / (end - start)
    values = np.stack([np.sin(2 * np.pi * phase), 3.0 + 2.0 * phase], axis=1)
    out = time_normalise(values, start, end, samples=100)
    p = np.arange(100) / 100
    assert out.shape == (100, 2)
    np.testing.assert_allclose(out[:, 0], np.sin(2 * np.pi * p), atol=2e-3)  # cubic spline error
    np.testing.assert_allclose(out[:, 1], 3.0 + 2.0 * p, atol=1e-9)  # linear: exact
    assert time_normalise(values[:, 0], start, end, 50).shape == (50,)
    with pytest.raises(ValueError, match="not inside"):
        time_normalise(values, 50.0, 90.0)


# ---------------------------------------------------------------------------- real data


def test_cmu_amc_matches_the_mat_channel_matrix(shared_data) -> None:
    cmu = shared_data / "mocap" / "cmu"
    skel = read_asf(cmu / "35.asf")
    assert len(skel.channel_names) == 62
    assert skel.channel_names[6:13] == ("lfemur.rx", "lfemur.ry", "lfemur.rz", "ltibia.rx", "lfoot.rx",
                                        "lfoot.rz", "ltoes.rx")
    amc = read_amc(cmu / "35_01.amc", skel)
    assert amc.frame_count == 358
    trials = read_cmu35_walkjog_mat(cmu / "cmu35WalkJog.mat", skel)
    assert len(trials) == 33 and trials[0].trial == "35_01"
    assert sorted(t.trial for t in trials) == [f"35_{i:02d}" for i in range(1, 35) if i != 27]
    # The .mat keeps every 4th AMC frame, with the same column layout: an exact match.
    np.testing.assert_array_equal(trials[0].channels, amc.channels[::4])


def test_cmu_walk_kinematics_are_plausible(shared_data) -> None:
    cmu = shared_data / "mocap" / "cmu"
    skel = read_asf(cmu / "35.asf")
    amc = read_amc(cmu / "35_01.amc", skel)
    names, pos = asf_joint_positions(skel, amc.channels)
    m = skel.metres_per_unit
    root = pos[:, 0] * m
    assert (root[-1, 2] - root[0, 2]) / m == pytest.approx(68.0, abs=3.0)  # README: ≈ 68 units along +z
    hip, knee = (pos[:, names.index(n)] * m for n in ("lhipjoint", "lfemur"))
    assert 0.75 < np.median(root[:, 1]) < 1.1  # pelvis height, metres
    assert np.ptp(np.linalg.norm(knee - hip, axis=1)) < 1e-9  # rigid bones
    lm = Landmarks(**{f"{s}_{k}": pos[:, names.index(s + b)] for s in "lr" for k, b in (
        ("hip", "hipjoint"), ("knee", "femur"), ("ankle", "tibia"), ("toe", "foot"),
        ("shoulder", "clavicle"), ("elbow", "humerus"), ("wrist", "radius"))})
    knee_angle = sagittal_angles(lm, window_frames=120)["l_knee"]
    assert 5.0 < knee_angle.min() < 20.0 and 60.0 < knee_angle.max() < 80.0  # README: ltibia 11–71°
    strikes = heel_strikes(lm.l_ankle, lm.pelvis, walking_direction(lm.pelvis, window_frames=120), 120.0)
    assert np.median(np.diff(strikes)) / 120.0 == pytest.approx(1.12, abs=0.06)  # README: stride ≈ 1.12 s


def test_xia_bvh_reads(shared_data) -> None:
    bvh = read_bvh(shared_data / "mocap" / "xia" / "neutral_01_000.bvh")
    assert bvh.frame_count == 327 and bvh.fps == 120.0
    assert {"Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "Neck", "Head",
            "LeftArm", "LeftForeArm", "LeftHand"} <= set(bvh.names)
    rot, pos = bvh_forward_kinematics(bvh)
    assert np.isfinite(pos).all()
    legs = np.linalg.norm(pos[:, bvh.index("LeftLeg")] - pos[:, bvh.index("LeftUpLeg")], axis=1)
    assert np.ptp(legs) < 1e-9
