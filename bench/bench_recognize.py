"""Benchmark (not a test): frames per second of the recognize stage at 640×360.

    python bench/bench_recognize.py [--repeats 3] [--threads 1,2] [--device auto]

Inputs, both 640×360:
- sports2d: the real Sports2D demo clip (../shared/data, 230 frames, a woman walking across a
  static camera), decoded once to the processing raster (timed separately: decoding is shared by
  all stages), with the crude walker box of tests/test_recognize_realdata.py as its placement
  and masks; skipped when the data folder is absent;
- painted: a synthetic walk (the model walker painted over a textured background, as in
  tests/test_recognize_core.py), 200 frames, no masks.

For each, `stages.recognize.core.recognize` runs on frames already in memory (the stage's own
work: model templates for every obliquity group, canonical resampling, edges, eq. 8 for all
frames × poses × shifts, the fit), `--repeats` times; the median wall time gives the fps. The
template share is timed on its own. The machine's load average is recorded because these
cores are shared: other processes slow every figure down. Writes bench/results/recognize.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
RESULTS = REPO / "bench" / "results"
SHARED = Path(os.environ.get("WALKCAP_SHARED_DATA", REPO.parent / "shared" / "data"))


def sports2d_input():
    import tempfile

    from pipeline.frames import FrameSource
    from stages.recognize.core import WalkerGeometry
    from stages.recognize.model_walker import ViewGeometry
    from tests.test_recognize_realdata import FOCAL_FULL_PX, crude_walker, robust_line

    video = SHARED / "video" / "sports2d_demo.mp4"
    if not video.is_file():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.monotonic()
        source = FrameSource.open(video, Path(tmp) / "cache", max_size=640)
        frames = np.stack(list(source.frames()))
        decode_s = time.monotonic() - t0
        scale = source.scale_xy[0]
        fps = source.fps
        source.close()
    n, h, w, _ = frames.shape
    masks, col, top, bottom = crude_walker(frames)
    k = np.arange(n)
    sel = (k >= 52) & (k <= 190) & np.isfinite(col)
    ax, bx = robust_line(k[sel], col[sel])
    at, bt = robust_line(k[sel], top[sel])
    ab, bb = robust_line(k[sel], np.minimum(bottom[sel], 0.936 * h))
    height = (ab * k + bb) - (at * k + bt)
    ppm = height / 1.70
    root = np.stack([ax * k + bx, (ab * k + bb) - 0.674 * height], axis=1)
    axes = np.zeros((n, 2, 2))
    axes[:, 0, 0] = -ppm
    axes[:, 1, 1] = -ppm
    f_px = FOCAL_FULL_PX * scale
    view = ViewGeometry(near_side=-1, distance_m=float(f_px / np.median(ppm)))
    geometry = WalkerGeometry(root, axes, (k >= 52) & (k <= 190), view, (root[:, 0] - w / 2) / f_px)
    return {"name": "sports2d", "frames": list(frames), "masks": list(masks), "geometry": geometry, "fps": fps,
            "decode_s": decode_s}


def painted_input():
    from tests.test_recognize_core import synthetic_walk

    frames, _, geometry, _ = synthetic_walk(n=200, period=33.0, phase=0.2, direction=1, size=(640, 360), seed=1)
    return {"name": "painted", "frames": frames, "masks": None, "geometry": geometry, "fps": 30.0, "decode_s": None}


def run_case(inp, threads: int, device: str, repeats: int) -> dict:
    from schemas.body import Body
    from schemas.gait import load_gait_prior
    from stages.recognize.config import RecognizeConfig
    from stages.recognize.core import (
        build_templates,
        group_view,
        obliquity_groups,
        recognize,
        resolve_device,
        torch_threads,
    )

    cfg = RecognizeConfig(threads=threads, device=device)
    body, prior = Body(1.70), load_gait_prior()
    geometry = inp["geometry"]
    n = geometry.frame_count
    groups = np.unique(obliquity_groups(geometry, cfg.obliquity_step))
    times, tmpl = [], []
    res = None
    load_before = os.getloadavg()
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = recognize(iter(inp["frames"]), geometry, body, prior, inp["fps"], cfg,
                        masks=iter(inp["masks"]) if inp["masks"] is not None else None)
        times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        with torch_threads(cfg.threads):
            for g in groups:
                build_templates(prior, body, group_view(geometry.view, int(g), cfg.obliquity_step), cfg,
                                resolve_device(device))
        tmpl.append(time.perf_counter() - t0)
    load_after = os.getloadavg()
    times.sort()
    tmpl.sort()
    median = times[len(times) // 2]
    t_med = tmpl[len(tmpl) // 2]
    return {
        "input": inp["name"], "frames": n, "size": [int(inp["frames"][0].shape[1]), int(inp["frames"][0].shape[0])],
        "masks": inp["masks"] is not None, "threads": threads, "device": str(resolve_device(device)),
        "obliquity_groups": len(groups), "median_s": round(median, 3), "fps": round(n / median, 1),
        "runs_s": [round(t, 3) for t in times], "templates_s": round(t_med, 3),
        "per_frame_ms": round(1000 * max(median - t_med, 0.0) / n, 3),
        "fps_excluding_templates": round(n / max(median - t_med, 1e-9), 1),
        "decode_s": None if inp["decode_s"] is None else round(inp["decode_s"], 2),
        "period_frames": round(res.fit.period_frames, 3), "load_average_before_after": [round(load_before[0], 2), round(load_after[0], 2)],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--output", default=str(RESULTS / "recognize.json"))
    args = ap.parse_args()
    import torch

    inputs = [i for i in (sports2d_input(), painted_input()) if i is not None]
    rows = []
    for inp in inputs:
        for threads in [int(t) for t in args.threads.split(",")]:
            row = run_case(inp, threads, args.device, args.repeats)
            rows.append(row)
            print(f"{row['input']:>9} {row['size'][0]}x{row['size'][1]} {row['frames']} frames  threads {threads}  "
                  f"{row['device']}  groups {row['obliquity_groups']}  median {row['median_s']:.2f} s  "
                  f"{row['fps']:6.1f} fps  (templates {row['templates_s']:.2f} s, {row['per_frame_ms']:.2f} ms/frame; "
                  f"load {row['load_average_before_after']})")
    from importlib.metadata import version

    report = {
        "bench": "recognize",
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "python": platform.python_version(),
                    "cpus": os.cpu_count(), "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None},
        "versions": {p: version(p) for p in ("torch", "kornia", "opencv-contrib-python-headless", "numpy")},
        "note": "fps = frames / median wall time of stages.recognize.core.recognize on decoded frames (templates "
                "included); decoding is shared by all stages and reported apart (decode_s)",
        "rows": rows,
    }
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
