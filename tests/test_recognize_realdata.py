"""Recognize on real video: the Sports2D demo (a woman walks right to left, static camera, 30 fps).

The walker's placement comes from a crude box made here, not from preprocess (so this test
judges recognize alone; tests/test_capture_recognize.py runs the whole capture): the
temporal median of the frames as background, the difference to it thresholded below the
horizon line of the walk, the one large blob that moves steadily, and straight-line fits (a
steady walk on flat ground in front of a static camera) of its torso column, head top and sole
line. Pixels per metre = apparent height / 1.70 m; torso centre 0.674 of the height above the
soles; focal length 2520 px at full size (the clip's Calib_demo.toml).

The judge is the step rhythm counted by eye (frames 54–195 at full resolution, feet cropped):
the leading heel lands at frames ≈ 77, 95, 114, 132, 150, 169 and 187 (alternating feet), i.e.
six steps in 110 frames, 18.3 frames a step, a gait cycle (two steps) of 36.7 frames. The
frames where her crossing feet pass each other (the narrowest foot spread of the crude mask:
72, 91, 109, 127, 146, 164, 182) give the same 18.33 frames a step.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

COUNTED_CYCLE_FRAMES = 110.0 / 6.0 * 2.0  # 36.67
COUNTED_HEEL_STRIKES = [77, 95, 114, 132, 150, 169, 187]
FOCAL_FULL_PX = 2520.0

pytestmark = pytest.mark.realdata


def robust_line(x: np.ndarray, y: np.ndarray, iterations: int = 6) -> tuple[float, float]:
    w = np.ones_like(y)
    a = b = 0.0
    for _ in range(iterations):
        a, b = np.polyfit(x, y, 1, w=w)
        r = y - (a * x + b)
        s = 1.4826 * np.median(np.abs(r[w > 0])) + 1e-6
        w = (np.abs(r) < 2.5 * s).astype(float)
    return float(a), float(b)


def crude_walker(frames: np.ndarray):
    """Masks (T, H, W), and per frame: torso column, head top, sole line, found flags."""
    n, h, w, _ = frames.shape
    bg = np.median(frames[::3], axis=0).astype(np.int16)
    top_band = int(0.47 * h)  # the walk happens below the roof of the box the man stands on
    masks = np.zeros((n, h, w), bool)
    col = np.full(n, np.nan)
    top = np.full(n, np.nan)
    bottom = np.full(n, np.nan)
    prev = None
    for k in range(n):
        diff = (np.abs(frames[k].astype(np.int16) - bg).max(axis=2) > 35).astype(np.uint8)
        diff[:top_band] = 0
        diff = cv2.morphologyEx(diff, cv2.MORPH_CLOSE, np.ones((7, 7), np.uint8))
        count, lab, stats, cents = cv2.connectedComponentsWithStats(diff)
        best = None
        for i in range(1, count):
            if stats[i, 4] < 800 or stats[i, 3] < 60:
                continue
            if prev is not None and abs(cents[i][0] - prev) > 40:
                continue
            if best is None or stats[i, 4] > stats[best, 4]:
                best = i
        if best is None:
            continue
        x, y, bw, bh, _ = stats[best]
        near = [i for i in range(1, count) if stats[i, 4] > 30 and stats[i, 0] < x + bw + 10
                and stats[i, 0] + stats[i, 2] > x - 10 and stats[i, 1] < y + bh + 10 and stats[i, 1] + stats[i, 3] > y - 10]
        mk = np.isin(lab, near)
        ys, xs = np.nonzero(mk)
        t, b = ys.min(), ys.max() + 1
        upper = (ys > t + 0.15 * (b - t)) & (ys < t + 0.45 * (b - t))
        masks[k], col[k], top[k], bottom[k] = mk, xs[upper].mean(), t, b
        prev = cents[best][0]
    return masks, col, top, bottom


def test_period_matches_the_counted_step_rhythm(shared_data, tmp_path):
    from pipeline.frames import FrameSource
    from schemas.body import Body
    from schemas.gait import load_gait_prior
    from stages.recognize.config import RecognizeConfig
    from stages.recognize.core import WalkerGeometry, recognize
    from stages.recognize.model_walker import ViewGeometry

    video = shared_data / "video" / "sports2d_demo.mp4"
    source = FrameSource.open(video, tmp_path / "cache", max_size=640)
    frames = np.stack(list(source.frames()))
    n, h, w, _ = frames.shape
    assert (w, h) == (640, 360) and n == 230
    masks, col, top, bottom = crude_walker(frames)
    k = np.arange(n)
    # Fit where she is clear of the tree trunk on the right and inside the frame on the left.
    sel = (k >= 52) & (k <= 190) & np.isfinite(col)
    ax, bx = robust_line(k[sel], col[sel])
    at, bt = robust_line(k[sel], top[sel])
    ab, bb = robust_line(k[sel], np.minimum(bottom[sel], 0.936 * h))  # the frame's bottom rows are grass noise
    assert ax < -2.0  # walking left, ~3.6 px a frame
    height_px = (ab * k + bb) - (at * k + bt)
    ppm = height_px / 1.70
    root = np.stack([ax * k + bx, (ab * k + bb) - 0.674 * height_px], axis=1)
    axes = np.zeros((n, 2, 2))
    axes[:, 0, 0] = -ppm  # forward is image-left
    axes[:, 1, 1] = -ppm
    f_px = FOCAL_FULL_PX * source.scale_xy[0]
    view = ViewGeometry(near_side=-1, distance_m=float(f_px / np.median(ppm)))  # her left side faces us
    geometry = WalkerGeometry(root, axes, (k >= 52) & (k <= 190), view, (root[:, 0] - w / 2) / f_px)
    res = recognize(iter(frames), geometry, Body(1.70), load_gait_prior(), source.fps, RecognizeConfig(),
                    masks=iter(masks))
    period = res.fit.period_frames
    assert abs(period - COUNTED_CYCLE_FRAMES) / COUNTED_CYCLE_FRAMES <= 0.05, period
    # Heel strikes of either foot (anchors and complement anchors) land where they were counted.
    strikes = sorted(a for a in res.anchors + res.complement_anchors if 60 <= a <= 195)
    for counted in COUNTED_HEEL_STRIKES:
        assert min(abs(s - counted) for s in strikes) <= 3, (counted, strikes)
    source.close()
