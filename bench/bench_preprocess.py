"""Benchmark (not a test): the whole preprocess stage through `walkcap capture`, speed and memory.

1. Speed: `walkcap capture` of the Sports2D clip (1768×994, 230 frames, static camera) at the
   default processing size (640×360), the preprocess stage alone; frames per second of the
   stage as run.json records it (decoding excluded: it is the runner's, once per capture),
   median over `--runs`.
2. Memory: a 1-minute clip (1800 frames at 30 fps, 640×360, the Sports2D clip played forwards
   and backwards) and a 20-second one (600 frames) made from it; the peak resident memory of the
   whole `walkcap capture` process tree (ru_maxrss of the children) for each. Memory that does
   not grow with the number of frames shows as equal peaks.
Every run is a fresh subprocess. The load average at the start is recorded (the machine is
shared). Results go to bench/results/preprocess.json.

    python bench/bench_preprocess.py [--runs 3] [--skip-memory]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CLIP = ROOT.parent / "shared" / "data" / "video" / "sports2d_demo.mp4"
RUNNER = """
import sys
import pipeline.capture_config as cc
from stages.preprocess import SPEC
cc.capture_stages = lambda: [SPEC]
from pipeline.cli import main
sys.exit(main(sys.argv[1:]))
"""


def capture_preprocess(video: Path, out: Path) -> tuple[dict, float, int]:
    """Run preprocess alone on `video` in a child; (its run.json stage entry, wall s, peak RSS KiB)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-c", RUNNER, "capture", str(video), "-o", str(out)], cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    run = json.loads((out / "run.json").read_text())
    return run["stages"]["preprocess"], wall, max(peak, before)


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
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "preprocess.json"))
    args = ap.parse_args()
    if not CLIP.is_file():
        print(f"bench_preprocess: {CLIP} not found (needs ../shared/data)", file=sys.stderr)
        return 1
    result: dict = {"load_average": os.getloadavg(), "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fps, walls = [], []
        for r in range(args.runs):
            entry, wall, _ = capture_preprocess(CLIP, tmp / f"speed{r}")
            fps.append(entry["fps"])
            walls.append(wall)
            print(f"run {r}: preprocess {entry['fps']:.1f} fps ({entry['seconds']:.2f} s), capture wall {wall:.1f} s")
        result["speed"] = {"clip": CLIP.name, "frames": 230, "processing_size": [640, 360],
                           "fps_median": statistics.median(fps), "fps_best": max(fps), "fps_runs": fps,
                           "capture_wall_s_median": statistics.median(walls)}
        print(f"preprocess at 640x360: median {statistics.median(fps):.1f} fps, best {max(fps):.1f} fps")
        if not args.skip_memory:
            result["memory"] = {}
            for frames in (600, 1800):
                video = tmp / f"long{frames}.mp4"
                make_long_clip(video, frames)
                # A fresh interpreter per size: ru_maxrss of children is a running maximum.
                code = (f"import sys; sys.path.insert(0, {str(ROOT)!r}); from bench.bench_preprocess import "
                        f"capture_preprocess; from pathlib import Path; e, w, p = capture_preprocess("
                        f"Path({str(video)!r}), Path({str(tmp / f'mem{frames}')!r})); print(e['fps'], w, p)")
                out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, capture_output=True, text=True)
                stage_fps, wall, peak_kib = out.stdout.split()
                result["memory"][str(frames)] = {"peak_rss_mib": round(int(peak_kib) / 1024, 1),
                                                 "preprocess_fps": float(stage_fps), "capture_wall_s": float(wall)}
                print(f"{frames} frames (640x360): peak RSS {int(peak_kib) / 1024:.0f} MiB, "
                      f"preprocess {float(stage_fps):.1f} fps")
                video.unlink()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
