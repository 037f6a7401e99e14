"""Per-frame binary masks as a lossless video (FFV1, 8-bit grey, in Matroska).

A capture keeps a mask per frame (the walker's silhouette, all movers) for later stages and
checks. A lossless video streams in both directions with one frame in memory, compresses
binary masks to a few hundred bytes a frame, and opens in any FFmpeg-based viewer. Values are
0 (background) and 255 (mask); a reader thresholds at 128. Written atomically.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from pipeline.atomic import atomic_path
from pipeline.errors import BadInputError
from pipeline.video import fps_fraction


class MaskWriter:
    """Write bool (H, W) masks, one per frame: `with MaskWriter(path, w, h, fps) as mw: mw.write(m)`."""

    def __init__(self, path: str | os.PathLike, width: int, height: int, fps: float | Fraction):
        self.path = Path(path)
        self.width, self.height = int(width), int(height)
        self.fps = fps_fraction(fps)
        self.count = 0
        self._atomic = None
        self._container = None
        self._stream = None

    def __enter__(self) -> MaskWriter:
        self._atomic = atomic_path(self.path)
        tmp = self._atomic.__enter__()
        self._container = av.open(str(tmp), "w", format="matroska", container_options={"fflags": "+bitexact"})
        self._stream = self._container.add_stream("ffv1", rate=self.fps)
        self._stream.width, self._stream.height, self._stream.pix_fmt = self.width, self.height, "gray"
        self._stream.codec_context.thread_count = 1  # deterministic bytes
        self._stream.codec_context.flags |= av.codec.context.Flags.bitexact
        return self

    def write(self, mask: np.ndarray) -> None:
        mask = np.asarray(mask)
        if mask.shape != (self.height, self.width):
            raise ValueError(f"mask must be ({self.height}, {self.width}), got {mask.shape}")
        frame = av.VideoFrame.from_ndarray(np.where(mask, 255, 0).astype(np.uint8), format="gray")
        frame.pts = self.count
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.count += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                for packet in self._stream.encode():  # flush
                    self._container.mux(packet)
            self._container.close()
        except BaseException as err:
            self._atomic.__exit__(type(err), err, err.__traceback__)  # discards the temporary
            raise
        self._atomic.__exit__(exc_type, exc, tb)  # renames into place, or discards on error


def iter_stage_masks(path: str | os.PathLike, size: tuple[int, int]) -> Iterator[np.ndarray]:
    """`iter_masks`, each mask checked against the processing raster `size` (w, h): a stage
    reading preprocess's masks over a run made at another --max-size fails with one line."""
    w, h = size
    for mask in iter_masks(path):
        if mask.shape != (h, w):
            raise BadInputError(f"{path}: masks are {mask.shape[1]}x{mask.shape[0]}, the processing raster is "
                                f"{w}x{h}; rerun preprocess (walkcap capture without --resume)")
        yield mask


def iter_masks(path: str | os.PathLike) -> Iterator[np.ndarray]:
    """Read masks back, bool (H, W) per frame, streaming."""
    path = Path(path)
    if not path.is_file():
        raise BadInputError(f"{path}: no such mask file; rerun `walkcap capture` to make it")
    try:
        container = av.open(str(path))
    except av.error.FFmpegError as exc:
        raise BadInputError(f"{path}: not a readable mask video ({' '.join(str(exc).split())})") from None
    try:
        for frame in container.decode(video=0):
            yield frame.to_ndarray(format="gray") >= 128
    finally:
        container.close()
