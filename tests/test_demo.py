"""`walkcap demo` and its embedded clip.

The clip is checked in the fast tier (what the docs say it is), rebuilt from the Sports2D
original in the real-data tier (`python -m pipeline.make_demo_clip --check`: same bytes), and
the whole demo (capture → compare → report) runs in the slow tier.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import pytest

from pipeline.cli import main

ASSETS = Path(resources.files("pipeline")) / "assets"


def test_embedded_clip_is_the_documented_cut():
    from pipeline import make_demo_clip
    from pipeline.video import probe_video

    clip = ASSETS / "demo_walk.mp4"
    info = probe_video(clip)
    assert (info.width, info.height, info.fps) == (*make_demo_clip.SIZE, 30.0)
    assert info.frame_count == make_demo_clip.STOP_FRAME - make_demo_clip.FIRST_FRAME == 120
    assert info.codec == "h264"
    assert clip.stat().st_size < 1_500_000
    notice = (ASSETS / "LICENSE-Sports2D.txt").read_text(encoding="utf-8")
    assert "BSD 3-Clause" in notice and "demo_walk.mp4" in notice and "pipeline.make_demo_clip" in notice
    assert f"source frames {make_demo_clip.FIRST_FRAME} to {make_demo_clip.STOP_FRAME - 1}" in notice


@pytest.mark.realdata
def test_embedded_clip_is_rebuilt_byte_for_byte(shared_data, tmp_path):
    from pipeline import make_demo_clip

    source = shared_data / "video" / "sports2d_demo.mp4"
    assert make_demo_clip.main(["--source", str(source), "-o", str(ASSETS / "demo_walk.mp4"), "--check"]) == 0


@pytest.mark.slow
def test_demo_runs_capture_compare_and_report(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    for rel in ("walker.usda", "run.json", "layers/texture.usda", "compare/compare.json",
                "compare/contact_sheet.png", "compare/compare_metrics.png", "report/index.html",
                "report/report.json", "report/recognize_similarity.png"):
        assert (out / rel).is_file(), rel
    for rel in ("walker.usda", "report/index.html", "compare/compare.json"):
        assert str(out / rel) in printed
    assert "walkcap render" in printed
    run = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert run["input"]["file"] == "demo_walk.mp4"
    assert {s["status"] for s in run["stages"].values()} == {"done"}
    report = json.loads((out / "report" / "report.json").read_text(encoding="utf-8"))
    assert {k: v["available"] for k, v in report["sections"].items()} == {k: True for k in report["sections"]}
    assert report["validation"]["ok"]
    compare = json.loads((out / "compare" / "compare.json").read_text(encoding="utf-8"))
    assert report["compare"]["summary"] == compare["summary"]
    assert len(compare["per_frame"]["frame"]) == 120
