"""stages.preprocess.pursuit: head-and-torso similarity per frame.

Fast tier: a drawn figure whose head and torso move by known similarities (translation, zoom,
a small lean) while its legs and arms swing, over a textured background; the recovered pose
must follow the known one. Slow tier: `walkcap synth` shots, against the truth torso joint
projected through the truth camera and the truth apparent size (focal length / depth).
`python -m tests.test_preprocess_pursuit --bench` prints the pursuit cost per frame;
`python -m tests.test_preprocess_pursuit --report` the per-case synthetic figures (minutes).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stages.preprocess.config import PreprocessConfig
from stages.preprocess.core import pursue_walker
from stages.preprocess.pursuit import HeadTorsoPursuit, choose_template_frame, pursue
from stages.preprocess.types import WalkerTrack
from stages.preprocess.walker_config import PursuitConfig

H, W = 200, 260
SS = 4  # supersampling of the drawing


def _background(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = cv2.resize(rng.normal(0, 1, (H // 8 + 2, W // 8 + 2, 3)).astype(np.float32), (W, H), interpolation=cv2.INTER_CUBIC)
    return np.clip(110 + 40 * noise, 0, 255).astype(np.float32)


def _upper_body_layer(height: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RGBA of head+torso drawn at the origin-centred reference (torso centre at (0, 0)),
    supersampled; returns (rgb, alpha, offset) with offset the reference point's position."""
    size = int(SS * height)
    rgb = np.zeros((size, size, 3), np.float32)
    alpha = np.zeros((size, size), np.float32)
    c = np.array([size / 2, size / 2])
    u = SS * height
    head = (int(c[0]), int(c[1] - 0.26 * u))
    cv2.ellipse(alpha, head, (int(0.06 * u), int(0.065 * u)), 0, 0, 360, 1.0, -1)
    cv2.ellipse(rgb, head, (int(0.06 * u), int(0.065 * u)), 0, 0, 360, (200, 150, 120), -1)
    torso = (int(c[0]), int(c[1]))
    cv2.ellipse(alpha, torso, (int(0.09 * u), int(0.17 * u)), 0, 0, 360, 1.0, -1)
    cv2.ellipse(rgb, torso, (int(0.09 * u), int(0.17 * u)), 0, 0, 360, (70, 60, 160), -1)
    # Clothing texture: blotches rather than stripes, so the test is about the method, not aliasing.
    rng = np.random.default_rng(3)
    for _ in range(25):
        p = (int(c[0] + rng.uniform(-0.08, 0.08) * u), int(c[1] + rng.uniform(-0.15, 0.15) * u))
        cv2.circle(rgb, p, int(rng.uniform(0.01, 0.03) * u), tuple(float(v) for v in rng.uniform(40, 220, 3)), -1)
    rgb *= alpha[..., None]
    return rgb, alpha, c


def render_figure(k: int, pose: tuple[float, float, float, float], height: float, bg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frame k: the upper body at pose (x, y, scale, angle ccw in the image) of its torso
    centre, legs and arms swinging about it. Returns (uint8 frame, bool mask)."""
    x, y, s, a = pose
    rgb, alpha, c = _upper_body_layer(height)
    # Similarity on the supersampled layer into the supersampled frame (OpenCV centres).
    rot = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]]) * s
    dst = np.array([x, y]) * SS
    m = np.hstack([rot, (dst - 0.5 * SS + 0.5 - rot @ (c - 0.5 + 0.5)).reshape(2, 1)])
    size = (W * SS, H * SS)
    layer = cv2.warpAffine(rgb, m, size, flags=cv2.INTER_LINEAR)
    cover = cv2.warpAffine(alpha, m, size, flags=cv2.INTER_LINEAR)
    limbs = np.zeros((H * SS, W * SS), np.float32)
    u = SS * height * s
    hip = dst + rot @ np.array([0.0, 0.16 * SS * height])
    swing = 0.2 * np.sin(2 * np.pi * k / 20.0)
    for sign in (1, -1):
        foot = hip + u * np.array([sign * swing, 0.5])
        cv2.line(limbs, tuple(int(v) for v in hip), tuple(int(v) for v in foot), 1.0, int(0.07 * u))
        sh = dst + rot @ np.array([0.0, -0.12 * SS * height])
        hand = sh + u * np.array([-sign * 0.7 * swing, 0.32])
        cv2.line(limbs, tuple(int(v) for v in sh), tuple(int(v) for v in hand), 1.0, int(0.035 * u))
    limb_cover = limbs * (1.0 - cover)
    colour = layer + limb_cover[..., None] * np.array([40.0, 40.0, 90.0], np.float32)
    total = cover + limb_cover
    colour = cv2.resize(colour, (W, H), interpolation=cv2.INTER_AREA)
    total = cv2.resize(total, (W, H), interpolation=cv2.INTER_AREA)
    frame = colour + (1.0 - total[..., None]) * bg
    return np.clip(np.rint(frame), 0, 255).astype(np.uint8), total >= 0.5


def _poses(n: int) -> np.ndarray:
    k = np.arange(n)
    x = 80 + 1.6 * k
    y = 70 + 1.0 * np.sin(2 * np.pi * k / 10.0)  # two bobs per gait cycle
    s = 1.0 + 0.15 * k / max(n - 1, 1)            # the camera zooms in by 15 %
    a = np.radians(3.0) * np.sin(2 * np.pi * k / 20.0)
    return np.stack([x, y, s, a], axis=1)


def _track_from_masks(masks: list[np.ndarray], visible: np.ndarray | None = None) -> WalkerTrack:
    n = len(masks)
    present = np.array([m.any() for m in masks])
    bbox = np.full((n, 4), np.nan)
    cent = np.full((n, 2), np.nan)
    for k, m in enumerate(masks):
        if m.any():
            ys, xs = np.nonzero(m)
            bbox[k] = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
            cent[k] = (xs.mean() + 0.5, ys.mean() + 0.5)
    vis = present if visible is None else present & visible
    return WalkerTrack(present, vis, bbox, cent, 1, 1.0)


@pytest.fixture(scope="module")
def drawn():
    n, height = 40, 120.0
    bg = _background()
    poses = _poses(n)
    shots = [render_figure(k, tuple(poses[k]), height, bg) for k in range(n)]
    return poses, [f for f, _ in shots], [m for _, m in shots]


def test_pursuit_follows_a_known_similarity(drawn):
    poses, frames, masks = drawn
    track = _track_from_masks(masks)
    res = pursue(zip(frames, masks), track)
    assert np.isfinite(res.translation).all() and np.isfinite(res.scale).all()
    # The reference point moves rigidly with the upper body: map the template frame's through
    # the poses (scale and angle are relative to the template frame).
    k0 = int(np.flatnonzero(res.scale == 1.0)[0])
    p0 = res.translation[k0]
    x0, y0, s0, a0 = poses[k0]
    rel = p0 - [x0, y0]
    err, scale_err, angle_err = [], [], []
    for k, (x, y, s, a) in enumerate(poses):
        da, ds = a - a0, s / s0
        rot = np.array([[np.cos(da), np.sin(da)], [-np.sin(da), np.cos(da)]]) * ds
        err.append(np.linalg.norm(res.translation[k] - ([x, y] + rot @ rel)))
        scale_err.append(abs(res.scale[k] / ds - 1.0))
        angle_err.append(abs(res.angle_rad[k] - da))
    assert np.median(err) <= 0.4 and max(err) <= 1.0, f"translation error median {np.median(err):.2f}, max {max(err):.2f} px"
    assert max(scale_err) <= 0.02, f"scale error max {max(scale_err):.4f}"
    assert np.degrees(max(angle_err)) <= 1.0, f"angle error max {np.degrees(max(angle_err)):.2f} deg"
    assert np.nanmin(res.score) > 0.8
    # torso_height_px: scale × the template's head+torso height (0.47 of the silhouette's).
    ratio = res.torso_height_px / res.scale
    assert np.allclose(ratio, ratio[0]) and 0.4 * 120 <= ratio[0] <= 0.5 * 125


def test_reference_point_is_the_torso_centre(drawn):
    poses, frames, masks = drawn
    res = pursue(zip(frames, masks), _track_from_masks(masks))
    # Drawn figure: head top at 0.325 H above the torso centre, so the estimate (0.326 of the
    # silhouette's height below its top) lands on it within a couple of pixels.
    k0 = int(np.flatnonzero(res.scale == 1.0)[0])
    assert np.linalg.norm(res.translation[k0] - poses[k0, :2]) <= 3.0


def test_template_frame_is_the_first_clear_one_and_earlier_frames_are_backfilled(drawn):
    _, frames, masks = drawn
    masks = [m if k >= 4 else np.zeros_like(m) for k, m in enumerate(masks)]  # absent at first
    visible = np.arange(len(masks)) >= 12                                      # cut, say, before 12
    track = _track_from_masks(masks, visible)
    cfg = PursuitConfig(stable_frames=5, template_skip=0.0, template_search=0)
    assert choose_template_frame(track, cfg) == 12
    # By default the first 15 % of the visible span (an entry from behind scenery) is skipped.
    assert choose_template_frame(track) == 12 + int(0.15 * 28)
    p = HeadTorsoPursuit(track, cfg)
    for k, (f, m) in enumerate(zip(frames, masks)):
        p.update(k, f, m)
    res = p.result()
    assert np.isnan(res.translation[:4]).all() and np.isnan(res.score[:4]).all()  # absent: NaN
    assert np.isfinite(res.translation[4:]).all()                                 # backfilled
    assert res.scale[12] == 1.0 and res.angle_rad[12] == 0.0
    full = pursue(zip(frames, [m for m in drawn[2]]), _track_from_masks(drawn[2]))
    # Same motion whichever frame holds the template: compare displacements from frame 12.
    d_back = res.translation[4:] - res.translation[12]
    d_full = full.translation[4:] - full.translation[12]
    assert np.abs(d_back - d_full).max() <= 1.0


def test_choose_template_frame_skips_unstable_heights():
    n = 30
    present = np.ones(n, bool)
    bbox = np.zeros((n, 4))
    bbox[:, 3] = 100.0
    bbox[3:6, 3] = 60.0   # a merge or dropout: the box is far off the median height
    track = WalkerTrack(present, present.copy(), bbox, np.zeros((n, 2)), 1, 1.0)
    assert choose_template_frame(track, PursuitConfig(stable_frames=5, template_skip=0.0)) == 6
    none = WalkerTrack(np.zeros(n, bool), np.zeros(n, bool), np.full((n, 4), np.nan), np.full((n, 2), np.nan), 0, 0.0)
    assert choose_template_frame(none) is None
    assert np.isnan(pursue(((np.zeros((8, 8, 3), np.uint8), np.zeros((8, 8), bool)) for _ in range(n)), none).scale).all()


def test_the_walker_pass_reads_one_mover_mask_per_frame_and_closes_the_reader():
    """Pass 4 reads the mover masks on its worker: a mask too few or too many is an error, and
    the reader is closed either way."""
    n = 4
    track = WalkerTrack(np.zeros(n, bool), np.zeros(n, bool), np.full((n, 4), np.nan), np.full((n, 2), np.nan), 0, 0.0)
    frames = [np.zeros((24, 32, 3), np.uint8)] * n
    closed = []

    def reader(count: int):
        try:
            yield from [np.zeros((24, 32), bool)] * count
        finally:
            closed.append(count)

    written = []
    _, areas = pursue_walker(frames, reader(n), track, [[]] * n, PreprocessConfig(), written.append)
    assert len(written) == n and not areas.any()
    with pytest.raises(ValueError, match="3 mover masks for 4 frames"):
        pursue_walker(frames, reader(n - 1), track, [[]] * n, PreprocessConfig(), written.append)
    with pytest.raises(ValueError, match="more mover masks"):
        pursue_walker(frames, reader(n + 1), track, [[]] * n, PreprocessConfig(), written.append)
    assert closed == [n, n - 1, n + 1]


def test_frames_must_increase(drawn):
    _, frames, masks = drawn
    p = HeadTorsoPursuit(_track_from_masks(masks))
    p.update(0, frames[0], masks[0])
    with pytest.raises(ValueError, match="increasing"):
        p.update(0, frames[0], masks[0])


# -- slow tier: walkcap synth -------------------------------------------------------------------

def truth_torso(stage_path, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(T, 2) truth torso joint in pixels and (T,) apparent size focal_px / depth."""
    from pxr import Usd

    from pipeline.usd.camera import read_camera
    from pipeline.usd.shot_info import read_resolution
    from pipeline.usd.walker import joint_world_positions

    stage = Usd.Stage.Open(str(stage_path))
    w, h = read_resolution(stage)
    cam = read_camera(stage, w, h, range(frames))
    joints = joint_world_positions(stage, range(frames))
    px, size = [], []
    for k in range(frames):
        p, depth = cam.project(joints[k, :1], k)  # joint 0 is the torso (the torso centre)
        px.append(p[0])
        size.append(cam.focal_px[k] / depth[0])
    return np.array(px), np.array(size)


@pytest.mark.slow
@pytest.mark.parametrize("camera,direction", [("static", "right"), ("static", "left"), ("panzoom", "right"),
                                              ("panzoom", "left"), ("handheld", "right"), ("handheld", "left")])
def test_synthetic_pursuit_follows_the_truth_torso(camera, direction):
    from tests.test_preprocess_walker import synthetic_case

    case = synthetic_case(camera, direction)
    res = pursue(zip(case["frames"], case["walker_masks"]), case["track"])
    torso, size = truth_torso(case["truth_stage"], len(case["frames"]))
    ok = np.isfinite(res.translation[:, 0])
    assert ok.mean() >= 0.95
    err = np.linalg.norm(res.translation - torso, axis=1)[ok]
    k0 = int(np.flatnonzero(res.scale == 1.0)[0])  # the template frame
    scale_err = np.abs(res.scale / (size / size[k0]) - 1.0)[ok]
    # Measured on these 90-frame shots: torso error median 0.8–1.2 px, max 1.1–1.8 px;
    # scale error median 0.6–1.6 %, max 2.2–4.5 %.
    assert np.median(err) <= 2.0 and err.max() <= 5.0, f"torso error median {np.median(err):.2f} max {err.max():.2f} px"
    assert np.median(scale_err) <= 0.03 and scale_err.max() <= 0.07, f"scale error median {np.median(scale_err):.3f}"


def _bench() -> None:
    import time

    poses = _poses(60)
    bg = _background()
    shots = [render_figure(k, tuple(poses[k]), 150.0, bg) for k in range(60)]
    track = _track_from_masks([m for _, m in shots])
    cv2.setNumThreads(1)
    start = time.perf_counter()
    pursue(shots, track)
    dt = (time.perf_counter() - start) / len(shots)
    print(f"pursuit: {1000 * dt:.2f} ms/frame (walker 150 px tall, 1 OpenCV thread)")


def _report() -> None:
    """Per synthetic case: walker-mask IoU (median, 10th percentile) and pursuit errors."""
    from tests.test_preprocess_walker import CASES, synthetic_case

    print("case              IoU med  IoU p10 | torso err px med  p90  max | scale err med  max ")
    for camera, direction in CASES:
        case = synthetic_case(camera, direction)
        iou = case["iou"]
        res = pursue(zip(case["frames"], case["walker_masks"]), case["track"])
        torso, size = truth_torso(case["truth_stage"], len(case["frames"]))
        ok = np.isfinite(res.translation[:, 0])
        err = np.linalg.norm(res.translation - torso, axis=1)[ok]
        k0 = int(np.flatnonzero(res.scale == 1.0)[0])
        se = np.abs(res.scale / (size / size[k0]) - 1.0)[ok]
        print(f"{camera:8s} {direction:5s}     {np.nanmedian(iou):.3f}    {np.nanpercentile(iou, 10):.3f} |"
              f"           {np.median(err):.2f} {np.percentile(err, 90):.2f} {err.max():.2f} |"
              f"        {np.median(se):.3f} {se.max():.3f} | template frame {k0}, pursued {ok.sum()}/{len(ok)}")


if __name__ == "__main__":
    import sys

    if "--bench" in sys.argv:
        _bench()
    if "--report" in sys.argv:
        _report()
