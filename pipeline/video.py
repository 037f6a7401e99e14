"""Video files through PyAV: probe, stream-decode to 8-bit RGB, and encode H.264 atomically.

Colour: walkcap's frames are 8-bit R'G'B' code values that `pipeline.colourspace` treats as
sRGB-encoded (linear light goes through the sRGB curve before it reaches a frame, and comes
back through its inverse). Between those code values and the Y'CbCr planes of a video we
always use the BT.709 matrix, limited ("MPEG", 16–235) range, and the writer tags the stream
as BT.709 matrix and primaries with the sRGB (IEC 61966-2-1) transfer, so a player or ffprobe sees what the pixels are.
The reader converts with the matrix and range the stream is tagged with; where a stream
leaves the matrix unspecified it guesses as video players do (BT.709 for HD, BT.601 for SD,
≤ 576 lines) and assumes limited range. Frames written here are always tagged, so they read
back with the same BT.709 conversion they were written with.

Decoding streams (`iter_frames`): one frame in memory at a time, however long the video. A
truncated file is a real hazard: FFmpeg often decodes a cut-off file without any error, just
with fewer frames, so the reader counts what it decoded against what the container declares
and raises BadInputError at the end when frames are missing. Oversize frames (the header's
width × height above a cap) are refused before anything is decoded.

Encoding (`VideoWriter`): H.264 (libx264), yuv420p, into MP4 with the index at the front
(`+faststart`), written to a temporary file and renamed into place on success, so an
interrupted encode leaves nothing under the final name. Output bytes are deterministic for the
same frames and settings: the muxer runs with `+bitexact` (no library version strings), the
encoder with a fixed thread count, and with x264's macroblock-tree rate control turned off,
because in this build (libx264 core 165 in PyAV 18.1.1) `mbtree` made CRF output differ from
run to run even single-threaded.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
from av.video.reformatter import Colorspace, ColorRange, Interpolation

from pipeline.atomic import atomic_path
from pipeline.errors import BadInputError

DEFAULT_CRF = 16
"""x264 constant rate factor: 0 is lossless, 51 worst; 16 is visually transparent."""

DEFAULT_PRESET = "medium"
PIXEL_FORMATS = ("yuv420p", "yuv444p")
"""yuv420p plays everywhere; yuv444p (High 4:4:4) keeps full chroma, for synthetic test inputs
whose fine colour detail 4:2:0 would blur."""
DEFAULT_MAX_FRAME_PIXELS = 8192 * 8192
"""Largest video frame (width × height) walkcap decodes unless told otherwise."""

ENCODER_THREADS = 4
"""x264 threads: fixed (not 'auto') so that the bytes do not depend on the machine's cores."""

# swscale's defaults drop chroma detail: without FULL_CHR_H_INT, yuv420p → RGB replicates
# chroma horizontally, which alone caps a smooth test clip near 40 dB; with full-chroma
# interpolation on both sides the conversion round trip is about 51 dB. BITEXACT on the
# encode side keeps the bytes independent of the CPU's SIMD code paths.
_TO_YUV = Interpolation.BICUBIC | Interpolation.ACCURATE_RND | Interpolation.FULL_CHR_H_INP | Interpolation.BITEXACT
_TO_RGB = Interpolation.BICUBIC | Interpolation.ACCURATE_RND | Interpolation.FULL_CHR_H_INT

_AVCOL_BT709 = 1  # AVColorPrimaries / AVColorTransferCharacteristic / AVColorSpace "BT709"
_AVCOL_TRC_SRGB = 13  # AVColorTransferCharacteristic "IEC61966_2_1": our code values are sRGB-encoded
_AVCOL_RANGE_MPEG = 1
_AVCOL_RANGE_JPEG = 2

# AVColorSpace (what a stream is tagged with) → swscale matrix.
_MATRIX_OF_AVCOL_SPC: dict[int, Colorspace] = {
    1: Colorspace.ITU709,  # BT709
    4: Colorspace.FCC,
    5: Colorspace.ITU601,  # BT470BG
    6: Colorspace.SMPTE170M,
    7: Colorspace.SMPTE240M,
    9: Colorspace.BT2020,  # BT2020 NCL
    10: Colorspace.BT2020,  # BT2020 CL (approximated by NCL)
}


@dataclass(frozen=True)
class VideoInfo:
    """What a video's container declares, before decoding.

    Attributes:
        width, height: frame size in pixels.
        fps: frames per second, the stream's exact rational rate as a float (30000/1001 →
            29.97002997…).
        frame_count: frames the container declares (from its frame count, less the samples a
            MOV/MP4 edit list leaves out; else estimated from its duration; 0 when it declares
            neither).
        codec: the decoder's name (`h264`, `mpeg4`, …).
        fps_rational: `fps` as the exact fraction.
        frame_count_exact: True when `frame_count` is a count the container stores, False when
            it is estimated from a duration.
    """

    width: int
    height: int
    fps: float
    frame_count: int
    codec: str
    fps_rational: Fraction = Fraction(0)
    frame_count_exact: bool = True


def _one_line(exc: BaseException) -> str:
    text = re.sub(r"\[Errno -?\d+\]\s*", "", " ".join(str(exc).split()))
    return text[:200] or type(exc).__name__


def _open_input(path: Path):
    if not path.is_file():
        raise BadInputError(f"{path}: no such video file; give the path of a video (mp4, mov, mkv, avi)")
    try:
        container = av.open(str(path), "r")
    except (av.error.FFmpegError, OSError, ValueError, UnicodeDecodeError) as exc:
        raise BadInputError(
            f"{path}: not a readable video ({_one_line(exc)}); re-export it or check the file"
        ) from None
    if not container.streams.video:
        container.close()
        raise BadInputError(f"{path}: contains no video stream; give a file with a video track")
    stream = container.streams.video[0]
    # PyAV can crash the interpreter decoding a stream without a codec context (PyAV #2344).
    if stream.codec_context is None:
        container.close()
        raise BadInputError(f"{path}: the video stream has no decodable codec (file cut inside its header?)")
    return container, stream


def _info(path: Path, container, stream) -> VideoInfo:
    cc = stream.codec_context
    rate = stream.average_rate or stream.guessed_rate or stream.base_rate
    if not rate or rate <= 0:
        raise BadInputError(f"{path}: the video declares no frame rate; re-mux it with a constant frame rate")
    rate = Fraction(rate)
    count, exact = int(stream.frames or 0), True
    if count > 0 and "mov" in container.format.name.split(","):
        count = _edit_list_frames(stream, count)
    if count <= 0:
        exact = False
        if stream.duration and stream.time_base:
            count = int(round(float(stream.duration * stream.time_base * rate)))
        elif container.duration:
            count = int(round(container.duration / 1_000_000 * float(rate)))
        count = max(count, 0)
    return VideoInfo(int(cc.width), int(cc.height), float(rate), count, str(cc.name), rate, exact)


def _edit_list_frames(stream, samples: int) -> int:
    """Frames a MOV/MP4 video stream of `samples` samples decodes to under its edit list.

    The stored count is the sample table's, but an edit list can leave samples out of the
    presentation (a phone's recording ending on a sample past the edit: 443 samples, 442
    frames). FFmpeg's demuxer reads the edit list with the header: it drops the samples the
    decoder does not need from the stream's index and flags the others discard, and the
    decoder outputs neither. The index comes from the header alone, so a file cut short still
    counts every sample it declares (and its decode is still caught short).
    """
    entries = stream.index_entries
    kept = sum(1 for entry in entries if not entry.is_discard)
    return kept if 0 < kept < samples else samples


def probe_video(path: str | os.PathLike) -> VideoInfo:
    """Read a video's size, rate, declared frame count and codec without decoding frames.

    Raises BadInputError (exit 3) for a missing or unreadable file, or one without video.
    """
    path = Path(path)
    container, stream = _open_input(path)
    try:
        return _info(path, container, stream)
    finally:
        container.close()


def _matrix_and_range(frame) -> tuple[Colorspace, ColorRange]:
    matrix = _MATRIX_OF_AVCOL_SPC.get(int(frame.colorspace))
    if matrix is None:
        # Untagged: guess as players do (mpv, VLC): HD is BT.709, SD (≤ 576 lines) BT.601.
        matrix = Colorspace.ITU709 if frame.width >= 1280 or frame.height > 576 else Colorspace.ITU601
    fmt = frame.format.name
    if int(frame.color_range) == _AVCOL_RANGE_JPEG or fmt.startswith("yuvj"):
        rng = ColorRange.JPEG
    else:
        rng = ColorRange.MPEG
    return matrix, rng


def frame_to_rgb8(frame, size: tuple[int, int] | None = None) -> np.ndarray:
    """A decoded PyAV VideoFrame → uint8 (H, W, 3) R'G'B' code values (tagged matrix/range).

    With `size` = (w, h) smaller than the frame, swscale converts and downsizes in one step
    with area averaging: an order of magnitude cheaper than converting at full size first
    (a 1768×994 VP9 frame: 2.7 ms against 48 ms here), and the same pixel-area mapping as
    cv2.INTER_AREA (corner-origin coordinates scale exactly).
    """
    if size is not None and tuple(size) != (frame.width, frame.height):
        matrix, rng = _matrix_and_range(frame)
        return frame.reformat(
            width=int(size[0]), height=int(size[1]), format="rgb24",
            src_colorspace=matrix, dst_colorspace=matrix, src_color_range=rng,
            dst_color_range=ColorRange.JPEG, interpolation=Interpolation.AREA,
        ).to_ndarray()
    if frame.format.name in ("rgb24",):
        return frame.to_ndarray()
    matrix, rng = _matrix_and_range(frame)
    return frame.to_ndarray(
        format="rgb24",
        src_colorspace=matrix,
        dst_colorspace=matrix,
        src_color_range=rng,
        dst_color_range=ColorRange.JPEG,
        interpolation=_TO_RGB,
    )


def iter_frames(
    path: str | os.PathLike,
    max_frame_pixels: int = DEFAULT_MAX_FRAME_PIXELS,
    max_frames: int | None = None,
    size: tuple[int, int] | None = None,
) -> Iterator[np.ndarray]:
    """Decode a video one frame at a time, as uint8 (H, W, 3) R'G'B' code values.

    Memory stays flat: only the current frame is held. After the last frame it checks the
    count: fewer frames than the container declares (a truncated or damaged file) raise
    BadInputError, after the frames that did decode were yielded. A decode error mid-stream,
    frames larger than `max_frame_pixels`, or more than `max_frames` frames raise BadInputError
    too, naming the file and the frame index. `size` = (w, h) downsizes while converting.
    """
    path = Path(path)
    container, stream = _open_input(path)
    try:
        info = _info(path, container, stream)
        if info.width <= 0 or info.height <= 0 or info.width * info.height > max_frame_pixels:
            raise BadInputError(
                f"{path}: video frames are {info.width}x{info.height}, more than the {max_frame_pixels}-pixel "
                "limit; downscale the video first"
            )
        stream.thread_type = "AUTO"
        decoded = 0
        try:
            for frame in container.decode(stream):
                if frame.width != info.width or frame.height != info.height:
                    raise BadInputError(
                        f"{path}: frame {decoded} is {frame.width}x{frame.height}, the stream declares "
                        f"{info.width}x{info.height}; walkcap needs a constant frame size (re-encode the video)"
                    )
                if max_frames is not None and decoded >= max_frames:
                    raise BadInputError(f"{path}: more than {max_frames} frames; cut the clip shorter")
                yield frame_to_rgb8(frame, size)
                decoded += 1
        except av.error.FFmpegError as exc:
            raise BadInputError(
                f"{path}: decoding failed at frame {decoded} ({_one_line(exc)}); the file is damaged, re-export it"
            ) from None
        # A count we estimated from a duration may be off by one frame; a stored count is exact.
        tolerance = 0 if info.frame_count_exact else 1
        if info.frame_count and decoded < info.frame_count - tolerance:
            raise BadInputError(
                f"{path}: only {decoded} of the {info.frame_count} frames the file declares could be decoded "
                "(truncated or damaged); re-copy or re-export the video"
            )
        if decoded == 0:
            raise BadInputError(f"{path}: no frame could be decoded; re-export the video")
    finally:
        container.close()


def fps_fraction(fps: float | Fraction) -> Fraction:
    """The exact rate a float fps stands for (29.97002997… → 30000/1001, 25.0 → 25)."""
    if isinstance(fps, Fraction):
        rate = fps
    else:
        if not math.isfinite(fps) or fps <= 0:
            raise ValueError(f"fps must be a positive number, got {fps}")
        rate = Fraction(fps).limit_denominator(100_000)
    if rate <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    return rate


class VideoWriter:
    """An H.264 MP4 written atomically, one frame at a time.

        with VideoWriter(path, width, height, fps, crf=16) as vw:
            vw.write(rgb8)            # uint8 (H, W, 3) R'G'B' code values
            vw.write_linear(linear)   # or float (H, W, 3) linear Rec.709, sRGB-encoded here

    The file appears under `path` only when the `with` block ends without an exception (and
    at least one frame was written); otherwise nothing is left behind. Width and height must
    be even (4:2:0 chroma), crf in 0..51.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        width: int,
        height: int,
        fps: float | Fraction,
        crf: int = DEFAULT_CRF,
        preset: str = DEFAULT_PRESET,
        pix_fmt: str = "yuv420p",
    ):
        if pix_fmt not in PIXEL_FORMATS:
            raise ValueError(f"pixel format {pix_fmt!r}; valid: {', '.join(PIXEL_FORMATS)}")
        if width < 2 or height < 2 or width % 2 or height % 2:
            raise ValueError(f"H.264 needs an even width and height, got {width}x{height}")
        if not 0 <= int(crf) <= 51:
            raise ValueError(f"crf must be in 0..51, got {crf}")
        self.path = Path(path)
        self.width, self.height = int(width), int(height)
        self.fps = fps_fraction(fps)
        self.crf, self.preset, self.pix_fmt = int(crf), preset, pix_fmt
        self.frames_written = 0
        self._atomic = None
        self._container = None
        self._stream = None

    def __enter__(self) -> VideoWriter:
        self._atomic = atomic_path(self.path)
        tmp = self._atomic.__enter__()
        try:
            self._container = av.open(
                str(tmp), "w", format="mp4",
                container_options={"movflags": "+faststart", "fflags": "+bitexact"},
            )
            stream = self._container.add_stream(
                "libx264", rate=self.fps,
                options={"crf": str(self.crf), "preset": self.preset,
                         "x264-params": f"threads={ENCODER_THREADS}:mbtree=0"},
            )
            stream.width, stream.height, stream.pix_fmt = self.width, self.height, self.pix_fmt
            cc = stream.codec_context
            cc.thread_count = ENCODER_THREADS
            cc.colorspace = _AVCOL_BT709
            cc.color_primaries = _AVCOL_BT709
            cc.color_trc = _AVCOL_TRC_SRGB
            cc.color_range = _AVCOL_RANGE_MPEG
            self._stream = stream
        except BaseException as exc:
            self._abort(exc)
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                if self.frames_written == 0:
                    raise ValueError(f"no frames were written to {self.path}")
                for packet in self._stream.encode():  # flush the encoder
                    self._container.mux(packet)
                self._container.close()
            except BaseException as err:
                self._abort(err)
                raise
            self._atomic.__exit__(None, None, None)  # rename into place
        else:
            self._abort(exc)

    def _abort(self, exc: BaseException) -> None:
        # The temporary is discarded by atomic_path; closing must not mask the real error.
        if self._container is not None:
            with contextlib.suppress(Exception):
                self._container.close()
        if self._atomic is not None:
            with contextlib.suppress(Exception):
                self._atomic.__exit__(type(exc), exc, exc.__traceback__)
            self._atomic = None

    def write(self, rgb8: np.ndarray) -> None:
        """Append one frame: uint8 (H, W, 3) R'G'B' code values (sRGB-encoded, see module doc)."""
        if self._stream is None:
            raise RuntimeError("VideoWriter.write outside its `with` block")
        rgb8 = np.asarray(rgb8)
        if rgb8.dtype != np.uint8 or rgb8.shape != (self.height, self.width, 3):
            raise ValueError(f"expected uint8 ({self.height}, {self.width}, 3), got {rgb8.dtype} {rgb8.shape}")
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb8), format="rgb24")
        yuv = frame.reformat(
            format=self.pix_fmt,
            src_colorspace=Colorspace.ITU709,
            dst_colorspace=Colorspace.ITU709,
            src_color_range=ColorRange.JPEG,
            dst_color_range=ColorRange.MPEG,
            interpolation=_TO_YUV,
            threads=1,
        )
        yuv.pts = self.frames_written
        for packet in self._stream.encode(yuv):
            self._container.mux(packet)
        self.frames_written += 1

    def write_linear(self, linear: np.ndarray) -> None:
        """Append one frame of linear Rec.709 RGB floats (H, W, 3): sRGB-encoded to 8 bits
        (clipped to [0, 1]) by `pipeline.colourspace.linear_to_srgb8`, then written."""
        from pipeline.colourspace import linear_to_srgb8  # colour-science: imported on first use

        self.write(linear_to_srgb8(np.asarray(linear)[..., :3]))


def open_video_writer(
    path: str | os.PathLike,
    width: int,
    height: int,
    fps: float | Fraction,
    crf: int = DEFAULT_CRF,
    preset: str = DEFAULT_PRESET,
) -> VideoWriter:
    """`VideoWriter(...)`: use as `with open_video_writer(p, w, h, fps) as vw: vw.write(f)`."""
    return VideoWriter(path, width, height, fps, crf, preset)


def write_video(
    path: str | os.PathLike,
    frames,
    fps: float | Fraction,
    crf: int = DEFAULT_CRF,
) -> int:
    """Encode an iterable of uint8 (H, W, 3) frames to `path` (streamed); returns the count."""
    it = iter(frames)
    try:
        first = np.asarray(next(it))
    except StopIteration:
        raise ValueError(f"no frames to write to {path}") from None
    if first.ndim != 3:
        raise ValueError(f"expected uint8 (H, W, 3) frames, got shape {first.shape}")
    with open_video_writer(path, first.shape[1], first.shape[0], fps, crf) as vw:
        vw.write(first)
        for frame in it:
            vw.write(frame)
        return vw.frames_written
