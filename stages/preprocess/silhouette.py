"""The walker's silhouette made solid: one person, no camouflage gaps.

Where the walker's clothes match the background (a grey shirt in front of a grey wall) the
mover mask breaks her torso into pieces separated by thin gaps and holes. Every later stage
reads this mask as the walker's outline (track's silhouette residuals, texture's valid samples,
compare's IoU), so a gap there is an error everywhere. A closing at a radius proportional to the
walker's own height joins the pieces; holes that are small against her area are then filled. The
big enclosed regions (between the legs in mid-stride, between an arm and the torso) are real
background and stay open. Sizes scale with the walker, not with the frame, so a small walker far
away is treated like a large one near.
"""

from __future__ import annotations

import cv2
import numpy as np


def solid_silhouette(mask: np.ndarray, close_frac: float, max_hole_frac: float) -> np.ndarray:
    """Close and hole-fill one walker's mask.

    Args:
        mask: bool (H, W), the walker's own mask in one frame (`walker_select.walker_mask`).
        close_frac: radius of the closing, as a fraction of the mask's height (rows it spans);
            a radius under 1 px leaves the mask as it is.
        max_hole_frac: enclosed background regions smaller than this fraction of the mask's
            area (after the closing) are filled.

    Returns:
        bool (H, W): the solid silhouette; all False where `mask` is.
    """
    mask = np.asarray(mask, dtype=bool)
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return mask.copy()
    cols = np.flatnonzero(mask.any(axis=0))
    radius = round(close_frac * (rows[-1] - rows[0] + 1))
    # Work in the mask's box, padded with background by more than the closing reaches: the same
    # result as on the whole frame, at the cost of the box only, and a silhouette at the
    # frame's edge is neither glued to it nor has holes that open onto it.
    pad = radius + 1
    y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    sub = cv2.copyMakeBorder(mask[y0:y1, x0:x1].view(np.uint8), pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    if radius >= 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        sub = cv2.morphologyEx(sub, cv2.MORPH_CLOSE, kernel)
    solid = sub.astype(bool)
    if max_hole_frac > 0:
        _, labels, stats, _ = cv2.connectedComponentsWithStats((~solid).view(np.uint8), connectivity=4)
        sh, sw = solid.shape
        x, y, bw, bh, area = (stats[:, i] for i in range(5))
        hole = (x > 0) & (y > 0) & (x + bw < sw) & (y + bh < sh) & (area < max_hole_frac * solid.sum())
        hole[0] = False  # label 0 is the silhouette itself
        solid |= hole[labels]
    out = np.zeros_like(mask)
    out[y0:y1, x0:x1] = solid[pad:-pad, pad:-pad]  # a closing stays inside the mask's box
    return out
