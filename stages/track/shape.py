"""The walker's own part widths, measured on the walker mask while tracking.

The body model (schemas.body) has the fixed proportions of a 1.70 m body; a real walker's
clothes and build differ (on the Sports2D clip a loose T-shirt makes her torso and upper arms
far wider than the model's, her hair widens the head, trousers the legs). A silhouette fit with
parts of the wrong width trades pose for area: a too-narrow limb is pulled to the middle of the
mask's wider limb, or a too-narrow torso leaves the mask's edges uncovered whatever the pose.

Each part's in-plane width is scaled by a factor s (the sagittal semi-axis `a` of its cone and
caps, which a side view sees; the lateral semi-axis `b` is not observed and is kept). Scaling
is an affine map of the part's (t, r) frame (t along the axis, r across it): a point at
(t, r) moves to (t, s·r) and a normal (n_t, n_r) to (n_t, n_r / s) renormalised (the inverse
transpose), so the sample points keep their identity (templates stay valid) when s changes.

Measurement (per tracked frame, at the final pose): for the outline points that lie on the
union silhouette's boundary along a part's flanks (its caps excluded), the mask's signed
distance there says how far the mask's edge lies outside (+) or inside (−) the model's. The
median of each flank is taken and the two flanks averaged, so a part that sits a little to one
side (a pose error) adds nothing to its width: only parts seen on both flanks are measured. A
width in metres, s·a + δ, over the part's unscaled mean semi-axis gives the frame's measured
scale; a group's scale (left and right parts share one: the walker is symmetric and one side
is often hidden) is the median over its measurements so far. Measurements stop once every group
has `width_frames` of them, so memory does not grow with the shot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from schemas.body import JOINT_NAMES
from stages.track.parts import PartSamples, PartShape

WIDTH_GROUPS: tuple[str, ...] = ("torso", "head", "upper_arm", "forearm", "thigh", "shank", "foot")
"""Parts that share one width scale (left and right together)."""

PART_GROUP: np.ndarray = np.array(
    [WIDTH_GROUPS.index(n[2:] if n[:2] in ("l_", "r_") else n) for n in JOINT_NAMES], dtype=np.int64
)
"""(12,) width group of each part (joint order)."""

FLANK_MARGIN = 0.05
"""Outline points within this fraction of a part's length from its ends are cap points, not flank."""


def scale_shape(shape: PartShape, scales: np.ndarray) -> PartShape:
    """`shape` with each part's in-plane semi-axes times `scales` (12,) (caps' lengths kept)."""
    s = np.asarray(scales, dtype=np.float64)
    return PartShape(shape.start, shape.end, shape.radius * s[:, None], shape.caps)


def scale_samples(samples: PartSamples, shape: PartShape, scales: np.ndarray) -> PartSamples:
    """Sample points of the unscaled `shape` moved to the widths `scales` (12,): (t, r) → (t, s·r).

    Outward normals follow the inverse transpose, (n_t, n_r / s), renormalised; interior points
    (zero normal) keep a zero normal.
    """
    s = np.asarray(scales, dtype=np.float64)[samples.part]
    d = shape.direction[samples.part]
    n = np.stack([d[:, 1], -d[:, 0]], axis=1)  # the part's across-axis direction (parts.interior_samples)
    rel = samples.points - shape.start[samples.part]
    t = np.sum(rel * d, axis=1)
    r = np.sum(rel * n, axis=1)
    points = shape.start[samples.part] + t[:, None] * d + (s * r)[:, None] * n
    nt = np.sum(samples.normal * d, axis=1)
    nr = np.sum(samples.normal * n, axis=1) / s
    normal = nt[:, None] * d + nr[:, None] * n
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.where(length > 1e-12, normal / np.maximum(length, 1e-12), 0.0)
    return PartSamples(points, samples.part, normal)


def flank_sides(shape: PartShape, outline: PartSamples) -> tuple[np.ndarray, np.ndarray]:
    """(flank (S,) bool, side (S,) ±1) of outline points: on a part's flank (not its caps), and
    which side of its axis (the sign of r)."""
    j = outline.part
    d = shape.direction[j]
    rel = outline.points - shape.start[j]
    t = np.sum(rel * d, axis=1)
    r = rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0]
    length = shape.length[j]
    flank = (t >= FLANK_MARGIN * length) & (t <= (1.0 - FLANK_MARGIN) * length)
    return flank, np.where(r >= 0, 1.0, -1.0)


def width_residuals(mask_sd_px: np.ndarray, part: np.ndarray, usable: np.ndarray, side: np.ndarray,
                    px_per_m: float, min_points: int) -> np.ndarray:
    """(12,) metres: per part, how much wider (+) or narrower (−) the mask is than the model.

    Args:
        mask_sd_px: (S,) the mask's signed distance at each outline point, pixels (> 0 outside).
        part: (S,) part of each outline point; usable: (S,) on the union boundary, on a flank,
            inside the crop; side: (S,) ±1 the flank.
        px_per_m: the frame's image scale at the walker.
        min_points: fewest usable points on each flank for a part to be measured (else NaN).
    """
    out = np.full(12, np.nan)
    grow = -np.asarray(mask_sd_px, dtype=np.float64) / px_per_m
    for j in range(12):
        sel = usable & (part == j)
        a = grow[sel & (side > 0)]
        b = grow[sel & (side < 0)]
        if len(a) >= min_points and len(b) >= min_points:
            out[j] = 0.5 * (float(np.median(a)) + float(np.median(b)))
    return out


@dataclass
class WidthEstimator:
    """The running width scales of the 7 groups from per-frame measurements.

    Attributes:
        mean_radius: (12,) the unscaled model's mean in-plane semi-axis per part, metres.
        limits: (low, high) clip of every scale.
        frames: measurements kept per group (then the group's scale is final).
        min_frames: a group keeps scale 1 until it has this many measurements.
    """

    mean_radius: np.ndarray
    limits: tuple[float, float]
    frames: int
    min_frames: int
    samples: list[list[float]] = field(default_factory=lambda: [[] for _ in WIDTH_GROUPS])

    def scales(self) -> np.ndarray:
        """(12,) the current scale of every part."""
        lo, hi = self.limits
        g = np.ones(len(WIDTH_GROUPS))
        for i, values in enumerate(self.samples):
            if len(values) >= self.min_frames:
                # Rounded to 1e-4 (a width is not known better than a percent): the last bits of
                # a measurement vary from run to run, and fed back into the model they would make
                # the whole track differ in its last bits (captures must be byte-identical).
                g[i] = round(float(np.clip(np.median(values), lo, hi)), 4)
        return g[PART_GROUP]

    @property
    def done(self) -> bool:
        return all(len(v) >= self.frames for v in self.samples)

    def add(self, residual_m: np.ndarray, scales_used: np.ndarray) -> bool:
        """Add one frame's residuals (12,) (NaN: not measured), taken at `scales_used` (12,).

        Returns whether anything was added (the scales may have changed).
        """
        added = False
        absolute = (scales_used * self.mean_radius + residual_m) / self.mean_radius
        for i in range(len(WIDTH_GROUPS)):
            if len(self.samples[i]) >= self.frames:
                continue
            vals = absolute[(PART_GROUP == i) & np.isfinite(absolute)]
            if len(vals):
                # Both sides of a pair in one frame count as one measurement (their mean).
                self.samples[i].append(float(np.mean(vals)))
                added = True
        return added


__all__ = [
    "PART_GROUP",
    "WIDTH_GROUPS",
    "WidthEstimator",
    "flank_sides",
    "scale_samples",
    "scale_shape",
    "width_residuals",
]
