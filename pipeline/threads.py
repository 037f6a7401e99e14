"""A library's own thread pool set for a block of work, and put back after.

The capture stages keep both cores busy with threads of their own (workers, read-ahead) or
make many small library calls (a remap of a few thousand points); a library splitting each
call over its own pool as well only adds handovers. Measured on the real clip with
`bench/ab_stage.py`: preprocess took 19 % less CPU and 2 % less wall with single-threaded
OpenCV (`--base <1343073> --pairs 6`, an idle host, the same layer).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def pool_threads(get: Callable[[], int], set_: Callable[[int], object], count: int) -> Iterator[None]:
    """`set_(count)` for the block, the count `get()` gave restored after (count <= 0: unchanged)."""
    if count <= 0:
        yield
        return
    before = get()
    set_(count)
    try:
        yield
    finally:
        set_(before)


def opencv_threads(count: int):
    """OpenCV's pool at `count` threads for the block (`pool_threads`)."""
    import cv2

    return pool_threads(cv2.getNumThreads, cv2.setNumThreads, count)


__all__ = ["opencv_threads", "pool_threads"]
