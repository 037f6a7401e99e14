"""Damaged inputs for the hardening corpora: seeded byte-level corruptions and forged headers.

Everything is generated (nothing is downloaded or committed) and small: tiny videos in four
codecs, PNG/JPEG/EXR images, and byte-level damage of any file. `mutations(data, rng, n)`
yields (kind, bytes) pairs: truncation at a random offset, bit flips in the header or the
body, zeroed chunks, duplicated chunks and random bytes over a span.
"""

from __future__ import annotations

import random
import struct
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path

import numpy as np

CODECS = {
    # name: (encoder, container format, file suffix, pixel format, options)
    "h264": ("libx264", "mp4", ".mp4", "yuv420p", {"preset": "ultrafast"}),
    "vp9": ("libvpx-vp9", "webm", ".webm", "yuv420p", {"deadline": "realtime", "cpu-used": "8"}),
    "mjpeg": ("mjpeg", "avi", ".avi", "yuvj420p", {}),
    "ffv1": ("ffv1", "matroska", ".mkv", "yuv420p", {}),
}
"""Four codecs PyAV encodes here; a clip of 12 frames at 64x48 is 4-16 KB."""


def test_frame(k: int, width: int, height: int) -> np.ndarray:
    """uint8 (H, W, 3) frame k of a moving pattern (enough detail that every codec spends bits)."""
    y, x = np.mgrid[0:height, 0:width]
    img = np.stack([(x * 4 + k * 9) % 256, (y * 5) % 256, ((x + y + k * 3) * 2) % 256], 2).astype(np.uint8)
    img[(y // 8 + x // 8 + k) % 3 == 0] //= 2
    return img


def write_clip(path: Path, codec: str, frames: int = 12, width: int = 64, height: int = 48, rate: int = 24,
               pts_ms: list[int] | None = None) -> Path:
    """Encode a small clip; `pts_ms` gives each frame's presentation time in ms (variable rate)."""
    import av

    encoder, fmt, _, pix, options = CODECS[codec]
    with av.open(str(path), "w", format=fmt) as container:
        stream = container.add_stream(encoder, rate=rate, options=dict(options))
        stream.width, stream.height, stream.pix_fmt = width, height, pix
        if pts_ms is not None:
            stream.codec_context.time_base = Fraction(1, 1000)
            stream.time_base = Fraction(1, 1000)
        for k in range(frames):
            frame = av.VideoFrame.from_ndarray(test_frame(k, width, height), format="rgb24").reformat(format=pix)
            if pts_ms is not None:
                frame.pts, frame.time_base = pts_ms[k], Fraction(1, 1000)
            else:
                frame.pts = k
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def y4m_header_only(width: int, height: int) -> bytes:
    """A YUV4MPEG2 stream whose header claims width x height, with one short frame after it."""
    return f"YUV4MPEG2 W{width} H{height} F24:1 Ip A1:1 C420jpeg\nFRAME\n".encode() + bytes(64)


def patch_avi_size(data: bytes, width: int, height: int) -> bytes:
    """An AVI whose main header (avih) and stream format (strf BITMAPINFOHEADER) claim
    width x height (32-bit fields, so 100000 fits), the frames left as they are."""
    b = bytearray(data)
    i = b.find(b"avih")
    if i < 0:
        raise ValueError("no avih chunk")
    # avih: cb, then 10 DWORDs; dwWidth and dwHeight are the 9th and 10th (offsets 32, 36 of the data)
    struct.pack_into("<II", b, i + 8 + 32, width, height)
    j = b.find(b"strf")
    if j < 0:
        raise ValueError("no strf chunk")
    struct.pack_into("<ii", b, j + 8 + 4, width, height)  # biSize, then biWidth, biHeight
    return bytes(b)


def patch_avi_frames(data: bytes, frames: int) -> bytes:
    """An AVI whose main header (dwTotalFrames) and stream header (dwLength) claim `frames`."""
    b = bytearray(data)
    i = b.find(b"avih")
    j = b.find(b"strh")
    if i < 0 or j < 0:
        raise ValueError("no avih/strh chunk")
    struct.pack_into("<I", b, i + 8 + 16, frames)
    struct.pack_into("<I", b, j + 8 + 32, frames)
    return bytes(b)


def patch_mkv_size(data: bytes, old: tuple[int, int], new: tuple[int, int]) -> bytes:
    """A Matroska file whose PixelWidth / PixelHeight elements claim `new` (w, h) instead of `old`.

    The elements are found by their id and their encoded `old` value and rewritten in place
    at the same encoded size (FFmpeg writes the smallest, so give `old` sides of 256-65535 to
    have two bytes to forge with).
    """
    b = bytearray(data)
    for ident, was, value in ((0xB0, old[0], new[0]), (0xBA, old[1], new[1])):
        nbytes = max(1, (was.bit_length() + 7) // 8)
        pattern = bytes([ident, 0x80 | nbytes]) + was.to_bytes(nbytes, "big")
        i = b.find(pattern)
        if i < 0:
            raise ValueError(f"no element {ident:#x} = {was}")
        if value >= 1 << (8 * nbytes):
            raise ValueError(f"{value} does not fit the element's {nbytes} byte(s)")
        b[i + 2:i + 2 + nbytes] = value.to_bytes(nbytes, "big")
    return bytes(b)


def png_bytes(width: int = 16, height: int = 16, seed: int = 0) -> bytes:
    """A small valid RGB PNG."""
    import tempfile

    from pipeline.images import write_rgb8

    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.png"
        write_rgb8(p, rng.integers(0, 256, (height, width, 3), dtype=np.uint8))
        return p.read_bytes()


def png_claiming(width: int, height: int) -> bytes:
    """A PNG whose IHDR claims width x height (CRC fixed, so only the size check can refuse it)."""
    import zlib

    b = bytearray(png_bytes())
    assert b[12:16] == b"IHDR"
    struct.pack_into(">II", b, 16, width, height)
    struct.pack_into(">I", b, 29, zlib.crc32(bytes(b[12:29])) & 0xFFFFFFFF)
    return bytes(b)


def mutations(data: bytes, rng: random.Random, n: int, header: int = 600) -> Iterator[tuple[str, bytes]]:
    """`n` damaged copies of `data`, cycling through the kinds of damage (seeded by `rng`).

    header: bytes at the front counted as the header (container boxes, crate bootstrap,
    usda preamble) for the header flips; the body flips hit the rest.
    """
    size = len(data)
    header = min(header, max(size // 4, 1))
    kinds = ("truncate", "flip-header", "flip-body", "zero-chunk", "dup-chunk", "random-span")
    for i in range(n):
        kind = kinds[i % len(kinds)]
        b = bytearray(data)
        if kind == "truncate":
            b = b[: rng.randrange(0, size)]
        elif kind == "flip-header":
            for _ in range(rng.randint(1, 4)):
                j = rng.randrange(0, header)
                b[j] ^= 1 << rng.randrange(8)
        elif kind == "flip-body":
            for _ in range(rng.randint(1, 8)):
                j = rng.randrange(header, size)
                b[j] ^= 1 << rng.randrange(8)
        elif kind == "zero-chunk":
            j = rng.randrange(0, size)
            k = rng.randint(16, max(17, size // 8))
            b[j:j + k] = bytes(len(b[j:j + k]))
        elif kind == "dup-chunk":
            j = rng.randrange(0, size)
            k = rng.randint(16, max(17, size // 8))
            b = b[:j + k] + b[j:j + k] + b[j + k:]
        else:
            j = rng.randrange(0, size)
            k = rng.randint(4, 64)
            b[j:j + k] = rng.randbytes(len(b[j:j + k]))
        yield kind, bytes(b)


def crate_array_count_offset(data: bytes, values: np.ndarray) -> int:
    """Offset of the uint64 element count in front of an uncompressed array in a .usdc file
    (found by the array's raw bytes), to forge a huge size claim there."""
    raw = np.ascontiguousarray(values).tobytes()
    i = data.find(raw[: min(len(raw), 96)])
    if i < 8:
        raise ValueError("array not found uncompressed in the crate file")
    count = struct.unpack_from("<Q", data, i - 8)[0]
    if count != len(values):
        raise ValueError(f"the word before the array is {count}, not its length {len(values)}")
    return i - 8
