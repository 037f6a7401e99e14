"""Per-shot shape of the walker: part widths and per-frame placement from the walker mask.

The body model (schemas.body) has the proportions of a 1.70 m body in tight clothes; a real
walker's clothes, hair and build make some parts wider (on the Sports2D clip a loose T-shirt
widens her torso and upper arms by a third or more). Recognition's posture Θ_M(p_fit(k)) is the
gait prior's, whatever the walker wears, so the silhouette rendered from it misses the mask by
what the widths and the root track's per-frame error put between them. Recognize fits, once
per shot, what the prior does not say and the posture does not change:

- one in-plane width scale per part group (`WIDTH_GROUPS`: left and right parts share one,
  the walker is symmetric and one side is often hidden), the sagittal semi-axis `a` of each
  part's cone and caps (the lateral `b`, which a side view does not see, and the caps'
  lengths are kept: the same convention as the track stage's width measurement);
- per frame, a small translation of the model (the root track's error), searched around eq. 8's
  translation, so that the widths are not made to cover placement errors (and, with the
  stage's `root_correction`, authored as a torso-centre correction).

Both maximise the overlap (IoU) of the model silhouette with the walker mask in the canonical
raster, over a bounded sample of the frames the gait line fitted: a coordinate search of the
widths, each candidate re-rasterising only the parts it widens (`model_walker.SilhouetteRaster`),
alternating with the translations. numpy and OpenCV.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from schemas.body import JOINT_NAMES, Body
from stages.recognize.model_walker import (
    CanonicalFrame,
    SilhouetteRaster,
    ViewGeometry,
)

WIDTH_GROUPS: tuple[str, ...] = ("torso", "head", "upper_arm", "forearm", "thigh", "shank", "foot")
"""Parts that share one width scale (left and right together)."""

PART_GROUP: np.ndarray = np.array(
    [WIDTH_GROUPS.index(n[2:] if n[:2] in ("l_", "r_") else n) for n in JOINT_NAMES], dtype=np.int64
)
"""(12,) width group of each part (joint order)."""


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    inter = (a & b).sum(axis=(-2, -1))
    union = (a | b).sum(axis=(-2, -1))
    return inter / np.maximum(union, 1)


def shift_masks(masks: np.ndarray, shifts: np.ndarray) -> np.ndarray:
    """Masks (F, H, W) moved by minus each frame's model translation `shifts` (F, 2) int (dx, dy):
    comparing them with an unshifted model is comparing the masks with a model moved by +shift."""
    out = np.zeros_like(masks)
    h, w = masks.shape[-2:]
    for i, (dx, dy) in enumerate(np.asarray(shifts, dtype=np.int64)):
        ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy), slice(-dy, h))
        xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx), slice(-dx, w))
        out[i, yd, xd] = masks[i, ys, xs]
    return out


def best_shifts(
    model: np.ndarray, masks: np.ndarray, start: np.ndarray, radius: int
) -> tuple[np.ndarray, np.ndarray]:
    """Each frame's model translation within `radius` of `start` that maximises the IoU.

    Args:
        model: (F, H, W) bool model silhouettes (untranslated).
        masks: (F, H, W) bool walker masks.
        start: (F, 2) int translations (dx, dy) to search around, canonical px.
        radius: search radius, canonical px (a disc).

    Returns:
        (shifts (F, 2) int64, iou (F,) at them).
    """
    start = np.asarray(start, dtype=np.int64).reshape(-1, 2)
    best = np.full(len(model), -1.0)
    out = start.copy()
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if dx * dx + dy * dy > radius * radius + 0.5:
                continue
            cand = start + np.array([dx, dy])
            score = _iou(model, shift_masks(masks, cand))
            better = score > best
            best[better] = score[better]
            out[better] = cand[better]
    return out, best


@dataclass(frozen=True)
class ShapeFit:
    """The per-shot width fit.

    Attributes:
        width_scales: (G,) in-plane width scale of each group of `WIDTH_GROUPS`.
        shifts: (F, 2) int64, each sampled frame's model translation (dx, dy), canonical px.
        iou_before: (F,) IoU of the unscaled model at the start translations.
        iou: (F,) IoU at the fitted widths and translations.
    """

    width_scales: np.ndarray
    shifts: np.ndarray
    iou_before: np.ndarray
    iou: np.ndarray

    @property
    def part_scales(self) -> np.ndarray:
        """(12,) the width scale of every part, joint order."""
        return self.width_scales[PART_GROUP]


def fit_widths(
    theta: np.ndarray,
    body: Body,
    frame: CanonicalFrame,
    view: ViewGeometry | Sequence[ViewGeometry],
    masks: np.ndarray,
    start_shifts: np.ndarray,
    radius: int,
    scale_range: tuple[float, float] = (0.7, 2.0),
    rounds: int = 3,
) -> ShapeFit:
    """Width scales (per group) and per-frame translations maximising the model-mask overlap.

    Alternates (a) each frame's translation within `radius` canonical px of its start, at the
    current widths, and (b) a coordinate search of each group's scale over factors e^(±δ),
    e^(±2δ) (δ = 0.12, halved each round) within `scale_range`, maximising the MEAN IoU over the
    frames (not the median: every frame's evidence moves the widths; a frame whose mask is
    broken, occluded or merged with another mover, moves them little either way).

    Args:
        theta: (F, 12) the frames' postures Θ_M(p_fit(k)), radians.
        body, frame: as for `render_silhouettes`.
        view: the view of every frame, or one per frame (a static camera sees the walker from
            ahead, side-on, then from behind: stages.recognize.core's obliquity groups).
        masks: (F, H, W) bool walker masks in the canonical raster.
        start_shifts: (F, 2) int translations to start from (eq. 8's), canonical px.
        radius: translation search radius around the start, canonical px.
        scale_range: admissible width scales.
        rounds: alternations of (a) and (b).
    """
    masks = np.asarray(masks, dtype=bool)
    theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
    if masks.shape != (len(theta), frame.height, frame.width):
        raise ValueError(f"masks {masks.shape} must be (F, H, W) = {(len(theta), frame.height, frame.width)}")
    views = [view] * len(theta) if isinstance(view, ViewGeometry) else list(view)
    if len(views) != len(theta):
        raise ValueError(f"{len(views)} views for {len(theta)} frames")
    # Frames seen from the same view are rendered together; their postures do not change, so
    # each view's parts are placed once and a trial re-rasterises only the group it widens.
    by_view: dict[ViewGeometry, list[int]] = {}
    for i, v in enumerate(views):
        by_view.setdefault(v, []).append(i)
    rasters = [(idx, SilhouetteRaster(theta[idx], body, frame, v)) for v, idx in by_view.items()]

    def render(sc: np.ndarray, parts=range(12), bases: list | None = None) -> np.ndarray:
        out = np.empty(masks.shape, bool)
        for r, (idx, raster) in enumerate(rasters):
            out[idx] = raster.render(sc[PART_GROUP], parts, None if bases is None else bases[r])
        return out

    scales = np.ones(len(WIDTH_GROUPS))
    start = np.asarray(start_shifts, dtype=np.int64).reshape(-1, 2)
    before = _iou(render(scales), shift_masks(masks, start))
    lo, hi = scale_range
    step = 0.12
    shifts = start
    for _ in range(rounds):
        shifts, _ = best_shifts(render(scales), masks, start, radius)
        moved = shift_masks(masks, shifts)
        current = float(_iou(render(scales), moved).mean())
        for gi in range(len(scales)):
            group = np.flatnonzero(PART_GROUP == gi)
            others = np.flatnonzero(PART_GROUP != gi)
            bases = [raster.fine(scales[PART_GROUP], others) for _, raster in rasters]
            for factor in (math.exp(-2 * step), math.exp(-step), math.exp(step), math.exp(2 * step)):
                trial = scales.copy()
                trial[gi] = float(np.clip(scales[gi] * factor, lo, hi))
                score = float(_iou(render(trial, group, bases), moved).mean())
                if score > current + 1e-9:
                    current, scales = score, trial
        step *= 0.5
    final = _iou(render(scales), shift_masks(masks, shifts))
    return ShapeFit(scales, shifts, before, final)


__all__ = ["PART_GROUP", "WIDTH_GROUPS", "ShapeFit", "best_shifts", "fit_widths", "shift_masks"]
