"""Triangle meshes of the body parts: truncated elliptical cones closed by half-ellipsoid caps.

A part's surface is a surface of revolution-like sweep along its axis (`PartSpec.start` →
`PartSpec.end`, in the joint's local X-Y plane). Along the sweep the section is an ellipse with
semi-axis `a` in the plane (perpendicular to the axis) and `b` along local Z; the cone
interpolates the semi-axes linearly, each cap is a half-ellipsoid whose third semi-axis is the
cap length.

Texture space (`st`, USD convention: origin bottom-left, v up):
- u goes once around the section, starting at the in-plane direction n = (d_y, -d_x) (for a part
  whose axis is local +Y that is local +X) and turning towards +Z; the seam (u = 0 = 1) is
  duplicated so that `st` can be `vertex`-interpolated (one value per point, which Mitsuba
  needs anyway). The walker's lateral faces, which a side-view camera sees, are at u = 0.25
  (+Z side) and u = 0.75 (-Z side), far from the seam.
- v runs from 0 at the proximal pole to 1 at the distal pole, proportional to arc length along
  the profile.

Triangles wind counter-clockwise seen from outside (outward normals, USD `rightHanded`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.body import PartSpec


@dataclass(frozen=True)
class PartMesh:
    """A part's mesh in its joint's local frame.

    Attributes:
        points: (N, 3) float64, metres, joint-local.
        triangles: (F, 3) int32 point indices, counter-clockwise from outside.
        uv: (N, 2) float64 texture coordinates in [0, 1]², USD convention (v up).
    """

    points: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray


def part_mesh(spec: PartSpec, n_around: int = 16, n_cone: int = 6, n_cap: int = 4) -> PartMesh:
    """Mesh of one part (lengths as given in `spec`, usually metres).

    Args:
        spec: the part's cone and caps.
        n_around: segments around the section.
        n_cone: segments along the cone.
        n_cap: rings per cap, pole excluded.
    """
    if n_around < 3 or n_cone < 1 or n_cap < 1:
        raise ValueError("part_mesh needs n_around >= 3, n_cone >= 1, n_cap >= 1")
    start = np.array([spec.start[0], spec.start[1], 0.0])
    end = np.array([spec.end[0], spec.end[1], 0.0])
    axis = end - start
    length = float(np.linalg.norm(axis))
    if length <= 0:
        raise ValueError(f"part {spec.name!r} has a zero-length axis")
    d = axis / length
    n = np.array([d[1], -d[0], 0.0])
    z = np.array([0.0, 0.0, 1.0])
    (a0, b0), (a1, b1) = spec.start_radii, spec.end_radii
    c0, c1 = spec.cap_lengths

    # Profile rings: (centre offset along d from `start`, a, b), pole to pole.
    rings: list[tuple[float, float, float]] = []
    for i in range(n_cap + 1):  # proximal cap, pole first
        beta = 0.5 * np.pi * (1.0 - i / (n_cap + 0.0))
        rings.append((-c0 * np.sin(beta), a0 * np.cos(beta), b0 * np.cos(beta)))
    for i in range(1, n_cone):
        t = i / n_cone
        rings.append((t * length, (1 - t) * a0 + t * a1, (1 - t) * b0 + t * b1))
    for i in range(n_cap + 1):  # distal cap, pole last
        beta = 0.5 * np.pi * (i / (n_cap + 0.0))
        rings.append((length + c1 * np.sin(beta), a1 * np.cos(beta), b1 * np.cos(beta)))

    alpha = 2.0 * np.pi * np.arange(n_around + 1) / n_around
    cos_a, sin_a = np.cos(alpha), np.sin(alpha)
    pts = []
    for s, a, b in rings:
        centre = start + s * d
        pts.append(centre + np.outer(a * cos_a, n) + np.outer(b * sin_a, z))
    points = np.concatenate(pts, axis=0)

    # v by arc length along the profile (measured on the a-side silhouette).
    prof = np.array([[s, a] for s, a, _ in rings])
    seg = np.linalg.norm(np.diff(prof, axis=0), axis=1)
    v_ring = np.clip(np.concatenate([[0.0], np.cumsum(seg)]) / max(seg.sum(), 1e-12), 0.0, 1.0)
    u = np.tile(np.arange(n_around + 1) / n_around, len(rings))
    v = np.repeat(v_ring, n_around + 1)
    uv = np.stack([u, v], axis=1)

    ring_is_pole = [abs(a) < 1e-12 and abs(b) < 1e-12 for _, a, b in rings]
    width = n_around + 1
    tris = []
    for i in range(len(rings) - 1):
        for j in range(n_around):
            p00 = i * width + j
            p10 = (i + 1) * width + j
            p11 = (i + 1) * width + j + 1
            p01 = i * width + j + 1
            if not ring_is_pole[i + 1]:
                tris.append((p00, p10, p11))
            if not ring_is_pole[i]:
                tris.append((p00, p11, p01))
    return PartMesh(points=points, triangles=np.asarray(tris, dtype=np.int32), uv=uv)


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) column-vector transform to (N, 3) points."""
    return points @ matrix[:3, :3].T + matrix[:3, 3]
