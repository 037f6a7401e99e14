"""Benchmark (not a test): wall time of `walkcap synth` per camera mode and size.

    python bench/bench_synth.py [--frames 120] [--repeats 3] [--variant auto]

Prints a table and writes bench/results/synth.json (median of the repeats; the machine, the
Mitsuba variant and the library versions recorded). Each run is a fresh process, as a user
would run it, so the figure includes imports and Dr.Jit's kernel compilation.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--variant", default="auto")
    ap.add_argument("--cameras", default="static,panzoom")
    ap.add_argument("--sizes", default="320x240,640x360")
    args = ap.parse_args()
    rows = []
    for size in args.sizes.split(","):
        for camera in args.cameras.split(","):
            times = []
            for _ in range(args.repeats):
                with tempfile.TemporaryDirectory() as tmp:
                    start = time.monotonic()
                    subprocess.run(
                        [sys.executable, "-m", "pipeline.cli", "synth", "-o", f"{tmp}/shot", "--frames", str(args.frames),
                         "--size", size, "--camera", camera, "--variant", args.variant],
                        check=True, capture_output=True,
                    )
                    times.append(time.monotonic() - start)
            times.sort()
            median = times[len(times) // 2]
            rows.append({"size": size, "camera": camera, "frames": args.frames, "median_s": round(median, 2),
                         "fps": round(args.frames / median, 2), "runs_s": [round(t, 2) for t in times]})
            print(f"{size:>9}  {camera:>8}  {args.frames} frames  median {median:6.2f} s  ({args.frames / median:5.1f} fps)")
    from importlib.metadata import version

    from renders.variants import choose_variant

    report = {
        "bench": "synth",
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "python": platform.python_version()},
        "variant": choose_variant(args.variant),
        "versions": {p: version(p) for p in ("mitsuba", "drjit", "usd-core", "av", "numpy")},
        "rows": rows,
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "synth.json").write_text(json.dumps(report, indent=1) + "\n")
    print(f"variant {report['variant']}; wrote {RESULTS / 'synth.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
