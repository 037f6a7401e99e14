"""Run `walkcap capture` in this process with each stage instrumented (bench helper, not a test).

    python bench/capture_probe.py STAGES.json [--profile DIR] -- VIDEO -o OUT [capture options]

Everything after `--` goes to `walkcap capture` unchanged. Each capture stage's `run` is wrapped
(the stage list that `pipeline.capture_config.capture_stages` returns, replaced in this process
only) to record, per stage: wall seconds, CPU seconds of this process (user + system, all
threads: torch's, OpenCV's and Dr.Jit's workers included) and the process's peak resident set
size once the stage is done (VmHWM, a high-water mark: the stage that raises it is the one
that needs the memory). The record goes to STAGES.json when the capture ends, with the
torch thread count and the capture's exit code. With `--profile DIR`, each stage also runs
under its own cProfile (DIR/<stage>.prof, readable with pstats).

The runner's own `seconds` in run.json also include saving the stage's layer; these do not.
"""

from __future__ import annotations

import cProfile
import dataclasses
import json
import os
import resource
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def _hwm_mib() -> float:
    """This process's peak resident set (VmHWM), MiB. Not ru_maxrss: Linux carries the parent's
    peak over fork and exec into it, so a large launcher would show up here."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def main(argv: list[str]) -> int:
    if "--" not in argv or not argv or argv[0].startswith("-"):
        print(__doc__, file=sys.stderr)
        return 2
    sep = argv.index("--")
    own, capture_args = argv[:sep], argv[sep + 1:]
    record_path = Path(own[0])
    profile_dir = Path(own[own.index("--profile") + 1]) if "--profile" in own else None
    if profile_dir is not None:
        profile_dir.mkdir(parents=True, exist_ok=True)

    import pipeline.capture_config as cc
    from pipeline.cli import main as cli_main

    stages: dict[str, dict] = {}
    original = cc.capture_stages

    def wrap(spec):
        def run(ctx):
            prof = cProfile.Profile() if profile_dir is not None else None
            t0, c0 = time.monotonic(), _cpu_s()
            if prof is not None:
                prof.enable()
            try:
                return spec.run(ctx)
            finally:
                if prof is not None:
                    prof.disable()
                    prof.dump_stats(str(profile_dir / f"{spec.name}.prof"))
                stages[spec.name] = {
                    "wall_s": time.monotonic() - t0,
                    "cpu_s": _cpu_s() - c0,
                    "maxrss_after_mib": _hwm_mib(),
                }
        return dataclasses.replace(spec, run=run)

    cc.capture_stages = lambda: [wrap(s) for s in original()]
    t0, c0 = time.monotonic(), _cpu_s()
    rc = cli_main(["capture", *capture_args])
    torch = sys.modules.get("torch")
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    record = {
        "rc": rc,
        "stages": stages,
        "main_wall_s": time.monotonic() - t0,
        "main_cpu_s": _cpu_s() - c0,
        "self_maxrss_mib": _hwm_mib(),
        "children_cpu_s": children.ru_utime + children.ru_stime,
        "children_ru_maxrss_mib": children.ru_maxrss / 1024,  # includes this process's peak at their fork
        "torch_threads": torch.get_num_threads() if torch is not None else None,
        "cuda": bool(torch.cuda.is_available()) if torch is not None else None,
        "affinity": sorted(os.sched_getaffinity(0)),
    }
    record_path.write_text(json.dumps(record, indent=1) + "\n")
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
