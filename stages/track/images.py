"""Per-frame image measurements for tracking: blur levels, gradients, the mask's signed distance.

Everything is computed on a crop around the walker (the union of the predicted model and the
mask, plus a margin) and kept in processing-raster pixel coordinates (walkcap convention: x
right, y down, origin at the top-left corner; pixel centres at +½). Sampling is bilinear,
over all the points at once, by OpenCV's remap (`pipeline.bilinear`), on maps laid out
channels last.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.bilinear import remap_points
from pipeline.distance import euclidean_distance


@dataclass(frozen=True)
class FrameMaps:
    """Sampled maps of one frame's crop.

    Attributes:
        origin: (x0, y0) integer pixel offset of the crop in the processing raster.
        intensity: (L, h, w, 3) float32 per level: grey value in [0, 1] and its x, y gradients
            (per pixel) of the frame blurred by σ_l.
        sdf: (h, w, 3) float32 or None: the mask's signed distance (pixels, positive outside)
            and its gradients.
        contour: (M, 2) float64 mask-contour pixels (walkcap coordinates), excluding those on
            the image border (a walker cut by the frame edge has no contour there).
        mask_area: pixels in the mask.
    """

    origin: tuple[int, int]
    intensity: np.ndarray
    sdf: np.ndarray | None
    contour: np.ndarray
    mask_area: int


def level_sigma(level: int) -> float:
    """Blur σ (pixels) of coarse-to-fine level `level` (0 is the finest, unblurred)."""
    return 0.0 if level <= 0 else float(2 ** level) - 0.5


def crop_box(points: np.ndarray, mask_box: tuple[int, int, int, int] | None, size: tuple[int, int], margin: int) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) integer crop covering `points` (S, 2) and `mask_box`, plus `margin`."""
    w, h = size
    x0, y0 = np.floor(points.min(axis=0)).astype(int)
    x1, y1 = np.ceil(points.max(axis=0)).astype(int)
    if mask_box is not None:
        x0, y0 = min(x0, mask_box[0]), min(y0, mask_box[1])
        x1, y1 = max(x1, mask_box[2]), max(y1, mask_box[3])
    return (max(int(x0) - margin, 0), max(int(y0) - margin, 0), min(int(x1) + margin, w), min(int(y1) + margin, h))


def mask_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


def _with_gradient(img: np.ndarray) -> np.ndarray:
    """(h, w, 3) float32: the image and its x, y gradients, channels last (`sample`'s layout)."""
    gy, gx = np.gradient(img)
    return np.stack([img, gx, gy], axis=-1).astype(np.float32)


def signed_distance(mask: np.ndarray) -> np.ndarray:
    """(h, w) float32 signed distance to the mask's boundary, pixels: > 0 outside, < 0 inside.

    The zero crossing lies halfway between an inside and an outside pixel centre, i.e. on the
    pixel edge that the binary mask puts the boundary on.
    """
    m = mask.astype(np.uint8)
    out = euclidean_distance(1 - m)
    inside = euclidean_distance(m)
    return (np.where(m > 0, 0.5 - inside, out - 0.5)).astype(np.float32)


def contour_pixels(mask: np.ndarray, image_size: tuple[int, int], origin: tuple[int, int], limit: int,
                   sdf: np.ndarray | None = None) -> np.ndarray:
    """(M, 2) points on the mask's outer boundary (pixel-edge midpoints), at most `limit`.
    `sdf`: the mask's `_with_gradient(signed_distance(mask))` when the caller has it already."""
    m = mask.astype(np.uint8)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    pts = np.concatenate([c[:, 0, :] for c in contours]).astype(np.float64)
    # Contour pixels are inside pixels on the boundary; move each half a pixel outwards along
    # the signed distance's gradient so the point sits on the pixel edge (the boundary).
    if sdf is None:
        sdf = _with_gradient(signed_distance(mask))
    gx, gy = sdf[..., 1], sdf[..., 2]
    ix, iy = pts[:, 0].astype(int), pts[:, 1].astype(int)
    g = np.stack([gx[iy, ix], gy[iy, ix]], axis=1)
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-6)
    pts = pts + 0.5 + 0.5 * g + np.asarray(origin, dtype=np.float64)
    w, h = image_size
    keep = (pts[:, 0] > 2.0) & (pts[:, 0] < w - 2.0) & (pts[:, 1] > 2.0) & (pts[:, 1] < h - 2.0)
    pts = pts[keep]
    if len(pts) > limit:
        pts = pts[np.linspace(0, len(pts) - 1, limit).astype(int)]
    return pts


def frame_maps(
    grey: np.ndarray,
    mask: np.ndarray | None,
    box: tuple[int, int, int, int],
    levels: int,
    contour_limit: int,
) -> FrameMaps:
    """Crop `grey` (H, W) float32 and `mask` (H, W) bool to `box` and build the sampled maps."""
    x0, y0, x1, y1 = box
    crop = grey[y0:y1, x0:x1]
    inten = []
    for level in range(levels):
        s = level_sigma(level)
        img = cv2.GaussianBlur(crop, (0, 0), s) if s > 0 else crop
        inten.append(_with_gradient(img))
    sdf = contour = None
    area = 0
    if mask is not None:
        mc = mask[y0:y1, x0:x1]
        area = int(mask.sum())
        sdf = _with_gradient(signed_distance(mc))
        contour = contour_pixels(mc, (grey.shape[1], grey.shape[0]), (x0, y0), contour_limit, sdf)
    return FrameMaps((x0, y0), np.stack(inten), sdf, np.zeros((0, 2)) if contour is None else contour, area)


def sample(maps: np.ndarray, x: np.ndarray, origin: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear samples of (h, w, C) float32 `maps` at pixels x (S, 2) (walkcap coordinates);
    outside the crop, the nearest edge pixel's value.

    Returns:
        (values (C, S) float64, valid (S,) bool: inside the crop).
    """
    h, w = maps.shape[:2]
    fx = x[:, 0] - (origin[0] + 0.5)
    fy = x[:, 1] - (origin[1] + 0.5)
    valid = (fx >= 0) & (fy >= 0) & (fx <= w - 1) & (fy <= h - 1)
    v = remap_points(maps, fx, fy, cv2.BORDER_REPLICATE)
    return v.T.astype(np.float64), valid


__all__ = ["FrameMaps", "contour_pixels", "crop_box", "frame_maps", "level_sigma", "mask_box", "sample", "signed_distance"]
