"""Background mosaic (stages.preprocess.mosaic): robust temporal statistic of registered frames.

Fast tier: exact synthetic plane shots (tests.test_preprocess_registration.plane_shot) with
their exact homographies, so the mosaic is judged on its own; the clean background is the same
shot rendered without the mover and without noise. Real tier: the static Sports2D clip against
the shipped temporal-median plate made from it, and a real panning camera (DAVIS tennis) whose
registered mosaic must give its frames back outside the player's published masks.
"""

from __future__ import annotations

import tracemalloc

import cv2
import numpy as np
import pytest

from pipeline.colourspace import linear_to_srgb8, srgb8_to_linear
from stages.preprocess.config import MosaicConfig
from stages.preprocess.mosaic import MosaicBuilder, _shifted, build_mosaic, mosaic_geometry, mosaic_in_frame
from stages.preprocess.pixels import apply_homography
from stages.preprocess.types import CameraMotion
from tests.test_preprocess_registration import plane_shot

W, H = 200, 150


def motion_of(h: np.ndarray) -> CameraMotion:
    n = len(h)
    return CameraMotion(np.asarray(h, dtype=np.float64), np.zeros(n), np.ones(n), np.ones(n, bool))


def psnr(a: np.ndarray, b: np.ndarray, where: np.ndarray) -> float:
    d = a.astype(np.float64)[where] - b.astype(np.float64)[where]
    return float(10 * np.log10(255.0 ** 2 / max(np.mean(d ** 2), 1e-12)))


def test_static_walker_removed_by_the_median_alone():
    n = 40
    frames, truth, masks = plane_shot(n, W, H, yaw_deg=0.0)
    clean, _, _ = plane_shot(1, W, H, yaw_deg=0.0, mover=None, noise=0.0)
    mosaic = build_mosaic(frames, motion_of(truth))
    assert mosaic.image.dtype == np.uint8 and mosaic.image.shape[2] == 3
    img, valid = mosaic_in_frame(mosaic, motion_of(truth), 0, (H, W))
    assert valid[2:-2, 2:-2].all()
    inner = np.zeros((H, W), bool)
    inner[2:-2, 2:-2] = True
    assert psnr(img, clean[0], inner) > 40.0
    # Where the walker stood in frame 0 the mosaic shows the background, not the walker.
    walker0 = masks[0] & inner
    assert walker0.sum() > 100
    assert np.abs(img.astype(int) - clean[0].astype(int))[walker0].mean() < 3.0
    assert np.abs(frames[0].astype(int) - clean[0].astype(int))[walker0].mean() > 40.0


def test_pan_zoom_mosaic_psnr_over_the_area_seen():
    n = 50
    t = np.linspace(0, 1, n)
    yaw, zoom = -12 + 24 * t, 1 + 0.25 * np.sin(np.pi * t) ** 2
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=yaw, zoom=zoom)
    clean, _, _ = plane_shot(n, W, H, yaw_deg=yaw, zoom=zoom, mover=None, noise=0.0)
    motion = motion_of(truth)
    mosaic = build_mosaic(frames, motion)
    # The mosaic spans the union of all views: every frame's corners land inside it.
    rect = np.array([[0.0, 0], [W, 0], [W, H], [0, H]])
    hm, wm = mosaic.covered.shape
    for k in range(n):
        p = apply_homography(mosaic.frame_to_mosaic(motion, k), rect)
        assert np.all(p >= -1.0) and np.all(p[:, 0] <= wm + 1) and np.all(p[:, 1] <= hm + 1)
    assert wm > 1.5 * W
    values = []
    for k in range(0, n, 7):
        img, valid = mosaic_in_frame(mosaic, motion, k, (H, W))
        valid = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        assert valid.mean() > 0.9
        values.append(psnr(img, clean[k], valid))
    assert min(values) >= 35.0, values


def test_samples_spread_over_the_time_a_pixel_is_seen():
    """A mover that sits on a region for the first 40 % of the shot is rejected: the samples
    are spread evenly over the whole shot, not taken from its beginning."""
    n = 60
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=0.0, mover=None)
    clean, _, _ = plane_shot(1, W, H, yaw_deg=0.0, mover=None, noise=0.0)
    box = (slice(40, 100), slice(60, 120))
    for f in frames[:24]:
        f[box] = (230, 20, 20)
    mosaic = build_mosaic(frames, motion_of(truth), MosaicConfig(samples_per_pixel=9, reservoir_frames=9))
    img, _ = mosaic_in_frame(mosaic, motion_of(truth), 0, (H, W))
    assert np.abs(img[box].astype(int) - clean[0][box].astype(int)).mean() < 3.0


def test_masks_exclude_a_mover_the_median_cannot():
    """A mover that stands on a region 70 % of the time defeats any median; its masks don't."""
    n = 30
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=0.0, mover=None)
    clean, _, _ = plane_shot(1, W, H, yaw_deg=0.0, mover=None, noise=0.0)
    box = (slice(50, 110), slice(80, 130))
    masks = []
    for k, f in enumerate(frames):
        m = np.zeros((H, W), bool)
        if k < 21:
            f[box] = (20, 200, 40)
            m[box] = True
        masks.append(m)
    without = build_mosaic(frames, motion_of(truth))
    with_masks = build_mosaic(frames, motion_of(truth), masks=masks)

    def err(mos):
        return np.abs(mosaic_in_frame(mos, motion_of(truth), 0, (H, W))[0][box].astype(int) - clean[0][box].astype(int)).mean()

    assert err(without) > 40.0
    assert err(with_masks) < 3.0
    assert with_masks.covered.mean() > 0.95


def test_pixels_never_seen_without_a_mover_are_not_covered():
    n = 10
    frames, truth, _ = plane_shot(n, W, H, yaw_deg=0.0, mover=None)
    masks = [np.zeros((H, W), bool) for _ in range(n)]
    for m in masks:
        m[60:80, 90:110] = True
    mosaic = build_mosaic(frames, motion_of(truth), MosaicConfig(mask_dilation_px=0, fill_value=77, edge_fill_px=0),
                          masks=masks)
    r2m = mosaic.reference_to_mosaic
    x0, y0 = int(round(r2m[0, 2])), int(round(r2m[1, 2]))
    hole = (slice(y0 + 61, y0 + 79), slice(x0 + 91, x0 + 109))
    assert not mosaic.covered[hole].any()
    assert np.all(mosaic.image[hole] == 77)
    # With the default edge fill, the hole's rim takes the neighbouring background, its middle
    # (farther than edge_fill_px from anything seen) keeps the fill value; still not covered.
    filled = build_mosaic(frames, motion_of(truth), MosaicConfig(mask_dilation_px=0, fill_value=77), masks=masks)
    assert not filled.covered[hole].any()
    middle = (slice(y0 + 66, y0 + 74), slice(x0 + 96, x0 + 104))
    assert np.all(filled.image[middle] == 77)
    rim = filled.image[y0 + 60, x0 + 91:x0 + 109].astype(int)
    assert np.abs(rim - filled.image[y0 + 59, x0 + 91:x0 + 109].astype(int)).max() <= 1
    assert not np.any(np.all(filled.image[y0 + 61, x0 + 92:x0 + 108] == 77, axis=-1))
    _, valid = mosaic_in_frame(mosaic, motion_of(truth), 3, (H, W))
    assert not valid[62:78, 92:108].any() and valid[10:50, 10:50].all()


def test_averaging_is_in_linear_light():
    """Flat frames alternating 60 and 200 (all inliers): the result is the sRGB encoding of the
    mean linear value (≈ 151.6), not the mean code value (130)."""
    frames = [np.full((40, 50, 3), v, np.uint8) for v in (60, 200) * 4]
    mosaic = build_mosaic(frames, motion_of(np.tile(np.eye(3), (8, 1, 1))), MosaicConfig(inlier_tolerance=255.0))
    expect = linear_to_srgb8(np.array([(srgb8_to_linear(np.uint8(60)) + srgb8_to_linear(np.uint8(200))) / 2.0]))[0]
    assert abs(int(expect) - 151) <= 1
    inner = mosaic.image[3:-3, 3:-3]
    assert np.all(np.abs(inner.astype(int) - int(expect)) <= 1)


def test_memory_stays_bounded_with_the_number_of_frames():
    """Frames streamed from a generator with a 12-frame reservoir: the peak of traced
    allocations does not grow with the number of frames and stays far below their total."""
    w, h = 64, 48
    frames, _, _ = plane_shot(1, w, h, yaw_deg=0.0, mover=None)
    base = frames[0]

    def gen(n):
        rng = np.random.default_rng(0)
        for _ in range(n):
            yield np.clip(base.astype(np.int16) + rng.integers(-2, 3, base.shape), 0, 255).astype(np.uint8)

    def peak(n):
        motion = motion_of(np.tile(np.eye(3), (n, 1, 1)))
        tracemalloc.start()
        try:
            mosaic = build_mosaic(gen(n), motion, MosaicConfig(reservoir_frames=12))
            return tracemalloc.get_traced_memory()[1], mosaic
        finally:
            tracemalloc.stop()

    peak(12)  # warm the colour tables (cached once per process)
    p100, _ = peak(100)
    p1000, mosaic = peak(1000)
    assert p1000 < 1.2 * p100 + 50_000, (p100, p1000)
    # (the peak is the robust statistic's working set: reservoir × tile, a few of its copies)
    assert p1000 < 0.4 * 1000 * base.nbytes, p1000
    assert np.abs(mosaic.image[3:-3, 3:-3].astype(int) - base[3:-3, 3:-3].astype(int)).mean() < 1.5


def test_geometry_scale_is_capped():
    h = np.tile(np.eye(3), (3, 1, 1))
    h[1, 0, 2] = -1000.0  # frames far to both sides
    h[2, 0, 2] = 1000.0
    r2m, wm, hm = mosaic_geometry(motion_of(h), W, H, MosaicConfig(max_pixels=200_000))
    assert wm * hm <= 200_000 * 1.02
    assert r2m[0, 0] < 1.0 and r2m[0, 0] == r2m[1, 1]


def test_progress_and_errors():
    frames, truth, _ = plane_shot(5, W, H, yaw_deg=0.0, mover=None)
    calls = []
    build_mosaic(frames, motion_of(truth), progress=lambda d, t: calls.append((d, t)))
    assert calls[-1] == (5, 5)
    with pytest.raises(ValueError, match="frames"):
        build_mosaic(frames[:4], motion_of(truth))
    with pytest.raises(ValueError, match="mask"):
        build_mosaic(frames, motion_of(truth), masks=[np.zeros((H, W), bool)] * 2)


def test_whole_pixel_shifts_copy_what_the_warps_would_give():
    """A static camera's tiles skip the warps (`_shifted`): for every kind of shift (inside the
    crop, over its edges, past it altogether) the copy equals warpPerspective's replicated
    image and its nearest-neighbour validity."""
    rng = np.random.default_rng(5)
    image = rng.integers(0, 65535, (37, 41, 3), dtype=np.uint16)
    valid = (rng.random((37, 41)) > 0.2).astype(np.uint8)
    for dx, dy, width, height in [(0, 0, 41, 37), (-3, -2, 30, 30), (1, 1, 41, 37), (-2, 1, 44, 36),
                                  (5, -7, 20, 40), (-40, 3, 16, 16), (60, 60, 8, 8)]:
        h_cv = np.array([[1.0, 0, dx], [0, 1.0, dy], [0, 0, 1.0]])
        want = cv2.warpPerspective(image, h_cv, (width, height), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        want_valid = cv2.warpPerspective(valid, h_cv, (width, height), flags=cv2.INTER_NEAREST,
                                         borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
        col, val = _shifted(image, valid, (dx, dy), width, height)
        assert np.array_equal(col, want), (dx, dy)
        assert val.dtype == bool and np.array_equal(val, want_valid), (dx, dy)


def test_builder_keeps_only_its_reservoir_and_checks_the_count():
    """Preprocess's mover pass offers every frame to a MosaicBuilder: it keeps only the frames
    its schedule wants (copies: the caller's arrays may change), and refuses a short or long
    shot as build_mosaic does."""
    n = 30
    frames, truth, masks = plane_shot(n, W, H, yaw_deg=0.0)
    cfg = MosaicConfig(samples_per_pixel=6, reservoir_frames=6)
    builder = MosaicBuilder(motion_of(truth), (W, H), cfg)
    wanted = [k for k in range(n) if builder.wants(k)]
    assert 1 <= len(wanted) <= 6
    scratch = np.empty_like(frames[0])
    for frame, mask in zip(frames, masks):
        scratch[:] = frame
        builder.offer(scratch, mask)
        scratch[:] = 0  # what the builder kept must not change with the caller's array
    assert [k for k, _, _ in builder._reservoir] == wanted
    mosaic = builder.finish(workers=1)
    same = build_mosaic(frames, motion_of(truth), cfg, masks)
    assert np.array_equal(mosaic.image, same.image) and np.array_equal(mosaic.covered, same.covered)
    with pytest.raises(ValueError, match="more frames"):
        builder.offer(frames[0])
    short = MosaicBuilder(motion_of(truth), (W, H), cfg)
    for frame in frames[:-1]:
        short.offer(frame)
    with pytest.raises(ValueError, match=f"got {n - 1} frames"):
        short.finish()
    with pytest.raises(ValueError, match="mask"):
        MosaicBuilder(motion_of(truth), (W, H), cfg).offer(frames[0], np.zeros((H, W + 1), bool))


@pytest.mark.slow
@pytest.mark.realdata
def test_real_static_mosaic_matches_the_shipped_plate(shared_data):
    """The shipped background plate is a temporal-median plate of this very clip (1280×720):
    our mosaic of the clip at 640×360 must agree with it where both see the background."""
    from importlib import resources

    from pipeline.images import read_rgb8
    from pipeline.video import iter_frames
    from stages.preprocess.registration import register_frames

    def frames():
        for f in iter_frames(shared_data / "video" / "sports2d_demo.mp4"):
            yield cv2.resize(f, (640, 360), interpolation=cv2.INTER_AREA)

    motion = register_frames(frames())
    mosaic = build_mosaic(frames(), motion)
    with resources.as_file(resources.files("pipeline").joinpath("assets", "background_sports2d.jpg")) as p:
        plate = cv2.resize(read_rgb8(p), (640, 360), interpolation=cv2.INTER_AREA)
    img, valid = mosaic_in_frame(mosaic, motion, 0, (360, 640))
    valid = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert valid.mean() > 0.97
    assert psnr(img, plate, valid) > 30.0


@pytest.mark.realdata
def test_real_pan_registers_and_its_mosaic_gives_the_frames_back(shared_data):
    """A real camera panning and zooming after a tennis player (its last frame's corners about
    110 px from the first's): the registration and the mosaic built without the player (the clip's own
    masks, player and shadow) give every frame back outside those masks. The fitted camera is
    printed, not asserted: the best of our models misses this registration by about 2 px, and
    the plate rendered through it (what the stage's USD shows) is printed beside the
    registration's (see stages.preprocess.camera_fit's limitation)."""
    from pipeline.images import read_rgb8
    from stages.preprocess.camera_fit import fit_camera
    from stages.preprocess.config import PreprocessConfig
    from stages.preprocess.pixels import corner_error
    from stages.preprocess.registration import register_frames

    folder = shared_data / "video" / "davis_tennis_e2fgvi"
    frames = [read_rgb8(p) for p in sorted((folder / "tennis").glob("*.png"))]
    masks = [read_rgb8(p)[..., 0] > 127 for p in sorted((folder / "tennis_mask").glob("*.png"))]
    assert len(frames) == len(masks) == 70
    h, w = frames[0].shape[:2]
    background = [~cv2.dilate(m.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool) for m in masks]
    cfg = PreprocessConfig()

    def plates(motion: CameraMotion) -> tuple[list[float], list[float]]:
        """Each frame's PSNR against the mosaic built with `motion`, outside the dilated masks,
        and the fraction of the frame compared."""
        mosaic = build_mosaic(iter(frames), motion, cfg.mosaic, iter(masks), frame_size=(w, h))
        out, seen = [], []
        for k, (frame, outside) in enumerate(zip(frames, background)):
            plate, valid = mosaic_in_frame(mosaic, motion, k, (h, w))
            out.append(psnr(plate, frame, valid & outside))
            seen.append(float((valid & outside).mean()))
        return out, seen

    motion = register_frames(iter(frames), cfg.registration)
    registered, seen = plates(motion)
    moved = corner_error(motion.to_reference[-1], np.eye(3), w, h)
    fit = fit_camera(motion, w, h, 10.0, cfg.camera_fit)
    through_camera, _ = plates(CameraMotion(fit.homographies(), motion.residual_px, motion.inlier_fraction,
                                            motion.refined))
    rotation_p90 = fit.model_scores["rotation"][0]
    print(f"[tennis pan {w}x{h}] registration residual median {np.median(motion.residual_px):.3f} px; last frame's "
          f"corners {moved:.0f} px from frame 0's; plate PSNR outside the masks median {np.median(registered):.2f} dB, "
          f"min {np.min(registered):.2f} (compared {np.median(seen):.0%} of a frame); camera model {fit.model!r} "
          f"misses it by {np.median(fit.residual_px):.2f} px median (rotation p90 {rotation_p90:.2f}); plate through "
          f"that camera median {np.median(through_camera):.2f} dB")
    assert moved > 100  # the camera does move: the test would pass on a static one trivially
    assert np.median(motion.residual_px) < 0.5
    assert np.median(registered) >= 33.0 and np.min(registered) >= 29.0
