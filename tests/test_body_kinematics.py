"""The knowledge database: body dimensions, joint frames, 3-D and planar kinematics."""

import numpy as np
import pytest

from schemas.body import CHAINS, JOINT_INDEX, JOINT_NAMES, JOINT_PATHS, PARENTS, Body
from schemas.kinematics import (
    forward_kinematics,
    matrix_to_quat,
    planar_joint_positions,
    quat_multiply,
    quat_slerp,
    quat_to_matrix,
    rest_pose,
    sagittal_to_local_rotations,
    segment_angles,
)


def test_joint_contract():
    assert len(JOINT_PATHS) == 12 and len(set(JOINT_NAMES)) == 12
    for j, p in enumerate(PARENTS):
        assert p < j  # parents before children
    assert set(n for chain in CHAINS.values() for n in chain) == set(JOINT_NAMES)


def test_rest_pose_landmarks_match_the_table():
    body = Body(1.70)
    rot, pos = forward_kinematics(*rest_pose(body))
    h = body.height_m
    assert pos[JOINT_INDEX["torso"], 1] == pytest.approx(0.674 * h)
    assert pos[JOINT_INDEX["head"], 1] == pytest.approx(0.818 * h)
    assert pos[JOINT_INDEX["l_shank"], 1] == pytest.approx(0.285 * h)  # knee
    assert pos[JOINT_INDEX["r_foot"], 1] == pytest.approx(0.039 * h)  # ankle
    assert pos[JOINT_INDEX["l_thigh"], 2] < 0 < pos[JOINT_INDEX["r_thigh"], 2]  # left is -Z
    assert body.leg_length_m == pytest.approx(0.491 * h)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)  # no mirrored frames


def test_each_joint_local_y_points_to_its_child():
    body = Body()
    rot, pos = forward_kinematics(*rest_pose(body))
    for j, parent in enumerate(PARENTS):
        if parent <= 0:
            continue
        to_child = pos[j] - pos[parent]
        to_child /= np.linalg.norm(to_child)
        assert rot[parent][:, 1] @ to_child == pytest.approx(1.0, abs=1e-9), JOINT_NAMES[parent]


def test_positive_thigh_angle_swings_the_leg_forward_and_knee_flexes_back():
    body = Body()
    theta = np.zeros(12)
    theta[JOINT_INDEX["l_thigh"]] = np.radians(30)
    theta[JOINT_INDEX["l_shank"]] = -np.radians(60)
    _, pos = forward_kinematics(sagittal_to_local_rotations(theta), body.rest_offsets)
    hip, knee, ankle = (pos[JOINT_INDEX[n]] for n in ("l_thigh", "l_shank", "l_foot"))
    assert knee[0] > hip[0]  # thigh forward
    assert ankle[0] < knee[0]  # shank folds back
    assert np.degrees(np.arctan2(knee[0] - hip[0], hip[1] - knee[1])) == pytest.approx(30.0)


@pytest.mark.parametrize("facing", [1, -1])
def test_planar_model_equals_3d_chain(facing):
    body = Body(1.8)
    rng = np.random.default_rng(1)
    theta = rng.normal(0, 0.6, (7, 12))
    root = rng.normal(0, 1, (7, 2))
    local_r = sagittal_to_local_rotations(theta, 0.0 if facing > 0 else np.pi)
    local_t = np.broadcast_to(body.rest_offsets, (7, 12, 3)).copy()
    local_t[:, 0, :2] = root
    _, pos = forward_kinematics(local_r, local_t)
    np.testing.assert_allclose(planar_joint_positions(root, theta, body, facing), pos[..., :2], atol=1e-12)


def test_segment_angles_of_rest_pose():
    seg = segment_angles(np.zeros(12))
    assert seg[JOINT_INDEX["torso"]] == 0
    assert seg[JOINT_INDEX["l_shank"]] == pytest.approx(np.pi)
    assert seg[JOINT_INDEX["r_foot"]] == pytest.approx(1.5 * np.pi)


def test_quaternion_round_trips():
    rng = np.random.default_rng(2)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(q)), q, atol=1e-10)
    a, b = q[:25], q[25:]
    np.testing.assert_allclose(quat_to_matrix(quat_multiply(a, b)), quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-12)
    np.testing.assert_allclose(quat_slerp(a, b, np.zeros(25)), a, atol=1e-12)
    end = quat_slerp(a, b, np.ones(25))
    np.testing.assert_allclose(np.abs(np.sum(end * b, axis=1)), 1.0, atol=1e-12)


def test_body_rejects_absurd_heights():
    with pytest.raises(ValueError):
        Body(12.0)
