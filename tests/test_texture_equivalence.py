"""The texture stage's vectorised cores equal the straightforward versions they replaced.

The z-buffer of `stages.texture.core.nearest_other_depth` (one erode of all parts' buffers
stacked, a running smallest/second-smallest over the parts) and the one-pass rasteriser of
`stages.texture.atlas.part_atlas` were rewritten for speed (issue 8); the references below are
the per-part / per-triangle loops they replaced, kept here to hold the new code to them
exactly, ties and image borders included.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from schemas.body import Body
from schemas.geometry import PartMesh, part_mesh
from stages.texture.atlas import part_atlas
from stages.texture.core import nearest_other_depth


def _reference_nearest_other(pix, part, depth, box, n_parts):
    """Per-part z-buffers, a per-part 3×3 erode (edges replicated), argmin + partition."""
    bw, bh = box
    zbuf = np.full(n_parts * bh * bw, np.inf, dtype=np.float32)
    np.minimum.at(zbuf, part * (bh * bw) + pix, depth.astype(np.float32))
    zbuf = zbuf.reshape(n_parts, bh, bw)
    for p in np.unique(part):
        zbuf[p] = cv2.erode(zbuf[p], np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    zbuf = zbuf.reshape(n_parts, bh * bw)
    nearest_part = np.argmin(zbuf, axis=0)
    two = np.partition(zbuf, 1, axis=0)
    return np.where(nearest_part[pix] == part, two[1, pix], two[0, pix])


@pytest.mark.parametrize("seed", range(8))
def test_nearest_other_depth_equals_per_part_zbuffers(seed):
    rng = np.random.default_rng(seed)
    bw, bh = int(rng.integers(1, 40)), int(rng.integers(1, 40))
    n_parts = int(rng.integers(2, 13))
    n = int(rng.integers(1, 3 * bw * bh + 2))
    pix = rng.integers(0, bw * bh, n)
    part = rng.integers(0, n_parts, n).astype(np.int16)  # the stage's dtype: products must not overflow
    # Coarse depths make ties between parts common (the tie rule must match too).
    depth = (rng.integers(1, 6, n) * 0.25 if seed % 2 else rng.random(n) + 0.1).astype(np.float32)
    want = _reference_nearest_other(pix, part.astype(np.int64), depth, (bw, bh), n_parts)
    got = nearest_other_depth(pix, part, depth, (bw, bh), n_parts)
    np.testing.assert_array_equal(got, want)
    select = np.flatnonzero(rng.random(n) < 0.5)
    np.testing.assert_array_equal(nearest_other_depth(pix, part, depth, (bw, bh), n_parts, select), want[select])


def test_nearest_other_depth_ignores_own_part_and_closes_one_pixel_gaps():
    # Part 1 covers a 5×5 box at depth 1 except a one-pixel hole; part 0 lies behind it at
    # depth 2 everywhere. Part 0's samples see part 1 in front (the hole closed too);
    # part 1's samples see part 0 behind; nothing sees its own part.
    bw = bh = 5
    grid = np.arange(bw * bh)
    front = grid[grid != 12]
    pix = np.concatenate([grid, front])
    part = np.concatenate([np.zeros(25, np.int16), np.ones(24, np.int16)])
    depth = np.concatenate([np.full(25, 2.0), np.full(24, 1.0)]).astype(np.float32)
    got = nearest_other_depth(pix, part, depth, (bw, bh), 2)
    np.testing.assert_array_equal(got[:25], 1.0)
    np.testing.assert_array_equal(got[25:], 2.0)
    assert np.isinf(nearest_other_depth(pix[:25], part[:25], depth[:25], (bw, bh), 1)).all()


def _reference_atlas(mesh: PartMesh, size: int):
    """The per-triangle loop: the last triangle covering a texel centre owns it."""
    uv = np.asarray(mesh.uv, dtype=np.float64)
    tx, ty = uv[:, 0] * size, (1.0 - uv[:, 1]) * size
    owner = np.full(size * size, -1, dtype=np.int64)
    bary = np.zeros((size * size, 3))
    for f, (a, b, c) in enumerate(np.asarray(mesh.triangles)):
        xs, ys = np.array([tx[a], tx[b], tx[c]]), np.array([ty[a], ty[b], ty[c]])
        det = (xs[1] - xs[0]) * (ys[2] - ys[0]) - (xs[2] - xs[0]) * (ys[1] - ys[0])
        if abs(det) < 1e-14:
            continue
        c0, c1 = max(int(np.floor(xs.min() - 0.5)), 0), min(int(np.ceil(xs.max() - 0.5)), size - 1)
        r0, r1 = max(int(np.floor(ys.min() - 0.5)), 0), min(int(np.ceil(ys.max() - 0.5)), size - 1)
        if c1 < c0 or r1 < r0:
            continue
        cc, rr = np.meshgrid(np.arange(c0, c1 + 1), np.arange(r0, r1 + 1))
        px, py = cc.ravel() + 0.5, rr.ravel() + 0.5
        l1 = ((px - xs[0]) * (ys[2] - ys[0]) - (xs[2] - xs[0]) * (py - ys[0])) / det
        l2 = ((xs[1] - xs[0]) * (py - ys[0]) - (px - xs[0]) * (ys[1] - ys[0])) / det
        l0 = 1.0 - l1 - l2
        inside = (l0 >= -1e-9) & (l1 >= -1e-9) & (l2 >= -1e-9)
        idx = (rr.ravel() * size + cc.ravel())[inside]
        owner[idx] = f
        bary[idx] = np.stack([l0, l1, l2], axis=1)[inside]
    covered = np.flatnonzero(owner >= 0)
    return covered, bary[covered], owner[covered]


@pytest.mark.parametrize("size", [5, 16, 37, 64])
def test_part_atlas_equals_per_triangle_loop(size):
    body = Body(1.7)
    for index in (0, 1, 7, 11):  # torso, head, a shank, a foot: different profiles
        mesh = part_mesh(body.part(index))
        covered, bary, owner = _reference_atlas(mesh, size)
        atlas = part_atlas(mesh, size)
        np.testing.assert_array_equal(atlas.texel, covered)
        corners = np.asarray(mesh.points, dtype=np.float64)[np.asarray(mesh.triangles)[owner]]
        np.testing.assert_array_equal(atlas.points, np.einsum("mk,mka->ma", bary, corners))
    # A degenerate triangle (zero area in texture space) and one outside the square add nothing.
    tri = np.array([[0, 1, 2], [0, 1, 3], [4, 5, 6]], np.int32)
    pts = np.eye(7, 3)
    uv = np.array([[0.1, 0.1], [0.9, 0.1], [0.5, 0.9], [0.5, 0.1], [1.5, 1.5], [1.7, 1.5], [1.6, 1.9]])
    mesh = PartMesh(points=pts, triangles=tri, uv=uv)
    covered, _, _ = _reference_atlas(mesh, size)
    np.testing.assert_array_equal(part_atlas(mesh, size).texel, covered)
