"""End to end: `walkcap capture` (preprocess, then recognize) against the truth (issue 4).

test_recognize_synth runs recognize over the truth layers (the truth standing in for
preprocess); here the same synthetic shots go through the whole capture, so the gait is
recovered from the video alone: the camera, the walker's placement and its masks are our own.
The real clip's period is judged against the step rhythm counted by eye (see
test_recognize_realdata: a gait cycle of 36.7 frames).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd

from tests.test_recognize_synth import CASES, FRAMES, case_name, make_shot

pytestmark = pytest.mark.slow

COUNTED_CYCLE_FRAMES = 110.0 / 3.0  # six steps in 110 frames, two steps a cycle


def capture(video: Path, out: Path) -> dict:
    from pipeline.capture_config import CaptureConfig, capture_stages
    from pipeline.model_layer import MODEL_SPEC
    from pipeline.runner import capture as run_capture

    return run_capture(video, out, CaptureConfig(), capture_stages(), MODEL_SPEC)


@pytest.mark.parametrize("case", CASES, ids=[case_name(c) for c in CASES])
def test_capture_recovers_period_and_phase(case, shot_root, tmp_path, request):
    from pipeline.usd.shot_info import read_gait

    mocap = request.getfixturevalue("shared_data") / "mocap" if case[0] == "bvh" else None
    shot = make_shot(shot_root, case, mocap)
    run = capture(shot / "video.mp4", tmp_path / "run")
    assert [run["stages"][s]["status"] for s in ("model", "preprocess", "recognize")] == ["done"] * 3
    truth = read_gait(Usd.Stage.Open(str(shot / "truth.usda")), range(FRAMES))
    got = read_gait(Usd.Stage.Open(str(tmp_path / "run" / "walker.usda")), range(FRAMES))
    period_err = (got["period_frames"] - truth["period_frames"]) / truth["period_frames"]
    phase_err = (got["phase"] - truth["phase"] + 0.5) % 1.0 - 0.5
    pose_err = np.abs((got["pose"] - truth["pose"] + 0.5) % 1.0 - 0.5)
    print(f"[{case_name(case)}] period {got['period_frames']:.3f} vs {truth['period_frames']:.3f} "
          f"({100 * period_err:+.2f} %), phase error {100 * phase_err:+.2f} % of a cycle, "
          f"pose error median {np.median(pose_err):.4f} max {pose_err.max():.4f}")
    assert abs(period_err) <= 0.015
    assert abs(phase_err) <= 0.03
    assert np.median(pose_err) <= 0.02


@pytest.mark.realdata
def test_real_clip_period_and_silhouette(shared_data, tmp_path):
    """Sports2D, captured up to recognize (as tests/test_track_realdata does before tracking):
    the period within 5 % of the counted rhythm; the walker rendered from the composed stage
    (recognize over preprocess, nothing refined yet) overlaps the detected walker mask with a
    median IoU of at least 0.6 over the frames where she is fully in view (issue 4)."""
    from pipeline.capture_config import CaptureConfig
    from pipeline.mask_video import iter_masks
    from pipeline.model_layer import MODEL_SPEC
    from pipeline.runner import capture as run_capture
    from stages.preprocess import SPEC as PREPROCESS
    from stages.recognize import SPEC as RECOGNIZE
    from tests.support.truth import walker_masks

    out = tmp_path / "run"
    run = run_capture(shared_data / "video" / "sports2d_demo.mp4", out, CaptureConfig(), [PREPROCESS, RECOGNIZE],
                      MODEL_SPEC, progress_enabled=False)
    rec = run["stages"]["recognize"]["quality"]
    period = rec["period_frames"]
    err = (period - COUNTED_CYCLE_FRAMES) / COUNTED_CYCLE_FRAMES
    visible = run["stages"]["preprocess"]["per_frame"]["walker_fully_visible"]
    w, h = run["input"]["processing_size"]
    detected = list(iter_masks(out / "masks" / "walker.mkv"))
    ious = [float((m & detected[k]).sum() / max(1, (m | detected[k]).sum()))
            for k, m in walker_masks(out / "walker.usda", tmp_path / "work", size=(w, h)) if visible[k]]
    print(f"[sports2d] period {period:.2f} frames vs {COUNTED_CYCLE_FRAMES:.2f} counted ({100 * err:+.2f} %); "
          f"recognize-alone silhouette IoU over {len(ious)} fully visible frames: median {np.median(ious):.3f}, "
          f"p10 {np.percentile(ious, 10):.3f}; widths torso {rec['width_scale_torso']:.2f}, "
          f"upper arm {rec['width_scale_upper_arm']:.2f}")
    (tmp_path / "figures.json").write_text(json.dumps({"period": period, "iou": ious}))
    assert abs(err) <= 0.05
    assert len(ious) >= 80
    # 0.56 with the body model's widths; her loose T-shirt and hair make the torso, upper arms
    # and head a fifth to four fifths wider, which the shape fit measures (0.62 measured).
    assert np.median(ious) >= 0.6
    assert rec["width_scale_torso"] > 1.2


def test_capture_is_byte_identical_across_runs(shot_root, tmp_path):
    """Two captures of the same video write the same bytes (layers, textures, masks, plot)."""
    from pipeline.capture_config import CaptureConfig, capture_stages
    from pipeline.model_layer import MODEL_SPEC
    from pipeline.runner import capture as run_capture

    shot = make_shot(shot_root, CASES[0], None)
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        run_capture(shot / "video.mp4", out, CaptureConfig(), capture_stages(), MODEL_SPEC, frames="0:60")
    files = sorted(p.relative_to(outs[0]) for p in outs[0].rglob("*") if p.is_file() and p.name != "run.json")
    assert len(files) >= 8
    assert sorted(p.relative_to(outs[1]) for p in outs[1].rglob("*") if p.is_file() and p.name != "run.json") == files
    for rel in files:
        assert (outs[0] / rel).read_bytes() == (outs[1] / rel).read_bytes(), rel
