"""Physical camera from homographies (stages.preprocess.camera_fit).

Truth homographies are made independently of the module's algebra: plane points projected
through a pipeline.camera_model.CameraTrack (its own `project`) and fitted by cv2, exactly as
tests/support/truth.py does from a USD stage.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipeline.camera_model import CameraTrack, rotation_yaw_pitch_roll
from stages.preprocess.camera_fit import background_plane_corners, fit_camera, plane_homographies
from stages.preprocess.config import CameraFitConfig
from stages.preprocess.pixels import apply_homography, corner_error
from stages.preprocess.types import CameraMotion, Mosaic

W, H = 320, 240
DEPTH = 8.0


def focal(hfov_deg: float) -> float:
    return W / 2.0 / np.tan(np.radians(hfov_deg) / 2.0)


def track(yaw, pitch, roll, f, centres=None) -> CameraTrack:
    n = len(f)
    mats = np.tile(np.eye(4), (n, 1, 1))
    for k in range(n):
        mats[k, :3, :3] = rotation_yaw_pitch_roll(yaw[k], pitch[k], roll[k])
        if centres is not None:
            mats[k, :3, 3] = centres[k]
    return CameraTrack(W, H, mats, np.asarray(f, dtype=np.float64), W / 2.0, H / 2.0)


def truth_homographies(cam: CameraTrack, depth: float = DEPTH) -> np.ndarray:
    """Frame k → frame 0 through the plane z = -depth, from projected points (CameraTrack)."""
    xs, ys = np.meshgrid(np.linspace(-3, 3, 5), np.linspace(-2, 2, 5))
    pts = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, -depth)], axis=1)
    p0, _ = cam.project(pts, 0)
    out = []
    for k in range(cam.frame_count):
        pk, _ = cam.project(pts, k)
        h, _ = cv2.findHomography(pk, p0, 0)
        out.append(h / h[2, 2])
    return np.array(out)


def motion_of(h: np.ndarray) -> CameraMotion:
    n = len(h)
    return CameraMotion(h, np.zeros(n), np.ones(n), np.ones(n, bool))


def max_corner_error(a: np.ndarray, b: np.ndarray) -> float:
    return max(corner_error(a[k], b[k], W, H) for k in range(len(a)))


N = 40
T = np.linspace(0.0, 1.0, N)


def jitter(h: np.ndarray, sigma_px: float, seed: int = 0) -> np.ndarray:
    """Homographies re-fitted to their corners moved by Gaussian noise (registration-like)."""
    rng = np.random.default_rng(seed)
    c = np.array([[0.0, 0.0], [W, 0], [W, H], [0, H]])
    out = [h[0]]
    for k in range(1, len(h)):
        g, _ = cv2.findHomography(c, apply_homography(h[k], c) + rng.normal(0, sigma_px, (4, 2)), 0)
        out.append(g / g[2, 2])
    return np.array(out)


def test_rotation_and_zoom_recovered():
    yaw = np.radians(-20 + 40 * T)
    pitch = np.radians(3 * np.sin(2 * np.pi * T))
    roll = np.radians(1.5 * T)
    f = focal(50) * (1 + 0.3 * np.sin(np.pi * T) ** 2)
    cam = track(yaw, pitch, roll, f)
    h = truth_homographies(cam)
    fit = fit_camera(motion_of(h), W, H, DEPTH, CameraFitConfig(estimate_focal=False))
    assert fit.model == "rotation"
    assert fit.residual_px.max() < 1e-4 and fit.residual_reference_px.max() < 1e-3
    assert np.allclose(fit.track.focal_px, f, rtol=1e-6)
    # In the reference camera's frame: camera k's rotation relative to camera 0's.
    rel = np.swapaxes(cam.cam_to_world[0, :3, :3], 0, 1) @ cam.cam_to_world[:, :3, :3]
    assert np.allclose(fit.track.cam_to_world[:, :3, :3], rel, atol=1e-7)
    assert np.allclose(fit.track.cam_to_world[:, :3, 3], 0.0)
    # The fitted cameras reproduce the measured homographies through the plane.
    assert max_corner_error(fit.homographies(), h) < 1e-3
    assert (fit.track.cx, fit.track.cy) == (W / 2.0, H / 2.0)


def test_focal_length_estimated_from_a_rotating_camera():
    """Shot at 65° while the default assumes 50°: a rotating, zooming camera fixes f0."""
    yaw = np.radians(-15 + 30 * T)
    pitch = np.radians(4 * np.sin(2 * np.pi * T))
    f = focal(65) * (1 + 0.2 * T)
    h = jitter(truth_homographies(track(yaw, pitch, np.zeros(N), f)), 0.05)  # registration noise
    fit = fit_camera(motion_of(h), W, H, DEPTH)
    assert fit.focal_estimated
    assert abs(fit.reference_focal_px / focal(65) - 1) < 0.01, fit.reference_focal_px
    assert fit.model == "rotation" and fit.residual_px.max() < 0.3
    assumed = fit_camera(motion_of(h), W, H, DEPTH, CameraFitConfig(estimate_focal=False))
    assert not assumed.focal_estimated and assumed.reference_focal_px == pytest.approx(focal(50))
    assert assumed.residual_px.max() > 5 * fit.residual_px.max() + 0.1


def test_focal_kept_when_the_shot_cannot_tell():
    """A 0.05° wobble measured with 0.05 px noise carries no focal information: f0 stays."""
    yaw = np.radians(0.05 * np.sin(2 * np.pi * T))
    h = jitter(truth_homographies(track(yaw, np.zeros(N), np.zeros(N), np.full(N, focal(65)))), 0.05)
    fit = fit_camera(motion_of(h), W, H, DEPTH)
    assert not fit.focal_estimated
    assert fit.reference_focal_px == pytest.approx(focal(50))


def test_crop_window_is_the_translation_model():
    """A moving, zooming crop window (a similarity per frame) is a camera sliding parallel to
    the plane with a zoom: exact, chosen over rotation and full."""
    s = 1 + 0.4 * T  # zoom in
    tx, ty = 60 * T, -20 * np.sin(np.pi * T)
    # frame-k pixel p came from source p/s + (x0, y0): frame k → frame 0 similarity
    h = np.array([[[1 / s[k], 0, tx[k] + (1 - 1 / s[k]) * W / 2], [0, 1 / s[k], ty[k] + (1 - 1 / s[k]) * H / 2], [0, 0, 1]]
                  for k in range(N)])
    fit = fit_camera(motion_of(h), W, H, DEPTH)
    assert fit.model == "translation"
    assert fit.residual_px.max() < 1e-6
    assert np.allclose(fit.track.cam_to_world[:, :3, :3], np.eye(3))
    f0 = fit.reference_focal_px
    assert np.allclose(fit.track.focal_px, f0 * s)
    # The camera moves parallel to the plane by the shift seen at the plane's depth.
    c = fit.track.cam_to_world[:, :3, 3]
    assert np.allclose(c[:, 2], 0.0)
    assert np.allclose(c[:, 0], tx * DEPTH / f0) and np.allclose(c[:, 1], -ty * DEPTH / f0)
    assert max_corner_error(fit.homographies(), h) < 1e-6


def test_full_model_for_rotation_plus_translation():
    # Camera 0 faces the plane (the model's reference); then it pans and dollies sideways.
    yaw = np.radians(16 * T)
    f = np.full(N, focal(50))
    centres = np.stack([1.5 * T, 0.4 * np.sin(np.pi * T), np.zeros(N)], axis=1)
    cam = track(yaw, np.zeros(N), np.zeros(N), f, centres)
    h = truth_homographies(cam)
    fit = fit_camera(motion_of(h), W, H, DEPTH, CameraFitConfig(estimate_focal=False))
    assert fit.model == "full"
    assert fit.model_scores["rotation"][0] > 0.5 and fit.model_scores["translation"][0] > 0.5
    assert fit.residual_px.max() < 1e-3
    assert np.allclose(fit.track.cam_to_world[:, :3, 3], centres, atol=1e-4)
    assert max_corner_error(fit.homographies(), h) < 1e-3


def test_static_shot_gets_one_exact_camera():
    rng = np.random.default_rng(0)
    h = np.tile(np.eye(3), (N, 1, 1))
    h[1:, :2, 2] += rng.normal(0, 0.05, (N - 1, 2))  # registration jitter
    h[1:, 2, :2] += rng.normal(0, 3e-7, (N - 1, 2))
    fit = fit_camera(motion_of(h), W, H, DEPTH)
    assert fit.model == "static"
    assert np.array_equal(fit.track.cam_to_world, np.tile(np.eye(4), (N, 1, 1)))
    assert np.all(fit.track.focal_px == fit.reference_focal_px)
    assert fit.residual_px.max() < 0.5


def test_a_slow_pan_is_not_static():
    h = truth_homographies(track(np.radians(np.linspace(0, 1.0, N)), np.zeros(N), np.zeros(N), np.full(N, focal(50))))
    fit = fit_camera(motion_of(h), W, H, DEPTH)
    assert fit.model in ("rotation", "translation") and fit.model != "static"
    assert fit.residual_px.max() < 0.5


def test_noisy_homographies_residual_reports_the_noise():
    yaw = np.radians(-10 + 20 * T)
    cam = track(yaw, np.zeros(N), np.zeros(N), np.full(N, focal(50)))
    h = truth_homographies(cam)
    rng = np.random.default_rng(1)
    noisy = h.copy()
    # One badly registered frame: stretched 1 % along x only, which no camera motion does.
    noisy[5] = noisy[5] @ np.array([[1.01, 0, -0.01 * W / 2], [0, 1, 0], [0, 0, 1.0]])
    for k in range(1, N):
        noisy[k, :2, :2] += rng.normal(0, 1e-4, (2, 2))
    fit = fit_camera(motion_of(noisy), W, H, DEPTH, CameraFitConfig(estimate_focal=False))
    assert fit.model == "rotation"
    assert fit.residual_px[5] > 0.5 and np.median(fit.residual_px) < 0.1
    assert np.argmax(fit.residual_px) == 5


def test_plane_homographies_match_projection():
    cam = track(np.radians(np.linspace(0, 25, N)), np.radians(np.linspace(0, -5, N)), np.zeros(N),
                focal(40) * np.linspace(1, 1.3, N), np.stack([np.linspace(0, 1, N), np.zeros(N), np.zeros(N)], 1))
    assert max_corner_error(plane_homographies(cam, DEPTH), truth_homographies(cam)) < 1e-4


def test_background_plane_corners_reproduce_mosaic_to_frame():
    """Render-side check: the textured plane's corners projected through camera k land where
    the mosaic → frame-k mapping puts the mosaic image's corners."""
    yaw = np.radians(-12 + 24 * T)
    f = focal(50) * (1 + 0.2 * T)
    cam = track(yaw, np.radians(2 * T), np.zeros(N), f)
    h = truth_homographies(cam)
    fit = fit_camera(motion_of(h), W, H, DEPTH, CameraFitConfig(estimate_focal=False))
    r2m = np.array([[0.5, 0, 140.0], [0, 0.5, 60.0], [0, 0, 1]])
    mosaic = Mosaic(np.zeros((300, 500, 3), np.uint8), np.zeros((300, 500), bool), r2m)
    corners = background_plane_corners(fit.track, mosaic, DEPTH)
    assert corners.shape == (4, 3) and np.allclose(corners[:, 2], -DEPTH)
    # bottom-left, bottom-right, top-right, top-left: counter-clockwise seen from the camera
    assert corners[0, 0] < corners[1, 0] and corners[1, 1] < corners[2, 1] and corners[3, 0] < corners[2, 0]
    img_corners = np.array([[0.0, 300], [500, 300], [500, 0], [0, 0]])
    for k in (0, N // 2, N - 1):
        proj, depth = fit.track.project(corners, k)
        assert np.all(depth > 0)
        expect = apply_homography(np.linalg.inv(r2m @ h[k]), img_corners)
        assert np.abs(proj - expect).max() < 1e-3


def test_rejects_bad_input():
    with pytest.raises(ValueError, match="depth"):
        fit_camera(motion_of(np.tile(np.eye(3), (3, 1, 1))), W, H, 0.0)
    with pytest.raises(ValueError, match="models"):
        fit_camera(motion_of(np.tile(np.eye(3), (3, 1, 1))), W, H, 1.0, CameraFitConfig(models=("orbit",)))
