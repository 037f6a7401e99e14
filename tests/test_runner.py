"""The capture runner: layer order, run.json, resume by digests, atomic outputs."""

import json
from dataclasses import dataclass, field, replace

import numpy as np
import pytest
from pxr import Usd

from pipeline.model_layer import MODEL_SPEC
from pipeline.runner import StageOutcome, StageSpec, capture
from pipeline.usd.camera import author_camera
from pipeline.usd.shot_info import author_shot_info
from pipeline.video import VideoWriter


@dataclass(frozen=True)
class DummyConfig:
    offset: float = 0.0


@dataclass(frozen=True)
class DummyCapture:
    max_size: int = 64
    walker_height_m: float = 1.7
    preprocess: DummyConfig = field(default_factory=DummyConfig)


CALLS: list[str] = []


def run_dummy(ctx):
    from pipeline.camera_model import CameraTrack, look_at

    CALLS.append(ctx.name)
    n = ctx.source.frame_count
    frames = list(ctx.source.frames())
    assert len(frames) == n and frames[0].shape == (48, 64, 3)
    w, h = ctx.source.info.width, ctx.source.info.height
    mats = np.stack([look_at(np.array([ctx.config.offset, 1.0, 5.0]), np.array([ctx.config.offset, 1.0, 0.0]))] * n)
    author_camera(ctx.stage, CameraTrack(w, h, mats, np.full(n, 100.0), w / 2, h / 2))
    author_shot_info(ctx.stage, w, h, ctx.source.fps, n, ctx.source.path.name)
    tex = ctx.run_dir / "textures" / "x.txt"
    tex.parent.mkdir(exist_ok=True)
    tex.write_text("x")
    return StageOutcome(files=("textures/x.txt",), quality={"score": 1.0}, warnings=("just a test",))


SPEC = StageSpec("preprocess", 1, run_dummy, "preprocess")


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    path = tmp_path_factory.mktemp("v") / "clip.mp4"
    rng = np.random.default_rng(0)
    with VideoWriter(path, 128, 96, 25.0) as vw:
        for _ in range(10):
            vw.write(rng.integers(0, 255, (96, 128, 3), dtype=np.uint8))
    return path


def test_capture_writes_layers_root_and_run_json(tmp_path, video):
    CALLS.clear()
    out = tmp_path / "run"
    record = capture(video, out, DummyCapture(), [SPEC], MODEL_SPEC)
    assert CALLS == ["preprocess"]
    stage = Usd.Stage.Open(str(out / "walker.usda"))
    assert stage.GetRootLayer().subLayerPaths == ["./layers/preprocess.usda", "./layers/model.usda"]
    assert stage.GetTimeCodesPerSecond() == 25 and stage.GetEndTimeCode() == 9
    assert stage.GetPrimAtPath("/Shot/Camera") and stage.GetPrimAtPath("/Shot/Walker/Skel")
    saved = json.loads((out / "run.json").read_text())
    assert saved == json.loads(json.dumps(record))
    assert saved["stages"]["preprocess"]["status"] == "done"
    assert saved["stages"]["preprocess"]["warnings"] == ["just a test"]
    assert saved["input"]["processing_size"] == [64, 48]
    assert saved["validation"]["partial"] is True and saved["validation"]["errors"] == []
    assert not [p for p in out.rglob(".walkcap-tmp-*")]


def test_resume_skips_unchanged_stages_and_reruns_changed_ones(tmp_path, video):
    out = tmp_path / "run"
    capture(video, out, DummyCapture(), [SPEC], MODEL_SPEC)
    first = (out / "layers" / "preprocess.usda").read_bytes()
    CALLS.clear()
    record = capture(video, out, DummyCapture(), [SPEC], MODEL_SPEC, resume=True)
    assert CALLS == [] and record["stages"]["preprocess"]["status"] == "skipped"
    assert (out / "layers" / "preprocess.usda").read_bytes() == first
    changed = replace(DummyCapture(), preprocess=DummyConfig(offset=1.0))
    record = capture(video, out, changed, [SPEC], MODEL_SPEC, resume=True)
    assert CALLS == ["preprocess"] and record["stages"]["preprocess"]["status"] == "done"
    # A file that no longer matches its recorded digest forces a rerun too.
    (out / "textures" / "x.txt").write_text("tampered")
    CALLS.clear()
    capture(video, out, changed, [SPEC], MODEL_SPEC, resume=True)
    assert CALLS == ["preprocess"]


def test_layers_are_byte_identical_across_runs(tmp_path, video):
    a, b = tmp_path / "a", tmp_path / "b"
    capture(video, a, DummyCapture(), [SPEC], MODEL_SPEC)
    capture(video, b, DummyCapture(), [SPEC], MODEL_SPEC)
    for rel in ("walker.usda", "layers/model.usda", "layers/preprocess.usda"):
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_frame_range_and_refusing_foreign_directories(tmp_path, video):
    from pipeline.errors import UsageError

    record = capture(video, tmp_path / "r", DummyCapture(), [SPEC], MODEL_SPEC, frames="2:8")
    assert record["input"]["frames"] == [2, 8]
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="not a walkcap run"):
        capture(video, foreign, DummyCapture(), [SPEC], MODEL_SPEC)
    with pytest.raises(UsageError, match="--frames"):
        capture(video, tmp_path / "r2", DummyCapture(), [SPEC], MODEL_SPEC, frames="5:99")


def _failing(ctx):
    from pipeline.errors import BadInputError

    raise BadInputError("no walker here")


FAILING = StageSpec("preprocess", 1, _failing, "preprocess")


def test_a_failed_capture_leaves_nothing_new(tmp_path, video):
    from pipeline.errors import BadInputError

    fresh = tmp_path / "fresh"
    with pytest.raises(BadInputError, match="no walker"):
        capture(video, fresh, DummyCapture(), [FAILING], MODEL_SPEC)
    assert not fresh.exists()  # a directory it created is removed

    done = tmp_path / "done"
    capture(video, done, DummyCapture(), [SPEC], MODEL_SPEC)
    before = {p: p.read_bytes() for p in done.rglob("*") if p.is_file()}
    with pytest.raises(BadInputError):
        capture(video, done, DummyCapture(), [FAILING], MODEL_SPEC)
    after = {p: p.read_bytes() for p in done.rglob("*") if p.is_file()}
    assert after == before  # the earlier run is intact: root, layers, run.json, textures


def test_later_stages_warm_up_in_a_thread_once_a_stage_runs(tmp_path, video):
    import threading

    seen: list[tuple[str, bool]] = []

    def warm(name):
        def hook():
            seen.append((name, threading.current_thread() is not threading.main_thread()))
            if name == "bad":
                raise ImportError("no such library")  # ignored: the stage reports it itself
        return hook

    later = replace(SPEC, name="track", warm_up=warm("later"))
    bad = replace(SPEC, name="recognize", warm_up=warm("bad"))
    out = tmp_path / "run"
    capture(video, out, DummyCapture(), [SPEC, bad, later], MODEL_SPEC)
    # The model runs first: every stage after it warms up, in order, off the main thread.
    assert seen == [("bad", True), ("later", True)]
    seen.clear()
    capture(video, out, DummyCapture(), [SPEC, bad, later], MODEL_SPEC, resume=True)
    assert seen == []  # nothing ran, so nothing warmed up


def test_a_full_capture_warms_the_stages_up_while_the_decoder_runs(tmp_path, video, monkeypatch):
    from pipeline import frames

    decoding = {"now": False}
    opened = frames.FrameSource.open.__func__

    def open_(cls, *a, **k):
        decoding["now"] = True
        try:
            return opened(cls, *a, **k)
        finally:
            decoding["now"] = False

    monkeypatch.setattr(frames.FrameSource, "open", classmethod(open_))
    seen = []
    late = replace(SPEC, name="track", warm_up=lambda: seen.append(decoding["now"]))
    capture(video, tmp_path / "run", DummyCapture(), [SPEC, late], MODEL_SPEC)
    assert seen == [True]  # during the decode: the child works, this process waits for it
