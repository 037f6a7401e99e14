"""`walkcap render` end to end on make_stage, plus determinism of the render and its files."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.video import DEFAULT_CRF, iter_frames, probe_video
from renders import command
from renders.render import DEFAULT_SPP, render_frames
from tests.support.stages import make_stage
from tests.test_render_helpers import fast_variants


@pytest.fixture(scope="module")
def stage_path(tmp_path_factory):
    return make_stage(tmp_path_factory.mktemp("stage"), frames=6, pan=True)


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_render_to_mp4(stage_path, tmp_path, capsys):
    out = tmp_path / "shot.mp4"
    assert main(["render", str(stage_path), "-o", str(out), "--variant", "scalar_rgb", "--spp", "2"]) == 0
    info = probe_video(out)
    assert (info.width, info.height, info.frame_count, info.codec) == (160, 120, 6, "h264")
    assert info.fps == pytest.approx(30.0)
    assert sum(1 for _ in iter_frames(out)) == 6
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "scalar_rgb" in line and "6 frames 160x120" in line and str(out) in line
    assert [p.name for p in tmp_path.iterdir()] == ["shot.mp4"]  # no temporary left behind


def test_render_png_directory_with_frame_slicing(stage_path, tmp_path):
    out = tmp_path / "frames"
    base = ["render", str(stage_path), "-o", str(out), "--spp", "2", "--variant", "scalar_rgb"]
    assert main([*base, "--frames", "2:5"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["frame_00002.png", "frame_00003.png", "frame_00004.png"]
    assert main([*base, "--frames", "4:"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["frame_00004.png", "frame_00005.png"]  # replaced as a whole
    assert oct(out.stat().st_mode & 0o777) != oct(0o700)


def test_render_exr_frames_are_linear(stage_path, tmp_path):
    from pipeline.images import read_linear

    out = tmp_path / "lin"
    assert main(["render", str(stage_path), "-o", str(out), "--format", "exr", "--frames", "1",
                 "--spp", "2", "--variant", "scalar_rgb", "--size", "80x60"]) == 0
    image = read_linear(out / "frame_00001.exr")
    (_, ref), = list(render_frames(stage_path, frames=range(1, 2), size=(80, 60), spp=2, variant="scalar_rgb"))
    np.testing.assert_allclose(image[:, :, :3], ref, rtol=1e-3, atol=1e-4)  # half precision


@pytest.mark.parametrize("argv, needle", [
    (["--size", "100x100"], "aspect ratio"),
    (["--size", "big"], "WIDTHxHEIGHT"),
    (["--frames", "3:40"], "outside the stage's frames"),
    (["--frames", "4:2"], "selects no frame"),
    (["--frames", "a-b"], "give A:B"),
    (["--spp", "0"], "spp"),
    (["--crf", "60"], "0..51"),
    (["--format", "png"], "--format png is for a frames directory"),
    (["--size", "170x120"], "aspect ratio"),
    (["--size", "161x121"], "even width and height"),  # 4:3 within 0.5 %, but 4:2:0 video needs even sizes
])
def test_bad_requests_exit_2(stage_path, tmp_path, capsys, argv, needle):
    out = tmp_path / "x.mp4"
    code = main(["render", str(stage_path), "-o", str(out), "--variant", "scalar_rgb", *argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert needle in err and "Traceback" not in err
    assert not out.exists()


def test_missing_or_corrupt_stage_exits_3(tmp_path, capsys):
    assert main(["render", str(tmp_path / "nope.usda"), "-o", str(tmp_path / "x.mp4")]) == 3
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\n( this is not usd")
    assert main(["render", str(bad), "-o", str(tmp_path / "x.mp4")]) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("walkcap: error:") == 2


def test_help_defaults_match_the_library():
    assert command.SPP_DEFAULT == DEFAULT_SPP and command.CRF_DEFAULT == DEFAULT_CRF


def test_interrupted_render_leaves_no_output(stage_path, tmp_path, monkeypatch):
    from renders import output

    calls = {"n": 0}
    real = output.encode_srgb8

    def failing(image):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(image)

    monkeypatch.setattr(output, "encode_srgb8", failing)
    for out in (tmp_path / "v.mp4", tmp_path / "frames"):
        calls["n"] = 0
        assert main(["render", str(stage_path), "-o", str(out), "--spp", "1", "--variant", "scalar_rgb"]) == 130
        assert not out.exists()
    assert list(tmp_path.iterdir()) == []


# -- determinism ------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", fast_variants())
def test_same_stage_twice_gives_identical_float_output_across_thread_counts(stage_path, variant):
    """Bit-identical linear floats: twice with 2 threads, and with 1 and 3 threads."""
    def run(threads):
        job = render_frames(stage_path, frames=range(0, 3), spp=3, variant=variant, threads=threads)
        return [image for _, image in job]

    first = run(2)
    for threads in (2, 1, 3):
        again = run(threads)
        assert all(np.array_equal(a, b) for a, b in zip(first, again)), f"threads={threads}"


def test_a_frame_renders_the_same_alone_or_in_a_range(stage_path):
    whole = dict(render_frames(stage_path, spp=2, variant="scalar_rgb"))
    (frame, alone), = list(render_frames(stage_path, frames=range(4, 5), spp=2, variant="scalar_rgb"))
    assert frame == 4 and np.array_equal(alone, whole[4])


def test_cli_renders_are_byte_identical(stage_path, tmp_path):
    for kind in ("a", "b"):
        for out in (tmp_path / kind / "v.mp4", tmp_path / kind / "f"):
            assert main(["render", str(stage_path), "-o", str(out), "--spp", "2", "--threads", "2",
                         "--frames", "0:4"]) == 0
    assert _digest(tmp_path / "a" / "v.mp4") == _digest(tmp_path / "b" / "v.mp4")
    names = sorted(p.name for p in (tmp_path / "a" / "f").iterdir())
    assert len(names) == 4
    for name in names:
        assert _digest(tmp_path / "a" / "f" / name) == _digest(tmp_path / "b" / "f" / name)
