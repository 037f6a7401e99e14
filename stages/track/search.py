"""Pose hypotheses tried before the Gauss-Newton refinement: escaping its local minima.

Gauss-Newton on the silhouette only sees the outline it is on. A limb that the initial pose
puts inside the torso has no outline on the union silhouette, so nothing pulls it out to where
the mask shows it; mask-contour points of that limb pair with the torso's outline instead. On
the Sports2D clip her arms swing far wider than the gait prior's and her steps drift from the
recognised phase, and tracking kept both arms along the body. Two discrete searches, scored
against the walker mask, set the starting pose of each measured frame:

1. Local phase (the deterministic gait model of paper §III): the whole posture Θ_M(p(k) + δ),
   plus the walker's current deviation from the prior, for δ on a grid around the recognised
   pose p(k); score = silhouette IoU − w·(δ/σ)² − w·((δ − δ_prev)/σ_t)². The chosen Θ_M(p + δ)
   is also the prior mean of the refinement (a walker's step need not keep the fitted line's
   phase).
2. Each limb chain, in the tracking order (near limbs first), on a grid of its proximal and
   middle joint angles (shoulder and elbow, hip and knee; the foot follows the shank), scored by
   the region gain of the chain's area: +1 for a mask pixel that no other part covers, −λ for a
   pixel outside the mask, 0 where another part already is (a blurred map sampled at a grid of
   points inside the chain's parts: area in pixels), minus a Gaussian prior towards the prior
   mean in the same pixel units. This is the change of the silhouette's overlap when the chain
   moves, so a limb goes where the mask has an unexplained limb-shaped region.

Both are cheap: the phase search rasterises a dozen silhouettes, the limb search samples one
map at a few thousand points per chain (every candidate pose at once).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from stages.track.images import sample
from stages.track.manipulator import image_points_batch
from stages.track.parts import PART_CHAIN
from stages.track.raster import iou, outline_points, part_coverage, rasterise


def phase_search(model, q: np.ndarray, dev: np.ndarray, thetas: np.ndarray, penalty: np.ndarray,
                 mask: np.ndarray, box: tuple[int, int, int, int], h_parts: np.ndarray) -> int:
    """Index of the best phase hypothesis.

    Args:
        q: (14,) the current pose (its root is kept); dev: (12,) deviation from the prior carried
            over from the previous frame (added to every hypothesis).
        thetas: (D, 12) radians, Θ_M(p + δ_d); penalty: (D,) the prior cost of each δ_d (IoU units).
        mask: (h, w) bool walker mask over the crop `box`.
    """
    best, best_score = 0, -math.inf
    outline = outline_points(model, h_parts)
    for d in range(len(thetas)):
        qc = np.array(q, dtype=np.float64)
        qc[2:] = np.clip(thetas[d] + dev, model.lower[2:], model.upper[2:])
        score = iou(rasterise(model, qc, h_parts, box, supersample=1, outline=outline), mask) - penalty[d]
        if score > best_score:
            best, best_score = d, score
    return best


def limb_search(model, q: np.ndarray, mu: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int],
                h_parts: np.ndarray, cfg) -> np.ndarray:
    """(14,) q with every limb chain moved to its best grid hypothesis (see the module docstring).

    Args:
        q: (14,) the starting pose; mu: (12,) the prior mean (radians).
        mask: (h, w) bool walker mask over the crop `box`.
        cfg: TrackConfig (search_* fields).
    """
    q = np.array(q, dtype=np.float64)
    outline = outline_points(model, h_parts)
    coverage = part_coverage(model, q, h_parts, box, range(12), outline)
    prox = np.radians(np.asarray(cfg.search_proximal_deg, dtype=np.float64))
    mid = np.radians(np.asarray(cfg.search_middle_deg, dtype=np.float64))
    grid = np.stack(np.meshgrid(prox, mid, indexing="ij"), axis=-1).reshape(-1, 2)
    lam = cfg.search_outside_cost
    sigma = math.radians(cfg.search_prior_deg)
    area = cfg.search_spacing_px ** 2  # one point's area, px² (points are laid out at that spacing)
    origin = (box[0], box[1])
    pts = model.search_points
    for chains in model.stage_chains[1:]:
        for c in chains:
            cp = np.flatnonzero(PART_CHAIN == c)
            others = np.any(coverage[np.flatnonzero(PART_CHAIN != c)], axis=0)
            gain = np.where(others, 0.0, np.where(mask, 1.0, -lam)).astype(np.float32)
            if cfg.search_blur_px > 0:
                gain = cv2.GaussianBlur(gain, (0, 0), cfg.search_blur_px)
            sel = (PART_CHAIN == c)[pts.part]
            local, part = pts.points[sel], pts.part[sel]
            j0, j1 = cp[0], cp[1]
            qs = np.repeat(q[None], len(grid), axis=0)
            qs[:, 2 + j0] += grid[:, 0]
            qs[:, 2 + j1] += grid[:, 1]
            qs[:, 2:] = np.clip(qs[:, 2:], model.lower[2:], model.upper[2:])
            # The proximal part moves with the proximal angle only: its points are projected and
            # sampled once per proximal angle (the grid rows with the first middle angle).
            near = part == j0
            value = np.empty((len(qs), len(part)))
            inside = np.empty((len(qs), len(part)), dtype=bool)
            x = image_points_batch(qs[::len(mid)], model.body, local[near], part[near], h_parts)
            v, ok = sample(gain[..., None], x.reshape(-1, 2), origin)
            value[:, near] = np.repeat(v[0].reshape(len(prox), -1), len(mid), axis=0)
            inside[:, near] = np.repeat(ok.reshape(len(prox), -1), len(mid), axis=0)
            x = image_points_batch(qs, model.body, local[~near], part[~near], h_parts)
            v, ok = sample(gain[..., None], x.reshape(-1, 2), origin)
            value[:, ~near] = v[0].reshape(len(qs), -1)
            inside[:, ~near] = ok.reshape(len(qs), -1)
            score = np.where(inside, value, -lam).sum(axis=1) * area
            score -= cfg.search_prior_px * np.sum(((qs[:, 2 + cp] - mu[cp]) / sigma) ** 2, axis=1)
            best = int(np.argmax(score))
            if np.any(qs[best] != q):
                q = qs[best]
                coverage[cp] = part_coverage(model, q, h_parts, box, cp, outline)
    return q


__all__ = ["limb_search", "phase_search"]
