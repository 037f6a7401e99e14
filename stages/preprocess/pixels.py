"""Pixel-coordinate conventions of the preprocess stage.

walkcap's pixel coordinates (DESIGN §4): x right, y down, origin at the top-left CORNER of the
top-left pixel, so pixel (i, j) covers [i, i+1) × [j, j+1) and its centre is (i + 0.5, j + 0.5).
OpenCV puts pixel centres at integers. Every homography and point this stage stores is in
walkcap's convention; OpenCV calls convert at the call site with these helpers.

With corner-origin coordinates, resizing an image by a factor s maps points by exactly
p' = s·p, so a homography on a downscaled processing raster lifts to full resolution by
conjugation with diag(s, s, 1).
"""

from __future__ import annotations

import numpy as np

_CV_TO_OURS = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
_OURS_TO_CV = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])


def points_cv_to_ours(points: np.ndarray) -> np.ndarray:
    """(..., 2) OpenCV pixel coordinates (centres at integers) → walkcap's (centres at +0.5)."""
    return np.asarray(points, dtype=np.float64) + 0.5


def points_ours_to_cv(points: np.ndarray) -> np.ndarray:
    return np.asarray(points, dtype=np.float64) - 0.5


def homography_cv_to_ours(h_cv: np.ndarray) -> np.ndarray:
    """A 3×3 homography between OpenCV pixel coordinates, expressed in walkcap's."""
    return _CV_TO_OURS @ np.asarray(h_cv, dtype=np.float64) @ _OURS_TO_CV


def homography_ours_to_cv(h_ours: np.ndarray) -> np.ndarray:
    """The OpenCV-convention form of a walkcap homography (for cv2.warpPerspective & co)."""
    return _OURS_TO_CV @ np.asarray(h_ours, dtype=np.float64) @ _CV_TO_OURS


def rescale_homography(h: np.ndarray, scale_src: float, scale_dst: float | None = None) -> np.ndarray:
    """H between rasters scaled by s_src / s_dst → H between the unscaled rasters.

    If `h` maps points of a source raster resized by `scale_src` to a destination raster
    resized by `scale_dst` (default the same), the result maps the original rasters:
    H_full = diag(1/s_dst) · H · diag(s_src).
    """
    s_dst = scale_src if scale_dst is None else scale_dst
    return np.diag([1.0 / s_dst, 1.0 / s_dst, 1.0]) @ np.asarray(h, dtype=np.float64) @ np.diag([scale_src, scale_src, 1.0])


def apply_homography(h: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map (..., 2) points by a 3×3 homography."""
    p = np.asarray(points, dtype=np.float64)
    ph = np.concatenate([p, np.ones(p.shape[:-1] + (1,))], axis=-1) @ np.asarray(h, dtype=np.float64).T
    return ph[..., :2] / ph[..., 2:3]


def corner_error(h_est: np.ndarray, h_true: np.ndarray, width: int, height: int) -> float:
    """Largest distance (px) between where two homographies put the raster's four corners."""
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    return float(np.max(np.linalg.norm(apply_homography(h_est, corners) - apply_homography(h_true, corners), axis=-1)))
