"""Run one capture stage alone over an existing run directory's lower layers, timed (bench helper).

    python bench/stage_alone.py STAGE RUN VIDEO [--reps N] [--set KEY=VALUE ...] [--max-size PX] [--json FILE]
                                [--tree CHECKOUT] [--yardstick] [--target-fps F]

STAGE is preprocess, recognize, track or texture; RUN a finished `walkcap capture` of VIDEO
(its layers below STAGE, masks and textures are copied to a temporary directory, so RUN is
not touched). The stage runs N times as the runner runs it (its warm-up imports done first);
prints wall and CPU seconds per run, their medians and the load average (`--json FILE`: also as
JSON). `--set` overrides a field of the stage's config section, e.g. `--set
brightness_weight=0.1` for track. With
WALKCAP_STAGE_OUT=FILE, the last run's layer is written to FILE (and its quality figures to
FILE.json): `cmp` two of them to check an optimisation changed no output. With `--yardstick`,
bench/yardstick.py's fixed workload is timed before every run: a long series then shows how much
of its spread is the host's speed (the correlation of the runs' walls with the yardstick).
"""

from __future__ import annotations

import argparse
import ast
import importlib
import json
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import yardstick  # after the path: it lives next to this script

ORDER = ("model", "preprocess", "recognize", "track", "texture")


def _cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("stage", choices=ORDER[1:])
    ap.add_argument("run", type=Path)
    ap.add_argument("video", type=Path)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--max-size", type=int, default=640)
    ap.add_argument("--json", type=Path, help="also write the runs' figures to this JSON file")
    ap.add_argument("--yardstick", action="store_true",
                    help="time bench/yardstick.py's reference workload before every run")
    ap.add_argument("--target-fps", type=float, help="also count the runs at or above this speed")
    ap.add_argument("--tree", type=Path, default=REPO,
                    help="the walkcap checkout whose stages run (default: this one; bench/ab_stage.py passes another)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(args.tree.resolve()))

    from pipeline.capture_config import CaptureConfig
    from pipeline.frames import FrameSource
    from pipeline.progress import FrameProgress
    from pipeline.runner import StageContext, _stage_over, _start_warm_ups

    spec = importlib.import_module(f"stages.{args.stage}").SPEC
    lower = list(ORDER[:ORDER.index(args.stage)])
    capture_cfg = CaptureConfig()
    cfg = getattr(capture_cfg, spec.config_key)
    overrides = dict(kv.split("=", 1) for kv in args.set)
    if overrides:
        cfg = replace(cfg, **{k: type(getattr(cfg, k))(ast.literal_eval(v)) for k, v in overrides.items()})
    tmp = Path(tempfile.mkdtemp(prefix="walkcap-stage-alone-"))
    try:
        (tmp / "layers").mkdir()
        for name in lower:
            shutil.copy(args.run / "layers" / f"{name}.usda", tmp / "layers")
        for sub in ("masks", "textures"):
            if (args.run / sub).is_dir():
                shutil.copytree(args.run / sub, tmp / sub)
        source = FrameSource.open(args.video, tmp / "cache", max_size=args.max_size)
        _start_warm_ups([spec]).join()
        walls, cpus, sticks = [], [], []
        for _ in range(args.reps):
            if args.yardstick:
                sticks.append(yardstick.measure())
            stage, layer = _stage_over(tmp, list(reversed(lower)), args.stage, source.fps, source.frame_count)
            ctx = StageContext(args.stage, source, tmp, stage, layer, cfg, capture_cfg,
                               lambda label: FrameProgress(label, enabled=False))
            t0, c0 = time.monotonic(), _cpu_s()
            outcome = spec.run(ctx)
            walls.append(time.monotonic() - t0)
            cpus.append(_cpu_s() - c0)
        n = source.frame_count
        wall, cpu = statistics.median(walls), statistics.median(cpus)
        print(f"{args.stage}: wall {[round(w, 2) for w in walls]} s, median {wall:.2f} s = {n / wall:.1f} fps; "
              f"CPU median {cpu:.2f} s; load {os.getloadavg()}")
        record = {"stage": args.stage, "frames": n, "wall_s": walls, "cpu_s": cpus, "load": os.getloadavg()}
        if args.target_fps is not None:
            fps = sorted(n / w for w in walls)
            print(f"  fps over the runs: min {fps[0]:.1f}, median {statistics.median(fps):.1f}, max {fps[-1]:.1f}; "
                  f"{sum(f >= args.target_fps for f in fps)} of {len(fps)} at >= {args.target_fps:g}")
        if sticks:
            r = float(np.corrcoef(walls, sticks)[0, 1]) if len(walls) >= 3 else float("nan")
            print(f"  yardstick {[round(y, 4) for y in sticks]} s (median {statistics.median(sticks):.4f}); "
                  f"correlation of wall with it r = {r:.2f}")
            record.update(yardstick_s=sticks, wall_yardstick_correlation=r)
        if args.json:
            args.json.write_text(json.dumps(record))
        out = os.environ.get("WALKCAP_STAGE_OUT")
        if out:
            Path(out).write_text(layer.ExportToString())
            Path(out + ".json").write_text(json.dumps(outcome.quality, indent=1))
        source.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
