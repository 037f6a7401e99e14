"""Benchmark (not a test): cv2.remap of scattered points laid out as one row against one
column (pipeline.bilinear's layout choice), 1 and 3 float32 channels, the same samples.

    python bench/bench_remap_layout.py
"""

from __future__ import annotations

import sys
import timeit
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    cv2.setNumThreads(1)  # as the stages run it
    rng = np.random.default_rng(0)
    print("channels  points   column us   row us   column/row   same samples")
    for channels in (1, 3):
        shape = (360, 640) if channels == 1 else (360, 640, channels)
        image = rng.random(shape).astype(np.float32)
        for n in (200, 2200, 9000):
            x = (rng.random(n) * 630).astype(np.float32)
            y = (rng.random(n) * 350).astype(np.float32)

            def remap(mx, my, image=image):
                return cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)

            col, row = (x.reshape(-1, 1), y.reshape(-1, 1)), (x.reshape(1, -1), y.reshape(1, -1))
            same = np.array_equal(remap(*col).reshape(n, -1), remap(*row).reshape(n, -1))
            number = max(20, 200_000 // n)
            t_col = min(timeit.repeat(lambda col=col: remap(*col), number=number, repeat=5)) / number * 1e6
            t_row = min(timeit.repeat(lambda row=row: remap(*row), number=number, repeat=5)) / number * 1e6
            print(f"{channels:8d}  {n:6d}   {t_col:9.1f}   {t_row:6.1f}   {t_col / t_row:10.2f}   {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
