"""Issue 6's acceptance: the whole capture, rendered back by Mitsuba, reproduces the shot.

`walkcap capture` (all four stages) then `walkcap compare` (renders.compare_run), on
- a synthetic shot: panzoom camera, a real BVH walk that is not the prior's (Xia neutral walk),
  320×240, 120 frames (the synthetic tier: it proves the algebra end to end);
- the real clip (Sports2D demo), over the frames where the walker is fully in view (the judge).
The figures are printed (run with -s); the asserts hold what the pipeline reaches today, each
next to the issue's target, so a regression fails and a gap stays visible.
"""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow


def _capture(video, run):
    from pipeline.capture_config import CaptureConfig, capture_stages
    from pipeline.model_layer import MODEL_SPEC
    from pipeline.runner import capture

    return capture(video, run, CaptureConfig(), capture_stages(), MODEL_SPEC, progress_enabled=False)


def _medians(result: dict, subset: str) -> dict:
    summary = result["summary"][subset]
    return {k: summary[k]["median"] for k in ("psnr", "psnr_background", "psnr_walker_box", "iou", "delta_e")
            if summary.get(k) and summary[k].get("median") is not None}


def test_synthetic_capture_resynthesises_the_shot(shot_root, shared_data, tmp_path):
    from pipeline.synth import SynthConfig, synth
    from renders.compare_run import compare_stage

    shot = shot_root / "resynth_panzoom_xia"
    if not (shot / "truth.usda").is_file():
        synth(shot, SynthConfig(frames=120, camera="panzoom",
                                motion=str(shared_data / "mocap" / "xia" / "neutral_01_000.bvh")))
    run = tmp_path / "run"
    record = _capture(shot / "video.mp4", run)
    assert record["stages"]["texture"]["quality"]["texture"] == 1.0
    m = _medians(compare_stage(run / "walker.usda", shot / "video.mp4"), "all")
    print(f"\nsynthetic panzoom BVH capture vs its video: {m}")
    assert m["psnr"] >= 35.0  # target 35 dB: measured 35.25
    assert m["psnr_walker_box"] >= 28.0  # target 28 dB: measured 28.016 (28.007 without light gains; 28.15 with track.fine_passes=2)
    assert m["iou"] >= 0.85


@pytest.mark.realdata
def test_real_capture_resynthesises_the_clip(shared_data, tmp_path):
    from renders.compare_run import compare_stage

    video = shared_data / "video" / "sports2d_demo.mp4"
    run = tmp_path / "run"
    record = _capture(video, run)
    visible = record["stages"]["preprocess"]["per_frame"]["walker_fully_visible"]
    seen = [k for k, v in enumerate(visible) if v]
    result = compare_stage(run / "walker.usda", video, frames=range(seen[0], seen[-1] + 1))
    m = _medians(result, "fully_visible")
    print(f"\nSports2D capture vs the clip, fully visible frames: {m}")
    assert m["psnr"] >= 30.0  # target 30 dB: measured 30.73 (30.66 without light gains)
    assert m["psnr_walker_box"] >= 24.0  # target 24 dB: measured 24.22 (24.10 without light gains; moves ±0.3 dB with small track changes)
    assert m["iou"] >= 0.75  # target 0.75: measured 0.769
