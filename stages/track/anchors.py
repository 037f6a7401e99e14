"""Anchor frames: AR(1) prediction and SSD search (paper §VI, eq. 10).

Anchor frames A_m are the frames at pose p ≈ 0 (left heel strike), complement anchors A_m^c
those at p ≈ ½. Recognize gives a first estimate of each (the frames nearest those poses on
its fitted line). Cycle durations follow the AR(1) model Δ_m = Δ_{m-1} + ξ_m, ξ_m ∈ ±α0
(schemas.gait), so the next anchor is predicted at A_m + Δ_m and searched within ±α0 of that
prediction for the frame that looks most like the previous anchor: the walker's silhouette,
resampled into a walker-centred patch (torso centre fixed, scale and heading removed, so a
left-walking shot compares like a right-walking one), compared by the sum of squared
differences. Walking at the same pose one cycle later looks the same; half a cycle away it is
the mirror pose, which the ±α0 window (a few frames) never reaches.

The silhouette is the cue (intensity changes with lighting along the path; the mask does not),
chosen over the intensity SSD of the paper because the preprocess mask is already on hand and
is what the whole walker's pose shows in.
"""

from __future__ import annotations

import cv2
import numpy as np

BOX_U = (-0.47, 0.47)
BOX_V = (-0.75, 0.37)
"""The patch covers u ∈ BOX_U·H (forward), v ∈ BOX_V·H (up) around the torso centre."""


def silhouette_patch(mask: np.ndarray, h_torso: np.ndarray, height_m: float, patch_px: int) -> np.ndarray:
    """(patch_px, w) float32 walker-centred silhouette: the mask resampled on the torso plane.

    Args:
        mask: (H, W) bool processing-raster mask.
        h_torso: (3, 3) torso-plane homography ((u, v, 1) metres → pixels).
        height_m: the walker's height (sets the patch's extent).
    """
    s = patch_px / ((BOX_V[1] - BOX_V[0]) * height_m)  # patch px per metre
    w = int(np.ceil((BOX_U[1] - BOX_U[0]) * height_m * s))
    xs = (np.arange(w) + 0.5) / s + BOX_U[0] * height_m
    ys = BOX_V[1] * height_m - (np.arange(patch_px) + 0.5) / s
    u, v = np.meshgrid(xs, ys)
    ph = np.einsum("ab,bhw->ahw", h_torso, np.stack([u, v, np.ones_like(u)]))
    mx = (ph[0] / ph[2] - 0.5).astype(np.float32)
    my = (ph[1] / ph[2] - 0.5).astype(np.float32)
    src = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 1.0)
    return cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)


def ssd(a: np.ndarray, b: np.ndarray) -> float:
    """Mean squared difference of two patches (∞ when either is empty)."""
    if a is None or b is None or a.sum() < 1 or b.sum() < 1:
        return float("inf")
    return float(np.mean((a - b) ** 2))


def search_anchors(
    patches: list[np.ndarray | None],
    first: int,
    period: float,
    alpha0: float,
) -> list[int]:
    """Anchor frames of one kind, from `first` (kept) both ways along the shot (eq. 10).

    Args:
        patches: per frame a silhouette patch, or None where the walker is not seen.
        first: a first anchor (recognize's frame nearest the pose).
        period: the first cycle duration Δ, frames.
        alpha0: search radius around each prediction, frames.

    Returns:
        Sorted anchor frames inside [0, N). Where no frame of a window shows the walker the
        prediction itself is kept (so the AR(1) recursion can go on).
    """
    n = len(patches)
    radius = int(np.floor(alpha0 + 1e-9))
    out = {int(first)}
    for sign in (1, -1):
        prev, delta = int(first), float(period)
        while True:
            pred = prev + sign * delta
            if not (-radius <= pred <= n - 1 + radius):
                break
            centre = round(pred)
            cands = [k for k in range(centre - radius, centre + radius + 1) if 0 <= k < n]
            if not cands:
                break
            cost = [ssd(patches[k], patches[prev]) for k in cands]
            if np.isfinite(min(cost)):
                best = cands[int(np.argmin(cost))]
            else:
                best = min(max(centre, 0), n - 1)
            if best == prev:
                break
            # Δ_m = Δ_{m-1} + ξ_m with |ξ_m| ≤ α0: the measured step, kept within the model.
            delta = float(np.clip(abs(best - prev), delta - alpha0, delta + alpha0))
            prev = best
            out.add(best)
    return sorted(out)


__all__ = ["BOX_U", "BOX_V", "search_anchors", "silhouette_patch", "ssd"]
