"""The walker's 3-D placement from its silhouette boxes and torso track (exact inputs)."""

import numpy as np
import pytest

from pipeline.camera_model import CameraTrack
from pipeline.synth import SynthConfig, build_scene
from pipeline.usd.walker import walker_points_world
from schemas.body import Body
from schemas.gait import load_gait_prior
from schemas.motion import prior_motion
from stages.preprocess.placement import APPARENT_HEIGHT_FRACTION, place_walker


def test_apparent_height_fraction_matches_the_model_walker():
    body = Body(1.7)
    motion, _ = prior_motion(load_gait_prior(), body, 100, 30.0, 100.0)
    pts = walker_points_world(body, motion)
    extent = pts[..., 1].max(axis=1) - pts[..., 1].min(axis=1)
    assert np.median(extent) / body.height_m == pytest.approx(APPARENT_HEIGHT_FRACTION, abs=0.003)


@pytest.mark.parametrize("camera", ["static", "pan", "handheld"])
@pytest.mark.parametrize("direction", ["left", "right"])
def test_root_track_heading_and_ground_from_exact_observations(camera, direction):
    scene = build_scene(SynthConfig(frames=90, camera=camera, direction=direction, seed=2))
    cam = scene.camera
    inv0 = np.linalg.inv(cam.cam_to_world[0])
    reference = CameraTrack(cam.width, cam.height, np.einsum("ab,tbc->tac", inv0, cam.cam_to_world),
                            cam.focal_px, cam.cx, cam.cy)
    pts = walker_points_world(scene.body, scene.motion)
    _, joints = scene.motion.joint_world()
    n = scene.motion.frame_count
    bbox, torso, visible = np.zeros((n, 4)), np.zeros((n, 2)), np.zeros(n, bool)
    for k in range(n):
        px, _ = cam.project(pts[k], k)
        bbox[k] = [px[:, 0].min(), px[:, 1].min(), px[:, 0].max(), px[:, 1].max()]
        visible[k] = px[:, 0].min() > 0 and px[:, 0].max() < cam.width
        torso[k] = cam.project(joints[k, 0][None], k)[0][0]
    sign = 1 if direction == "right" else -1
    placed = place_walker(reference, bbox, np.ones(n, bool), visible, torso, sign, scene.body.height_m)
    # The truth in the same world layout: plane z = 0, ground y = 0, reference camera at x = 0.
    truth = joints[:, 0] - [cam.cam_to_world[0][0, 3], 0.0, 0.0]
    err = np.linalg.norm(placed.root - truth, axis=1)
    assert np.median(err) < 0.06 and err.max() < 0.1
    assert np.degrees(placed.heading_rad) == pytest.approx(0.0 if sign > 0 else 180.0, abs=1.0) or \
        np.degrees(placed.heading_rad) == pytest.approx(-180.0, abs=1.0)
    camera0 = placed.reference_to_world @ np.array([0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(camera0[:3], [0.0, cam.cam_to_world[0][1, 3], cam.cam_to_world[0][2, 3]], atol=0.04)
    assert placed.front_parallel == (camera == "static")
