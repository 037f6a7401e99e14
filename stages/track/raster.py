"""The model walker's silhouette on the processing raster, by scan conversion of its outlines.

Each part's outline samples run round the part in order (parts.outline_samples), so projected
to pixels they are the part's polygon. Walkcap pixel convention: x right, y down, origin at the
top-left corner of the top-left pixel (pixel centres at +½); OpenCV's fill puts pixel centres on
integers, hence the −½ shift.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from stages.track import kernel
from stages.track.manipulator import chain_pose

_SHIFT = 4
"""Fractional bits of the polygon vertices handed to cv2.fillPoly (1/16 px)."""


def outline_points(model, h_parts: np.ndarray) -> kernel.PointSet:
    """The model's outline points under one frame's part homographies (12, 3, 3), for the
    `outline` argument of `rasterise` and `part_coverage` (many poses, one frame)."""
    return kernel.PointSet.of(model.outline.points, model.outline.part, kernel.transposed_homographies(h_parts))


def _polygons(model, q: np.ndarray, h_parts: np.ndarray, origin: tuple[int, int], scale: int,
              outline: kernel.PointSet | None) -> list[np.ndarray]:
    """Each part's outline polygon (12 × (n_j, 2) int32, fillPoly's fixed point)."""
    pts = outline_points(model, h_parts) if outline is None else outline
    x, _ = kernel.project(pts.h, kernel.plane(chain_pose(q, model.body), pts), derivative=False)
    poly = np.rint(((x.T - np.asarray(origin, dtype=np.float64)) * scale - 0.5) * (1 << _SHIFT)).astype(np.int32)
    # Outline points run part by part (parts.outline_samples).
    bounds = np.searchsorted(model.outline.part, np.arange(13))
    return [np.ascontiguousarray(poly[bounds[j]:bounds[j + 1]]) for j in range(12)]


def rasterise(model, q: np.ndarray, h_parts: np.ndarray, box: tuple[int, int, int, int],
              supersample: int = 4, outline: kernel.PointSet | None = None) -> np.ndarray:
    """(h, w) bool model silhouette over the crop `box` (x0, y0, x1, y1): pixels at least half covered.

    Every part's projected outline polygon is scan-converted with sub-pixel vertices on a
    `supersample`× finer grid and area-averaged (supersample 1: pixels whose centre is inside).
    `outline`: `outline_points(model, h_parts)`, when the caller rasterises many poses.
    """
    x0, y0, x1, y1 = box
    ss = int(supersample)
    fine = np.zeros(((y1 - y0) * ss, (x1 - x0) * ss), np.uint8)
    poly = _polygons(model, q, h_parts, (x0, y0), ss, outline)
    for j in range(12):  # one call per part: a multi-polygon call fills overlaps even-odd
        cv2.fillPoly(fine, [poly[j]], 255, lineType=cv2.LINE_8, shift=_SHIFT)
    if ss == 1:
        return fine > 0
    cover = cv2.resize(fine, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    return cover >= 128


def part_coverage(model, q: np.ndarray, h_parts: np.ndarray, box: tuple[int, int, int, int],
                  parts: Sequence[int], outline: kernel.PointSet | None = None) -> np.ndarray:
    """(len(parts), h, w) bool: each listed part's own silhouette over the crop (pixel centres inside)."""
    x0, y0, x1, y1 = box
    out = np.zeros((len(parts), y1 - y0, x1 - x0), np.uint8)
    poly = _polygons(model, q, h_parts, (x0, y0), 1, outline)
    for i, j in enumerate(parts):
        cv2.fillPoly(out[i], [poly[j]], 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return out.astype(bool)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool masks (NaN when both are empty)."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else float("nan")


__all__ = ["iou", "outline_points", "part_coverage", "rasterise"]
