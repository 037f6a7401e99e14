"""The per-iteration point arithmetic of tracking, laid out as structure of arrays.

A tracked frame runs some forty Gauss-Newton iterations over a few thousand sample points and
a dozen visibility tests; each is a few dozen array operations on arrays of a few hundred to a
few thousand elements, so the cost is the number of numpy calls and how the data lie in
memory, not the arithmetic. Here every per-point quantity is a row of its own — points
(2, S), per-point homographies (3, 3, S), Jacobians (2, K, S) over the K active parameters
only — so each operation runs over contiguous memory, and a point subset is one gather.

The formulas are those of manipulator (plane points, the pinhole projection and its
derivative, the Jacobian of eq. 14) and parts (the signed distance to a part), term by term in
the same order: the results are the same bits as theirs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.track.manipulator import ANCESTORS, ChainPose


@dataclass(frozen=True)
class PointSet:
    """Part-local points with what projecting them needs.

    Attributes:
        lx, ly: (S,) joint-local coordinates, metres.
        part: (S,) part index.
        h: (3, 3, S) each point's chain-plane homography.
        nx, ny: (S,) outward part-local normals (outline points), or None.
    """

    lx: np.ndarray
    ly: np.ndarray
    part: np.ndarray
    h: np.ndarray
    nx: np.ndarray | None = None
    ny: np.ndarray | None = None

    @staticmethod
    def of(local: np.ndarray, part: np.ndarray, h_t: np.ndarray, normal: np.ndarray | None = None) -> PointSet:
        """From (S, 2) points and their parts, with `h_t` (3, 3, 12) the parts' homographies."""
        lx, ly = np.ascontiguousarray(local[:, 0]), np.ascontiguousarray(local[:, 1])
        nx = ny = None
        if normal is not None:
            nx, ny = np.ascontiguousarray(normal[:, 0]), np.ascontiguousarray(normal[:, 1])
        return PointSet(lx, ly, part, h_t.take(part, axis=2), nx, ny)

    def subset(self, sel: np.ndarray) -> PointSet:
        """The points `sel` (indices or a bool mask)."""
        sel = np.flatnonzero(sel) if sel.dtype == bool else sel
        nx = None if self.nx is None else self.nx[sel]
        ny = None if self.ny is None else self.ny[sel]
        return PointSet(self.lx[sel], self.ly[sel], self.part[sel], self.h.take(sel, axis=2), nx, ny)


def transposed_homographies(h_parts: np.ndarray) -> np.ndarray:
    """(3, 3, 12) contiguous from (12, 3, 3)."""
    return np.ascontiguousarray(np.moveaxis(h_parts, 0, -1))


def plane(pose: ChainPose, pts: PointSet) -> np.ndarray:
    """(2, S) plane positions (manipulator.plane_points)."""
    c, s = pose.cos.take(pts.part), pose.sin.take(pts.part)
    jx, jy = pose.joints[:, 0].take(pts.part), pose.joints[:, 1].take(pts.part)
    return np.stack([jx + (c * pts.lx - s * pts.ly), jy + (s * pts.lx + c * pts.ly)])


def project(h: np.ndarray, p: np.ndarray, derivative: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Pixels x (2, S) and ∂x/∂P (2, 2, S) of plane points P (2, S) under per-point H (3, 3, S)
    (manipulator.project)."""
    hx = h[:, 0] * p[0] + h[:, 1] * p[1] + h[:, 2]
    w = hx[2]
    x = hx[:2] / w
    if not derivative:
        return x, None
    return x, (h[:2, :2] - x[:, None, :] * h[2:3, :2]) / w


@dataclass(frozen=True)
class Columns:
    """The active parameters `idx` (K,) of q, split as the Jacobian needs them."""

    idx: np.ndarray
    u: np.ndarray  # (K,) bool: the column of u
    v: np.ndarray  # (K,) bool: the column of v
    at: np.ndarray  # (K_j,) the joint columns
    joints: np.ndarray  # (K_j,) their joint indices

    @staticmethod
    def of(idx: np.ndarray) -> Columns:
        at = np.flatnonzero(idx >= 2)
        return Columns(idx, idx == 0, idx == 1, at, idx[at] - 2)

    def ancestors(self, part: np.ndarray) -> np.ndarray:
        """(K_j, S) whether each joint column moves each point (of parts `part`)."""
        return ANCESTORS.T[self.joints].take(part, axis=1)


def jacobian(p: np.ndarray, dxdp: np.ndarray, pose: ChainPose, cols: Columns, anc: np.ndarray) -> np.ndarray:
    """(2, K, S) ∂x/∂q[idx] of plane points P (2, S) with ∂x/∂P (2, 2, S) (eq. 14 under the camera;
    manipulator.plane_jacobian and chain_rule). `anc` is `cols.ancestors(part)`."""
    s = p.shape[1]
    k = len(cols.idx)
    pj0 = np.zeros((k, s))
    pj1 = np.zeros((k, s))
    pj0[cols.u] = 1.0
    pj1[cols.v] = 1.0
    if len(cols.at):
        lever = p[:, None, :] - pose.joints.T[:, cols.joints, None]  # (2, K_j, S)
        pj0[cols.at] = -lever[1] * anc
        pj1[cols.at] = lever[0] * anc
    return dxdp[:, 0, None, :] * pj0 + dxdp[:, 1, None, :] * pj1


def rows(grad: np.ndarray, jac: np.ndarray) -> np.ndarray:
    """(S, K) residual rows gᵀ · ∂x/∂q for image vectors grad (2, S), Jacobians jac (2, K, S).

    Column-major (the transpose of a C-ordered (K, S) array; `jac` must be C-ordered, e.g. a
    subset taken with np.take), the layout the rows have always had: the normal equations'
    matrix product sums in an order that depends on it.
    """
    return (grad[0] * jac[0] + grad[1] * jac[1]).T


def normals(pose: ChainPose, pts: PointSet, dxdp: np.ndarray) -> np.ndarray:
    """(2, S) outward unit image normals of outline points `pts` with ∂x/∂P (2, 2, S).

    The part-local normal carried through the part's rotation and the plane's homography
    Jacobian (a first-order push of the point along its normal).
    """
    c, s = pose.cos.take(pts.part), pose.sin.take(pts.part)
    n0 = c * pts.nx - s * pts.ny
    n1 = s * pts.nx + c * pts.ny
    n = dxdp[:, 0] * n0 + dxdp[:, 1] * n1
    return n / np.maximum(np.linalg.norm(n, axis=0), 1e-12)


def shape_table(shape) -> np.ndarray:
    """(9, 12) a PartShape's start x, y, direction x, y, length, radii a0, a1, caps c0, c1."""
    return np.ascontiguousarray(np.concatenate([shape.start.T, shape.direction.T, shape.length[None],
                                                shape.radius.T, shape.caps.T]))


def part_distance(table: np.ndarray, lx: np.ndarray, ly: np.ndarray, part: np.ndarray) -> np.ndarray:
    """(P,) parts.part_signed_distance of joint-local points (lx, ly) (P,) to parts `part` (P,)."""
    sx, sy, dx, dy, length, a0, a1, c0, c1 = table.take(part, axis=1)
    rx, ry = lx - sx, ly - sy
    t = rx * dx + ry * dy
    r = rx * dy - ry * dx
    # parts.half_width
    cone = a0 + (a1 - a0) * np.clip(t / length, 0.0, 1.0)
    cap0 = a0 * np.sqrt(np.clip(1.0 - (t / c0) ** 2, 0.0, 1.0))
    cap1 = a1 * np.sqrt(np.clip(1.0 - ((t - length) / c1) ** 2, 0.0, 1.0))
    a = np.where(t < 0, cap0, np.where(t > length, cap1, cone))
    across = np.abs(r) - a
    beyond = np.maximum(-c0 - t, t - length - c1)
    return np.where(beyond > 0, np.hypot(beyond, np.maximum(np.abs(r) - a, 0.0)), np.maximum(across, np.minimum(beyond, 0.0)))


def visibility(pose: ChainPose, h_inv_t: np.ndarray, table: np.ndarray, px_per_m: float,
               x_int: np.ndarray, x_out: np.ndarray, outline_starts: np.ndarray,
               nearer: np.ndarray, other: np.ndarray, margin_px: float) -> tuple[np.ndarray, np.ndarray]:
    """(visible interior points (S_i,), outline points on the union silhouette (S_o,)): core._visibility
    on points (2, S), with the inverse homographies `h_inv_t` (3, 3, 12), the parts' `shape_table`,
    the first outline point of each part, and the (S, 12) pairs that may hide (`nearer`) or
    cover (`other`) a point."""
    pad = 3.0 * margin_px + 2.0
    lo = np.minimum.reduceat(x_out, outline_starts, axis=1) - pad  # (2, 12)
    hi = np.maximum.reduceat(x_out, outline_starts, axis=1) + pad

    def pairs(x: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        px, py = x[0][:, None], x[1][:, None]
        inside = (px >= lo[0]) & (px <= hi[0]) & (py >= lo[1]) & (py <= hi[1]) & allowed
        pt, pj = np.nonzero(inside)
        if not len(pt):
            return pt, np.zeros(0)
        hh = h_inv_t.take(pj, axis=2)
        xp, yp = x[0].take(pt), x[1].take(pt)
        ph = hh[:, 0] * xp + hh[:, 1] * yp + hh[:, 2]
        rx = ph[0] / ph[2] - pose.joints[:, 0].take(pj)
        ry = ph[1] / ph[2] - pose.joints[:, 1].take(pj)
        c, s = pose.cos.take(pj), pose.sin.take(pj)
        return pt, part_distance(table, c * rx + s * ry, -s * rx + c * ry, pj) * px_per_m

    pt, sd = pairs(x_int, nearer)
    vis = np.ones(x_int.shape[1], dtype=bool)
    vis[pt[sd < margin_px]] = False
    pt, sd = pairs(x_out, other)
    boundary = np.ones(x_out.shape[1], dtype=bool)
    boundary[pt[sd < -0.25]] = False
    return vis, boundary


__all__ = [
    "Columns",
    "PointSet",
    "jacobian",
    "normals",
    "part_distance",
    "plane",
    "project",
    "rows",
    "shape_table",
    "transposed_homographies",
    "visibility",
]
