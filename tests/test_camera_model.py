"""Pixel ↔ USD camera conventions, checked against USD's own Gf.Camera."""

import numpy as np
import pytest
from pxr import Gf, Usd

from pipeline.camera_model import CameraTrack, camera_from_usd, look_at, rotation_yaw_pitch_roll
from pipeline.usd.camera import author_camera, read_camera

INTRINSICS = [  # (W, H, f_px, cx, cy)
    (320, 240, 300.0, 160.0, 120.0),
    (320, 240, 600.0, 140.0, 130.0),
    (640, 360, 500.0, 330.5, 170.25),
    (160, 120, 90.0, 70.0, 65.0),
    (1280, 720, 1500.0, 600.0, 400.0),
]


def gf_project(cam: Gf.Camera, world: np.ndarray, w: int, h: int) -> np.ndarray:
    """Project with Gf.Camera's frustum (NDC y up) and map to our pixel convention."""
    frustum = cam.frustum
    view, proj = frustum.ComputeViewMatrix(), frustum.ComputeProjectionMatrix()
    out = []
    for p in world:
        ndc = proj.Transform(view.Transform(Gf.Vec3d(*p)))
        out.append([(ndc[0] + 1) / 2 * w, (1 - ndc[1]) / 2 * h])
    return np.array(out)


@pytest.mark.parametrize("w,h,f,cx,cy", INTRINSICS)
def test_projection_matches_gf_camera(w, h, f, cx, cy):
    m = np.eye(4)
    m[:3, :3] = rotation_yaw_pitch_roll(0.2, -0.1, 0.05)
    m[:3, 3] = [0.3, 1.2, 5.0]
    track = CameraTrack(w, h, m[None], np.array([f]), cx, cy)
    stage = Usd.Stage.CreateInMemory()
    author_camera(stage, track)
    gc = stage.GetPrimAtPath("/Shot/Camera")
    from pxr import UsdGeom

    cam = UsdGeom.Camera(gc).GetCamera(Usd.TimeCode(0))
    rng = np.random.default_rng(0)
    world = rng.uniform([-1, 0, -1], [1.5, 2, 1], (20, 3))
    ours, depth = track.project(world, 0)
    assert (depth > 0).all()
    np.testing.assert_allclose(ours, gf_project(cam, world, w, h), atol=1e-3)
    back = read_camera(stage, w, h, range(1))
    assert back.cx == pytest.approx(cx, abs=1e-4) and back.cy == pytest.approx(cy, abs=1e-4)
    assert back.focal_px[0] == pytest.approx(f, rel=1e-6)


def test_principal_point_offsets_have_the_documented_signs():
    # Notes: hOffset = +0.1·hAp puts the optical axis at x = 25.6 of 64; vOffset = +0.1·vAp at y = 28.8 of 48.
    track = camera_from_usd(64, 48, np.eye(4)[None], np.array([0.5]), 0.36, 0.036, 0.1 * 0.36 * 48 / 64)
    assert track.cx == pytest.approx(25.6) and track.cy == pytest.approx(28.8)


def test_look_at_points_minus_z_at_the_target():
    m = look_at(np.array([1.0, 2.0, 5.0]), np.array([1.0, 2.0, 0.0]))
    np.testing.assert_allclose(m[:3, 2], [0, 0, 1], atol=1e-12)  # camera -Z looks at the target
    track = CameraTrack(100, 100, m[None], np.array([100.0]), 50.0, 50.0)
    px, _ = track.project(np.array([[1.0, 2.0, 0.0], [1.5, 2.0, 0.0]]), 0)
    np.testing.assert_allclose(px[0], [50, 50])
    assert px[1, 0] > 50  # +x world is to the right
