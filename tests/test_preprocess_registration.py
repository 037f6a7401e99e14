"""Camera motion (stages.preprocess.registration): homographies frame k → frame 0.

Fast tier: exact synthetic shots of a textured plane (the shipped background photograph) seen
by a rotating, zooming, shaking camera, rendered by box-filtered supersampling so the
frame-k → frame-0 homography is known exactly, plus a mover. Real tier (`realdata`): the
static Sports2D clip, and a virtual pan-and-zoom camera cut from it with an exact crop window.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from importlib import resources

import cv2
import numpy as np
import pytest

from pipeline.images import read_rgb8
from stages.preprocess.config import RegistrationConfig
from stages.preprocess.pixels import apply_homography, corner_error
from stages.preprocess.registration import poor_frames, register_frames

# -- exact synthetic shots (shared with the camera-fit and mosaic tests) ----------------------


@lru_cache(maxsize=1)
def texture() -> np.ndarray:
    with resources.as_file(resources.files("pipeline").joinpath("assets", "background_sports2d.jpg")) as p:
        return read_rgb8(p)


def _rot(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return ry @ rx @ rz


def plane_shot(
    n: int,
    width: int,
    height: int,
    yaw_deg,
    pitch_deg=0.0,
    roll_deg=0.0,
    zoom=1.0,
    shift_px=None,
    hfov_deg: float = 50.0,
    noise: float = 1.0,
    mover: str | None = "walker",
    seed: int = 0,
    supersample: int = 2,
    plane_half_width: float = 1.3,
) -> tuple[list[np.ndarray], np.ndarray, list[np.ndarray]]:
    """Frames (uint8 RGB), exact homographies (T, 3, 3) frame k → frame 0 (walkcap pixels) and
    mover masks of a plane z = 1 (camera axes: x right, y down, z forward) seen by a camera at
    the origin with rotation R_k and focal f·zoom_k; `shift_px` (T, 2) adds an image-space shift
    after projection (a hand-held jolt, still a homography). Rendered by `supersample`²
    samples per pixel (box filter); sRGB texture values averaged in linear light."""
    from pipeline.colourspace import linear_to_srgb8, srgb8_to_linear

    encode = linear_to_srgb8((np.arange(65536) + 0.5) / 65536.0)  # table: one gather per frame
    tex = srgb8_to_linear(texture())
    th, tw = tex.shape[:2]
    a = plane_half_width
    b = a * th / tw
    rng = np.random.default_rng(seed)

    def bc(v):
        return np.broadcast_to(np.asarray(v, dtype=np.float64), (n,))

    yaw, pitch, roll, zoom = (np.radians(bc(yaw_deg)), np.radians(bc(pitch_deg)), np.radians(bc(roll_deg)), bc(zoom))
    shift = np.zeros((n, 2)) if shift_px is None else np.asarray(shift_px, dtype=np.float64)
    f = width / 2.0 / np.tan(np.radians(hfov_deg) / 2.0)
    ss = supersample
    xs, ys = np.meshgrid((np.arange(width * ss) + 0.5) / ss, (np.arange(height * ss) + 0.5) / ss)
    pix = np.stack([xs, ys, np.ones_like(xs)], -1).reshape(-1, 3)
    # plane coords (x, y, 1) → texture pixels (OpenCV convention for remap)
    to_tex = np.array([[tw / (2 * a), 0, tw / 2.0 - 0.5], [0, th / (2 * b), th / 2.0 - 0.5], [0, 0, 1.0]])
    frames, hs, masks = [], [], []
    g0 = None
    for k in range(n):
        kk = np.array([[f * zoom[k], 0, width / 2.0 + shift[k, 0]], [0, f * zoom[k], height / 2.0 + shift[k, 1]], [0, 0, 1.0]])
        g = kk @ _rot(yaw[k], pitch[k], roll[k]).T  # plane → pixels
        g0 = g if g0 is None else g0
        hs.append(g0 @ np.linalg.inv(g))
        q = pix @ (to_tex @ np.linalg.inv(g)).T
        q = (q[:, :2] / q[:, 2:3]).astype(np.float32)
        img = cv2.remap(tex, q[:, 0].reshape(height * ss, width * ss), q[:, 1].reshape(height * ss, width * ss),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
        img = encode[np.clip(img * 65536.0, 0, 65535).astype(np.uint16)].astype(np.float32)
        mask = np.zeros((height, width), bool)
        if mover == "walker":
            cx = int(width * (0.25 + 0.5 * k / max(n - 1, 1)))
            m8 = np.zeros((height, width), np.uint8)
            cv2.rectangle(m8, (cx - width // 30, int(height * 0.35)), (cx + width // 30, int(height * 0.9)), 1, -1)
            cv2.circle(m8, (cx, int(height * 0.28)), width // 36, 1, -1)
            mask = m8 > 0
            stripes = ((np.arange(width)[None, :] // 3 + np.arange(height)[:, None] // 5) % 2)[..., None]
            img = np.where(mask[..., None], np.where(stripes, [200.0, 40, 160], [40.0, 60, 200]), img)
        img += rng.normal(0.0, noise, img.shape)
        frames.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
        masks.append(mask)
    h = np.array([x / x[2, 2] for x in hs])
    return frames, h, masks


def frame_errors(est: np.ndarray, truth: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame corner errors: (in frame-0 pixels, in frame-k pixels)."""
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    e0 = np.array([corner_error(est[k], truth[k], width, height) for k in range(len(est))])
    ek = np.array([np.max(np.linalg.norm(apply_homography(np.linalg.inv(est[k]) @ truth[k], corners) - corners, axis=1))
                   for k in range(len(est))])
    return e0, ek


W, H = 240, 180


# -- tests --------------------------------------------------------------------------------------


def test_static_camera_gives_identity_without_drift():
    frames, truth, _ = plane_shot(40, W, H, yaw_deg=0.0)
    motion = register_frames(frames)
    assert motion.to_reference.shape == (40, 3, 3)
    assert np.allclose(truth, np.eye(3))
    e0, _ = frame_errors(motion.to_reference, truth, W, H)
    assert e0.max() < 0.05, e0.max()
    # No drift: the last frames are as good as the first ones.
    assert e0[-10:].mean() < 0.03
    assert motion.refined.all()
    assert not poor_frames(motion).any()
    assert np.all(motion.inlier_fraction > 0.5)  # the striped walker holds many strong corners


def test_pan_tilt_zoom_accuracy_and_bounded_drift():
    n = 70
    t = np.linspace(0, 1, n)
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=-18 + 36 * t, pitch_deg=2 * np.sin(2 * np.pi * t),
                                  zoom=1 + 0.3 * np.sin(np.pi * t) ** 2)
    motion = register_frames(frames)
    e0, ek = frame_errors(motion.to_reference, truth, W, H)
    # The pan covers more than 1.5 frame widths, so many keyframe hand-offs happen.
    assert np.median(ek) < 0.1, np.median(ek)
    assert ek.max() < 0.3, ek.max()
    assert np.median(e0) < 0.15, np.median(e0)
    assert not poor_frames(motion).any()


def test_wide_pan_far_frames_hold_in_frame_0_pixels():
    """A 48° pan: the last frames' far corners stretch to about 10 frame-0 pixels per pixel of
    theirs, so their error is magnified as much in the mapping to frame 0. Their refinement
    (dense, and judged in their own pixels, not frame 0's) and the keyframe chain must hold
    the far end to half a frame-0 pixel (0.74 px before both, with the same frame-k error)."""
    from tests.test_capture_preprocess import magnification

    n = 49
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=np.linspace(0, 48, n), mover=None, plane_half_width=2.5)
    motion = register_frames(frames)
    e0, ek = frame_errors(motion.to_reference, truth, W, H)
    mag = np.array([magnification(truth[k], W, H).max() for k in range(n)])
    assert mag[-1] > 8.0, mag[-1]  # the shot is as wide as it claims
    assert motion.refined.all(), np.flatnonzero(~motion.refined)
    assert ek.max() < 0.1, ek.max()
    assert e0.max() < 0.6, (e0.max(), int(e0.argmax()))


def test_corners_tracked_ahead_from_a_nearby_prediction_register_the_same():
    """register_frames tracks frame k+1's corners while frame k is refined, from a prediction
    it checks afterwards (SPECULATION_PX): such a flow must give the registration KLT gives from
    the exact prediction, and a flow of other corners must not be used."""
    from stages.preprocess.registration import SPECULATION_PX, _Registrar

    frames, _, _ = plane_shot(2, W, H, yaw_deg=[0.0, 1.5], mover=None)
    cfg = RegistrationConfig()
    gray = [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in frames]
    reg = _Registrar(cfg, gray[0])
    kf = reg.make_keyframe(0, gray[0], gray[0], np.eye(3))
    to_kf = np.eye(3)  # the prediction "no motion" (the registrar works in OpenCV pixels)
    exact = reg.track(gray[1], kf, to_kf)
    nudged = to_kf.copy()
    nudged[:2, 2] += 0.6 * SPECULATION_PX  # a prediction off by 0.6 of the tolerance
    ahead = reg.klt(gray[1], kf, nudged)
    assert ahead is not None and np.array_equal(ahead.inside, reg._in_view(kf, to_kf)[0])
    reused = reg.track(gray[1], kf, to_kf, ahead)
    corners = np.array([[0.0, 0.0], [W, 0.0], [W, H], [0.0, H]])
    moved = np.linalg.norm(apply_homography(reused.to_keyframe, corners) - apply_homography(exact.to_keyframe, corners), axis=1)
    assert moved.max() < 0.01, moved.max()
    assert reused.inliers >= exact.inliers - 2
    # A flow of another corner set (here: of fewer corners) is ignored, not misaligned.
    other = type(ahead)(ahead.inside.copy(), ahead.tracked, ahead.status)
    other.inside[np.flatnonzero(other.inside)[0]] = False
    again = reg.track(gray[1], kf, to_kf, other)
    assert np.array_equal(again.to_keyframe, exact.to_keyframe)
    # The worker also fits the corners its own gate kept; the frame takes that fit only for
    # the very corners its gate keeps (here: a marked fit, to see which one it took).
    # (From a prediction at the answer, so that the gate applies.)
    good = exact.to_keyframe
    fitted = reg.klt_and_fit(gray[1], kf, good)
    assert fitted.near is not None and fitted.gated is not None
    assert np.array_equal(reg.track(gray[1], kf, good).to_keyframe, fitted.gated.to_keyframe)
    own_near = reg._gated(kf, reg._in_view(kf, good), fitted)[2]
    marked = replace(fitted.gated, to_keyframe=np.full((3, 3), 7.0))
    assert reg.track(gray[1], kf, good, replace(fitted, near=own_near, gated=marked)) is marked
    other_near = own_near.copy()
    other_near[0] = not other_near[0]
    refitted = reg.track(gray[1], kf, good, replace(fitted, near=other_near, gated=marked))
    assert refitted is not marked
    assert np.array_equal(refitted.to_keyframe, reg.track(gray[1], kf, good, replace(fitted, near=None)).to_keyframe)


def test_handheld_shake_with_jolts():
    n = 60
    rng = np.random.default_rng(3)
    shake = np.cumsum(rng.normal(0, 1.5, (n, 2)), axis=0)
    shake[30:] += [9.0, -6.0]  # a sudden jolt between two frames
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=np.linspace(-3, 3, n) + rng.normal(0, 0.15, n),
                                  roll_deg=rng.normal(0, 0.4, n), shift_px=shake, seed=1)
    motion = register_frames(frames)
    _, ek = frame_errors(motion.to_reference, truth, W, H)
    assert np.median(ek) < 0.1 and ek.max() < 0.3, (np.median(ek), ek.max())


def test_recovers_after_a_jump():
    """A jump larger than the tracker's reach (a cut within the same view, 70 px): the ORB
    fallback re-acquires the keyframe and registration goes on without error."""
    n = 30
    shift = np.zeros((n, 2))
    shift[15:] = [70.0, 25.0]
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=0.0, shift_px=shift)
    motion = register_frames(frames)
    _, ek = frame_errors(motion.to_reference, truth, W, H)
    assert ek.max() < 0.2, ek.max()


def test_a_large_mover_is_rejected():
    """A mover covering a quarter of the frame, moving across it, does not pull the background."""
    n = 30
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=np.linspace(0, 6, n), mover=None)
    for k, f in enumerate(frames):
        x = int(10 + 4 * k)
        block = np.random.default_rng(k).integers(0, 255, (H // 2, W // 2, 3), dtype=np.uint8)
        f[H // 4:H // 4 + H // 2, x:x + W // 2] = block[:, :max(0, min(W // 2, W - x))]
    motion = register_frames(frames)
    _, ek = frame_errors(motion.to_reference, truth, W, H)
    assert ek.max() < 0.2, ek.max()
    assert np.median(motion.inlier_fraction[1:]) < 0.95  # the mover's corners were rejected


def test_crop_window_truth_in_walkcap_pixels():
    """A zooming crop window cut with the exact affine (corner-origin pixels): the homography
    is the window's similarity, which pins the half-pixel convention (an OpenCV-convention
    result would be off by (s − 1)/2 px)."""
    src = texture()
    n = 30
    t = np.linspace(0, 1, n)
    w_win = 900 - 300 * t
    x0 = 100 + 150 * t
    y0 = 60 + 40 * t
    s = W / w_win
    frames, truth = [], []
    a0 = None
    for k in range(n):
        a = np.array([[s[k], 0, -s[k] * x0[k]], [0, s[k], -s[k] * y0[k]], [0, 0, 1.0]])
        a0 = a if a0 is None else a0
        m_cv = np.array([[s[k], 0, s[k] * (0.5 - x0[k]) - 0.5], [0, s[k], s[k] * (0.5 - y0[k]) - 0.5]])
        blurred = cv2.GaussianBlur(src, (0, 0), 0.45 / s[k])  # pre-filter: no aliasing
        frames.append(cv2.warpAffine(blurred, m_cv, (W, H), flags=cv2.INTER_LINEAR))
        truth.append(a0 @ np.linalg.inv(a))
    motion = register_frames(frames)
    e0, _ = frame_errors(motion.to_reference, np.array(truth), W, H)
    assert np.median(e0) < 0.1 and e0.max() < 0.25, (np.median(e0), e0.max())


def test_few_keyframes_still_bounded():
    """With a working mosaic of only 3 keyframes (memory bound) a pan still registers."""
    n = 60
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=np.linspace(-15, 15, n))
    motion = register_frames(frames, RegistrationConfig(max_keyframes=3))
    _, ek = frame_errors(motion.to_reference, truth, W, H)
    assert ek.max() < 0.5, ek.max()


def test_magnification_is_the_largest_stretch_at_the_corners():
    """`_magnification` decides which frames get the dense refinement: the largest singular
    value of the homography's Jacobian over the raster's corners (here against numerical
    Jacobians and numpy's SVD)."""
    from stages.preprocess.registration import _frame_corners, _magnification

    assert _magnification(np.diag([2.0, 0.5, 1.0]), 64, 48) == pytest.approx(2.0, rel=1e-12)
    rng = np.random.default_rng(2)
    for _ in range(50):
        h = np.eye(3) + rng.normal(0.0, 1.0, (3, 3)) * [[0.2, 0.2, 20.0], [0.2, 0.2, 20.0], [2e-4, 2e-4, 0.0]]
        want = 0.0
        for x, y in _frame_corners(64, 48):
            eps = 1e-5
            jac = np.stack([(apply_homography(h, np.array([[x + eps, y]])) - apply_homography(h, np.array([[x - eps, y]])))[0],
                            (apply_homography(h, np.array([[x, y + eps]])) - apply_homography(h, np.array([[x, y - eps]])))[0]],
                           axis=1) / (2 * eps)
            want = max(want, np.linalg.svd(jac, compute_uv=False)[0])
        assert _magnification(h, 64, 48) == pytest.approx(want, rel=1e-6)


def test_progress_and_generator_input():
    frames, _, _ = plane_shot(8, W, H, yaw_deg=np.linspace(0, 2, 8))
    calls = []
    motion = register_frames((f for f in frames), progress=lambda d, t: calls.append((d, t)), frame_count=8)
    assert motion.frame_count == 8
    assert calls[-1] == (8, 8) and len(calls) == 8
    assert np.allclose(motion.to_reference[0], np.eye(3))


def test_rejects_bad_frames():
    good = np.zeros((H, W, 3), np.uint8)
    with pytest.raises(ValueError, match="uint8"):
        register_frames([good.astype(np.float32)])
    with pytest.raises(ValueError, match="size|first frame"):
        register_frames([good, np.zeros((H + 2, W, 3), np.uint8)])
    with pytest.raises(ValueError, match="no frames"):
        register_frames([])


def test_flat_frame_is_flagged_poor():
    """A frame with nothing to register (uniform grey) is reported, not silently trusted."""
    frames, _, _ = plane_shot(12, W, H, yaw_deg=np.linspace(0, 2, 12))
    frames[6] = np.full_like(frames[6], 128)
    motion = register_frames(frames)
    poor = poor_frames(motion)
    assert poor[6] and poor.sum() == 1


# -- real data -----------------------------------------------------------------------------------


def _sports2d_frames(shared_data, size=(640, 360)):
    from pipeline.video import iter_frames

    for f in iter_frames(shared_data / "video" / "sports2d_demo.mp4"):
        yield cv2.resize(f, size, interpolation=cv2.INTER_AREA)


@pytest.mark.slow
@pytest.mark.realdata
def test_real_static_clip_is_static(shared_data):
    from stages.preprocess.camera_fit import fit_camera

    motion = register_frames(_sports2d_frames(shared_data))
    corners = np.array([[0.0, 0.0], [640, 0], [640, 360], [0, 360]])
    moved = np.array([np.max(np.linalg.norm(apply_homography(h, corners) - corners, axis=1)) for h in motion.to_reference])
    assert motion.frame_count == 230
    assert moved.max() < 1.0, moved.max()
    assert np.median(moved) < 0.2, np.median(moved)
    fit = fit_camera(motion, 640, 360, 10.0)
    assert fit.model == "static"
    assert np.allclose(fit.track.cam_to_world, np.eye(4)) and np.allclose(fit.track.focal_px, fit.track.focal_px[0])


VIRTUAL_HALF = (884, 497)
"""The virtual pan-zoom's source raster: the Sports2D clip halved (INTER_AREA)."""


def _virtual_window_params(n: int, follow: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame of the virtual pan-zoom: (scale, left, top) of its window on the halved clip.

    The default window (the registration figures') is tight: at its closest it is 160 px of
    the clip's 640×360 raster tall, and it never reaches below y 286 there, so it cuts the
    woman (y 182–350) at the hips in every frame. `follow` frames her whole instead, as a
    camera following her would: a wider window (600 → 470 px of the halved clip, zoom 1.28)
    kept within 12 px of the clip's bottom."""
    ws, hs = VIRTUAL_HALF
    t = np.linspace(0, 1, n)
    w = (600 if follow else 520) - 130 * np.sin(np.pi * t) ** 2
    h = w * 360 / 640
    cx = w / 2 + (ws - w) * (0.5 - 0.5 * np.cos(np.pi * t))
    if follow:
        return 640 / w, cx - w / 2, hs - h - 6 + 6 * np.sin(2 * np.pi * t)
    cy = hs / 2 + 20 * np.sin(2 * np.pi * t)
    return 640 / w, cx - w / 2, np.clip(cy - h / 2, 0, hs - h)


def virtual_pan_zoom_windows(n: int = 230, follow: bool = False) -> np.ndarray:
    """(n, 3, 3): frame k's window of the virtual pan-zoom, as the similarity from the halved
    clip's corner-origin pixels to the 640×360 crop's."""
    s, x0, y0 = _virtual_window_params(n, follow)
    return np.array([[[s[k], 0, -s[k] * x0[k]], [0, s[k], -s[k] * y0[k]], [0, 0, 1]] for k in range(n)])


def virtual_pan_zoom(shared_data, n_max: int | None = None, follow: bool = False):
    """Frames of a smoothly panning and zooming 640×360 window over the static Sports2D clip
    (decoded, halved with INTER_AREA: exactly p/2 in corner-origin pixels) and the exact
    frame k → frame 0 homographies (the window's similarities). `follow`: the window that
    frames the woman whole (`_virtual_window_params`)."""
    from pipeline.video import iter_frames

    n = 230 if n_max is None else n_max
    a = virtual_pan_zoom_windows(n, follow)
    truth = np.array([a[0] @ np.linalg.inv(a[k]) for k in range(n)])
    s, x0, y0 = _virtual_window_params(n, follow)

    def frames():
        for k, f in zip(range(n), iter_frames(shared_data / "video" / "sports2d_demo.mp4")):
            half = cv2.resize(f, VIRTUAL_HALF, interpolation=cv2.INTER_AREA)
            m = np.array([[s[k], 0, s[k] * (0.5 - x0[k]) - 0.5], [0, s[k], s[k] * (0.5 - y0[k]) - 0.5]])
            yield cv2.warpAffine(half, m, (640, 360), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)

    return frames, truth


@pytest.mark.slow
@pytest.mark.realdata
def test_real_virtual_pan_zoom(shared_data, tmp_path):
    """Acceptance: registration + camera fit on a real moving-camera clip with exact truth,
    through an H.264 encode: median ≤ 0.5 px, max ≤ 2 px (corners, frame-0 pixels)."""
    from pipeline.video import VideoWriter, iter_frames
    from stages.preprocess.camera_fit import fit_camera

    frames, truth = virtual_pan_zoom(shared_data)
    path = tmp_path / "virtual.mp4"
    with VideoWriter(path, 640, 360, 30, crf=18) as vw:
        for f in frames():
            vw.write(f)
    motion = register_frames(iter_frames(path))
    fit = fit_camera(motion, 640, 360, 10.0)
    assert fit.model == "translation"  # a crop window is exactly a camera sliding along the plane
    for hs in (motion.to_reference, fit.homographies()):
        e0, _ = frame_errors(hs, truth, 640, 360)
        assert np.median(e0) <= 0.5, np.median(e0)
        assert e0.max() <= 2.0, e0.max()
    assert not poor_frames(motion).any()
