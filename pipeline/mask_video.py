"""Per-frame binary masks as a lossless video (FFV1, 8-bit grey, in Matroska).

A capture keeps a mask per frame (the walker's silhouette, all movers) for later stages and
checks. A lossless video streams in both directions with one frame in memory, compresses
binary masks to a few hundred bytes a frame, and opens in any FFmpeg-based viewer. Values are
0 (background) and 255 (mask); a reader thresholds at 128. Written atomically.

Encoding FFV1 costs about 1.2 ms a 640×360 frame: the writer encodes in a thread of its own
(FFmpeg runs without the GIL), a few frames behind the caller, so a stage's loop that writes a
mask per frame does not wait for it. The bytes are the same: one encoder, frames in order.
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from pipeline.atomic import atomic_path
from pipeline.errors import BadInputError
from pipeline.video import fps_fraction

_AHEAD = 4
"""Masks queued for the encoder thread at most (memory: a few frames)."""


class MaskWriter:
    """Write bool (H, W) masks, one per frame: `with MaskWriter(path, w, h, fps) as mw: mw.write(m)`.

    An encoding error surfaces at a later `write` or when the block ends (and the file is then
    not written)."""

    def __init__(self, path: str | os.PathLike, width: int, height: int, fps: float | Fraction):
        self.path = Path(path)
        self.width, self.height = int(width), int(height)
        self.fps = fps_fraction(fps)
        self.count = 0
        self._atomic = None
        self._container = None
        self._stream = None
        self._queue: queue.Queue = queue.Queue(_AHEAD)
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    def __enter__(self) -> MaskWriter:
        self._atomic = atomic_path(self.path)
        tmp = self._atomic.__enter__()
        self._container = av.open(str(tmp), "w", format="matroska", container_options={"fflags": "+bitexact"})
        self._stream = self._container.add_stream("ffv1", rate=self.fps)
        self._stream.width, self._stream.height, self._stream.pix_fmt = self.width, self.height, "gray"
        self._stream.codec_context.thread_count = 1  # deterministic bytes
        self._stream.codec_context.flags |= av.codec.context.Flags.bitexact
        self._thread = threading.Thread(target=self._encode_queued, name="mask-writer", daemon=True)
        self._thread.start()
        return self

    def write(self, mask: np.ndarray) -> None:
        mask = np.asarray(mask)
        if mask.shape != (self.height, self.width):
            raise ValueError(f"mask must be ({self.height}, {self.width}), got {mask.shape}")
        if self._error is not None:
            raise self._error
        # A new array (the caller may reuse `mask`); a bool mask's bytes are 0/1 already.
        grey = mask.view(np.uint8) * np.uint8(255) if mask.dtype == bool else np.where(mask, 255, 0).astype(np.uint8)
        self._queue.put((self.count, grey))
        self.count += 1

    def _encode_queued(self) -> None:
        """The encoder thread: encode and mux the queued masks in order until told to stop (None);
        after an error, keep taking masks (so that `write` never blocks) without encoding."""
        while (item := self._queue.get()) is not None:
            if self._error is not None:
                continue
            try:
                frame = av.VideoFrame.from_ndarray(item[1], format="gray")
                frame.pts = item[0]
                for packet in self._stream.encode(frame):
                    self._container.mux(packet)
            except BaseException as err:  # noqa: BLE001 (any error: handed to the caller's thread, which raises it)
                self._error = err

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self._queue.put(None)
            self._thread.join()
            if exc_type is None and self._error is not None:
                raise self._error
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
