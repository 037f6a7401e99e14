"""The numerical core of `walkcap remix --motion/--period` (pipeline.remix_motion), on known walks."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.remix_motion import (
    CaptureLine,
    canonical_walk,
    capture_line,
    crossing_frames,
    gait_track,
    motion_in_skeleton,
    motion_in_world,
    periodic_sample,
    place_on_line,
    retimed_walk,
    walk_period_s,
)
from schemas.body import Body
from schemas.gait import load_gait_prior
from schemas.kinematics import quat_about_y, quat_to_matrix
from schemas.motion import Motion, lowest_foot_height, prior_motion

FPS = 30.0
PERIOD = 33.0  # frames


@pytest.fixture(scope="module")
def walk() -> Motion:
    """A 100-frame gait-prior walk (three cycles) made canonical on a 1.70 m body."""
    body = Body(1.70)
    motion, _ = prior_motion(load_gait_prior(), body, 100, FPS, PERIOD, phase=0.2)
    return canonical_walk(motion, body, body)


def test_capture_line_follows_the_visible_root_and_anchors_at_the_first_seen_frame() -> None:
    t = np.arange(50, dtype=np.float64)
    root = np.stack([3.0 - 0.04 * t, 1.0 + 0.01 * np.sin(t), 0.02 * np.cos(t)], axis=1)
    root[:10] = root[10]  # held while the walker is not yet seen
    forward = np.tile([-1.0, 0.0, 0.0], (50, 1))
    visible = t >= 10
    line = capture_line(root, forward, visible)
    assert line.anchor == 10
    np.testing.assert_allclose(line.start, root[10])
    assert line.direction[0] == pytest.approx(-1.0, abs=1e-3) and line.direction[1] == 0.0
    assert line.heading == pytest.approx(np.pi, abs=2e-3) or line.heading == pytest.approx(-np.pi, abs=2e-3)
    # A walker that stands still faces somewhere: that is its direction.
    still = capture_line(np.tile([1.0, 1.0, 0.0], (20, 1)), np.tile([0.0, 0.0, -1.0], (20, 1)))
    np.testing.assert_allclose(still.direction, [0.0, 0.0, -1.0], atol=1e-12)


def test_canonical_walk_takes_the_new_bones_and_scales_the_path() -> None:
    src_body, body = Body(1.50), Body(1.80)
    motion, _ = prior_motion(load_gait_prior(), src_body, 80, FPS, PERIOD, direction=-1, start_x=2.0)
    out = canonical_walk(motion, src_body, body)
    np.testing.assert_allclose(out.translations[:, 1:], np.broadcast_to(body.rest_offsets[1:], (80, 11, 3)))
    root = out.translations[:, 0]
    assert root[0, 0] == pytest.approx(0.0, abs=1e-12) and root[0, 2] == pytest.approx(0.0, abs=1e-12)
    src_travel = abs(motion.translations[-1, 0, 0] - motion.translations[0, 0, 0])
    assert root[-1, 0] == pytest.approx(src_travel * 1.80 / 1.50, rel=1e-6)  # towards +X now
    assert lowest_foot_height(out, body).min() == pytest.approx(0.0, abs=1e-9)


def test_periodic_sample_extends_by_whole_cycles_both_ways(walk: Motion) -> None:
    period_s = walk_period_s(walk)
    assert period_s * FPS == pytest.approx(PERIOD, rel=1e-3)
    inside = np.array([0.5, 1.0, 1.5])
    before, pose_b = periodic_sample(walk, inside - 2 * period_s)
    mid, pose_m = periodic_sample(walk, inside)
    after, pose_a = periodic_sample(walk, inside + 3 * period_s)
    # Whole cycles later (or earlier) the joints are where they were (the prior is periodic) ...
    np.testing.assert_allclose(np.abs(np.sum(after.rotations * mid.rotations, axis=-1)), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(before.rotations * mid.rotations, axis=-1)), 1.0, atol=1e-6)
    np.testing.assert_allclose(pose_a, pose_m, atol=1e-6)
    np.testing.assert_allclose(pose_b, pose_m, atol=1e-6)
    # ... and the root has moved on by those cycles' strides.
    stride = walk.translations[-1, 0, 0] / walk.duration_s * period_s
    np.testing.assert_allclose(after.translations[:, 0, 0] - mid.translations[:, 0, 0], 3 * stride, rtol=1e-3)
    np.testing.assert_allclose(mid.translations[:, 0, 0] - before.translations[:, 0, 0], 2 * stride, rtol=1e-3)


def test_retimed_walk_keeps_the_stride_and_stands_on_the_ground(walk: Motion) -> None:
    body = Body(1.70)
    base, pose0 = retimed_walk(walk, body, 150, FPS)
    slow, pose1 = retimed_walk(walk, body, 150, FPS, period_frames=1.25 * PERIOD)
    g0, g1 = gait_track(pose0), gait_track(pose1)
    assert g0.period_frames == pytest.approx(PERIOD, rel=5e-3)
    assert g1.period_frames == pytest.approx(1.25 * PERIOD, rel=5e-3)
    speed0 = (base.translations[-1, 0, 0] - base.translations[0, 0, 0]) / 149
    speed1 = (slow.translations[-1, 0, 0] - slow.translations[0, 0, 0]) / 149
    assert speed1 * g1.period_frames == pytest.approx(speed0 * g0.period_frames, rel=0.01)
    np.testing.assert_allclose(lowest_foot_height(slow, body), 0.0, atol=1e-9)


def test_place_on_line_puts_the_anchor_frame_on_the_captured_start(walk: Motion) -> None:
    body = Body(1.70)
    motion, _ = retimed_walk(walk, body, 60, FPS, anchor=12)
    line = CaptureLine(start=np.array([2.5, 0.9, -0.3]), direction=np.array([-1.0, 0.0, 0.0]), anchor=12)
    placed = place_on_line(motion, line)
    root = placed.translations[:, 0]
    np.testing.assert_allclose(root[12, [0, 2]], [2.5, -0.3], atol=1e-12)
    assert root[-1, 0] < root[0, 0]  # walks towards -X
    fwd = quat_to_matrix(placed.rotations[:, 0])[:, :, 0]
    assert (fwd[:, 0] < -0.9).all()  # and faces that way
    np.testing.assert_allclose(lowest_foot_height(placed, body), 0.0, atol=1e-9)


def test_world_and_skeleton_space_round_trip(walk: Motion) -> None:
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(quat_about_y(np.array(0.7)))
    m[:3, 3] = [1.0, -0.5, 2.0]
    mats = np.broadcast_to(m, (walk.frame_count, 4, 4))
    back = motion_in_skeleton(motion_in_world(walk, mats), mats)
    np.testing.assert_allclose(back.translations, walk.translations, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.sum(back.rotations * walk.rotations, axis=-1)), 1.0, atol=1e-9)
    with pytest.raises(ValueError, match="not rigid"):
        motion_in_world(walk, np.broadcast_to(np.diag([2.0, 2.0, 2.0, 1.0]), mats.shape))


def test_gait_track_line_and_anchor_frames() -> None:
    k = np.arange(100)
    pose = np.mod(0.9 + k / 40.0, 1.0)
    g = gait_track(pose)
    assert g.period_frames == pytest.approx(40.0)
    assert g.phase == pytest.approx(0.9)
    assert g.anchors == [4, 44, 84]          # p = 0 at k = 4, 44, 84
    assert g.complement_anchors == [24, 64]  # p = ½ at k = 24, 64
    assert crossing_frames(np.array([0.1, 0.2]), 0.0) == []
