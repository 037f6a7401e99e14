"""End to end: `walkcap synth` makes a shot, `walkcap compare` scores its truth stage against its
own video (high), a stage one frame late (clearly lower), and refuses videos that do not fit."""

from __future__ import annotations

import json

import pytest
from pxr import Sdf

from pipeline.cli import main
from pipeline.video import VideoWriter, iter_frames

pytestmark = pytest.mark.slow

FRAMES = 24
SIZE = "160x120"


@pytest.fixture(scope="module")
def synth_shot(tmp_path_factory):
    root = tmp_path_factory.mktemp("compare_synth")
    shot = root / "shot"
    assert main(["synth", "-o", str(shot), "--frames", str(FRAMES), "--size", SIZE, "--camera", "panzoom"]) == 0
    return shot


def _late_stage(shot) -> str:
    """A root layer next to truth.usda that shows truth frame k-1 at time code k (layer offset +1)."""
    truth = Sdf.Layer.FindOrOpen(str(shot / "truth.usda"))
    late = Sdf.Layer.CreateNew(str(shot / "late.usda"))
    for key in ("timeCodesPerSecond", "framesPerSecond", "startTimeCode", "endTimeCode", "defaultPrim"):
        setattr(late, key, getattr(truth, key))
    late.pseudoRoot.SetInfo("upAxis", truth.pseudoRoot.GetInfo("upAxis"))
    late.pseudoRoot.SetInfo("metersPerUnit", truth.pseudoRoot.GetInfo("metersPerUnit"))
    late.subLayerPaths.append("./truth.usda")
    late.subLayerOffsets[0] = Sdf.LayerOffset(1.0, 1.0)
    late.Save()
    return str(shot / "late.usda")


def _run(argv, capsys) -> tuple[int, str, str]:
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_truth_stage_matches_its_own_video_and_a_late_one_does_not(synth_shot, capsys):
    shot = synth_shot
    code, out, err = _run(["compare", str(shot / "truth.usda"), str(shot / "video.mp4")], capsys)
    assert code == 0, err
    result = json.loads((shot / "compare" / "compare.json").read_text())
    assert str(shot / "compare" / "compare.json") in out
    s = result["summary"]["all"]
    # The video was rendered from this stage (16 spp, x264 CRF 6 4:4:4): only encoding and
    # sampling noise separate them. Measured here: about 44 dB whole frame.
    assert s["psnr"]["median"] > 40.0 and s["psnr"]["min"] > 38.0
    assert s["psnr_walker_box"]["median"] > 36.0
    assert s["ssim"]["median"] > 0.98
    assert s["delta_e"]["median"] < 2.0
    assert result["fully_visible_source"] == "stage" and result["size"] == [160, 120]
    assert result["masks"] == {"walker": None, "movers": None} and s["iou"]["count"] == 0

    late = _late_stage(shot)
    code, _, err = _run(["compare", late, str(shot / "video.mp4"), "-o", str(shot / "late_cmp")], capsys)
    assert code == 0, err
    bad = json.loads((shot / "late_cmp" / "compare.json").read_text())["summary"]["all"]
    assert bad["psnr"]["median"] < s["psnr"]["median"] - 8.0
    assert bad["psnr_walker_box"]["median"] < s["psnr_walker_box"]["median"] - 8.0
    assert bad["delta_e"]["median"] > s["delta_e"]["median"] + 2.0


def test_videos_that_do_not_fit_exit_3(synth_shot, tmp_path, capsys):
    shot = synth_shot
    short = tmp_path / "short.mp4"
    with VideoWriter(short, 160, 120, 30.0, crf=6, pix_fmt="yuv444p") as vw:
        for k, frame in enumerate(iter_frames(shot / "video.mp4")):
            if k < FRAMES - 3:
                vw.write(frame)
    small = tmp_path / "small.mp4"
    assert main(["render", str(shot / "truth.usda"), "-o", str(small), "--size", "80x60", "--spp", "1",
                 "--frames", "0:2"]) == 0
    (tmp_path / "text.mp4").write_text("not a video\n")
    cases = [
        (tmp_path / "missing.mp4", "no such video file"),
        (short, f"the video has {FRAMES - 3} frames"),
        (small, "the video is 80x60"),
        (tmp_path / "text.mp4", "not a readable video"),
    ]
    capsys.readouterr()
    for video, needle in cases:
        out = tmp_path / "cmp"
        code, _, err = _run(["compare", str(shot / "truth.usda"), str(video), "-o", str(out)], capsys)
        assert code == 3, err
        assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()
