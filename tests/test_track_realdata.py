"""Track on real video: the Sports2D demo (a woman walks right to left, static camera, 30 fps).

`walkcap capture`'s stages up to recognize run on the clip; the track stage then runs over
their layers as the runner would. The judge is the walker mask that preprocess detected: the
tracked model's silhouette must overlap it better than recognition's (median IoU over the
tracked frames, measured by the stage itself with the closed-form silhouette, at the part
widths it measured). An overlay video
of the projected skeletons on the input (recognize blue, track red, mask contour green) is
written to $WALKCAP_TEST_OUTPUTS (or the test's tmp directory) for a person to look at.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

pytestmark = [pytest.mark.realdata, pytest.mark.slow]

BONES = [(0, 1), (0, 2), (2, 3), (0, 4), (4, 5), (0, 6), (6, 7), (7, 8), (0, 9), (9, 10), (10, 11)]


def projected(stage, n: int, scale_xy) -> np.ndarray:
    from pipeline.usd.camera import read_camera
    from pipeline.usd.shot_info import read_resolution
    from pipeline.usd.walker import joint_world_positions

    w, h = read_resolution(stage)
    cam = read_camera(stage, w, h, range(n))
    pos = joint_world_positions(stage, range(n))
    return np.stack([cam.project(pos[k], k)[0] for k in range(n)]) * np.asarray(scale_xy)


def test_track_improves_the_silhouette_on_sports2d(shared_data, tmp_path):
    from pipeline.capture_config import CaptureConfig
    from pipeline.frames import FrameSource
    from pipeline.mask_video import iter_masks
    from pipeline.model_layer import MODEL_SPEC
    from pipeline.progress import FrameProgress
    from pipeline.runner import StageContext, _stage_over, capture
    from pipeline.usd.stage import save_layer
    from pipeline.video import write_video
    from stages.preprocess import SPEC as PREPROCESS
    from stages.recognize import SPEC as RECOGNIZE
    from stages.track import SPEC as TRACK
    from stages.track.config import TrackConfig

    video = shared_data / "video" / "sports2d_demo.mp4"
    run = tmp_path / "run"
    capture(video, run, CaptureConfig(), [PREPROCESS, RECOGNIZE], MODEL_SPEC, progress_enabled=False)
    source = FrameSource.open(video, tmp_path / "cache", max_size=CaptureConfig().max_size)
    n = source.frame_count
    lower = ["recognize", "preprocess", "model"]
    stage, layer = _stage_over(run, lower, "track", source.fps, n)
    ctx = StageContext("track", source, run, stage, layer, TrackConfig(), None, lambda label: FrameProgress(label, enabled=False))
    outcome = TRACK.run(ctx)
    save_layer(layer, run / "layers" / "track.usda")
    q = outcome.quality
    print(f"\nsports2d track: IoU {q['iou_before_median']:.3f} -> {q['iou_median']:.3f} over "
          f"{q['tracked_fraction']:.0%} of the frames; residual {q['residual_px_median']:.2f} px")
    assert q["tracked_fraction"] > 0.3  # the walker is whole and its mask sane in about 40 % of the clip
    # Recognition alone: 0.56. Tracking with the limb and phase searches and her own part
    # widths: 0.76 (the issue asks 0.75). It was 0.71 while her mask had gaps where her clothes
    # match the wall and the lawn, and while frames 39-44, where a tree trunk hides her front
    # half, counted as fully visible (preprocess's solid silhouette and shrunken-mask check).
    assert q["iou_median"] >= 0.75
    assert q["iou_median"] > q["iou_before_median"] + 0.15
    # Her T-shirt and hair are wider than the 1.70 m body model's torso and head.
    assert q["width_scale_torso"] > 1.15 and q["width_scale_head"] > 1.05

    # The overlay video: skeletons of both layers projected on the input.
    before_stage, _ = _stage_over(run, lower, "overlay", source.fps, n)
    before = projected(before_stage, n, source.scale_xy)
    after = projected(stage, n, source.scale_xy)
    out_dir = Path(os.environ.get("WALKCAP_TEST_OUTPUTS", tmp_path))
    out_dir.mkdir(parents=True, exist_ok=True)

    def frames():
        for k, (img, mask) in enumerate(zip(source.frames(), iter_masks(run / "masks" / "walker.mkv"))):
            img = img.copy()
            cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(img, cs, -1, (0, 255, 0), 1)
            for pts, col in ((before[k], (60, 60, 255)), (after[k], (255, 40, 40))):
                for a, b in BONES:
                    cv2.line(img, tuple(int(v) for v in pts[a]), tuple(int(v) for v in pts[b]), col, 1, cv2.LINE_AA)
            yield img

    count = write_video(out_dir / "track_overlay_sports2d.mp4", frames(), source.fps)
    assert count == n
    source.close()
