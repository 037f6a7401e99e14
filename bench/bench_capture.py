"""Benchmark (not a test): the capture stages through `walkcap capture`, speed and memory.

1. Speed: `walkcap capture` of the Sports2D clip (1768×994, 230 frames, static camera) at the
   default processing size (640×360); frames per second of each stage as run.json records it
   (decoding excluded: it is the runner's, once per capture; a stage's one-time imports, e.g.
   torch for recognize, included), median over `--runs`.
2. Scale: a 20-second (600 frames) and a 1-minute (1800 frames) clip at 640×360 made from it
   (the clip played forwards and backwards): each stage's frames per second (one-time costs
   amortised) and the peak resident memory of the capture process (ru_maxrss of the child;
   the sandboxed decoder is a separate, smaller process).
Every run is a fresh subprocess. The load average at the start is recorded (the machine is
shared). Results go to bench/results/capture.json.

    python bench/bench_capture.py [--runs 3] [--skip-scale] [--stages preprocess|all]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLIP = ROOT.parent / "shared" / "data" / "video" / "sports2d_demo.mp4"
RUNNER = """
import sys, resource
import pipeline.capture_config as cc
if sys.argv[1] == "preprocess":
    from stages.preprocess import SPEC
    cc.capture_stages = lambda: [SPEC]
from pipeline.cli import main
rc = main(sys.argv[2:])
print("PEAK_KIB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
sys.exit(rc)
"""


def run_capture(video: Path, out: Path, stages: str) -> tuple[dict, float, int]:
    """`walkcap capture` of `video` in a child; (run.json's stages, wall s, the child's peak RSS KiB)."""
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-c", RUNNER, stages, "capture", str(video), "-o", str(out)], cwd=ROOT,
                          check=True, capture_output=True, text=True)
    wall = time.monotonic() - t0
    peak = int(done.stdout.split("PEAK_KIB")[1].split()[0])
    run = json.loads((out / "run.json").read_text())
    return {k: v for k, v in run["stages"].items() if k != "model"}, wall, peak


def make_long_clip(path: Path, frames: int) -> None:
    """`frames` frames at 640×360: the Sports2D clip forwards, backwards, forwards, …"""
    sys.path.insert(0, str(ROOT))
    from pipeline.video import VideoWriter, iter_frames

    clip = list(iter_frames(CLIP, size=(640, 360)))
    cycle = clip + clip[-2:0:-1]
    with VideoWriter(path, 640, 360, 30.0) as vw:
        for k in range(frames):
            vw.write(cycle[k % len(cycle)])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--skip-scale", action="store_true")
    ap.add_argument("--stages", choices=("preprocess", "all"), default="all")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "capture.json"))
    args = ap.parse_args()
    if not CLIP.is_file():
        print(f"bench_capture: {CLIP} not found (needs ../shared/data)", file=sys.stderr)
        return 1
    result: dict = {"load_average": os.getloadavg(), "cpus": os.cpu_count(), "stages": args.stages}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        runs = []
        for r in range(args.runs):
            stages, wall, _ = run_capture(CLIP, tmp / f"speed{r}", args.stages)
            runs.append(stages)
            print(f"run {r}: " + ", ".join(f"{k} {v['fps']:.1f} fps ({v['seconds']:.2f} s)" for k, v in stages.items())
                  + f"; capture wall {wall:.1f} s")
        speed = {k: {"fps_median": statistics.median(r[k]["fps"] for r in runs),
                     "fps_best": max(r[k]["fps"] for r in runs)} for k in runs[0]}
        result["speed"] = {"clip": CLIP.name, "frames": 230, "processing_size": [640, 360], "per_stage": speed}
        for k, v in speed.items():
            print(f"{k} at 640x360, 230 frames: median {v['fps_median']:.1f} fps, best {v['fps_best']:.1f} fps")
        if "preprocess" in runs[0]:
            names = [q for q in runs[0]["preprocess"]["quality"] if q.startswith("seconds_")]
            passes = {q[len("seconds_"):]: statistics.median(r["preprocess"]["quality"][q] for r in runs) for q in names}
            result["speed"]["preprocess_passes_s"] = passes
            print("preprocess passes (median s): " + ", ".join(f"{k} {v:.2f}" for k, v in passes.items()))
        if not args.skip_scale:
            result["scale"] = {}
            for frames in (600, 1800):
                video = tmp / f"long{frames}.mp4"
                make_long_clip(video, frames)
                stages, wall, peak = run_capture(video, tmp / f"long{frames}", args.stages)
                result["scale"][str(frames)] = {"peak_rss_mib": round(peak / 1024, 1), "capture_wall_s": round(wall, 2),
                                                "fps": {k: v["fps"] for k, v in stages.items()}}
                print(f"{frames} frames (640x360): peak RSS {peak / 1024:.0f} MiB, "
                      + ", ".join(f"{k} {v['fps']:.1f} fps" for k, v in stages.items()))
                video.unlink()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
