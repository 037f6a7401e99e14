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
    owner = np.full(size * size, -1, dtype=np.int64)
    bary = np.zeros((size * size, 3))
    for f, (a, b, c) in enumerate(np.asarray(mesh.triangles)):
        xs = np.array([tx[a], tx[b], tx[c]])
        ys = np.array([ty[a], ty[b], ty[c]])
        det = (xs[1] - xs[0]) * (ys[2] - ys[0]) - (xs[2] - xs[0]) * (ys[1] - ys[0])
        if abs(det) < 1e-14:  # degenerate in texture space (none in our meshes; be safe)
            continue
        c0 = max(int(np.floor(xs.min() - 0.5)), 0)
        c1 = min(int(np.ceil(xs.max() - 0.5)), size - 1)
        r0 = max(int(np.floor(ys.min() - 0.5)), 0)
        r1 = min(int(np.ceil(ys.max() - 0.5)), size - 1)
        if c1 < c0 or r1 < r0:
            continue
        cc, rr = np.meshgrid(np.arange(c0, c1 + 1), np.arange(r0, r1 + 1))
        px, py = cc.ravel() + 0.5, rr.ravel() + 0.5
        l1 = ((px - xs[0]) * (ys[2] - ys[0]) - (xs[2] - xs[0]) * (py - ys[0])) / det
        l2 = ((xs[1] - xs[0]) * (py - ys[0]) - (px - xs[0]) * (ys[1] - ys[0])) / det
        l0 = 1.0 - l1 - l2
        inside = (l0 >= -_INSIDE_EPS) & (l1 >= -_INSIDE_EPS) & (l2 >= -_INSIDE_EPS)
        idx = (rr.ravel() * size + cc.ravel())[inside]
        owner[idx] = f
        bary[idx] = np.stack([l0, l1, l2], axis=1)[inside]
    covered = np.flatnonzero(owner >= 0)
    tris = np.asarray(mesh.triangles)[owner[covered]]
    pts = np.asarray(mesh.points, dtype=np.float64)
    corners = pts[tris]  # (M, 3 corners, 3)
    points = np.einsum("mk,mka->ma", bary[covered], corners)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-15)
    return PartAtlas(size=size, texel=covered, points=points, normals=normals)
