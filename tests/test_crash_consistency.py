"""Crash consistency of `walkcap capture` (issue 7): SIGKILL at 50 random points across its stages.

A 40-frame 160x120 synthetic shot is captured once without interruption (the baseline; its
duration T sets the kill delays). Then 50 captures are killed with SIGKILL (the process group:
the capture and its decoder child, as an out-of-memory kill or a crash would) after a seeded
random delay in [0, T):

- 25 into a fresh run directory, each attempt after the first with `--resume` in the same
  directory (a new one once an attempt completed before its kill). After each kill the
  directory holds nothing new: it is absent, or holds neither run.json nor walker.usda (it must
  not look like a finished run), or it is a complete run with the baseline's layers.
- 25 over a copy of the baseline, re-running every stage with a changed shared setting
  (`--resume --set walker_height_m=H`, H new each time). After each kill the previous
  complete state is intact: every file run.json lists has the sha256 it records, and walker.usda
  composes and validates (or the new run completed, and the same holds of it).

Each chain then finishes with `walkcap capture --resume` (default settings), whose layers must be
byte-identical to the baseline's. The two chains run side by side (as do two baseline captures,
which must agree byte for byte, so that T is measured under the same load). The test prints
where the kills landed (the last stage each attempt reported done) and its own duration.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.support.forkrun import REPO

KILLS_FRESH = 25
KILLS_RERUN = 25
SEED = 50
STAGES = ("model", "preprocess", "recognize", "track", "texture")
def changed(i: int) -> list[str]:
    """A walker height no earlier attempt used: every stage of attempt i re-runs and writes other
    bytes (the height scales the placement, the body, every joint track)."""
    return ["--set", f"walker_height_m={1.69 - 0.01 * i:.2f}"]


def _capture(video: Path, run: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "pipeline.cli", "capture", str(video), "-o", str(run), *extra],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )


def _finish(video: Path, run: Path, *extra: str) -> float:
    t0 = time.monotonic()
    proc = _capture(video, run, *extra)
    _, err = proc.communicate(timeout=900)
    assert proc.returncode == 0, err[-2000:]
    return time.monotonic() - t0


def _kill_after(video: Path, run: Path, delay: float, *extra: str) -> tuple[str, int | None]:
    """Start a capture, SIGKILL its process group after `delay` s; (last stage done, exit code
    if it ended by itself first)."""
    proc = _capture(video, run, *extra)
    try:
        proc.wait(timeout=delay)
        ended = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        ended = None
    err = proc.stderr.read() if proc.stderr else ""
    done = [s for s in STAGES if re.search(rf"walkcap capture: {s}: (\d+ frames in|unchanged, skipped)", err)]
    last = done[-1] if done else "start"
    if ended is not None:
        assert ended == 0, f"the capture failed by itself: {err[-1500:]}"
        last = "finished"
    return last, ended


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _complete_and_intact(run: Path) -> list[str]:
    """What is wrong with `run` as a complete run ([] when intact)."""
    from pipeline.errors import WalkcapError
    from pipeline.usd.stage import open_stage
    from pipeline.validate import failing, validate_stage

    problems = []
    try:
        record = json.loads((run / "run.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        return [f"run.json unreadable: {exc}"]
    for name, entry in record.get("stages", {}).items():
        for rel, sha in entry.get("outputs", {}).items():
            p = run / rel
            if not p.is_file():
                problems.append(f"{name}: {rel} is missing")
            elif _sha(p) != sha:
                problems.append(f"{name}: {rel} is not the file run.json records")
    if set(record.get("stages", {})) != set(STAGES):
        problems.append(f"run.json lists stages {sorted(record.get('stages', {}))}")
    try:
        stage = open_stage(run / "walker.usda", confine=True)
        bad = failing(validate_stage(stage, run_dir=run))
        if bad:
            problems.append(f"walker.usda does not validate: {bad[0]}")
        if len(stage.GetRootLayer().subLayerPaths) != len(STAGES):
            problems.append("walker.usda does not sublayer every stage's layer")
    except WalkcapError as exc:
        problems.append(f"walker.usda does not compose: {exc}")
    return problems


def _nothing_new_or_complete(run: Path) -> list[str]:
    if not run.exists():
        return []
    if (run / "run.json").exists():
        return _complete_and_intact(run)
    if (run / "walker.usda").exists():
        return ["walker.usda exists without run.json: the directory looks like a finished run"]
    return []


def _layers(run: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run / "layers").glob("*.usda"))}


def _chain_fresh(video: Path, root: Path, duration: float, rng: random.Random,
                 expected: dict[str, bytes]) -> tuple[Counter, list[str]]:
    """Kill captures into a fresh directory, each attempt resuming the previous one's; a directory
    that an attempt completed (it beat its kill) is checked and left, the next attempt starts anew."""
    landed: Counter = Counter()
    failures = []
    run = root / "0"
    for i in range(KILLS_FRESH):
        extra = ("--resume",) if run.exists() else ()
        last, _ = _kill_after(video, run, rng.uniform(0.0, duration), *extra)
        landed[last] += 1
        if problems := _nothing_new_or_complete(run):
            failures.append(f"fresh kill {i} after {last}: {problems}")
        if (run / "run.json").exists():
            if _layers(run) != expected:
                failures.append(f"fresh attempt {i}: its layers differ from the baseline's")
            run = root / str(i + 1)
    _finish(video, run, *(("--resume",) if run.exists() else ()))
    if _layers(run) != expected:
        failures.append("fresh: the resumed capture's layers differ from the baseline's")
    return landed, failures


def _chain_rerun(video: Path, rerun: Path, duration: float, rng: random.Random) -> tuple[Counter, list[str]]:
    landed: Counter = Counter()
    failures = []
    for i in range(KILLS_RERUN):
        last, _ = _kill_after(video, rerun, rng.uniform(0.0, duration), "--resume", *changed(i))
        landed[last] += 1
        if problems := _complete_and_intact(rerun):
            failures.append(f"rerun kill {i} after {last}: {problems}")
    _finish(video, rerun, "--resume")
    return landed, failures


@pytest.mark.slow
def test_sigkill_at_50_points_leaves_old_or_nothing_and_resume_is_byte_identical(tmp_path: Path) -> None:
    started = time.monotonic()
    shot = tmp_path / "shot"
    subprocess.run([sys.executable, "-m", "pipeline.cli", "synth", "-o", str(shot), "--frames", "40",
                    "--size", "160x120", "--spp", "2"], cwd=REPO, check=True, capture_output=True, timeout=600)
    video = shot / "video.mp4"
    # The two chains run side by side (half the wall time); so do the two baseline captures, so
    # that T, and with it where the kills land, is measured under the same load.
    baselines = [tmp_path / "baseline", tmp_path / "baseline2"]
    with ThreadPoolExecutor(2) as pool:
        duration = max(pool.map(lambda run: _finish(video, run), baselines))
    for run in baselines:
        assert _complete_and_intact(run) == []
    expected = _layers(baselines[0])
    assert _layers(baselines[1]) == expected  # two captures at once are byte-identical too

    rerun = tmp_path / "rerun"
    shutil.copytree(baselines[0], rerun)
    with ThreadPoolExecutor(2) as pool:
        fresh_chain = pool.submit(_chain_fresh, video, tmp_path / "fresh", duration, random.Random(SEED), expected)
        rerun_chain = pool.submit(_chain_rerun, video, rerun, duration, random.Random(SEED + 1))
        (landed_a, failures_a), (landed_b, failures_b) = fresh_chain.result(), rerun_chain.result()
    failures = failures_a + failures_b
    if _layers(rerun) != expected:
        failures.append("rerun: the resumed capture's layers differ from the baseline's")

    landed = landed_a + landed_b
    total = time.monotonic() - started
    print(f"\ncrash consistency: {KILLS_FRESH + KILLS_RERUN} SIGKILLs (two chains side by side; baseline capture "
          f"{duration:.1f} s), last stage done at the kill: {dict(sorted(landed.items()))}; {len(failures)} "
          f"failures; test took {total:.0f} s")
    assert not failures, "\n".join(failures[:20])
    assert sum(landed.values()) == KILLS_FRESH + KILLS_RERUN
