"""`walkcap compare` and renders.compare_run on make_stage: a video rendered from the stage scores
near-exact, a capture-style run directory brings its size, masks and flags, bad inputs exit 3."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.mask_video import MaskWriter
from pipeline.video import VideoWriter
from renders import compare_command, compare_run
from renders.render import render_frames
from renders.silhouette import render_silhouettes
from tests.support.stages import make_stage

VARIANT = "scalar_rgb"  # no JIT start-up in the fast tier
SPP = 2
FRAMES = 6


def _write_video(path, frames, size=None, pix_fmt="yuv444p"):
    """Encode linear frames (iterable of (k, image)) losslessly (crf 0, 4:4:4)."""
    frames = list(frames)
    h, w = frames[0][1].shape[:2]
    with VideoWriter(path, w, h, 30.0, crf=0, pix_fmt=pix_fmt) as vw:
        for _, image in frames:
            vw.write_linear(image)


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    """A stage, a lossless video rendered from it at the same spp, and its silhouettes."""
    root = tmp_path_factory.mktemp("compare_shot")
    stage = make_stage(root / "stage", frames=FRAMES, pan=True)
    renders = list(render_frames(stage, spp=SPP, variant=VARIANT))
    _write_video(root / "video.mp4", renders)
    # The same shot one frame late: frame k shows frame k-1 (the first frame repeated).
    _write_video(root / "late.mp4", [renders[0]] + renders[:-1])
    _write_video(root / "short.mp4", renders[:-1])
    _write_video(root / "small.mp4", list(render_frames(stage, spp=1, variant=VARIANT, size=(80, 60))))
    (root / "notavideo.mp4").write_text("hello")
    return {"root": root, "stage": stage, "video": root / "video.mp4"}


def _compare(shot, video, out, **kw):
    # The videos were rendered by render_frames (independent sampler): compare the same way, so
    # that a video of the stage is met by the very same samples.
    return compare_run.compare_stage(shot["stage"], video, out, spp=SPP, variant=VARIANT, sampler="independent", **kw)


@pytest.fixture(scope="module")
def good(shot):
    """The stage compared with the video rendered from it: (result, output directory)."""
    out = shot["root"] / "good"
    return _compare(shot, shot["video"], out), out


def test_a_video_rendered_from_the_stage_scores_near_exact(good):
    result, out = good
    s = result["summary"]["all"]
    # Same renderer, same samples: only the 8-bit and Y'CbCr round trip of the video is left.
    assert s["psnr"]["min"] > 45.0
    assert s["psnr_walker_box"]["min"] > 40.0
    assert s["ssim"]["min"] > 0.99
    assert s["delta_e"]["max"] < 1.0
    assert s["iou"]["count"] == 0 and all(v is None for v in result["per_frame"]["iou"])
    assert result["per_frame"]["frame"] == list(range(FRAMES))
    # make_stage authors no walkcap:walker:fullyVisible: no flags, no fully-visible summary.
    assert result["fully_visible_source"] is None and result["per_frame"]["fully_visible"] is None
    assert result["summary"]["fully_visible"] is None
    assert all(b is not None for b in result["per_frame"]["walker_box"])
    assert sorted(p.name for p in out.iterdir()) == ["compare.json", "compare_metrics.png", "contact_sheet.png"]
    assert json.loads((out / "compare.json").read_text()) == result
    assert result["format"] == "walkcap-compare" and result["version"] == 1
    assert result["size"] == [160, 120] and result["render"]["spp"] == SPP
    assert result["render"]["sampler"] == "independent"


def test_a_shot_one_frame_late_scores_clearly_lower(shot, good, tmp_path):
    good = good[0]["summary"]["all"]
    late = _compare(shot, shot["root"] / "late.mp4", tmp_path / "late")
    # Frame 0 is the same in both; every other frame is one step of pan and walk off.
    assert late["per_frame"]["psnr"][0] > 45.0
    assert late["summary"]["all"]["psnr"]["median"] < good["psnr"]["median"] - 15
    assert late["summary"]["all"]["psnr_walker_box"]["median"] < good["psnr_walker_box"]["median"] - 15


def test_frames_and_size_options(shot, tmp_path):
    result = compare_run.compare_stage(shot["stage"], shot["video"], tmp_path / "sub", frames=range(2, 5),
                                       size=(80, 60), spp=16, variant=VARIANT)
    assert result["frames"] == [2, 5] and result["per_frame"]["frame"] == [2, 3, 4]
    assert result["size"] == [80, 60]
    assert result["outputs"]["contact_frames"] == [2, 3, 4]
    assert result["summary"]["all"]["psnr"]["min"] > 30.0


def test_video_frames_are_downsized_in_linear_light(tmp_path):
    # Alternating black and white columns: the area average is 0.5 in linear light (sRGB code
    # 188), not the 0.5 code value (0.214 linear) that averaging code values would give.
    rgb8 = np.zeros((120, 160, 3), np.uint8)
    rgb8[:, ::2] = 255
    with VideoWriter(tmp_path / "cols.mp4", 160, 120, 30.0, crf=0, pix_fmt="yuv444p") as vw:
        vw.write(rgb8)
        vw.write(rgb8[:, ::-1])
    frames = list(compare_run._video_frames(tmp_path / "cols.mp4", 1, 1, (80, 60)))
    assert len(frames) == 1 and frames[0].shape == (60, 80, 3)
    assert frames[0] == pytest.approx(np.full((60, 80, 3), 0.5), abs=0.01)


def test_run_directory_brings_size_masks_and_flags(shot, tmp_path):
    """A capture-like run dir: run.json (processing size, fully-visible flags) and masks/."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(shot["stage"].parent, run)
    flags = [True, True, False, True, True, True]
    (run / "run.json").write_text(json.dumps({
        "input": {"file": "video.mp4", "width": 160, "height": 120, "declared_frames": FRAMES,
                  "frames": [0, FRAMES], "processing_size": [80, 60]},
        "stages": {"preprocess": {"per_frame": {"walker_fully_visible": flags}}},
    }))
    (run / "masks").mkdir()
    with MaskWriter(run / "masks" / "walker.mkv", 80, 60, 30.0) as mw:
        for _, m in render_silhouettes(run / "walker.usda", size=(80, 60), spp=SPP, variant=VARIANT):
            mw.write(m)
    argv = ["compare", str(run / "walker.usda"), str(shot["video"]), "--spp", str(SPP), "--variant", VARIANT]
    assert main(argv) == 0
    result = json.loads((run / "compare" / "compare.json").read_text())
    assert result["run_dir"] == str(run) and result["size"] == [80, 60]
    assert result["masks"]["walker"] == str(run / "masks" / "walker.mkv") and result["masks"]["movers"] is None
    assert result["fully_visible_source"] == "run.json" and result["per_frame"]["fully_visible"] == flags
    # The masks are the silhouettes the compare renders itself at spp 2: the same pixels.
    assert result["per_frame"]["iou"] == [1.0] * FRAMES
    assert result["summary"]["fully_visible"]["psnr"]["count"] == 5
    assert all(v > 0 for v in result["per_frame"]["detected_px"])


def test_cli_prints_a_summary_table_and_the_output(shot, tmp_path, capsys):
    out = tmp_path / "cli"
    argv = ["compare", str(shot["stage"]), str(shot["video"]), "-o", str(out), "--spp", str(SPP),
            "--variant", VARIANT, "--frames", "0:3"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    for needle in ("PSNR whole frame", "PSNR background", "PSNR walker box", "SSIM", "silhouette IoU",
                   "ΔE2000", str(out / "compare.json"), "frames 0..2 at 160x120"):
        assert needle in text, text
    assert compare_command.SPP_DEFAULT == compare_run.DEFAULT_SPP


@pytest.mark.parametrize("video, needle", [
    ("missing.mp4", "no such video file"),
    ("notavideo.mp4", "not a readable video"),
    ("short.mp4", "the video has 5 frames"),
    ("small.mp4", "the video is 80x60"),
])
def test_bad_inputs_exit_3_with_one_line_and_no_output(shot, tmp_path, capsys, video, needle):
    out = tmp_path / "bad"
    code = main(["compare", str(shot["stage"]), str(shot["root"] / video), "-o", str(out),
                 "--variant", VARIANT, "--spp", "1"])
    err = capsys.readouterr().err
    assert code == 3, err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_bad_requests_exit_2(shot, tmp_path, capsys):
    base = ["compare", str(shot["stage"]), str(shot["video"]), "-o", str(tmp_path / "x"), "--variant", VARIANT]
    for extra, needle in ((["--frames", "3:40"], "outside the stage's frames"),
                          (["--size", "100x100"], "aspect ratio"),
                          (["--masks", str(tmp_path / "nomasks")], "not a directory")):
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_missing_stage_exits_3(shot, tmp_path, capsys):
    assert main(["compare", str(tmp_path / "none.usda"), str(shot["video"])]) == 3
    assert "no such USD file" in capsys.readouterr().err


def test_silhouette_leaves_nothing_behind_and_matches_the_walker(shot, tmp_path):
    sil = render_silhouettes(shot["stage"], frames=range(2), spp=SPP, variant=VARIANT, work_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []  # the throw-away layers are gone once the scene is loaded
    masks = [m for _, m in sil]
    assert len(masks) == 2 and masks[0].shape == (120, 160) and masks[0].dtype == bool
    # The walker covers a plausible part of the frame, and the background does not count.
    assert 0.01 < masks[0].mean() < 0.3
    assert not (masks[0] == masks[1]).all()  # it walks
