"""The mover tracker alone, timed on a finished run's mover masks (bench helper, not a test).

    python bench/bench_tracker.py RUN [--reps N] [--tree CHECKOUT]

RUN is a finished `walkcap capture` of a STATIC-camera shot (the real Sports2D clip is one):
its mover masks (`masks/movers.mkv`) are cut into blobs once (`movers.blobs`, as preprocess's
mover pass does), then `walker_select.MoverTracker.update` is timed over all frames, N times,
with the identity homography (a static camera's; a moving camera's run is refused, since the
tracker would then link other tracks). Prints the best time per frame, the tracks made and the
walker chosen. `--tree` runs another checkout's tracker on the same blobs, to compare two
versions: their track and walker lines must agree.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--tree", type=Path, default=REPO, help="the walkcap checkout whose tracker runs")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(args.tree.resolve()))

    import numpy as np

    from pipeline.mask_video import iter_masks
    from stages.preprocess.config import PreprocessConfig
    from stages.preprocess.movers import blobs
    from stages.preprocess.walker_select import MoverTracker

    run = json.loads((args.run / "run.json").read_text())
    notes = run["stages"]["preprocess"].get("notes", [])
    if not notes or "camera model 'static'" not in notes[0]:
        print(f"{args.run}: not a static-camera run ({notes[:1]}); the tracker needs its homographies", file=sys.stderr)
        return 2
    fps = float(run["input"]["fps"])
    cfg = PreprocessConfig().walker
    found = [blobs(mask, k) for k, mask in enumerate(iter_masks(args.run / "masks" / "movers.mkv"))]
    eye = np.eye(3)
    best = float("inf")
    for _ in range(max(1, args.reps)):
        tracker = MoverTracker(fps, cfg)
        t0 = time.perf_counter()
        for k, frame_blobs in enumerate(found):
            tracker.update(k, frame_blobs, eye)
        best = min(best, time.perf_counter() - t0)
    walker = tracker.select(len(found))
    print(f"tracker ({args.tree}): {1e3 * best / len(found):.3f} ms a frame (best of {args.reps}), "
          f"{len(found)} frames, {sum(map(len, found))} blobs")
    print(f"  tracks: {len(tracker.tracks)}, frames per track {[len(t.observations) for t in tracker.tracks]}")
    print(f"  walker: present in {int(np.sum(walker.present))} frames, fully visible in "
          f"{int(np.sum(walker.fully_visible))}, walking score {walker.walking_score:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
