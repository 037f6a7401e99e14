"""A fixed reference workload, timed: how fast this machine is right now (bench helper).

    python bench/yardstick.py [--reps N]

This machine is a VM on a shared host, and its speed swings: the same preprocess stage of the
same code ran at a median of 104.5 fps and, twenty minutes later, of 63.4, with the VM itself
idle (bench/results/preprocess_series.json, made with `stage_alone.py --yardstick`). A figure measured
against an absolute target ("≥ 60 fps on this machine") then says as much about the host's hour
as about the code. The yardstick is timed next to each run (`stage_alone.py --yardstick`), so a
series of runs shows whether a slow run was a slow host (the yardstick slowed with it) or the
code.

The workload is the kind of work the capture stages do, on fixed synthetic 640×360 frames:
OpenCV filters and connected components over whole frames, pyramidal Lucas-Kanade on a few
hundred corners, a numpy median, and a Python loop of small-array numpy calls (the
interpreter-bound part of the stages), run by two threads at once (the stages use both cores).
Its time is in seconds (smaller is faster); only ratios between its values mean anything.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from functools import cache

import cv2
import numpy as np

_ITERATIONS = 12
"""Per thread and measurement: about 0.1 s on this machine in a fast hour."""


@cache
def _inputs() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(8)
    base = cv2.GaussianBlur(rng.integers(0, 256, (360, 640, 3), dtype=np.uint8), (0, 0), 2.0)
    moved = np.roll(base, (1, 2), axis=(0, 1))
    gray0 = cv2.cvtColor(base, cv2.COLOR_RGB2GRAY)
    corners = cv2.goodFeaturesToTrack(gray0, 250, 0.01, 8).reshape(-1, 2).astype(np.float32)
    return base, moved, gray0, corners


def _work() -> None:
    base, moved, gray0, corners = _inputs()
    gray1 = cv2.cvtColor(moved, cv2.COLOR_RGB2GRAY)
    for _ in range(_ITERATIONS):
        diff = cv2.absdiff(cv2.GaussianBlur(moved, (0, 0), 1.0), base)
        grown = cv2.dilate(diff.reshape(360, -1), np.ones((3, 3), np.uint8))
        cv2.connectedComponentsWithStats((grown > 40).view(np.uint8), connectivity=8)
        cv2.calcOpticalFlowPyrLK(gray0, gray1, corners, None, winSize=(11, 11), maxLevel=2)
        np.median(diff[::4, ::4])
        x = np.zeros(2)
        for i in range(200):
            x = x + np.array([i, 1.0]) / (1.0 + np.hypot(*x))


def measure(reps: int = 3) -> float:
    """The median over `reps` of the wall seconds two threads take for the workload at once."""
    _inputs()
    times = []
    for _ in range(max(1, reps)):
        threads = [threading.Thread(target=_work) for _ in range(2)]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"yardstick: {measure(args.reps):.4f} s (median of {args.reps})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
