"""Sample points on and inside the 12 body parts, and the parts' in-plane shape (paper §III).

A part seen from its side (along the walker's lateral axis) is the set of points within a(t)
of its axis: a(t) interpolates the cone's in-plane semi-axes linearly between `start` and
`end` and follows an ellipse over each cap (schemas.body.PartSpec). Tracking needs two kinds
of points per part, laid out once per shot in the part's joint-local frame (metres):

- interior points (brightness constancy, eqs. 21–26): a grid over the part, kept a margin
  inside its outline, each carrying the appearance it had when last seen;
- outline points (silhouette term): the outline sampled along its length, with the outward
  normal.

`part_signed_distance` tells, for points in the walker's plane, how far inside or outside each
part they are (negative inside): occlusion tests, the union silhouette's boundary, and the
rasterised model silhouette all come from it, in closed form, with no meshes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from schemas.body import CHAINS, JOINT_NAMES, Body
from schemas.kinematics import part_lateral_offsets

CHAIN_NAMES: tuple[str, ...] = tuple(CHAINS)
"""head_torso, l_arm, r_arm, l_leg, r_leg (schemas.body.CHAINS order)."""

PART_CHAIN: np.ndarray = np.array(
    [next(i for i, parts in enumerate(CHAINS.values()) if name in parts) for name in JOINT_NAMES], dtype=np.int64
)
"""(12,) chain index of each part (joint order)."""


@dataclass(frozen=True)
class PartShape:
    """In-plane shape of the 12 parts, arrays over parts (joint order), metres.

    Attributes:
        start, end: (12, 2) axis end points in the joint-local X-Y plane.
        radius: (12, 2) in-plane semi-axis a at start and end.
        caps: (12, 2) cap lengths (proximal, distal).
    """

    start: np.ndarray
    end: np.ndarray
    radius: np.ndarray
    caps: np.ndarray

    # Cached: the visibility tests ask for them thousands of times a shot (the arrays are not
    # meant to be changed in place).
    @cached_property
    def length(self) -> np.ndarray:
        return np.linalg.norm(self.end - self.start, axis=1)

    @cached_property
    def direction(self) -> np.ndarray:
        return (self.end - self.start) / self.length[:, None]


def part_shape(body: Body) -> PartShape:
    specs = [body.part(j) for j in range(12)]
    return PartShape(
        start=np.array([s.start for s in specs], dtype=np.float64),
        end=np.array([s.end for s in specs], dtype=np.float64),
        radius=np.array([(s.start_radii[0], s.end_radii[0]) for s in specs], dtype=np.float64),
        caps=np.array([s.cap_lengths for s in specs], dtype=np.float64),
    )


def half_width(shape: PartShape, t: np.ndarray, parts: np.ndarray | None = None) -> np.ndarray:
    """a(t): the in-plane half width at axis coordinate t (metres from `start`), 0 off the part.

    `t` is (..., P) with P = 12 (or len(parts)), the part axis last.
    """
    idx = np.arange(12) if parts is None else np.asarray(parts)
    length = shape.length[idx]
    a0, a1 = shape.radius[idx, 0], shape.radius[idx, 1]
    c0, c1 = shape.caps[idx, 0], shape.caps[idx, 1]
    cone = a0 + (a1 - a0) * np.clip(t / length, 0.0, 1.0)
    cap0 = a0 * np.sqrt(np.clip(1.0 - (t / c0) ** 2, 0.0, 1.0))
    cap1 = a1 * np.sqrt(np.clip(1.0 - ((t - length) / c1) ** 2, 0.0, 1.0))
    return np.where(t < 0, cap0, np.where(t > length, cap1, cone))


def part_signed_distance(shape: PartShape, local: np.ndarray, parts: np.ndarray | None = None) -> np.ndarray:
    """Approximate signed distance (metres, negative inside) of points to each part's outline.

    Args:
        local: (..., P, 2) each point in each part's joint-local frame, P = 12 (or len(parts)).
        parts: the parts of the last-but-one axis (default all 12, joint order).

    Returns:
        (..., P): |r| − a(t) across the axis, and beyond the caps the distance past the pole
        (exact on the flanks, an upper bound near the caps: good enough for visibility).
    """
    idx = np.arange(12) if parts is None else np.asarray(parts)
    rel = local - shape.start[idx]
    d = shape.direction[idx]
    t = np.sum(rel * d, axis=-1)
    r = rel[..., 0] * d[:, 1] - rel[..., 1] * d[:, 0]
    a = half_width(shape, t, idx)
    across = np.abs(r) - a
    c0, c1, length = shape.caps[idx, 0], shape.caps[idx, 1], shape.length[idx]
    beyond = np.maximum(-c0 - t, t - length - c1)
    return np.where(beyond > 0, np.hypot(beyond, np.maximum(np.abs(r) - a, 0.0)), np.maximum(across, np.minimum(beyond, 0.0)))


@dataclass(frozen=True)
class PartSamples:
    """Sample points of every part in its joint-local frame.

    Attributes:
        points: (S, 2) float64 metres, joint-local X-Y.
        part: (S,) int64 part (joint) index of each point.
        normal: (S, 2) outward unit normal (outline points; zeros for interior points).
    """

    points: np.ndarray
    part: np.ndarray
    normal: np.ndarray

    def __len__(self) -> int:
        return len(self.part)


def interior_samples(shape: PartShape, spacing_m: float, margin_m: float) -> PartSamples:
    """A grid over each part with `spacing_m`, kept `margin_m` inside (at most half the width)."""
    pts, idx = [], []
    for j in range(12):
        length, (c0, c1) = shape.length[j], shape.caps[j]
        t = np.arange(-c0 + 0.5 * spacing_m, length + c1, spacing_m)
        a = half_width(shape, t[:, None], np.array([j]))[:, 0]
        keep = np.maximum(a - margin_m, 0.5 * a)
        amax = float(shape.radius[j].max())
        r = np.arange(-amax, amax + 1e-12, spacing_m)
        r = r - 0.5 * (r[0] + r[-1])  # symmetric about the axis
        tt, rr = np.meshgrid(t, r, indexing="ij")
        inside = np.abs(rr) <= keep[:, None]
        inside[np.arange(len(t)), np.argmin(np.abs(rr), axis=1)] |= a > 0  # the axis row always
        d = shape.direction[j]
        n = np.array([d[1], -d[0]])
        p = shape.start[j] + tt[inside, None] * d + rr[inside, None] * n
        pts.append(p)
        idx.append(np.full(len(p), j))
    points = np.concatenate(pts)
    return PartSamples(points, np.concatenate(idx).astype(np.int64), np.zeros_like(points))


def outline_samples(shape: PartShape, spacing_m: float) -> PartSamples:
    """Each part's outline (flanks and cap arcs) at about `spacing_m`, with outward normals."""
    pts, idx, nrm = [], [], []
    for j in range(12):
        length, (c0, c1) = shape.length[j], shape.caps[j]
        a0, a1 = shape.radius[j]
        d = shape.direction[j]
        n = np.array([d[1], -d[0]])
        # Parametrise by angle on the caps and by t on the flanks; sample by arc length.
        psi = np.linspace(0.0, np.pi, 64)
        cap0 = np.stack([-c0 * np.sin(psi), a0 * np.cos(psi)], 1)  # (t, r) from +a0 round to −a0
        cap1 = np.stack([length + c1 * np.sin(psi), -a1 * np.cos(psi)], 1)  # −a1 round to +a1
        loop = np.concatenate([cap0, cap1, cap0[:1]])
        seg = np.linalg.norm(np.diff(loop, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        m = max(int(np.ceil(s[-1] / spacing_m)), 8)
        q = (np.arange(m) + 0.5) * s[-1] / m
        t = np.interp(q, s, loop[:, 0])
        r = np.interp(q, s, loop[:, 1])
        tan_t = np.interp(q + 1e-4, s, loop[:, 0]) - np.interp(q - 1e-4, s, loop[:, 0])
        tan_r = np.interp(q + 1e-4, s, loop[:, 1]) - np.interp(q - 1e-4, s, loop[:, 1])
        # The loop runs clockwise in (t, r) → outward normal is (−tan_r, tan_t) up to sign; fix
        # the sign by pointing away from the axis / the nearer pole.
        no = np.stack([tan_r, -tan_t], 1)
        no /= np.maximum(np.linalg.norm(no, axis=1, keepdims=True), 1e-12)
        centre_t = np.clip(t, 0.0, length)
        away = np.stack([t - centre_t, r], 1)
        no *= np.where(np.sum(no * away, axis=1, keepdims=True) < 0, -1.0, 1.0)
        p = shape.start[j] + t[:, None] * d + r[:, None] * n
        normal = no[:, :1] * d + no[:, 1:] * n
        pts.append(p)
        nrm.append(normal)
        idx.append(np.full(len(p), j))
    return PartSamples(np.concatenate(pts), np.concatenate(idx).astype(np.int64), np.concatenate(nrm))


def chain_lateral_offsets(body: Body) -> np.ndarray:
    """(5,) metres: the lateral offset of each chain's plane (CHAIN_NAMES order)."""
    z = part_lateral_offsets(body)
    return np.array([z[PART_CHAIN == c][0] for c in range(len(CHAIN_NAMES))])


__all__ = [
    "CHAIN_NAMES",
    "PART_CHAIN",
    "PartSamples",
    "PartShape",
    "chain_lateral_offsets",
    "half_width",
    "interior_samples",
    "outline_samples",
    "part_lateral_offsets",
    "part_shape",
    "part_signed_distance",
]
