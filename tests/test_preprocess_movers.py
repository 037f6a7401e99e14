"""stages.preprocess.movers: the per-frame mover mask and its blobs.

Fast tier: a drawn, antialiased walker figure composited over a textured background (known
coverage), with noise, lighting change, sub-pixel misregistration and unknown background.
Synthetic-shot IoU (walkcap synth) is in test_preprocess_walker.py (slow tier), the real clips
there too. `python -m tests.test_preprocess_movers --bench [VIDEO]` prints the movers + blobs
throughput at 640×360 (not a test: tests never assert on time).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stages.preprocess.movers import (
    background_spread,
    blobs,
    mover_mask,
    mover_mask_and_blobs,
    previous_in_frame,
)
from stages.preprocess.walker_config import MoverConfig

H, W = 180, 240


def textured_background(h: int = H, w: int = W, seed: int = 0) -> np.ndarray:
    """uint8 (h, w, 3): smooth colour noise plus some edges (a natural-looking plate)."""
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, 1.0, (h // 6 + 2, w // 6 + 2, 3)).astype(np.float32)
    smooth = cv2.resize(noise, (w, h), interpolation=cv2.INTER_CUBIC)
    img = 120 + 35 * smooth
    img[: h // 3] += 40  # a brighter "sky" band with a hard horizon edge
    img[:, w // 2: w // 2 + 3] -= 110  # a dark post: a sharp, high-contrast edge
    return np.clip(img, 0, 255).astype(np.uint8)


def walker_coverage(h: int, w: int, cx: float, top: float, height: float, phase: float, ss: int = 4) -> np.ndarray:
    """float32 (h, w) coverage in [0, 1] of a stick-and-ellipse walker (supersampled ×ss)."""
    big = np.zeros((h * ss, w * ss), np.uint8)
    s = ss * height

    def pt(x: float, y: float) -> tuple[int, int]:
        return round((cx + x * height) * ss), round((top + y * height) * ss)

    cv2.ellipse(big, pt(0.0, 0.065), (int(0.06 * s), int(0.065 * s)), 0, 0, 360, 255, -1)  # head
    cv2.ellipse(big, pt(0.0, 0.32), (int(0.085 * s), int(0.19 * s)), 0, 0, 360, 255, -1)  # torso
    swing = 0.22 * np.sin(phase)
    hip = (0.0, 0.5)
    for sign in (1, -1):
        foot = (hip[0] + sign * swing, 1.0)
        cv2.line(big, pt(*hip), pt(*foot), 255, int(0.07 * s))
        hand = (sign * -0.6 * swing, 0.52)
        cv2.line(big, pt(0.0, 0.2), pt(*hand), 255, int(0.04 * s))
    return cv2.resize(big.astype(np.float32) / 255.0, (w, h), interpolation=cv2.INTER_AREA)


def composite(background: np.ndarray, coverage: np.ndarray, colour=(60, 40, 150), seed: int = 1, noise: float = 1.5) -> np.ndarray:
    """uint8 frame: a striped walker over the background, plus Gaussian noise."""
    h = coverage.shape[0]
    yy = np.arange(h)[:, None, None]
    walker = np.array(colour, np.float32)[None, None, :] + 30.0 * (np.sin(yy / 2.0) > 0)
    a = coverage[..., None]
    img = a * walker + (1.0 - a) * background.astype(np.float32)
    img += np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


@pytest.fixture(scope="module")
def scene():
    bg = textured_background()
    cov_prev = walker_coverage(H, W, 99.0, 40.0, 110.0, 0.3)
    cov = walker_coverage(H, W, 102.0, 40.0, 110.0, 0.5)
    return bg, composite(bg, cov_prev, seed=2), composite(bg, cov, seed=3), cov


def test_mask_recovers_the_silhouette_by_coverage(scene):
    bg, prev, frame, cov = scene
    mask = mover_mask(frame, composite(bg, np.zeros_like(cov), seed=9), None, prev)
    truth = cov >= 0.5
    assert mask.dtype == bool and mask.shape == (H, W)
    assert iou(mask, truth) >= 0.93
    # Edge pixels are decided by coverage: nothing the walker covers by < 20 % is kept, and
    # almost everything it covers by > 80 % is.
    assert (mask & (cov < 0.2)).sum() <= 0.01 * truth.sum()
    assert (~mask & (cov > 0.8)).sum() <= 0.02 * truth.sum()


def test_coverage_edges_beat_a_fixed_threshold(scene):
    """Without the coverage step, high-contrast edges inflate: the IoU is measurably lower."""
    bg, prev, frame, cov = scene
    from stages.preprocess import movers

    plain = movers._refine_edge
    try:
        movers._refine_edge = lambda mask, diff, floor: mask
        without = mover_mask(frame, bg, None, prev)
    finally:
        movers._refine_edge = plain
    with_edges = mover_mask(frame, bg, None, prev)
    assert iou(with_edges, cov >= 0.5) > iou(without, cov >= 0.5) + 0.01
    assert (with_edges & (cov < 0.3)).sum() < 0.5 * (without & (cov < 0.3)).sum()


def test_a_precomputed_background_spread_gives_the_same_mask(scene):
    """A static camera hands the same background (and its spread, computed once) to every
    frame: the mask is the one computed from scratch, also on a window, and a spread that
    does not apply (the background is gain-compensated first) is recomputed, not misused."""
    bg, prev, frame, _ = scene
    cfg = MoverConfig()
    spread = background_spread(bg, cfg)
    assert spread.shape == bg.shape and spread.dtype == np.uint8 and spread.any()
    assert np.array_equal(mover_mask(frame, bg, None, prev, cfg, spread=spread), mover_mask(frame, bg, None, prev, cfg))
    roi = (80.0, 30.0, 130.0, 160.0)
    assert np.array_equal(mover_mask(frame, bg, None, prev, cfg, roi=roi, spread=spread),
                          mover_mask(frame, bg, None, prev, cfg, roi=roi))
    brighter = np.clip(frame.astype(np.float32) * 1.18, 0, 255).astype(np.uint8)
    assert np.array_equal(mover_mask(brighter, bg, None, None, cfg, spread=spread), mover_mask(brighter, bg, None, None, cfg))
    assert background_spread(bg, MoverConfig(tolerance_px=0.0)) is None


def test_global_lighting_change_is_absorbed(scene):
    bg, _, frame, cov = scene
    brighter = np.clip(frame.astype(np.float32) * 1.18, 0, 255).astype(np.uint8)
    mask = mover_mask(brighter, bg, None, None)
    outside = cov < 0.05
    assert (mask & outside).sum() < 0.002 * outside.sum()
    assert iou(mask, cov >= 0.5) >= 0.85
    # Without it the adaptive threshold rises with the (global) difference and loses the walker.
    without = mover_mask(brighter, bg, None, None, MoverConfig(gain_compensation=False))
    assert iou(without, cov >= 0.5) < iou(mask, cov >= 0.5) - 0.05


def test_subpixel_misregistration_is_tolerated(scene):
    bg, _, frame, cov = scene
    shift = np.float32([[1, 0, 0.3], [0, 1, -0.3]])
    moved = cv2.warpAffine(bg, shift, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    outside = cv2.dilate((cov > 0).astype(np.uint8), np.ones((5, 5), np.uint8)) == 0
    tolerant = mover_mask(frame, moved, None, None)
    strict = mover_mask(frame, moved, None, None, MoverConfig(tolerance_px=0.0, min_blob_frac=0.0))
    assert (tolerant & outside).sum() <= 0.001 * outside.sum()
    assert (strict & outside).sum() > 50 + (tolerant & outside).sum()
    assert iou(tolerant, cov >= 0.5) >= 0.85


def test_specks_dropped_and_small_holes_filled(scene):
    bg, _, _, cov = scene
    frame = composite(bg, cov, seed=4, noise=0.5)
    # A small patch of the walker that happens to match the background: a hole to fill.
    ys, xs = np.nonzero(cov > 0.99)
    cy, cx = int(np.median(ys[ys < 60])), int(np.median(xs))  # in the torso
    frame[cy - 2:cy + 2, cx - 2:cx + 2] = bg[cy - 2:cy + 2, cx - 2:cx + 2]
    # Isolated speckle far from the walker.
    frame[150:152, 20:22] = 255
    mask = mover_mask(frame, bg, None, None)
    assert mask[cy - 2:cy + 2, cx - 2:cx + 2].all()
    assert not mask[145:158, 15:28].any()
    # The background between the legs is not a "hole" to fill.
    assert cov[144, 100:105].max() < 0.01 and not mask[144, 100:105].any()


def test_motion_marks_movers_where_the_background_is_unknown(scene):
    bg, prev, frame, cov = scene
    valid = np.ones((H, W), bool)
    valid[:, 80:130] = False  # the mosaic has never seen the walker's surroundings
    with_motion = mover_mask(frame, bg, valid, prev)
    without = mover_mask(frame, bg, valid, None)
    band = ~valid & (cov >= 0.5)
    assert without[band].mean() < 0.05
    assert with_motion[band].mean() > 0.1


def test_roi_window_matches_the_whole_frame(scene):
    bg, prev, frame, cov = scene
    full = mover_mask(frame, bg, None, prev)
    ys, xs = np.nonzero(cov >= 0.5)
    box = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    part = mover_mask(frame, bg, None, prev, roi=box)
    win = (slice(box[1], box[3]), slice(box[0], box[2]))
    assert np.array_equal(part[win], full[win]) and part.any()
    assert not part[:, : max(0, box[0] - 40)].any()  # nothing computed far outside the window


def test_blobs_follow_the_pixel_convention():
    mask = np.zeros((50, 61), bool)
    mask[10:30, 0:12] = True  # touches the left border
    mask[40:45, 40:50] = True
    mask[25:28, 30:33] = True
    out = blobs(mask, 7)
    assert [b.area for b in out] == [240.0, 50.0, 9.0]  # largest first
    a, b, c = out
    assert a.frame == 7 and a.bbox == (0.0, 10.0, 12.0, 30.0) and a.touches_edge
    assert a.centroid == (6.0, 20.0)  # corner-origin pixels: pixel i's centre is i + 0.5
    assert b.bbox == (40.0, 40.0, 50.0, 45.0) and not b.touches_edge
    assert b.centroid == (45.0, 42.5) and b.lower_width == 10.0
    assert c.lower_width == 3.0
    assert blobs(mask, 7, min_area=10)[-1].area == 50.0
    assert blobs(np.zeros((8, 8), bool), 0) == []


def test_the_mask_with_its_blobs_is_the_mask_and_blobs_of_it(scene):
    """Pass 3 takes each mask's blobs from the labelling that drops its specks: the same
    records as `blobs` of the mask, also for movers whose windows merge."""
    bg, prev, frame, _ = scene
    busy = frame.copy()
    for x, y in [(20, 150), (40, 150), (60, 150), (190, 20), (200, 30), (215, 45)]:  # near neighbours
        busy[y:y + 9, x:x + 7] = (250, 250, 30)
    for img, previous in ((frame, prev), (busy, prev), (busy, None)):
        mask, found = mover_mask_and_blobs(img, bg, 4, None, previous)
        assert np.array_equal(mask, mover_mask(img, bg, None, previous))
        assert found == blobs(mask, 4) and len(found) >= 1
    assert len(mover_mask_and_blobs(busy, bg, 4, None, prev)[1]) > len(mover_mask_and_blobs(frame, bg, 4, None, prev)[1])


def test_merged_windows_do_not_overlap():
    """A box that grows by a merge can reach one already passed: merging goes on until no
    two windows overlap (each region is then in one window)."""
    from stages.preprocess.movers import _merge_boxes

    # The second and third overlap; their union, not either, overlaps the first.
    boxes = [(0, 0, 10, 10), (12, 20, 30, 30), (20, 0, 30, 25), (50, 50, 60, 60)]
    assert _merge_boxes(boxes, 2, 100, 100) == [(0, 0, 32, 32), (48, 48, 62, 62)]
    rng = np.random.default_rng(3)
    for _ in range(200):
        xy = rng.integers(0, 90, (8, 2))
        boxes = [(int(x), int(y), int(x) + int(rng.integers(1, 15)), int(y) + int(rng.integers(1, 15))) for x, y in xy]
        merged = _merge_boxes(boxes, 3, 100, 100)
        for i, a in enumerate(merged):
            for b in merged[i + 1:]:
                assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3])
        covered = np.zeros((100, 100), bool)
        for x0, y0, x1, y1 in merged:
            covered[y0:y1, x0:x1] = True
        assert all(covered[y0:y1, x0:x1].all() for x0, y0, x1, y1 in boxes)


def test_coarse_regions_partition_the_mask_and_seeds_select_among_them():
    from stages.preprocess.movers import _coarse_regions

    rng = np.random.default_rng(5)
    mask = rng.random((90, 123)) < 0.04  # noise: many regions, some boxes overlapping others
    mask[20:70, 30:34] = True
    mask[20:24, 30:90] = True  # an L whose box holds other regions' blocks
    seeds = rng.random(mask.shape) < 0.01
    regions = _coarse_regions(mask)
    rebuilt = np.zeros(mask.shape, int)
    for x0, y0, x1, y1, sub in regions:
        rebuilt[y0:y1, x0:x1] += sub
    assert np.array_equal(rebuilt, mask.astype(int))  # every pixel in exactly one region
    assert any((mask[y0:y1, x0:x1] & ~sub).any() for x0, y0, x1, y1, sub in regions)  # boxes shared
    seeded = [r for r in regions if (seeds[r[1]:r[3], r[0]:r[2]] & r[4]).any()]
    chosen = _coarse_regions(mask, seeds=seeds)
    assert 0 < len(chosen) < len(regions)
    assert [r[:4] for r in chosen] == [r[:4] for r in seeded]
    assert all(np.array_equal(a[4], b[4]) for a, b in zip(chosen, seeded, strict=True))


def test_blob_lower_width_measures_the_legs():
    cov = walker_coverage(H, W, 120.0, 30.0, 120.0, np.pi / 2)  # legs fully apart
    apart = blobs(cov >= 0.5, 0)[0]
    together = blobs(walker_coverage(H, W, 120.0, 30.0, 120.0, 0.0) >= 0.5, 0)[0]
    assert apart.lower_width > 2.5 * together.lower_width


def test_previous_in_frame_registers_a_translation():
    img = textured_background()
    h = np.array([[1.0, 0.0, 3.0], [0.0, 1.0, -2.0], [0.0, 0.0, 1.0]])  # k-1 → k: 3 right, 2 up
    warped, defined = previous_in_frame(img, h)
    assert np.array_equal(warped[10:100, 20:200], img[12:102, 17:197])
    assert not defined[:, :3].any() and not defined[-2:, :].any()
    assert defined[:-2, 3:].all()


def test_inputs_are_checked():
    bg = textured_background()
    with pytest.raises(ValueError, match="expected shape"):
        mover_mask(bg, bg[:-1])
    with pytest.raises(ValueError, match="uint8"):
        mover_mask(bg.astype(np.float32), bg)
    with pytest.raises(ValueError, match="valid"):
        mover_mask(bg, bg, np.ones((3, 3), bool))


def _bench(video: str, frames: int = 150) -> None:
    """Movers + blobs throughput at 640×360 (static camera, temporal-median background)."""
    import time

    from pipeline.video import iter_frames

    small = []
    for k, f in enumerate(iter_frames(video)):
        small.append(cv2.resize(f, (640, 360), interpolation=cv2.INTER_AREA))
        if k + 1 >= frames:
            break
    bg = np.median(np.stack(small), axis=0).astype(np.uint8)
    for threads in (1, 2):
        cv2.setNumThreads(threads)
        start, cpu = time.perf_counter(), time.process_time()
        for k in range(1, len(small)):
            blobs(mover_mask(small[k], bg, None, small[k - 1]), k)
        dt = (time.perf_counter() - start) / (len(small) - 1)
        dc = (time.process_time() - cpu) / (len(small) - 1)
        print(f"movers+blobs, {threads} OpenCV thread(s): wall {1000 * dt:.2f} ms/frame ({1 / dt:.0f} frames/s), "
              f"CPU {1000 * dc:.2f} ms/frame at 640x360")


if __name__ == "__main__":
    import sys

    if len(sys.argv) >= 2 and sys.argv[1] == "--bench":
        _bench(sys.argv[2] if len(sys.argv) > 2 else "../shared/data/video/sports2d_demo.mp4")
