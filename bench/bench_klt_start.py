"""How much KLT's answer depends on where it starts (the registration's SPECULATION_PX).

    python bench/bench_klt_start.py [VIDEO] [--frames 60] [--offsets 0.25 0.5 1.0]

The registration tracks a frame's corners from a prediction made before the last frame's
refinement finished, and uses that flow when the final prediction is within SPECULATION_PX.
This tracks the first frame's Shi-Tomasi corners into every 5th of the next `--frames` frames
of the real clip twice, once from the corners' own positions and once from them shifted by
each offset (in a random direction per frame), with the registration's KLT settings, and
prints how far apart the two answers land (median, p90, p99, max, px).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
CLIP = REPO.parent / "shared" / "data" / "video" / "sports2d_demo.mp4"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("video", nargs="?", type=Path, default=CLIP)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--offsets", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    args = ap.parse_args()

    from pipeline.frames import FrameSource
    from stages.preprocess.config import RegistrationConfig

    cfg = RegistrationConfig()
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        source = FrameSource.open(args.video, Path(tmp), max_size=640)
        grey = [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for _, f in zip(range(args.frames), source.frames())]
    key = grey[0]
    corners = cv2.goodFeaturesToTrack(key, 4 * cfg.max_corners, cfg.corner_quality, 8, blockSize=5)
    corners = corners.reshape(-1, 2)[:cfg.max_corners].astype(np.float32)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, cfg.klt_iterations, 0.01)
    win = (cfg.klt_window, cfg.klt_window)

    def track(frame: np.ndarray, start: np.ndarray):
        return cv2.calcOpticalFlowPyrLK(key, frame, corners, start.copy(), winSize=win, maxLevel=cfg.klt_levels,
                                        criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)[:2]

    rng = np.random.default_rng(0)
    print(f"{args.video.name}: {len(corners)} corners, frames 1..{len(grey) - 1} step 5")
    for offset in args.offsets:
        gaps = []
        for frame in grey[1::5]:
            p0, s0 = track(frame, corners)
            angle = rng.uniform(0, 2 * np.pi)
            p1, s1 = track(frame, corners + np.float32([np.cos(angle), np.sin(angle)]) * offset)
            ok = (s0[:, 0] == 1) & (s1[:, 0] == 1)
            gaps.append(np.linalg.norm(p0[ok] - p1[ok], axis=1))
        d = np.concatenate(gaps)
        print(f"start {offset:.2f} px apart: answers apart median {np.median(d):.4f}, p90 {np.percentile(d, 90):.4f}, "
              f"p99 {np.percentile(d, 99):.4f}, max {d.max():.3f} px")


if __name__ == "__main__":
    main()
