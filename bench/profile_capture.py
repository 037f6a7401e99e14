"""Profile one whole `walkcap capture` (not a test): the hotspots of each stage, for the team.

    python bench/profile_capture.py [VIDEO] [--top 10] [--max-size PX] [--profiler auto|py-spy|cprofile]
                                    [--py-spy PATH] [--out bench/results/profile_capture.json]

VIDEO defaults to the real clip (../shared/data/video/sports2d_demo.mp4). The capture runs in a
child (bench/capture_probe.py) pinned to the same two cores as bench_scale.py.

Profilers:
- py-spy (default when found: --py-spy, $WALKCAP_PY_SPY or PATH; it need not be installed in
  walkcap's venv: `pip download py-spy --no-deps` and unzip the wheel's scripts/py-spy). It
  samples every thread (preprocess computes mover masks and the pursuit in worker threads,
  which cProfile does not see) at 100 Hz without stopping the process. Each sample goes to the
  stage whose code is on its stack; a hotspot is the innermost walkcap function of the stack
  (its "own" samples: itself and the library calls it makes), listed with its hottest line and
  the library function most of those samples were in.
- cProfile (fallback): each stage under its own profiler, main thread only; hotspots by own
  time (a C function such as cv2.remap or a torch op is its own entry). Its overhead inflates
  Python-heavy code: read the ranking, not the absolute seconds.

Per stage it prints and records the `--top` hotspots, and the stage's wall and CPU seconds
(uninstrumented figures: bench_scale.py).
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO.parent / "shared" / "data" / "video" / "sports2d_demo.mp4"
PROBE = REPO / "bench" / "capture_probe.py"
STAGES = ("preprocess", "recognize", "track", "texture")


def _where(func: tuple[str, int, str]) -> str:
    path, line, name = func
    if path == "~" or not path:
        return name  # a C function: "<built-in method cv2.remap>" and the like
    p = Path(path)
    try:
        rel = p.resolve().relative_to(REPO)
        return f"{rel}:{line}({name})"
    except ValueError:
        parts = p.parts
        short = "/".join(parts[parts.index("site-packages") + 1:]) if "site-packages" in parts else p.name
        return f"{short}:{line}({name})"


def top_functions(prof: Path, top: int) -> tuple[float, list[dict]]:
    stats = pstats.Stats(str(prof))
    total = stats.total_tt
    rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    out = []
    for func, (cc, nc, tt, ct, _callers) in rows:
        out.append({"function": _where(func), "tottime_s": round(tt, 3), "share": round(tt / total, 3) if total else None,
                    "cumtime_s": round(ct, 3), "calls": nc, "primitive_calls": cc})
    return total, out


OWN = ("stages/", "pipeline/", "renders/", "schemas/")
_FRAME = re.compile(r"^(?P<func>.*) \((?P<file>[^()]*?):(?P<line>\d+)\)$")
_STAGE = re.compile(r"\(stages/(\w+)/")


def _parse_frame(frame: str) -> tuple[str, str, int] | None:
    m = _FRAME.match(frame)
    return (m["func"], m["file"], int(m["line"])) if m else None


def spy_hotspots(raw: Path, top: int) -> dict:
    """py-spy's raw (collapsed) stacks → per stage: samples and the `top` innermost walkcap
    functions by samples, each with its hottest line and its commonest library leaf."""
    per_stage: dict[str, dict] = {}
    for line in raw.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        n = int(count)
        m = _STAGE.search(stack)
        stage = m.group(1) if m else "other (start-up, decode, runner, validation)"
        entry = per_stage.setdefault(stage, {"samples": 0, "funcs": {}})
        entry["samples"] += n
        frames = [f for f in (_parse_frame(x) for x in stack.split(";")) if f is not None]
        own = [f for f in frames if f[1].startswith(OWN)]
        if not own:
            key, where, leaf = ("(no walkcap frame)", "", frames[-1][0] if frames else "?")
        else:
            func, file, lineno = own[-1]
            key, where = f"{file}:{func}", f"{file}:{lineno}"
            leaf = frames[-1][0] + f" ({frames[-1][1]})" if frames[-1] is not own[-1] else "(its own lines, or C code they call)"
        f = entry["funcs"].setdefault(key, {"samples": 0, "lines": {}, "leaves": {}})
        f["samples"] += n
        f["lines"][where] = f["lines"].get(where, 0) + n
        f["leaves"][leaf] = f["leaves"].get(leaf, 0) + n
    out = {}
    for stage, entry in per_stage.items():
        ranked = sorted(entry["funcs"].items(), key=lambda kv: kv[1]["samples"], reverse=True)[:top]
        out[stage] = {"samples": entry["samples"], "top": [
            {"function": key, "samples": f["samples"], "share": round(f["samples"] / entry["samples"], 3),
             "hottest_line": max(f["lines"], key=f["lines"].get),
             "mostly_in": max(f["leaves"], key=f["leaves"].get),
             "mostly_in_share": round(max(f["leaves"].values()) / f["samples"], 2)}
            for key, f in ranked]}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("video", nargs="?", default=str(CLIP))
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--max-size", type=int, default=None)
    ap.add_argument("--profiler", choices=("auto", "py-spy", "cprofile"), default="auto")
    ap.add_argument("--py-spy", default=os.environ.get("WALKCAP_PY_SPY") or shutil.which("py-spy"),
                    help="the py-spy executable (default $WALKCAP_PY_SPY, then PATH)")
    ap.add_argument("--rate", type=int, default=100, help="py-spy samples per second")
    ap.add_argument("--cores", default=None, help="CPU ids, e.g. 0,1 (default: the first two allowed)")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "profile_capture.json"))
    args = ap.parse_args(argv)
    if not Path(args.video).is_file():
        print(f"profile_capture: {args.video} not found", file=sys.stderr)
        return 1
    use_spy = args.profiler == "py-spy" or (args.profiler == "auto" and args.py_spy)
    if use_spy and not (args.py_spy and Path(args.py_spy).is_file()):
        print("profile_capture: py-spy not found (give --py-spy PATH, or --profiler cprofile)", file=sys.stderr)
        return 1
    cores = [int(c) for c in args.cores.split(",")] if args.cores else sorted(os.sched_getaffinity(0))[:2]
    os.sched_setaffinity(0, cores)
    with tempfile.TemporaryDirectory(prefix="walkcap-profile-") as tmp:
        tmp = Path(tmp)
        cmd = [sys.executable, str(PROBE), str(tmp / "probe.json")]
        if not use_spy:
            cmd += ["--profile", str(tmp / "prof")]
        cmd += ["--", args.video, "-o", str(tmp / "run")]
        if args.max_size:
            cmd += ["--max-size", str(args.max_size)]
        if use_spy:
            cmd = [args.py_spy, "record", "--rate", str(args.rate), "--nonblocking", "--threads", "--subprocesses",
                   "--format", "raw", "--output", str(tmp / "spy.txt"), "--", *cmd]
        load_before = list(os.getloadavg())
        t0 = time.monotonic()
        done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=False)
        wall = time.monotonic() - t0
        if done.returncode != 0 or not (tmp / "run" / "run.json").is_file():
            print(f"profile_capture: the capture failed: {done.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
            return 1
        probe = json.loads((tmp / "probe.json").read_text())
        run = json.loads((tmp / "run" / "run.json").read_text())
        n = run["input"]["frames"][1] - run["input"]["frames"][0]
        result = {"video": Path(args.video).name, "frames": n, "processing_size": run["input"]["processing_size"],
                  "cores": cores, "load_before": load_before, "load_after": list(os.getloadavg()), "wall_s": wall,
                  "profiler": (f"py-spy {args.rate} Hz, all threads, non-blocking" if use_spy
                               else "cProfile, one per stage, main thread only"), "stages": {}}
        spy = spy_hotspots(tmp / "spy.txt", args.top) if use_spy else {}
        for name in STAGES:
            st = probe["stages"].get(name, {})
            entry = {"wall_s": st.get("wall_s"), "cpu_s": st.get("cpu_s")}
            if use_spy:
                if name not in spy:
                    continue
                entry.update(spy.pop(name))
            else:
                prof = tmp / "prof" / f"{name}.prof"
                if not prof.is_file():
                    continue
                entry["profiled_s"], entry["top"] = top_functions(prof, args.top)
            result["stages"][name] = entry
        if spy:
            result["outside_stages"] = {k: v["samples"] for k, v in spy.items()}
    print(f"profile of walkcap capture {result['video']} ({n} frames at "
          f"{'x'.join(map(str, result['processing_size']))}), {result['profiler']}, cores {cores}, load "
          f"{load_before[0]:.2f}->{result['load_after'][0]:.2f}")
    for name, st in result["stages"].items():
        print(f"\n{name}: wall {st['wall_s']:.1f} s, CPU {st['cpu_s']:.1f} s (profiled)")
        if use_spy:
            print(f"  {'share':>6} {'samples':>8}  function (hottest line) -> mostly in")
            for t in st["top"]:
                print(f"  {100 * t['share']:5.1f}% {t['samples']:>8}  {t['function']} ({t['hottest_line']}) -> "
                      f"{t['mostly_in']} {100 * t['mostly_in_share']:.0f}%")
        else:
            print(f"  {'own s':>7} {'share':>6} {'cum s':>7} {'calls':>8}  function")
            for t in st["top"]:
                print(f"  {t['tottime_s']:7.2f} {100 * t['share']:5.1f}% {t['cumtime_s']:7.2f} {t['calls']:>8}  "
                      f"{t['function']}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
