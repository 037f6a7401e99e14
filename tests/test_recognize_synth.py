"""Acceptance of the recognize stage on synthetic shots (issue 4), slow tier.

Each case is a `walkcap synth` shot (Mitsuba render, 120 frames at 320×240, 4 spp) with its
truth stage; the truth layer stands in for preprocess (it has everything recognize reads: camera,
root track in the SkelAnimation's torso, direction, height, fullyVisible) and the true walker
silhouettes, rendered by Mitsuba, stand in for preprocess's masks (masks/walker.mkv). The stage
runs through its real entry point, `run(ctx)`, and the composed result is compared with the
truth's walkcap:gait attributes: period within 1.5 %, phase within 3 % of a cycle (which a wrong
left/right choice, off by half a cycle, cannot meet).

Shots are made once per test session (about 30 s each: render plus silhouettes). Set
WALKCAP_TEST_SHOT_CACHE to a directory to keep them between sessions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Usd

BVH = "xia/neutral_01_000.bvh"
FRAMES = 120
CASES = [
    # (motion, camera, direction, period in frames, seed)
    ("prior", "static", "right", 26.0, 0),
    ("prior", "static", "left", 32.0, 1),
    ("prior", "panzoom", "right", 36.0, 2),
    ("prior", "panzoom", "left", 40.0, 3),
    ("bvh", "static", "right", 30.0, 4),
    ("bvh", "static", "left", 34.0, 5),
    ("bvh", "panzoom", "right", 38.0, 6),
    ("bvh", "panzoom", "left", 28.0, 7),
]

pytestmark = pytest.mark.slow


def case_name(case) -> str:
    motion, camera, direction, period, _ = case
    return f"{motion}_{camera}_{direction}_{int(period)}"


def make_shot(root: Path, case, mocap_dir: Path | None) -> Path:
    """The synthetic shot of `case` with masks/walker.mkv, made once (cached)."""
    from pipeline.mask_video import MaskWriter
    from pipeline.synth import SynthConfig, synth
    from tests.support.truth import walker_masks

    motion, camera, direction, period, seed = case
    d = root / case_name(case)
    if not (d / "truth.usda").is_file():
        source = "prior" if motion == "prior" else str(mocap_dir / BVH)
        synth(d, SynthConfig(frames=FRAMES, camera=camera, motion=source, period_frames=period,
                             direction=direction, seed=seed, spp=4))
    mask_file = d / "masks" / "walker.mkv"
    if not mask_file.is_file():
        with MaskWriter(mask_file, 320, 240, 30.0) as mw:
            for _, m in walker_masks(d / "truth.usda", root / f"{d.name}_work"):
                mw.write(m)
    return d


def run_stage(shot: Path):
    """Run recognize over the truth layers as the runner would; returns (outcome, composed stage)."""
    from pipeline.frames import FrameSource
    from pipeline.progress import FrameProgress
    from pipeline.runner import StageContext, _stage_over
    from pipeline.usd.stage import save_layer
    from stages.recognize import SPEC
    from stages.recognize.config import RecognizeConfig

    source = FrameSource.open(shot / "video.mp4", shot / "cache")
    stage, layer = _stage_over(shot, ["truth", "model"], "recognize", source.fps, source.frame_count)
    ctx = StageContext("recognize", source, shot, stage, layer, RecognizeConfig(), None,
                       lambda label: FrameProgress(label, enabled=False))
    outcome = SPEC.run(ctx)
    save_layer(layer, shot / "layers" / "recognize.usda")
    return outcome, stage


def circular(a: float, b: float) -> float:
    return float((a - b + 0.5) % 1.0 - 0.5)


@pytest.mark.parametrize("case", CASES, ids=[case_name(c) for c in CASES])
def test_period_and_phase_match_the_truth(case, shot_root, request):
    from pipeline.usd.shot_info import read_gait

    mocap = None
    if case[0] == "bvh":
        mocap = request.getfixturevalue("shared_data") / "mocap"
    shot = make_shot(shot_root, case, mocap)
    outcome, stage = run_stage(shot)
    truth = read_gait(Usd.Stage.Open(str(shot / "truth.usda")), range(FRAMES))
    got = read_gait(stage, range(FRAMES))
    period_err = (got["period_frames"] - truth["period_frames"]) / truth["period_frames"]
    phase_err = circular(got["phase"], truth["phase"])
    assert abs(period_err) <= 0.015, f"period {got['period_frames']:.3f} vs {truth['period_frames']:.3f}"
    assert abs(phase_err) <= 0.03, f"phase {got['phase']:.4f} vs {truth['phase']:.4f}"
    # The per-frame pose follows the truth's everywhere (BVH: piecewise-linear between strikes).
    pose_err = np.abs((got["pose"] - truth["pose"] + 0.5) % 1.0 - 0.5)
    assert np.median(pose_err) <= 0.02 and pose_err.max() <= 0.06
    for key in ("anchors", "complement_anchors"):
        assert got[key]
        if len(got[key]) == len(truth[key]):  # (an anchor at either end of the shot may come or go)
            assert max(abs(a - b) for a, b in zip(got[key], truth[key])) <= 2
    assert outcome.quality["lr_confidence"] > 0.9
    assert (shot / "report" / "recognize_similarity.png").read_bytes()[:4] == b"\x89PNG"
    assert len(outcome.per_frame["p_sim"]) == FRAMES


def test_composed_walker_moves_with_the_video_walker(shot_root):
    """Over the truth, the recognize layer's animation puts the joints where the walker is."""
    from pipeline.usd.camera import read_camera
    from pipeline.usd.walker import joint_world_positions
    from pipeline.validate import failing, validate_stage

    case = CASES[0]
    shot = make_shot(shot_root, case, None)
    _, stage = run_stage(shot)
    truth_stage = Usd.Stage.Open(str(shot / "truth.usda"))
    frames = range(FRAMES)
    ours = joint_world_positions(stage, frames)
    true = joint_world_positions(truth_stage, frames)
    cam = read_camera(truth_stage, 320, 240, frames)
    err = np.array([np.linalg.norm(cam.project(ours[k], k)[0] - cam.project(true[k], k)[0], axis=1) for k in frames])
    walker_px = np.median([np.ptp(cam.project(true[k], k)[0][:, 1]) for k in frames])
    # Ankles (joints 8 and 11) within 5 % of the walker's joint span in the image, median.
    assert np.median(err[:, [8, 11]]) < 0.05 * walker_px
    assert np.median(err) < 0.03 * walker_px
    # The stage still meets the contract with the recognize layer on top (saved, as a capture's).
    from pxr import Sdf

    from pipeline.usd.stage import set_root_metadata

    (shot / "recognized.usda").unlink(missing_ok=True)
    root = Sdf.Layer.CreateNew(str(shot / "recognized.usda"))
    set_root_metadata(root, 30.0, FRAMES)
    root.subLayerPaths = ["./layers/recognize.usda", "./layers/truth.usda", "./layers/model.usda"]
    root.Save()
    findings = failing(validate_stage(shot / "recognized.usda"))
    assert findings == [], "\n".join(str(f) for f in findings)
