"""Image files through OpenImageIO: size caps checked from the header, atomic writes.

Colour images are 8-bit sRGB PNG (or JPEG on input); linear data is half-float EXR. Reading
checks the header's size against `limits.max_image_pixels` before any pixel is decoded, so a
forged 100000×100000 header costs nothing.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from pipeline.atomic import atomic_path
from pipeline.errors import BadInputError

DEFAULT_MAX_IMAGE_PIXELS = 8192 * 8192
"""Largest image (width × height) walkcap reads unless config says otherwise."""

COLOUR_FORMATS = (".png", ".jpg", ".jpeg")
LINEAR_FORMATS = (".exr",)


def _one_line(message: str) -> str:
    return " ".join(message.split())[:300] or "unknown error"


@contextlib.contextmanager
def _libraries_quiet() -> Iterator[None]:
    """Keep what image libraries print themselves (libpng's "IDAT: Read error" on a truncated
    file) off the process's stderr while OpenImageIO reads: the error reaches us through
    OpenImageIO's geterror() and becomes one BadInputError line. File descriptor 2 is pointed
    at a scratch file for the duration (reads happen on the calling thread)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable stderr: nothing to protect
        yield
        return
    try:
        with tempfile.TemporaryFile() as scratch:
            os.dup2(scratch.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)


def image_size(path: str | os.PathLike) -> tuple[int, int, int]:
    """(width, height, channels) from the header, without decoding pixels."""
    with _libraries_quiet():
        inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise BadInputError(f"{path}: not a readable image ({_one_line(oiio.geterror())})")
    try:
        spec = inp.spec()
        return int(spec.width), int(spec.height), int(spec.nchannels)
    finally:
        inp.close()


def read_rgb8(path: str | os.PathLike, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS) -> np.ndarray:
    """Read a colour image as uint8 (H, W, 3) sRGB code values (alpha dropped, grey expanded).

    Raises BadInputError (exit 3) for a missing, unreadable, truncated or oversize file.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInputError(f"{path}: no such image file")
    width, height, channels = image_size(path)
    if width <= 0 or height <= 0 or width * height > max_pixels:
        raise BadInputError(
            f"{path}: image is {width}x{height}, more than the {max_pixels}-pixel limit "
            "(limits.max_image_pixels); downscale it first"
        )
    with _libraries_quiet():
        inp = oiio.ImageInput.open(str(path))
        if inp is None:
            raise BadInputError(f"{path}: not a readable image")
        try:
            data = inp.read_image(0, 0, 0, min(channels, 4), oiio.UINT8)
            err = inp.geterror()
        finally:
            inp.close()
    if data is None or err:
        raise BadInputError(f"{path}: image data is corrupt or truncated ({_one_line(err or 'no pixels')})")
    data = np.asarray(data, dtype=np.uint8).reshape(height, width, -1)
    if data.shape[2] == 1:
        data = np.repeat(data, 3, axis=2)
    elif data.shape[2] == 2:  # grey + alpha
        data = np.repeat(data[:, :, :1], 3, axis=2)
    return np.ascontiguousarray(data[:, :, :3])


def read_linear(path: str | os.PathLike, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS) -> np.ndarray:
    """Read a linear image (EXR) as float32 (H, W, C)."""
    path = Path(path)
    if not path.is_file():
        raise BadInputError(f"{path}: no such image file")
    width, height, channels = image_size(path)
    if width * height > max_pixels:
        raise BadInputError(f"{path}: image is {width}x{height}, more than the {max_pixels}-pixel limit")
    with _libraries_quiet():
        buf = oiio.ImageBuf(str(path))
        data = buf.get_pixels(oiio.FLOAT)
    if data is None or buf.has_error:
        raise BadInputError(f"{path}: image data is corrupt or truncated ({_one_line(buf.geterror())})")
    return np.asarray(data, dtype=np.float32).reshape(height, width, channels)


def _write(path: Path, data: np.ndarray, fmt, attrs: dict) -> None:
    h, w = data.shape[:2]
    c = 1 if data.ndim == 2 else data.shape[2]
    spec = oiio.ImageSpec(w, h, c, fmt)
    for key, value in attrs.items():
        spec.attribute(key, value)
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise OSError(f"OpenImageIO cannot write {path.suffix} files")
        try:
            if not out.open(str(tmp), spec) or not out.write_image(np.ascontiguousarray(data)):
                raise OSError(f"could not write {path}: {out.geterror()}")
        finally:
            out.close()


def write_rgb8(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write uint8 (H, W, 3|4) sRGB code values as PNG/JPEG, atomically, colour space tagged."""
    path = Path(path)
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4):
        raise ValueError(f"expected uint8 (H, W, 3|4), got {image.dtype} {image.shape}")
    if path.suffix.lower() not in COLOUR_FORMATS:
        raise ValueError(f"colour images are written as {COLOUR_FORMATS}, not {path.suffix}")
    attrs = {"oiio:ColorSpace": "srgb_rec709_scene"}
    if path.suffix.lower() in (".jpg", ".jpeg"):
        attrs["Compression"] = "jpeg:95"
    _write(path, image, oiio.UINT8, attrs)


def write_linear_exr(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write float (H, W, C) linear values as a half-float EXR (zip), atomically."""
    path = Path(path)
    image = np.asarray(image, dtype=np.float32)
    if path.suffix.lower() != ".exr":
        raise ValueError(f"linear images are written as .exr, not {path.suffix}")
    _write(path, image, oiio.HALF, {"compression": "zip", "oiio:ColorSpace": "lin_rec709_scene"})
