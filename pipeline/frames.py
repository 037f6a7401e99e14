"""The input video as the stages see it: a frame range at processing size, streamed from a cache.

`FrameSource.open` has the sandboxed decoder (`pipeline.decode_worker`) probe and decode the
requested range once, resized (cv2.INTER_AREA) so that the long side is at most `max_size`,
into a raw uint8 cache file; stages then make as many passes as they like over `frames()`,
which reads one frame at a time from that file (memory stays flat in the number of frames;
the operating system's page cache, not the process, holds the file). The cache costs
width × height × 3 bytes per frame on disk (about 0.7 MB at 640×360) and is deleted with
`close()` unless kept.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import UsageError
from pipeline.video import VideoInfo

DEFAULT_MAX_FRAME_PIXELS = 8192 * 8192
DEFAULT_MAX_FRAMES = 108_000
"""An hour at 30 fps."""


def parse_frame_range(text: str | None, frame_count: int) -> tuple[int, int]:
    """'A:B' (Python slice semantics, either side optional) → (start, stop) within the video."""
    if not text or text == ":":
        return 0, frame_count
    try:
        a, b = text.split(":")
        start = int(a) if a.strip() else 0
        stop = int(b) if b.strip() else frame_count
    except ValueError:
        raise UsageError(f"--frames {text!r}: expected A:B, e.g. 0:120") from None
    if start < 0 or stop > frame_count or stop - start < 2:
        raise UsageError(f"--frames {text}: the video has frames 0..{frame_count - 1}; ask for at least 2 of them")
    return start, stop


def processing_size(width: int, height: int, max_size: int | None) -> tuple[int, int]:
    """The processing raster: the long side brought down to `max_size` (never up)."""
    if not max_size or max(width, height) <= max_size:
        return width, height
    if max_size < 32:
        raise UsageError(f"--max-size {max_size}: too small to see a walker; use 32 or more")
    s = max_size / max(width, height)
    return max(int(round(width * s)), 1), max(int(round(height * s)), 1)


@dataclass(frozen=True)
class FrameSource:
    """A decoded frame range of one video, at processing size, in a raw cache file."""

    path: Path
    """The input video."""
    info: VideoInfo
    start: int
    stop: int
    size: tuple[int, int]
    """Processing raster (width, height)."""
    cache: Path

    @classmethod
    def open(
        cls,
        path: str | os.PathLike,
        cache_dir: str | os.PathLike,
        frames: str | None = None,
        max_size: int | None = None,
        max_frame_pixels: int = DEFAULT_MAX_FRAME_PIXELS,
        max_frames: int = DEFAULT_MAX_FRAMES,
        progress: Callable[[int, int], None] | None = None,
        on_spawned: Callable[[], None] | None = None,
    ) -> FrameSource:
        """Probe and decode (in a sandboxed child) into `cache_dir`; BadInputError on bad input.
        `on_spawned`: called once the decoder child runs (`decode_worker.decode_to_cache`)."""
        from pipeline.decode_worker import decode_to_cache
        from pipeline.errors import BadInputError

        path = Path(path)
        if not path.is_file():
            raise BadInputError(f"{path}: no such video file")
        cache_dir = Path(cache_dir)
        cache_dir.mkdir(parents=True, exist_ok=True)
        cache = cache_dir / "frames.rgb8"
        decoded = decode_to_cache(path, cache, frames, max_size, max_frame_pixels, max_frames, progress,
                                  on_spawned=on_spawned)
        return cls(path, decoded.info, decoded.start, decoded.stop, (decoded.width, decoded.height), cache)

    @property
    def frame_count(self) -> int:
        return self.stop - self.start

    @property
    def fps(self) -> float:
        return float(self.info.fps)

    @property
    def scale(self) -> float:
        """Processing pixels per full-resolution pixel along x (≤ 1)."""
        return self.size[0] / self.info.width

    @property
    def scale_xy(self) -> tuple[float, float]:
        """Exact (x, y) scale between the full and the processing raster (rounding the sides to
        whole pixels makes them differ by < 0.5 px over the frame)."""
        return (self.size[0] / self.info.width, self.size[1] / self.info.height)

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[np.ndarray]:
        """uint8 (h, w, 3) frames [start, stop) of the range (indices relative to the range)."""
        w, h = self.size
        n = self.frame_count if stop is None else min(stop, self.frame_count)
        frame_bytes = w * h * 3
        # Straight into each frame's own array (unbuffered readinto): no bytes object to copy
        # out of, a sixth of the CPU of read + copy; every pass of every stage reads them all.
        with open(self.cache, "rb", buffering=0) as fh:
            fh.seek(start * frame_bytes)
            for _ in range(start, n):
                frame = np.empty((h, w, 3), np.uint8)
                view, got = memoryview(frame).cast("B"), 0
                while got < frame_bytes and (part := fh.readinto(view[got:])):
                    got += part
                if got != frame_bytes:
                    raise OSError(f"{self.cache}: frame cache is shorter than expected (was it modified?)")
                yield frame

    def close(self) -> None:
        """Delete the frame cache."""
        self.cache.unlink(missing_ok=True)
