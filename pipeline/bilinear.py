"""Bilinear samples of an image at scattered points, by OpenCV's remap.

cv2.remap on float32 data with float32 maps interpolates with float weights (no 1/32-pixel
quantisation, unlike its 8-bit paths), at a fraction of the cost of four numpy gathers and
their weights; it releases the GIL. Its maps are images: the points are laid out as one row,
or folded into rows of 1024 past remap's limit of SHRT_MAX columns. remap's cost goes with its
rows: a column of the same points took 1.4-4.6x as long (`bench/bench_remap_layout.py`, which
also checks that the samples are the same).
"""

from __future__ import annotations

import cv2
import numpy as np

_FOLD = 1024
_MAX_WIDTH = 32_000
"""Below remap's SHRT_MAX (32767) columns."""


def remap_points(image: np.ndarray, x: np.ndarray, y: np.ndarray, border: int = cv2.BORDER_CONSTANT) -> np.ndarray:
    """(N, C) float32 bilinear samples of a float32 (H, W) or (H, W, C) image at OpenCV pixel
    coordinates (x, y) (N,) each (pixel centres at integers); `border` is an OpenCV border
    mode (constant 0, or cv2.BORDER_REPLICATE: the nearest edge pixel's value)."""
    n = len(x)
    channels = 1 if image.ndim == 2 else image.shape[2]
    if n == 0:  # remap refuses empty maps
        return np.zeros((0, channels), np.float32)
    if n < _MAX_WIDTH:
        mx = np.ascontiguousarray(x, dtype=np.float32).reshape(1, -1)
        my = np.ascontiguousarray(y, dtype=np.float32).reshape(1, -1)
    else:
        rows = -(-n // _FOLD)
        mx = np.zeros(rows * _FOLD, np.float32)
        my = np.zeros(rows * _FOLD, np.float32)
        mx[:n], my[:n] = x, y
        mx, my = mx.reshape(rows, _FOLD), my.reshape(rows, _FOLD)
    out = cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=border, borderValue=0.0)
    return out.reshape(-1, channels)[:n]


__all__ = ["remap_points"]
