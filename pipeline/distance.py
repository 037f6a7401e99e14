"""Exact Euclidean distance transform, the same in every process.

cv2.distanceTransform (DIST_L2, DIST_MASK_PRECISE) gives the exact Euclidean distance to the
nearest zero pixel, but rounded differently from one process to the next (OpenCV 5.1.0: a
float32 ulp at some pixels; within one process repeated calls agree, which points at memory
layout, unconfirmed), so a capture run twice did not give the same track layer. The exact distance is the square root of an integer
(dx² + dy²): rounding the squared value to that integer and taking the root again removes the
noise, exactly, while the squared error stays under 0.5 (distances under 4096 px; farther
values, e.g. OpenCV's huge value for an image without a zero pixel, are left as they are).
"""

from __future__ import annotations

import cv2
import numpy as np

_EXACT_BELOW = 4096.0


def euclidean_distance(src: np.ndarray) -> np.ndarray:
    """float32 (H, W): each pixel's Euclidean distance (px) to the nearest zero pixel of uint8
    `src` (cv2.distanceTransform with DIST_L2 and DIST_MASK_PRECISE, made reproducible)."""
    d = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64)
    exact = np.sqrt(np.rint(d * d))
    return np.where(d < _EXACT_BELOW, exact, d).astype(np.float32)


__all__ = ["euclidean_distance"]
