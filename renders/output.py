"""Rendered frames → files: an H.264 MP4, or a directory of PNG (sRGB 8-bit) or EXR (linear half) frames.

Frames come in as linear Rec.709 RGB float32 (H, W, 3). Video and PNG get them sRGB-encoded
to 8 bits (`renders.srgb8.encode_srgb8`: the same codes as `pipeline.colourspace.linear_to_srgb8`,
clipped to [0, 1], in a fifth of the time and without importing colour-science); EXR keeps the
linear values (half float). Frame files are named `frame_%05d.<ext>` by frame index (time code).

Both kinds are atomic: the MP4 is encoded into a temporary file next to its destination and
renamed on success (`pipeline.video.open_video_writer`); a frames directory is filled as a
staging directory and swapped in as a whole (`pipeline.atomic.atomic_dir`). An interrupted
render (an error, Ctrl-C) leaves the previous output, or nothing, never half a result.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from pipeline.atomic import atomic_dir
from pipeline.errors import UsageError
from pipeline.images import write_linear_exr, write_rgb8
from pipeline.progress import ProgressFn, no_progress
from pipeline.video import DEFAULT_CRF, open_video_writer
from renders.srgb8 import encode_srgb8

FRAME_FORMATS = ("png", "exr")
VIDEO_SUFFIXES = (".mp4",)
_NOT_A_DIRECTORY = (".mov", ".mkv", ".avi", ".webm", ".m4v", ".png", ".exr", ".jpg", ".jpeg", ".tif", ".tiff")


def frame_name(frame: int, fmt: str) -> str:
    """File name of frame `frame` in a frames directory (`frame_00012.png`)."""
    return f"frame_{int(frame):05d}.{fmt}"


def output_kind(out: str | os.PathLike, fmt: str | None) -> str:
    """'mp4', 'png' or 'exr' for output path `out` and `--format` `fmt` (UsageError if they clash)."""
    path = Path(out)
    suffix = path.suffix.lower()
    if suffix in VIDEO_SUFFIXES:
        if fmt is not None:
            raise UsageError(
                f"--format {fmt} is for a frames directory, but {out} is a video; drop --format or give a directory"
            )
        if path.is_dir():
            raise UsageError(f"{out} is an existing directory; give a new .mp4 file name")
        return "mp4"
    if suffix in _NOT_A_DIRECTORY:
        raise UsageError(f"cannot write {suffix} output {out}; give OUT.mp4 for a video or a directory for frames")
    if fmt is None:
        return "png"
    if fmt not in FRAME_FORMATS:
        raise UsageError(f"frame format {fmt!r}; valid: {', '.join(FRAME_FORMATS)}")
    if path.exists() and not path.is_dir():
        raise UsageError(f"{out} is an existing file; give a directory for frames")
    return fmt


def check_video_size(width: int, height: int) -> None:
    """H.264 4:2:0 needs an even width and height (UsageError otherwise)."""
    if width % 2 or height % 2:
        raise UsageError(
            f"an .mp4 needs an even width and height (4:2:0 chroma), got {width}x{height}; "
            "give --size with even numbers or write frames to a directory"
        )


def write_video(
    frames: Iterable[tuple[int, np.ndarray]],
    out: str | os.PathLike,
    fps: float,
    crf: int = DEFAULT_CRF,
    progress: ProgressFn | None = None,
    total: int | None = None,
) -> int:
    """Encode (frame index, linear float32 (H, W, 3)) pairs to an MP4; returns the frame count.

    Frames are streamed: each is encoded as it arrives, none is kept.
    """
    progress = progress or no_progress
    it = iter(frames)
    try:
        _, first = next(it)
    except StopIteration:
        raise ValueError(f"no frames to write to {out}") from None
    height, width = first.shape[:2]
    check_video_size(width, height)
    with open_video_writer(out, width, height, fps, crf) as vw:
        vw.write(encode_srgb8(first))
        progress(1, total or 1)
        for _, image in it:
            vw.write(encode_srgb8(image))
            progress(vw.frames_written, total or vw.frames_written)
        return vw.frames_written


def write_frames(
    frames: Iterable[tuple[int, np.ndarray]],
    out: str | os.PathLike,
    fmt: str = "png",
    progress: ProgressFn | None = None,
    total: int | None = None,
) -> int:
    """Write (frame index, linear float32 (H, W, 3)) pairs as `out/frame_%05d.<fmt>`; returns the count.

    The directory appears (or replaces an existing one) only once every frame is written.
    """
    if fmt not in FRAME_FORMATS:
        raise UsageError(f"frame format {fmt!r}; valid: {', '.join(FRAME_FORMATS)}")
    progress = progress or no_progress
    count = 0
    with atomic_dir(out) as staging:
        for frame, image in frames:
            target = staging / frame_name(frame, fmt)
            if fmt == "png":
                write_rgb8(target, encode_srgb8(image))
            else:
                write_linear_exr(target, image)
            count += 1
            progress(count, total or count)
        if count == 0:
            raise ValueError(f"no frames to write to {out}")
    return count


def write_output(
    frames: Iterable[tuple[int, np.ndarray]],
    out: str | os.PathLike,
    kind: str,
    fps: float,
    crf: int = DEFAULT_CRF,
    progress: ProgressFn | None = None,
    total: int | None = None,
) -> int:
    """Dispatch on `kind` ('mp4', 'png', 'exr', see `output_kind`); returns the frame count."""
    if kind == "mp4":
        return write_video(frames, out, fps, crf, progress, total)
    return write_frames(frames, out, kind, progress, total)
