"""Benchmark (not a test): `walkcap render` throughput per Mitsuba variant and raster size.

For each size (default 320x240 and 640x360) it renders a stage, by default one made by
`tests.support.stages.make_stage` at that size (12-part walker, textured background, panning
and zooming camera), with every Mitsuba variant that works on this machine, several times,
and reports the median:
- setup: opening the stage, reading it and loading the Mitsuba scene (`render_frames` call);
- first frame: includes Dr.Jit kernel compilation (cached on disk across processes);
- fps: frames per second over the remaining frames (per-frame scene update + render, the
  steady state a long shot sees).
It prints a table and writes JSON (default bench/results/render.json) with the machine, the
library versions, the settings and every run.

    python bench/bench_render.py [--stage STAGE] [--sizes 320x240,640x360] [--frames 24]
                                 [--runs 3] [--spp 4] [--variants scalar_rgb,llvm_ad_rgb]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict:
    import av
    import drjit
    import mitsuba
    import numpy
    import OpenImageIO
    from pxr import Usd

    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return {
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "versions": {
            "mitsuba": mitsuba.__version__,
            "drjit": drjit.__version__,
            "usd": ".".join(map(str, Usd.GetVersion())),
            "numpy": numpy.__version__,
            "av": av.__version__,
            "OpenImageIO": OpenImageIO.__version__,
        },
        "git_commit": commit,
    }


def parse_size(text: str) -> tuple[int, int]:
    w, h = text.lower().split("x")
    return int(w), int(h)


def stage_for(size: tuple[int, int], frames: int, given: str | None, workdir: Path) -> tuple[Path, tuple[int, int]]:
    """The stage to render at `size` (made to measure unless one is given) and the raster to use."""
    if given:
        from pipeline.usd.stage import open_stage
        from renders.render import camera_aspect

        aspect = camera_aspect(open_stage(given))
        width = size[0]
        height = int(round(width / aspect / 2.0)) * 2
        return Path(given), (width, height)
    from tests.support.stages import make_stage

    directory = workdir / f"stage_{size[0]}x{size[1]}"
    return make_stage(directory, frames=frames, width=size[0], height=size[1], pan=True), size


def bench_once(stage: Path, size: tuple[int, int], variant: str, spp: int, frames: int | None) -> dict:
    from renders.render import render_frames

    t0 = time.perf_counter()
    job = render_frames(stage, frames=None if frames is None else range(0, frames), size=size, spp=spp, variant=variant)
    setup = time.perf_counter() - t0
    times = []
    t = time.perf_counter()
    for _ in job:
        now = time.perf_counter()
        times.append(now - t)
        t = now
    steady = times[1:] or times
    return {
        "setup_s": setup,
        "first_frame_s": times[0],
        "fps": len(steady) / sum(steady),
        "frames": len(times),
        "variant": job.variant,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stage", help="render this stage instead of make_stage ones")
    parser.add_argument("--sizes", default="320x240,640x360")
    parser.add_argument("--frames", type=int, default=24, help="frames per run")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--spp", type=int, default=4)
    parser.add_argument("--variants", default="", help="comma-separated (default: every working one)")
    parser.add_argument("--out", default=str(REPO / "bench" / "results" / "render.json"))
    args = parser.parse_args(argv)

    from renders.variants import PREFERENCE, probe_variant

    probes = {v: probe_variant(v) for v in PREFERENCE}
    chosen = [v for v in args.variants.split(",") if v] or [v for v in PREFERENCE if probes[v].works]
    sizes = [parse_size(s) for s in args.sizes.split(",") if s]
    info = machine_info()
    results = []
    with tempfile.TemporaryDirectory(prefix="walkcap-bench-") as tmp:
        for size in sizes:
            stage, raster = stage_for(size, args.frames, args.stage, Path(tmp))
            for variant in chosen:
                runs = [bench_once(stage, raster, variant, args.spp, args.frames) for _ in range(args.runs)]
                results.append({
                    "size": f"{raster[0]}x{raster[1]}",
                    "variant": variant,
                    "spp": args.spp,
                    "median_fps": statistics.median(r["fps"] for r in runs),
                    "median_setup_s": statistics.median(r["setup_s"] for r in runs),
                    "median_first_frame_s": statistics.median(r["first_frame_s"] for r in runs),
                    "runs": runs,
                })

    print(f"walkcap render benchmark: {info['cpu']} ({info['cpu_count']} cores, load {info['load_average_at_start']}), "
          f"mitsuba {info['versions']['mitsuba']}, drjit {info['versions']['drjit']}, "
          f"{args.frames} frames x {args.runs} runs, {args.spp} spp")
    print(f"{'size':>9}  {'variant':<12} {'fps':>7} {'ms/frame':>9} {'setup s':>8} {'1st frame s':>12}")
    for r in results:
        print(f"{r['size']:>9}  {r['variant']:<12} {r['median_fps']:7.1f} {1000 / r['median_fps']:9.1f} "
              f"{r['median_setup_s']:8.2f} {r['median_first_frame_s']:12.3f}")
    for v, p in probes.items():
        if not p.works:
            print(f"  ({v} not available: {p.detail[:100]})")

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "benchmark": "walkcap render",
        "command": " ".join([Path(sys.argv[0]).name, *(argv if argv is not None else sys.argv[1:])]),
        "machine": info,
        "settings": {"frames": args.frames, "runs": args.runs, "spp": args.spp,
                     "stage": args.stage or "tests.support.stages.make_stage(pan=True) at each size"},
        "unavailable_variants": {v: p.detail for v, p in probes.items() if not p.works},
        "results": results,
    }
    out.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
