"""Bad video input (issue 7): every damaged, forged or odd file ends in success or exit 3 with one
line, never a traceback, a crash of the interpreter, a hang or a partial output.

The corpus is generated here: 12-frame 64x48 clips in four codecs (H.264/mp4, VP9/webm,
MJPEG/avi, FFV1/mkv), each damaged 76 ways (tests.support.corrupt.mutations: truncation at a
random offset, bit flips in the header and in the body, zeroed, duplicated and random spans;
seeded), plus zero-byte, text, PNG and random-bytes files with video names, headers claiming
100000x100000 and 12000x12000 frames and 10^9 frames, and a variable-frame-rate clip.

The bulk goes through the sandboxed decoder child that `walkcap capture` uses
(pipeline.decode_worker), forked per case from a warm server (tests.support.forkrun), so a
crash or a hang is caught and counted; a sample goes through pipeline.frames.FrameSource.open
(the real child process and the parent's mapping of its outcome) and through the `walkcap
capture` CLI. Counts are printed (`pytest -s`).
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from pipeline.decode_worker import DEFAULT_ADDRESS_SPACE_BYTES
from pipeline.errors import BadInputError
from pipeline.frames import DEFAULT_MAX_FRAME_PIXELS, DEFAULT_MAX_FRAMES, FrameSource
from tests.support import corrupt
from tests.support.forkrun import REPO, run_cases

PER_CODEC = 76
"""Damaged copies per codec: 4 x 76 = 304 corrupted videos."""
SEED = 20261218
CASE_TIMEOUT_S = 30.0
"""A 12-frame clip decodes in well under a second; a case that takes 30 s is a hang."""
VFR_PTS_MS = [0, 40, 70, 130, 140, 200, 260, 270, 330, 420, 430, 500]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> list[dict]:
    """[{"id", "path", "family"}]: every case in its own directory (its cache goes next to it)."""
    root = tmp_path_factory.mktemp("bad_video")
    rng = random.Random(SEED)
    cases: list[dict] = []

    def add(name: str, family: str, data: bytes, suffix: str) -> None:
        d = root / name
        d.mkdir()
        path = d / f"input{suffix}"
        path.write_bytes(data)
        cases.append({"id": name, "path": path, "family": family})

    for codec, (_, _, suffix, _, _) in corrupt.CODECS.items():
        clean = corrupt.write_clip(root / f"clean_{codec}{suffix}", codec)
        data = clean.read_bytes()
        add(f"{codec}-clean", "clean", data, suffix)
        for i, (kind, bad) in enumerate(corrupt.mutations(data, rng, PER_CODEC)):
            add(f"{codec}-{kind}-{i:02d}", kind, bad, suffix)

    mjpeg = (root / "clean_mjpeg.avi").read_bytes()
    add("zero-bytes", "not-video", b"", ".mp4")
    add("text-as-mp4", "not-video", b"this is not a video\n" * 200, ".mp4")
    add("png-as-mp4", "not-video", corrupt.png_bytes(), ".mp4")
    add("random-as-mkv", "not-video", random.Random(1).randbytes(6000), ".mkv")
    add("random-as-avi", "not-video", b"RIFF" + random.Random(2).randbytes(4000), ".avi")
    add("y4m-100000x100000", "huge", corrupt.y4m_header_only(100_000, 100_000), ".y4m")
    add("y4m-12000x12000", "huge", corrupt.y4m_header_only(12_000, 12_000), ".y4m")
    ffv1 = corrupt.write_clip(root / "ffv1_256.mkv", "ffv1", frames=2, width=256, height=256).read_bytes()
    add("mkv-pixelwidth-65535", "huge", corrupt.patch_mkv_size(ffv1, (256, 256), (65535, 65535)), ".mkv")
    add("mkv-pixelwidth-12000", "huge", corrupt.patch_mkv_size(ffv1, (256, 256), (12000, 12000)), ".mkv")
    add("avi-header-100000x100000", "huge", corrupt.patch_avi_size(mjpeg, 100_000, 100_000), ".avi")
    add("avi-claims-1e9-frames", "huge", corrupt.patch_avi_frames(mjpeg, 1_000_000_000), ".avi")
    vfr = corrupt.write_clip(root / "vfr.mkv", "h264", pts_ms=VFR_PTS_MS).read_bytes()
    add("vfr-mkv", "vfr", vfr, ".mkv")
    return cases


def _worker_argv(case: dict) -> list[str]:
    cache = case["path"].parent / "cache" / "frames.rgb8"
    cache.parent.mkdir(exist_ok=True)
    return [str(case["path"]), str(cache), "--frames", ":", "--max-size", "0",
            "--max-frame-pixels", str(DEFAULT_MAX_FRAME_PIXELS), "--max-frames", str(DEFAULT_MAX_FRAMES)]


def _outcome_problems(case: dict, rec: dict) -> list[str]:
    """What is wrong with one case's outcome ([] when it is a success or one clear exit 3)."""
    problems = []
    if rec["timeout"]:
        return [f"hang (killed after {CASE_TIMEOUT_S:.0f} s)"]
    if rec["signal"] is not None:
        return [f"the decoder died of signal {rec['signal']}"]
    lines = [ln for ln in rec["stderr"].splitlines() if ln.strip()]
    cache_dir = case["path"].parent / "cache"
    leftovers = sorted(p.name for p in cache_dir.iterdir()) if cache_dir.is_dir() else []
    if rec["rc"] == 0:
        result = [json.loads(ln) for ln in rec["stdout"].splitlines() if ln.startswith("{")]
        info = next(m["info"] for m in result if "info" in m)
        decoded = next(m["result"]["decoded"] for m in result if "result" in m)
        expected = decoded * info["proc_width"] * info["proc_height"] * 3
        if leftovers != ["frames.rgb8"] or (cache_dir / "frames.rgb8").stat().st_size != expected:
            problems.append(f"success but the cache is not exactly {decoded} frames: {leftovers}")
        if lines:
            problems.append(f"success with {len(lines)} stderr line(s): {lines[:2]}")
    elif rec["rc"] == 3:
        if len(lines) != 1 or not lines[0].startswith("walkcap-error: "):
            problems.append(f"exit 3 without exactly one error line: {lines[:3]}")
        if leftovers:
            problems.append(f"exit 3 left a partial output: {leftovers}")
    else:
        problems.append(f"exit {rec['rc']}: {lines[-3:]}")
    return problems


def test_every_bad_video_ends_in_success_or_one_line_exit_3(corpus: list[dict], tmp_path: Path) -> None:
    cases = [{"id": c["id"], "argv": _worker_argv(c), "timeout": CASE_TIMEOUT_S,
              "address_space": DEFAULT_ADDRESS_SPACE_BYTES} for c in corpus]
    records = run_cases("pipeline.decode_worker:_child", cases, tmp_path / "forkrun",
                        preload=("pipeline.decode_worker", "pipeline.video", "pipeline.frames", "pipeline.atomic"))
    assert set(records) == {c["id"] for c in corpus}
    by_id = {c["id"]: c for c in corpus}
    problems = {cid: p for cid, rec in records.items() if (p := _outcome_problems(by_id[cid], rec))}

    counts = Counter((by_id[cid]["family"], "ok" if rec["rc"] == 0 else f"exit {rec['rc']}")
                     for cid, rec in records.items())
    corrupted = [c for c in corpus if c["family"] not in ("clean", "not-video", "huge", "vfr")]
    print(f"\nbad-video corpus: {len(records)} cases run ({len(corrupted)} corrupted across "
          f"{len(corrupt.CODECS)} codecs), {sum(r['rc'] == 0 for r in records.values())} ok, "
          f"{sum(r['rc'] == 3 for r in records.values())} exit 3, {len(problems)} failures; "
          f"slowest case {max(r['seconds'] for r in records.values()):.2f} s")
    for (family, outcome), n in sorted(counts.items()):
        print(f"  {family:12s} {outcome:7s} {n}")
    assert len(corrupted) >= 300
    assert not problems, "\n".join(f"{k}: {v}" for k, v in sorted(problems.items())[:20])

    # The specials end the way they must, not only in "success or exit 3".
    for cid in ("zero-bytes", "text-as-mp4", "png-as-mp4", "random-as-mkv", "y4m-100000x100000",
                "y4m-12000x12000", "mkv-pixelwidth-65535", "mkv-pixelwidth-12000", "avi-claims-1e9-frames"):
        assert records[cid]["rc"] == 3, (cid, records[cid]["stderr"])
    for cid in ("y4m-12000x12000", "mkv-pixelwidth-12000"):
        assert "limits.max_frame_pixels" in records[cid]["stderr"], records[cid]["stderr"]
    assert "limits.max_frames" in records["avi-claims-1e9-frames"]["stderr"]
    for codec in corrupt.CODECS:
        assert records[f"{codec}-clean"]["rc"] == 0, records[f"{codec}-clean"]["stderr"]
    # A header the frames contradict: MJPEG decodes the 64x48 JPEGs the AVI holds; an honest success.
    assert records["avi-header-100000x100000"]["rc"] == 0


def test_variable_frame_rate_clip_decodes_every_frame_at_its_average_rate(corpus: list[dict], tmp_path) -> None:
    case = next(c for c in corpus if c["id"] == "vfr-mkv")
    src = FrameSource.open(case["path"], tmp_path / "cache")
    try:
        assert src.frame_count == len(VFR_PTS_MS)
        assert src.size == (64, 48)
        assert len(list(src.frames())) == len(VFR_PTS_MS)
    finally:
        src.close()


SAMPLE = ("h264-truncate-00", "vp9-flip-header-01", "mjpeg-zero-chunk-03", "ffv1-dup-chunk-04",
          "zero-bytes", "y4m-12000x12000")


@pytest.mark.parametrize("cid", SAMPLE)
def test_sample_through_frame_source_api(corpus: list[dict], tmp_path: Path, cid: str) -> None:
    """The real path: FrameSource.open runs the child with its rlimits and maps its outcome."""
    case = next(c for c in corpus if c["id"] == cid)
    cache = tmp_path / "cache"
    try:
        src = FrameSource.open(case["path"], cache)
    except BadInputError as exc:
        assert "\n" not in str(exc) and str(case["path"]) in str(exc)
        assert not list(cache.iterdir())
        return
    try:
        assert src.frame_count >= 2 and len(list(src.frames())) == src.frame_count
    finally:
        src.close()


CLI_SAMPLE = ("zero-bytes", "text-as-mp4", "h264-truncate-12", "y4m-100000x100000", "mkv-pixelwidth-12000")


@pytest.mark.parametrize("cid", CLI_SAMPLE)
def test_sample_through_the_capture_cli(corpus: list[dict], tmp_path: Path, cid: str) -> None:
    case = next(c for c in corpus if c["id"] == cid)
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "capture", str(case["path"]), "-o", str(out)],
                          check=False, cwd=REPO, capture_output=True, text=True, timeout=120)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 3, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("walkcap: error: "), lines
    assert not out.exists()


def test_frame_caps_are_capture_settings(corpus: list[dict], tmp_path: Path) -> None:
    """`--set limits.max_frame_pixels=N` / `limits.max_frames=N` refuse a clean clip from its header."""
    case = next(c for c in corpus if c["id"] == "h264-clean")
    for key, value in (("max_frame_pixels", 64 * 48 - 1), ("max_frames", 11)):
        out = tmp_path / key
        proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "capture", str(case["path"]), "-o", str(out),
                               "--set", f"limits.{key}={value}"],
                              check=False, cwd=REPO, capture_output=True, text=True, timeout=120)
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert proc.returncode == 3 and len(lines) == 1 and f"limits.{key}" in lines[0], proc.stderr
        assert not out.exists()
