"""The input video as the stages see it: a frame range, decoded in a stream, at processing size.

`FrameSource` is cheap to pass around and can be iterated any number of times (each pass
decodes again from the start, holding one frame at a time), so a stage may make several passes
over a long video with flat memory. Frames come as uint8 (H, W, 3) sRGB code values, either
at full size or downscaled (cv2.INTER_AREA) so that the long side is at most `max_size`.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.errors import BadInputError, UsageError
from pipeline.video import VideoInfo, iter_frames, probe_video


def parse_frame_range(text: str | None, frame_count: int) -> tuple[int, int]:
    """'A:B' (Python slice semantics, either side optional) → (start, stop) within the video."""
    if not text:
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


def processing_scale(width: int, height: int, max_size: int | None) -> float:
    """Factor (≤ 1) that brings the long side down to `max_size` pixels, with even sides."""
    if not max_size or max(width, height) <= max_size:
        return 1.0
    if max_size < 32:
        raise UsageError(f"--max-size {max_size}: too small to see a walker; use 32 or more")
    return max_size / max(width, height)


@dataclass(frozen=True)
class FrameSource:
    """A streamed frame range of one video file."""

    path: Path
    info: VideoInfo
    start: int
    stop: int
    scale: float = 1.0
    max_frame_pixels: int = 8192 * 8192

    @classmethod
    def open(
        cls, path: str | os.PathLike, frames: str | None = None, max_size: int | None = None,
        max_frame_pixels: int = 8192 * 8192,
    ) -> FrameSource:
        path = Path(path)
        info = probe_video(path)
        if info.width * info.height > max_frame_pixels:
            raise BadInputError(
                f"{path}: frames are {info.width}x{info.height}, more than the {max_frame_pixels}-pixel limit "
                "(limits.max_frame_pixels); downscale the video first"
            )
        if info.frame_count < 2:
            raise BadInputError(f"{path}: the file declares {info.frame_count} frame(s); walkcap needs a clip")
        start, stop = parse_frame_range(frames, info.frame_count)
        return cls(path, info, start, stop, processing_scale(info.width, info.height, max_size), max_frame_pixels)

    @property
    def frame_count(self) -> int:
        return self.stop - self.start

    @property
    def fps(self) -> float:
        return float(self.info.fps)

    @property
    def size(self) -> tuple[int, int]:
        """Processing raster (width, height)."""
        return (int(round(self.info.width * self.scale)), int(round(self.info.height * self.scale)))

    @property
    def scale_xy(self) -> tuple[float, float]:
        """Exact (x, y) scale between the full and the processing raster. Rounding the sides to
        whole pixels makes them differ from `scale` by < 0.5 px over the frame; lifting
        coordinates to full size uses these."""
        w, h = self.size
        return (w / self.info.width, h / self.info.height)

    def full_frames(self) -> Iterator[np.ndarray]:
        """uint8 (H, W, 3) frames of the range at full size."""
        for k, frame in enumerate(iter_frames(self.path, self.max_frame_pixels, max_frames=None)):
            if k >= self.stop:
                return
            if k >= self.start:
                yield frame

    def frames(self) -> Iterator[np.ndarray]:
        """uint8 (h, w, 3) frames of the range at processing size."""
        w, h = self.size
        for frame in self.full_frames():
            if self.scale == 1.0:
                yield frame
            else:
                yield cv2.resize(frame, (w, h), interpolation=cv2.INTER_AREA)
