"""Each part's texture space as surface samples: where every texel lies on the part.

A part's texture is a square image over its mesh's `st` (schemas/geometry.py: u around the
section, v along the axis; the parametrisation covers the unit square). Rasterising the mesh's
triangles in st space gives, for every texel centre, the barycentric point of the triangle under
it: its position on the part (joint-local metres) and that triangle's outward normal. The
texture stage then only has to move these points with the tracked joints and look them up in
the frames.

Texel (row i, column c) of an S×S image has its centre at u = (c + ½)/S, v = 1 − (i + ½)/S
(image row 0 is the top of the texture, v = 1 in USD's convention: how a renderer maps a PNG).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from schemas.geometry import PartMesh

_INSIDE_EPS = 1e-9
"""Barycentric slack, so texel centres exactly on a shared edge belong to a triangle."""


@dataclass(frozen=True)
class PartAtlas:
    """The texels of one part that lie on its surface.

    Attributes:
        size: S, the texture's side in texels.
        texel: (M,) int64 flat indices (row · S + column) of the covered texels.
        points: (M, 3) float64 joint-local positions (metres) of their centres.
        normals: (M, 3) float64 unit outward normals there (joint-local).
    """

    size: int
    texel: np.ndarray
    points: np.ndarray
    normals: np.ndarray


def part_atlas(mesh: PartMesh, size: int) -> PartAtlas:
    """Rasterise `mesh`'s triangles in texture space at `size`×`size` texels.

    Args:
        mesh: the part's mesh in its joint's frame (points, counter-clockwise triangles, uv).
        size: the texture's side in texels (≥ 1).
    """
    if size < 1:
        raise ValueError(f"texture size must be ≥ 1, got {size}")
    uv = np.asarray(mesh.uv, dtype=np.float64)
    # Texel-space coordinates with (column, row) of centres at integers + ½.
    tx = uv[:, 0] * size
    ty = (1.0 - uv[:, 1]) * size
    # Every triangle's bounding box of texel centres, as (triangle, texel) pairs in one pass;
    # where triangles overlap (shared edges), the later triangle owns the texel.
    tri = np.asarray(mesh.triangles, dtype=np.int64).reshape(-1, 3)
    xs, ys = tx[tri], ty[tri]  # (F, 3)
    det = (xs[:, 1] - xs[:, 0]) * (ys[:, 2] - ys[:, 0]) - (xs[:, 2] - xs[:, 0]) * (ys[:, 1] - ys[:, 0])
    c0 = np.maximum(np.floor(xs.min(axis=1) - 0.5), 0).astype(np.int64)
    c1 = np.minimum(np.ceil(xs.max(axis=1) - 0.5), size - 1).astype(np.int64)
    r0 = np.maximum(np.floor(ys.min(axis=1) - 0.5), 0).astype(np.int64)
    r1 = np.minimum(np.ceil(ys.max(axis=1) - 0.5), size - 1).astype(np.int64)
    ok = (np.abs(det) >= 1e-14) & (c1 >= c0) & (r1 >= r0)  # degenerate in texture space: none in ours
    ncol = np.where(ok, c1 - c0 + 1, 0)
    count = ncol * np.where(ok, r1 - r0 + 1, 0)
    f = np.repeat(np.arange(len(tri)), count)
    j = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)  # index within the box
    cc = c0[f] + j % ncol[f]
    rr = r0[f] + j // ncol[f]
    px, py = cc + 0.5, rr + 0.5
    x, y, d = xs[f], ys[f], det[f]
    l1 = ((px - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (py - y[:, 0])) / d
    l2 = ((x[:, 1] - x[:, 0]) * (py - y[:, 0]) - (px - x[:, 0]) * (y[:, 1] - y[:, 0])) / d
    l0 = 1.0 - l1 - l2
    inside = (l0 >= -_INSIDE_EPS) & (l1 >= -_INSIDE_EPS) & (l2 >= -_INSIDE_EPS)
    idx, f = (rr * size + cc)[inside], f[inside]
    owner = np.full(size * size, -1, dtype=np.int64)
    np.maximum.at(owner, idx, f)
    last = owner[idx] == f
    bary = np.zeros((size * size, 3))
    bary[idx[last]] = np.stack([l0[inside][last], l1[inside][last], l2[inside][last]], axis=1)
    covered = np.flatnonzero(owner >= 0)
    tris = np.asarray(mesh.triangles)[owner[covered]]
    pts = np.asarray(mesh.points, dtype=np.float64)
    corners = pts[tris]  # (M, 3 corners, 3)
    points = np.einsum("mk,mka->ma", bary[covered], corners)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-15)
    return PartAtlas(size=size, texel=covered, points=points, normals=normals)
