"""OpenCV's own thread pool, set for a block of work and put back after.

The capture stages keep both cores busy with threads of their own (workers, read-ahead) or run
many small OpenCV calls (a remap of a few thousand points); OpenCV splitting each call over
its pool as well only adds handovers. Measured on the real clip with `bench/ab_stage.py`:
preprocess took 19 % less CPU and 2 % less wall with single-threaded OpenCV (`--base
<1343073> --pairs 6`, an idle host, the same layer).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def opencv_threads(count: int) -> Iterator[None]:
    """cv2.setNumThreads(count) for the block; the process-wide setting is restored after."""
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(count)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


__all__ = ["opencv_threads"]
