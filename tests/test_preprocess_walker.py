"""stages.preprocess.walker_select: linking movers, choosing THE walker, its own mask.

Fast tier: blob sequences with known motion (a walker, a jumping-jacks person bigger than it, a
standing arm-waver, a flipper, a panning camera) and a drawn mask with touching movers.
Slow tier: `walkcap synth` shots (static, panzoom, handheld × left, right): the walker mask
against the truth silhouette (the truth stage rendered with the background hidden and the
walker's materials unbound, so each walker pixel renders flat grey: its coverage).
Real-data tier: Sports2D (the walking woman, never the man on the box), OTB Crossing (boxes
against the benchmark's ground truth), vtest (several pedestrians: a walker is chosen).
`python -m tests.test_preprocess_walker --bench [VIDEO]` prints the per-stage cost of the whole
chain on a real clip; `--real [DATA]` the real-clip figures.
"""

from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from stages.preprocess.movers import MoverBlob, blobs, mover_mask, previous_in_frame
from stages.preprocess.types import WalkerTrack
from stages.preprocess.walker_select import (
    MoverTracker,
    track_walker,
    walker_mask,
    walking_direction,
    walking_evidence,
)

FPS = 30.0
W, H = 320, 240


def blob(k: int, cx: float, top: float, height: float, width: float, lower: float, edge: bool = False) -> MoverBlob:
    """A MoverBlob from a box: centred at cx, `top` to `top + height`."""
    x0, x1 = cx - width / 2, cx + width / 2
    return MoverBlob(k, (x0, top, x1, top + height), 0.45 * width * height, (cx, top + 0.45 * height), edge, lower)


def walker_blob(k: int, x0: float = 40.0, speed: float = 2.0, height: float = 100.0, top: float = 70.0) -> MoverBlob:
    """Walks at `speed` px/frame (0.6 heights/s at 100 px), legs spreading at 1.67 Hz (steps)."""
    step = abs(np.sin(np.pi * k / 18.0))
    return blob(k, x0 + speed * k, top + 1.5 * np.cos(2 * np.pi * k / 18.0), height, 32 + 14 * step, 12 + 26 * step)


def jumper_blob(k: int, cx: float = 250.0) -> MoverBlob:
    """Jumping jacks, bigger than the walker: stays put, bounces, arms up and down (1.5 Hz)."""
    ph = np.sin(2 * np.pi * 1.5 * k / FPS)
    return blob(k, cx + 1.0 * np.sin(k), 20 - 18 * max(ph, 0), 140 + 25 * ph, 50 + 40 * ph, 30 + 30 * ph)


def waver_blob(k: int, cx: float = 160.0) -> MoverBlob:
    """Stands still, waving the arms: the width oscillates, nothing progresses."""
    ph = np.sin(2 * np.pi * 2.0 * k / FPS)
    return blob(k, cx, 30, 150, 60 + 30 * ph, 35)


def flipper_blob(k: int, k0: int = 20) -> MoverBlob:
    """A flip: covers about one height in a second, with the box rotating and rising."""
    t = np.clip((k - k0) / 30.0, 0.0, 1.0)
    ang = 2 * np.pi * t
    hgt = 120 * (0.55 + 0.45 * abs(np.cos(ang)))
    wid = 120 * (0.55 + 0.45 * abs(np.sin(ang)))
    return blob(k, 20 + 120 * t, 10 + 60 * np.sin(np.pi * t), hgt, wid, 0.6 * wid)


def run_tracker(frames: list[list[MoverBlob]], to_ref=None) -> tuple[MoverTracker, WalkerTrack]:
    tr = MoverTracker(FPS)
    for k, bl in enumerate(frames):
        tr.update(k, bl, None if to_ref is None else to_ref[k])
    return tr, tr.select(len(frames))


def test_walker_beats_bigger_jumping_standing_and_flipping_movers():
    n = 90
    frames = [[jumper_blob(k), walker_blob(k), waver_blob(k)] + ([flipper_blob(k)] if 20 <= k < 50 else [])
              for k in range(n)]
    tr, w = run_tracker(frames)
    assert w.present.all() and w.fully_visible.all()
    assert np.allclose(w.centroid[:, 0], [walker_blob(k).centroid[0] for k in range(n)])
    assert w.direction == +1 and walking_direction(w) == +1
    assert w.walking_score > 0.5 and w.other_tracks >= 3
    scores = sorted((walking_evidence(t, FPS).score for t in tr.tracks), reverse=True)
    assert scores[0] == pytest.approx(w.walking_score) and scores[1] < 0.1 * scores[0]
    ev = walking_evidence(next(t for t in tr.tracks if abs(t.observations[0].centroid[0] - 40) < 1), FPS)
    assert 1.4 <= ev.step_hz <= 2.0 and ev.step_power > 0.4  # the legs' step frequency


def test_direction_follows_the_reference_frame_under_a_panning_camera():
    """The camera pans right at 3 px/frame and keeps the walker centred; a standing waver
    slides left through the frame. In reference coordinates the walker walks right."""
    n = 80
    to_ref = [np.array([[1.0, 0.0, 3.0 * k], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) for k in range(n)]
    frames = [[walker_blob(k, x0=120.0, speed=0.0), waver_blob(k, cx=300.0 - 3.0 * k)] for k in range(n)]
    frames = [[b for b in bl if 0 < b.bbox[0] and b.bbox[2] < W] for bl in frames]
    _, w = run_tracker(frames, to_ref)
    assert w.direction == +1 and w.present.sum() == n
    assert np.allclose(w.centroid[:, 0], 120.0)  # frame coordinates are reported
    # Ignoring the camera, the walker would not progress at all and the waver would.
    _, naive = run_tracker(frames)
    assert naive.walking_score < 0.2 * w.walking_score or not np.allclose(naive.centroid[:, 0], 120.0)


def test_absent_and_edge_frames_are_marked_not_guessed():
    n = 100
    frames = []
    for k in range(n):
        b = walker_blob(k, x0=-10.0, speed=3.0)
        if 40 <= k < 46:
            frames.append([])  # hidden behind something
            continue
        if b.bbox[0] <= 0:  # entering: cut by the frame's left edge
            x1 = b.bbox[2]
            b = MoverBlob(k, (0.0, b.bbox[1], x1, b.bbox[3]), b.area * x1 / (b.bbox[2] - b.bbox[0]),
                          (x1 / 2, b.centroid[1]), True, b.lower_width)
        frames.append([b])
    _, w = run_tracker(frames)
    assert not w.present[40:46].any() and np.isnan(w.bbox[40:46]).all() and np.isnan(w.centroid[40:46]).all()
    edge = np.array([bool(f) and f[0].touches_edge for f in frames])
    assert edge[:5].all() and not edge[15:].any()
    assert w.present[:40].all() and w.present[46:].all()
    assert not w.fully_visible[edge].any() and w.fully_visible[~edge & w.present].all()
    assert w.direction == +1


def test_no_walker_is_reported_as_none():
    frames = [[jumper_blob(k), waver_blob(k)] for k in range(60)]
    _, w = run_tracker(frames)
    assert not w.present.any() and w.direction == 0 and w.walking_score == 0.0
    assert w.notes and "no mover" in w.notes[0]


def test_track_walker_streams_from_an_iterable():
    w = track_walker(([walker_blob(k), jumper_blob(k)] for k in range(60)), FPS)
    assert w.present.shape == (60,) and w.present.all() and w.direction == +1


def test_split_silhouette_is_one_walker():
    """Legs split from the torso in some frames (a low-contrast stretch): one track, one box."""
    n = 80
    frames = []
    for k in range(n):
        b = walker_blob(k)
        x0, y0, x1, y1 = b.bbox
        if k % 4 == 1:  # torso and legs as two blobs, 4 px apart
            torso = MoverBlob(k, (x0 + 5, y0, x1 - 5, y0 + 52), 0.6 * b.area, (b.centroid[0], y0 + 26), False, x1 - x0 - 10)
            legs = MoverBlob(k, (x0, y0 + 56, x1, y1), 0.3 * b.area, (b.centroid[0], y0 + 78), False, b.lower_width)
            frames.append([torso, legs, jumper_blob(k)])
        else:
            frames.append([b, jumper_blob(k)])
    _, w = run_tracker(frames)
    assert w.present.all()
    heights = w.bbox[:, 3] - w.bbox[:, 1]
    assert np.all(np.abs(heights - 100.0) <= 2.0)  # the split frames' box spans both pieces


def _disc(mask: np.ndarray, cx: int, cy: int, rx: int, ry: int) -> None:
    cv2.ellipse(mask.view(np.uint8), (cx, cy), (rx, ry), 0, 0, 360, 1, -1)


def test_walker_mask_keeps_its_pieces_and_cuts_away_a_touching_mover():
    mask = np.zeros((H, W), bool)
    _disc(mask, 100, 90, 18, 40)    # walker: torso and head
    _disc(mask, 100, 165, 12, 28)   # walker: legs, a separate piece
    _disc(mask, 150, 90, 40, 50)    # another mover touching the walker's right side
    _disc(mask, 260, 100, 20, 50)   # a third mover, apart
    bl = blobs(mask, 3)
    assert len(bl) == 3  # walker+toucher, legs, apart
    track = WalkerTrack(
        present=np.array([False, False, False, True]), fully_visible=np.array([False, False, False, True]),
        bbox=np.array([[np.nan] * 4] * 3 + [[82.0, 50.0, 119.0, 194.0]]),
        centroid=np.array([[np.nan] * 2] * 3 + [[100.0, 120.0]]), direction=1, walking_score=1.0)
    mine = walker_mask(mask, bl, track, 3)
    assert mine[165, 100] and mine[70, 100]             # both of its pieces
    assert not mine[:, 121:].any()                      # the toucher is cut away, the far one excluded
    assert mine[90, 84:117].all()                       # its own pixels next to the toucher stay
    assert not walker_mask(mask, bl, track, 0).any()    # absent: nothing


# -- slow tier: walkcap synth -------------------------------------------------------------------

SYNTH_FRAMES = 90
CASES = [(cam, d) for cam in ("static", "panzoom", "handheld") for d in ("right", "left")]
_SYNTH_ROOT = Path(tempfile.mkdtemp(prefix="walkcap-walker-test-"))
atexit.register(shutil.rmtree, _SYNTH_ROOT, True)


def _render_silhouettes(shot: Path) -> np.ndarray:
    """float32 (T, H, W) walker coverage of a synthetic shot, rendered from its truth stage."""
    from pxr import Sdf, Usd, UsdGeom, UsdShade

    from pipeline.colourspace import srgb8_to_linear
    from pipeline.usd import prims
    from renders.render import render_frames
    from renders.shot_reader import FLAT_GREY_SRGB8

    truth = Usd.Stage.Open(str(shot / "truth.usda"))
    layer = Sdf.Layer.CreateNew(str(shot / "silhouette.usda"))
    layer.subLayerPaths.append("./truth.usda")
    layer.startTimeCode, layer.endTimeCode = truth.GetStartTimeCode(), truth.GetEndTimeCode()
    layer.timeCodesPerSecond = layer.framesPerSecond = truth.GetTimeCodesPerSecond()
    stage = Usd.Stage.Open(layer)
    stage.SetEditTarget(layer)
    UsdGeom.Imageable(stage.GetPrimAtPath(prims.BACKGROUND)).MakeInvisible()
    for prim in Usd.PrimRange(stage.GetPrimAtPath(prims.GEOM)):
        if prim.IsA(UsdGeom.Mesh):
            UsdShade.MaterialBindingAPI.Apply(prim).UnbindAllBindings()  # → flat grey
    layer.Save()
    grey = float(srgb8_to_linear(np.array([FLAT_GREY_SRGB8], np.uint8))[0])
    return np.stack([lin[..., 0] / grey for _, lin in render_frames(shot / "silhouette.usda", spp=16)])


def _median_mosaic(frames: np.ndarray, to_ref: np.ndarray):
    """Test stand-in for the colleague's mosaic: per-pixel median of frames registered by the
    truth homographies (every 2nd frame), and a function giving it warped into frame k."""
    from stages.preprocess.pixels import apply_homography, homography_ours_to_cv

    h, w = frames.shape[1:3]
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
    pts = np.concatenate([apply_homography(hk, corners) for hk in to_ref])
    x0, y0 = np.floor(pts.min(axis=0))
    x1, y1 = np.ceil(pts.max(axis=0))
    shift = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
    size = (int(x1 - x0), int(y1 - y0))
    stack = []
    for k in range(0, len(frames), 2):
        hcv = homography_ours_to_cv(shift @ to_ref[k])
        img = cv2.warpPerspective(frames[k], hcv, size).astype(np.float32)
        img[cv2.warpPerspective(np.ones((h, w), np.uint8), hcv, size, flags=cv2.INTER_NEAREST) == 0] = np.nan
        stack.append(img)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(np.stack(stack), axis=0)
    covered = np.isfinite(med[..., 0])
    mosaic = np.nan_to_num(med, nan=128.0).astype(np.uint8)

    def in_frame(k: int) -> tuple[np.ndarray, np.ndarray]:
        hcv = homography_ours_to_cv(np.linalg.inv(shift @ to_ref[k]))
        img = cv2.warpPerspective(mosaic, hcv, (w, h), borderMode=cv2.BORDER_REPLICATE)
        val = cv2.warpPerspective(covered.astype(np.uint8), hcv, (w, h), flags=cv2.INTER_NEAREST) > 0
        return img, val

    return in_frame


@functools.cache
def synthetic_case(camera: str, direction: str) -> dict:
    """Synthesise a shot, detect movers, choose the walker: everything the slow tests check.

    Returns a dict: frames (T, H, W, 3) uint8, to_reference (T, 3, 3) (truth homographies),
    track (WalkerTrack), walker_masks (T, H, W) bool, silhouettes (T, H, W) bool (coverage ≥ ½),
    iou (T,) per-frame IoU (NaN where the truth walker is not in view), truth_stage (Path).
    """
    from pipeline.cli import main
    from pipeline.video import iter_frames
    from tests.support.truth import background_homographies

    shot = _SYNTH_ROOT / f"{camera}_{direction}"
    assert main(["synth", "-o", str(shot), "--frames", str(SYNTH_FRAMES), "--camera", camera,
                 "--direction", direction]) == 0
    frames = np.stack(list(iter_frames(shot / "video.mp4")))
    to_ref = background_homographies(shot / "truth.usda")
    sil = _render_silhouettes(shot) >= 0.5
    if camera == "static":
        plate = np.median(frames, axis=0).astype(np.uint8)  # what the brief allows for static shots
        background = lambda k: (plate, None)
    else:
        background = _median_mosaic(frames, to_ref)
    masks, frame_blobs = [], []
    tracker = MoverTracker(FPS)
    for k in range(len(frames)):
        bg, valid = background(k)
        prev = pvalid = None
        if k:
            prev, pvalid = previous_in_frame(frames[k - 1], np.linalg.inv(to_ref[k]) @ to_ref[k - 1])
        m = mover_mask(frames[k], bg, valid, prev, previous_valid=pvalid)
        masks.append(m)
        frame_blobs.append(blobs(m, k))
        tracker.update(k, frame_blobs[-1], to_ref[k])
    track = tracker.select(len(frames))
    wm = np.stack([walker_mask(masks[k], frame_blobs[k], track, k) for k in range(len(frames))])
    inter = (wm & sil).sum(axis=(1, 2))
    union = (wm | sil).sum(axis=(1, 2))
    iou = np.where(sil.any(axis=(1, 2)), inter / np.maximum(union, 1), np.nan)
    return {"frames": frames, "to_reference": to_ref, "track": track, "walker_masks": wm,
            "silhouettes": sil, "iou": iou, "truth_stage": shot / "truth.usda"}


@pytest.mark.slow
@pytest.mark.parametrize("camera,direction", CASES)
def test_synthetic_walker_mask_matches_the_truth_silhouette(camera, direction):
    case = synthetic_case(camera, direction)
    track, iou = case["track"], case["iou"]
    assert track.direction == (+1 if direction == "right" else -1)
    assert track.present.all()
    # Measured on these 90-frame shots: median 0.95 (static) to 0.97 (panzoom), 10th
    # percentile 0.93–0.95. On 120-frame static shots (camera farther back, walker ~120 px
    # tall) the median is 0.91, p10 0.88–0.89: the edge pixels weigh more on a smaller walker.
    assert np.nanmedian(iou) >= 0.90, f"median IoU {np.nanmedian(iou):.3f}"
    assert np.nanpercentile(iou, 10) >= 0.85, f"10th percentile IoU {np.nanpercentile(iou, 10):.3f}"


# -- real-data tier ---------------------------------------------------------------------------

def _decode_small(path: Path, width: int = 640) -> np.ndarray:
    from pipeline.video import iter_frames

    out = []
    for f in iter_frames(path):
        h = round(f.shape[0] * width / f.shape[1])
        out.append(cv2.resize(f, (width, h), interpolation=cv2.INTER_AREA))
    return np.stack(out)


def _static_pipeline(frames: np.ndarray, fps: float) -> tuple[MoverTracker, WalkerTrack]:
    plate = np.median(frames[::2], axis=0).astype(np.uint8)
    tracker = MoverTracker(fps)
    for k in range(len(frames)):
        m = mover_mask(frames[k], plate, None, frames[k - 1] if k else None)
        tracker.update(k, blobs(m, k))
    return tracker, tracker.select(len(frames))


# Sports2D demo at 640×360 (the processing raster of its 1768×994 frames). Ground truth read
# by eye from downscaled frames with a 25-px grid drawn on them (frames 40, 55, …, 190): the
# woman's horizontal extent (left, right) in px at key frames, linear in between; she walks
# right → left between y ≈ 180 (head) and 350 (feet). Before frame 45 she is emerging from
# behind the tree trunk at the right; from about frame 187 she is cut by the left edge.
WOMAN_KEYS = {40: (530, 575), 55: (500, 545), 70: (455, 500), 85: (395, 465), 100: (330, 415),
              115: (265, 360), 130: (230, 290), 145: (185, 225), 160: (125, 190), 175: (45, 140),
              190: (0, 75)}
WOMAN_FULLY_IN_VIEW = range(45, 186)
# The man, read the same way: on the box top until about frame 140 (jumping jacks: arms and legs
# spread up to these extents), then a flip off the box to the right (140–186), then on the
# lawn (crouching, lunging) to the end. (x0, y0, x1, y1) at key frames, linear in between.
MAN_KEYS = {0: (160, 0, 300, 170), 140: (160, 0, 315, 170), 160: (250, 20, 345, 175),
            175: (290, 20, 385, 185), 186: (300, 100, 420, 335), 229: (320, 160, 480, 340)}


def _interp_keys(keys: dict, k: int) -> np.ndarray:
    frames = np.array(sorted(keys))
    values = np.array([keys[f] for f in frames], dtype=np.float64)
    return np.array([np.interp(k, frames, values[:, i]) for i in range(values.shape[1])])


@pytest.fixture(scope="module")
def sports2d(shared_data):
    frames = _decode_small(shared_data / "video" / "sports2d_demo.mp4")
    return _static_pipeline(frames, 30.0)


@pytest.mark.realdata
def test_sports2d_walker_is_the_woman_never_the_man(sports2d):
    _, w = sports2d
    assert w.direction == -1
    for k in WOMAN_FULLY_IN_VIEW:
        assert w.present[k], f"frame {k}: the walker is missing"
        left, right = _interp_keys(WOMAN_KEYS, k)
        cx, cy = w.centroid[k]
        assert left - 15 <= cx <= right + 15 and 180 <= cy <= 350, f"frame {k}: centroid {cx:.0f},{cy:.0f}"
    for k in np.flatnonzero(w.present):
        x0, y0, x1, y1 = _interp_keys(MAN_KEYS, min(k, 229))
        cx, cy = w.centroid[k]
        assert not (x0 <= cx <= x1 and y0 <= cy <= y1), f"frame {k}: the walker's centroid is on the man"
    # Most of her crossing counts as fully visible (her shadow reaching the bottom edge around
    # frames 60–85 is marked as cut: see the report).
    assert w.fully_visible[WOMAN_FULLY_IN_VIEW].mean() >= 0.6


@pytest.mark.realdata
def test_sports2d_man_scores_far_below_the_woman(sports2d):
    tracker, w = sports2d
    from stages.preprocess.walker_select import merge_fragment_tracks

    best_man = 0.0
    for t in merge_fragment_tracks(tracker.tracks):
        c = np.array([o.centroid for o in t.observations])
        k = np.array([o.frame for o in t.observations])
        boxes = np.array([_interp_keys(MAN_KEYS, min(f, 229)) for f in k])
        on_man = (c[:, 0] >= boxes[:, 0]) & (c[:, 0] <= boxes[:, 2]) & (c[:, 1] >= boxes[:, 1]) & (c[:, 1] <= boxes[:, 3])
        if on_man.mean() > 0.8:
            best_man = max(best_man, walking_evidence(t, 30.0).score)
    assert w.walking_score > 0.4 and best_man < 0.1 * w.walking_score


def _otb_crossing(root: Path) -> tuple[np.ndarray, np.ndarray]:
    files = sorted((root / "img").glob("*.jpg"))
    frames = np.stack([cv2.cvtColor(cv2.imread(str(f)), cv2.COLOR_BGR2RGB) for f in files])
    gt = np.loadtxt(root / "groundtruth_rect.txt", delimiter=",")
    # OTB boxes: x, y (1-based top-left pixel), w, h → walkcap corner coordinates.
    boxes = np.column_stack([gt[:, 0] - 1, gt[:, 1] - 1, gt[:, 0] - 1 + gt[:, 2], gt[:, 1] - 1 + gt[:, 3]])
    return frames, boxes


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    iw = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
    inter = iw * ih
    union = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]) + (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) - inter
    return inter / np.maximum(union, 1e-9)


@pytest.mark.realdata
def test_otb_crossing_finds_the_annotated_walker(shared_data):
    frames, gt = _otb_crossing(shared_data / "video" / "otb_Crossing")
    _, w = _static_pipeline(frames, 30.0)
    iou = box_iou(np.where(w.present[:, None], w.bbox, 0.0), gt)
    found = w.present & (iou > 0.3)
    # Measured: found in 68 of 120 frames (a car hides and merges with him in frames ~30–50,
    # and his dark legs on the shadowed road drop out of the mask); box IoU median 0.63 there.
    assert w.direction == -1
    assert found.sum() >= 55, f"walker found in {found.sum()} frames"
    assert np.median(iou[w.present]) >= 0.5
    assert (w.present & (iou < 0.1)).sum() <= 5  # when a walker is reported, it is this one


@pytest.mark.realdata
@pytest.mark.slow
def test_vtest_chooses_a_walking_pedestrian(shared_data):
    frames = _decode_small(shared_data / "video" / "opencv_vtest.avi", width=384)[:300]
    _, w = _static_pipeline(frames, 10.0)
    # Several pedestrians walk here; which one wins is reported, not asserted (see the
    # report: two tracks score within 15 % of each other). One of them must be chosen, seen
    # walking for at least two seconds.
    assert w.walking_score > 0.2 and w.direction in (-1, 1) and w.present.sum() >= 20
    assert w.other_tracks >= 3


def _bench(video: str) -> None:
    """Per-stage cost of the whole chain on a real clip at 640 px wide (static camera):
    movers + blobs + linking per frame, selection once, then walker mask + pursuit per frame
    (a second pass, as the stage runs it: selection needs the whole shot first)."""
    import time

    from stages.preprocess.pursuit import HeadTorsoPursuit

    cv2.setNumThreads(1)
    frames = _decode_small(Path(video))
    plate = np.median(frames[::2], axis=0).astype(np.uint8)
    n = len(frames)
    tracker = MoverTracker(30.0)
    c0 = time.process_time()
    for k in range(n):
        tracker.update(k, blobs(mover_mask(frames[k], plate, None, frames[k - 1] if k else None), k))
    c1 = time.process_time()
    track = tracker.select(n)
    c2 = time.process_time()
    pursuit = HeadTorsoPursuit(track)
    t_mask = t_pursuit = 0.0
    for k in range(n):
        a = time.process_time()
        # Only the walker's neighbourhood is needed now (`roi`).
        roi = tuple(track.bbox[k]) if track.present[k] else (0, 0, 1, 1)
        m = mover_mask(frames[k], plate, None, frames[k - 1] if k else None, roi=roi)
        wm = walker_mask(m, blobs(m, k), track, k)
        b = time.process_time()
        pursuit.update(k, frames[k], wm)
        t_mask += b - a
        t_pursuit += time.process_time() - b
    per = lambda s: 1000.0 * s / n
    total = (c1 - c0) + (c2 - c1) + t_mask + t_pursuit
    print(f"{n} frames {frames.shape[2]}x{frames.shape[1]}, CPU ms/frame (1 OpenCV thread):")
    print(f"  pass 1  movers+blobs+linking  {per(c1 - c0):.2f}")
    print(f"  select (once)                 {1000.0 * (c2 - c1):.1f} ms in all")
    print(f"  pass 2  movers+walker_mask    {per(t_mask):.2f}")
    print(f"          pursuit               {per(t_pursuit):.2f}  ({pursuit.fallback_frames} fallbacks, {pursuit.refreshes} refreshes)")
    print(f"  total {per(total):.2f} ms/frame = {n / total:.0f} frames/s")


def _real_report(data: Path) -> None:
    """The real-clip figures the report quotes (Sports2D, OTB Crossing, vtest)."""
    from stages.preprocess.walker_select import merge_fragment_tracks

    frames = _decode_small(data / "video" / "sports2d_demo.mp4")
    tracker, w = _static_pipeline(frames, 30.0)
    inside = 0
    for k in WOMAN_FULLY_IN_VIEW:
        left, right = _interp_keys(WOMAN_KEYS, k)
        inside += bool(w.present[k] and left - 15 <= w.centroid[k, 0] <= right + 15)
    print(f"sports2d: direction {w.direction:+d}, score {w.walking_score:.2f}, present {w.present.sum()} "
          f"(frames {np.flatnonzero(w.present)[0]}–{np.flatnonzero(w.present)[-1]}), fully visible {w.fully_visible.sum()}, "
          f"centroid on her in {inside}/{len(WOMAN_FULLY_IN_VIEW)} of her fully-in-view frames, other tracks {w.other_tracks}")
    print("  ", "; ".join(w.notes))
    frames, gt = _otb_crossing(data / "video" / "otb_Crossing")
    _, w = _static_pipeline(frames, 30.0)
    iou = box_iou(np.where(w.present[:, None], w.bbox, 0.0), gt)
    print(f"otb_Crossing: direction {w.direction:+d}, score {w.walking_score:.2f}, present {w.present.sum()}/120, "
          f"box IoU where present: median {np.median(iou[w.present]):.3f}, p10 {np.percentile(iou[w.present], 10):.3f}, "
          f"frames with IoU > 0.3: {(w.present & (iou > 0.3)).sum()}")
    frames = _decode_small(data / "video" / "opencv_vtest.avi", width=384)[:300]
    tracker, w = _static_pipeline(frames, 10.0)
    pk = np.flatnonzero(w.present)
    print(f"vtest (300 frames, 384x288): score {w.walking_score:.2f}, direction {w.direction:+d}, frames {pk[0]}–{pk[-1]} "
          f"({len(pk)}), centroid x {w.centroid[pk[0], 0]:.0f} → {w.centroid[pk[-1], 0]:.0f}, y {w.centroid[pk[-1], 1]:.0f}; "
          f"other tracks {w.other_tracks}")
    ranked = sorted(((walking_evidence(t, 10.0), t) for t in merge_fragment_tracks(tracker.tracks)), key=lambda e: -e[0].score)
    for ev, t in ranked[:4]:
        o = t.observations
        print(f"   track {t.id}: frames {o[0].frame}–{o[-1].frame}, x {o[0].centroid[0]:.0f} → {o[-1].centroid[0]:.0f}, "
              f"score {ev.score:.3f}, " + ", ".join(f"{k} {v:.2f}" for k, v in ev.factors.items()))


if __name__ == "__main__":
    import sys

    if len(sys.argv) >= 2 and sys.argv[1] == "--bench":
        _bench(sys.argv[2] if len(sys.argv) > 2 else "../shared/data/video/sports2d_demo.mp4")
    if len(sys.argv) >= 2 and sys.argv[1] == "--real":
        _real_report(Path(sys.argv[2] if len(sys.argv) > 2 else "../shared/data"))
