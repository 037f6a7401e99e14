"""Fast tests of the track stage's cores (issue 5): manipulator Jacobian, sampling, GN, limits."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from pipeline.camera_model import CameraTrack, look_at
from schemas.body import JOINT_INDEX, Body
from schemas.gait import load_gait_prior
from schemas.kinematics import planar_joint_positions
from stages.track.anchors import search_anchors
from stages.track.config import TrackConfig
from stages.track.core import Templates, build_model, rasterise, track_frame
from stages.track.images import frame_maps, sample, signed_distance
from stages.track.manipulator import chain_homographies, image_points, planar_chain, plane_jacobian, plane_points
from stages.track.parts import PART_CHAIN, chain_lateral_offsets, interior_samples, outline_samples, part_shape
from stages.track.solver import bounded_update, robust_weights

BODY = Body(1.7)


def _camera(n: int = 1, width: int = 320, height: int = 240, distance: float = 4.0) -> CameraTrack:
    m = look_at(np.array([0.3, 1.3, distance]), np.array([0.0, 1.0, 0.0]))
    return CameraTrack(width, height, np.repeat(m[None], n, 0), np.full(n, 300.0), width / 2, height / 2)


def _homographies(camera: CameraTrack, forward=(1.0, 0.0, 0.0)) -> np.ndarray:
    n = camera.frame_count
    root = np.tile([0.0, 0.674 * 1.7, 0.0], (n, 1))
    return chain_homographies(camera, root, np.tile(forward, (n, 1)), chain_lateral_offsets(BODY))


def test_planar_chain_matches_the_schema_fk():
    theta = load_gait_prior().theta(np.array([0.13]))[0]
    q = np.concatenate([[0.1, -0.05], theta])
    joints, _ = planar_chain(q, BODY)
    ref = planar_joint_positions(np.array([0.1, -0.05]), theta, BODY, facing=1)
    np.testing.assert_allclose(joints, ref, atol=1e-12)


def test_plane_jacobian_matches_finite_differences():
    """Eq. 14: ∂P/∂θ_i = R90 (P − o_i) for ancestors, checked against central differences."""
    rng = np.random.default_rng(0)
    q = np.concatenate([[0.02, 0.01], load_gait_prior().theta(np.array([0.4]))[0] + rng.normal(0, 0.1, 12)])
    shape = part_shape(BODY)
    pts = interior_samples(shape, 0.03, 0.005)
    p, joints, _ = plane_points(q, BODY, pts.points, pts.part)
    jac = plane_jacobian(p, joints, pts.part)
    eps = 1e-6
    for i in range(14):
        dq = np.zeros(14)
        dq[i] = eps
        num = (plane_points(q + dq, BODY, pts.points, pts.part)[0] - plane_points(q - dq, BODY, pts.points, pts.part)[0]) / (2 * eps)
        np.testing.assert_allclose(jac[:, :, i], num, atol=1e-7)


@pytest.mark.parametrize("forward", [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.3)])
def test_image_jacobian_and_homography_match_the_camera(forward):
    """The chain-plane homography equals CameraTrack.project of the 3-D point; ∂x/∂q (eqs.
    13–16) matches finite differences of the projected points."""
    cam = _camera()
    h = _homographies(cam, forward)[0]
    q = np.concatenate([[0.0, 0.0], load_gait_prior().theta(np.array([0.7]))[0]])
    pts = outline_samples(part_shape(BODY), 0.05)
    x, _ = image_points(q, BODY, pts.points, pts.part, h[PART_CHAIN])
    # 3-D check: a point of part j in the plane at lateral z_c, projected by the camera.
    p, _, _ = plane_points(q, BODY, pts.points, pts.part)
    fwd = np.array(forward) / np.linalg.norm(forward)
    up = np.array([0.0, 1.0, 0.0])
    right = np.cross(fwd, up)
    z = chain_lateral_offsets(BODY)[PART_CHAIN[pts.part]]
    world = np.array([0.0, 0.674 * 1.7, 0.0]) + p[:, :1] * fwd + p[:, 1:] * up + z[:, None] * right
    ref, _ = cam.project(world, 0)
    np.testing.assert_allclose(x, ref, atol=1e-9)
    hp = h[PART_CHAIN]
    eps = 1e-6
    for i in range(14):
        dq = np.zeros(14)
        dq[i] = eps
        num = (image_points(q + dq, BODY, pts.points, pts.part, hp, False)[0]
               - image_points(q - dq, BODY, pts.points, pts.part, hp, False)[0]) / (2 * eps)
        _, jac = image_points(q, BODY, pts.points, pts.part, hp)
        np.testing.assert_allclose(jac[:, :, i], num, atol=1e-5)


def test_bilinear_sample_and_signed_distance():
    img = np.add.outer(np.arange(20.0), 2 * np.arange(30.0)).astype(np.float32)  # value = y + 2x (indices)
    v, ok = sample(img[..., None], np.array([[5.5, 3.5], [10.25, 7.75]]), (0, 0))
    np.testing.assert_allclose(v[0], [3 + 10, 7.25 + 2 * 9.75], atol=1e-5)
    assert ok.all()
    mask = np.zeros((40, 40), bool)
    mask[10:30, 10:30] = True
    d = signed_distance(mask)
    # Sampled on the pixel edge x = 10 (walkcap coordinates), the zero level set.
    v, _ = sample(d[..., None], np.array([[10.0, 20.5], [30.0, 20.5], [5.5, 20.5]]), (0, 0))
    np.testing.assert_allclose(v[0], [0.0, 0.0, 4.5], atol=1e-5)  # 4.5 px from the edge


def test_robust_weights_and_joint_limits():
    r = np.array([0.0, 1.0, 3.0, 10.0])
    np.testing.assert_allclose(robust_weights(r, "huber", 1.5), [1, 1, 0.5, 0.15])
    w = robust_weights(r, "tukey", 4.685)
    assert w[0] == 1 and w[-1] == 0 and 0 < w[2] < w[1] < 1
    with pytest.raises(ValueError, match="valid: huber, tukey"):
        robust_weights(r, "cauchy")
    cfg = TrackConfig()
    model = build_model(BODY, 1, 60.0, cfg)
    q = np.zeros(14)
    knee = 2 + JOINT_INDEX["l_shank"]
    active = np.zeros(14, bool)
    active[knee] = True
    big = np.zeros(1) + 1.0  # a step that would hyperextend the knee by 57°
    out = bounded_update(q, big, active, np.full(14, 10.0), model.lower, model.upper)
    assert out[knee] == pytest.approx(math.radians(cfg.joint_limits_deg[JOINT_INDEX["l_shank"]][1]))
    # The gait prior's whole cycle lies inside the limits.
    theta = load_gait_prior().theta(np.linspace(0, 1, 101))
    assert np.all(theta >= model.lower[2:] - 1e-9) and np.all(theta <= model.upper[2:] + 1e-9)


def _render(model, q, h_parts, size, texture=True):
    """A synthetic image of the model: textured parts (stripes along each part) on grey."""
    w, h = size
    xs, ys = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    pts = np.stack([xs.ravel(), ys.ravel()], 1)
    from stages.track.core import to_local

    loc = to_local(model, q, h_parts, pts)
    from stages.track.parts import part_signed_distance

    sd = part_signed_distance(model.shape, loc)
    rank = np.where(sd < 0, model.part_rank[None, :] + 1e-3 * np.arange(12), -np.inf)
    top = np.argmax(rank, axis=1)
    inside = np.isfinite(rank.max(axis=1))
    ll = loc[np.arange(len(pts)), top]
    val = 0.55 + 0.25 * np.sin(ll[:, 1] * 25.0 + top) + 0.1 * np.cos(ll[:, 0] * 60.0) if texture else np.full(len(pts), 0.8)
    img = np.where(inside, val, 0.3).reshape(h, w).astype(np.float32)
    return cv2.GaussianBlur(img, (0, 0), 0.7), inside.reshape(h, w)


@pytest.mark.parametrize("silhouette", [False, True])
def test_gauss_newton_recovers_a_known_knee_and_hip_angle(silhouette):
    """A synthetic image of the model: starting 8° off at the front hip and knee, GN on
    brightness constancy alone (templates from the true pose) or on the mask alone recovers
    both angles to a fraction of a degree."""
    cam = _camera(distance=3.0)
    h_parts = _homographies(cam)[0][PART_CHAIN]
    cfg = TrackConfig(brightness_weight=0.0 if silhouette else 1.0, silhouette_weight=1.0 if silhouette else 0.0,
                      iterations=8, fine_passes=2, prior_sigma_deg=(1e3,) * 12, smooth_sigma_deg=1e3)
    # Two passes at the fine level too (the budget this test was written for): on brightness
    # alone the blurred level first takes the knee ~20° the wrong way, and the fine level needs
    # more than 8 iterations to bring it back (one fine pass ends 9° off).
    truth = np.concatenate([[0.0, 0.0], load_gait_prior().theta(np.array([0.3]))[0]])
    model = build_model(BODY, 1, 130.0, cfg)
    img, mask = _render(model, truth, h_parts, (cam.width, cam.height))
    maps = frame_maps(img, mask, (0, 0, cam.width, cam.height), cfg.levels, 800)
    x_int, _ = image_points(truth, BODY, model.interior.points, model.interior.part, h_parts, False)
    tvals = np.stack([sample(maps.intensity[lv], x_int, maps.origin)[0][0] for lv in range(cfg.levels)])
    templates = Templates(tvals, np.ones(len(x_int), bool))
    q0 = truth.copy()
    for j in ("r_thigh", "r_shank"):  # the near leg (camera on the walker's right)
        q0[2 + JOINT_INDEX[j]] += math.radians(8.0)
    q = track_frame(model, q0, q0[2:], None, None, maps, h_parts, templates, cfg)
    for j in ("r_thigh", "r_shank"):
        assert abs(math.degrees(q[2 + JOINT_INDEX[j]] - truth[2 + JOINT_INDEX[j]])) < 0.5, j
    sil = rasterise(model, q, h_parts, (0, 0, cam.width, cam.height))
    assert (sil & mask).sum() / (sil | mask).sum() > 0.97


def test_two_segment_arm_angle_is_recovered_from_brightness():
    """The classic two-link case: only the front arm (upper arm + forearm) is off, by 10° and
    −12°; the brightness term alone brings both back."""
    cam = _camera(distance=2.5)
    h_parts = _homographies(cam)[0][PART_CHAIN]
    cfg = TrackConfig(silhouette_weight=0.0, iterations=10, prior_sigma_deg=(1e3,) * 12, smooth_sigma_deg=1e3)
    truth = np.zeros(14)
    truth[2 + JOINT_INDEX["r_upper_arm"]] = math.radians(20)
    truth[2 + JOINT_INDEX["r_forearm"]] = math.radians(30)
    model = build_model(BODY, 1, 160.0, cfg)
    img, mask = _render(model, truth, h_parts, (cam.width, cam.height))
    maps = frame_maps(img, None, (0, 0, cam.width, cam.height), cfg.levels, 0)
    x_int, _ = image_points(truth, BODY, model.interior.points, model.interior.part, h_parts, False)
    templates = Templates(np.stack([sample(maps.intensity[lv], x_int, maps.origin)[0][0] for lv in range(cfg.levels)]),
                          np.ones(len(x_int), bool))
    q0 = truth.copy()
    q0[2 + JOINT_INDEX["r_upper_arm"]] += math.radians(10)
    q0[2 + JOINT_INDEX["r_forearm"]] -= math.radians(12)
    q = track_frame(model, q0, q0[2:], None, None, maps, h_parts, templates, cfg)
    err = np.degrees(np.abs(q - truth))[[2 + JOINT_INDEX["r_upper_arm"], 2 + JOINT_INDEX["r_forearm"]]]
    assert err.max() < 1.0, err


def test_anchor_search_follows_a_varying_cycle():
    """Patches that repeat with cycle durations 20, 21, 22 frames: the AR(1) search within
    ±α0 = 2 finds every anchor from the first one and a period guess of 20."""
    durations = [20, 21, 22, 21]
    starts = np.concatenate([[3], 3 + np.cumsum(durations)])
    n = int(starts[-1]) + 5
    pose = np.zeros(n)
    for a, d in zip(starts[:-1], durations):
        pose[a:a + d] = (np.arange(d) / d)
    pose[starts[-1]:] = np.arange(n - starts[-1]) / 21
    pose[:3] = 1 - (3 - np.arange(3)) / 20
    yy, xx = np.mgrid[0:24, 0:16]
    patches = [((xx - 8 - 5 * np.sin(2 * np.pi * p)) ** 2 + (yy - 12) ** 2 < 30).astype(np.float32) for p in pose]
    got = search_anchors(patches, int(starts[0]), 20.0, 2.0)
    assert got == [int(s) for s in starts]
