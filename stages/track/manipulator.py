"""The walker as planar manipulators, seen through the camera (paper §VI, eqs. 13–16).

The 14-DOF front-parallel model: the torso centre (u, v) in the walker's sagittal plane and
12 in-plane joint angles θ. Every limb chain is a planar manipulator rooted at the torso
(shoulder, hip) or, for the torso chain, at the torso centre. A point ℓ of part j (joint-local
metres) sits in the plane at

    P(θ) = o_j(θ) + R(φ_j) ℓ,        φ_j = Σ_{i ∈ anc(j) ∪ {j}} (θ_i + rest_i)

and its derivative with respect to every joint i on the way from the root (eq. 14, the
manipulator Jacobian of a revolute chain) is the in-plane rotation of its lever arm,

    ∂P/∂θ_i = R(90°) (P − o_i),    ∂P/∂u = (1, 0),  ∂P/∂v = (0, 1).

Eq. 16 takes the plane to the image under the walker's orientation Ω_y; we use the exact
pinhole map instead of the paper's orthographic one: each chain lies in a plane parallel to
the sagittal plane at its lateral offset z_c, and that plane maps to the processing raster by
a homography H_c (the camera, the walker's root, heading and world up, all per frame), so
x = π(H_c [P, 1]) and ∂x/∂P = (1/h₃) [[H₁₁ − x H₃₁, H₁₂ − x H₃₂], [H₂₁ − y H₃₁, H₂₂ − y H₃₂]].
Near limbs come out larger than far ones, and a camera above the hips foreshortens the feet.

Parameter vector q (14,): (u, v, θ_0..θ_11), u, v metres, θ radians. Pure numpy.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from pipeline.camera_model import CameraTrack
from schemas.body import PARENTS, REST_Z_ANGLES, Body

N_PARAMS = 14
ROOT_PARAMS = (0, 1)
"""Indices of (u, v) in q; joint j's angle is q[2 + j]."""

R90 = np.array([[0.0, -1.0], [1.0, 0.0]])

ANCESTORS: np.ndarray = np.zeros((12, 12), dtype=bool)
"""ANCESTORS[j, i]: joint i is j itself or on the way from the root to j."""
for _j in range(12):
    _i = _j
    while _i >= 0:
        ANCESTORS[_j, _i] = True
        _i = PARENTS[_i]


def planar_chain(q: np.ndarray, body: Body) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (12, 2) and absolute segment angles φ (12,) in the plane, metres.

    The walker faces +u (its forward); u, v are the torso centre. Matches
    schemas.kinematics.planar_joint_positions with facing +1.
    """
    pose = chain_pose(q, body)
    return pose.joints, pose.phi


class ChainPose(NamedTuple):
    """One pose's planar chain: joints (12, 2), φ (12,) and cos φ, sin φ (12,)."""

    joints: np.ndarray
    phi: np.ndarray
    cos: np.ndarray
    sin: np.ndarray


def chain_pose(q: np.ndarray, body: Body) -> ChainPose:
    """The planar chain of pose q (14,) (`planar_chain`), with cos φ and sin φ for `plane_points`.

    Twelve joints: scalar arithmetic on Python floats (the same IEEE operations, in the same
    order, as array code would do; a tracked frame asks for thousands of poses, and per-element
    numpy calls on 12 scalars cost more than the arithmetic).
    """
    q = np.asarray(q, dtype=np.float64)
    theta = q[2:].tolist()
    offsets = body.rest_offsets[:, :2].tolist()
    phi = [0.0] * 12
    cs = [0.0] * 12
    sn = [0.0] * 12
    pos = [(0.0, 0.0)] * 12
    for j, parent in enumerate(PARENTS):
        if parent < 0:
            pos[j] = (float(q[0]), float(q[1]))
            phi[j] = theta[j] + REST_Z_ANGLES[j]
        else:
            c, s = cs[parent], sn[parent]
            ox, oy = offsets[j]
            px, py = pos[parent]
            pos[j] = (px + (c * ox - s * oy), py + (s * ox + c * oy))
            phi[j] = phi[parent] + theta[j] + REST_Z_ANGLES[j]
        cs[j], sn[j] = math.cos(phi[j]), math.sin(phi[j])
    phi_a = np.array(phi)
    return ChainPose(np.array(pos), phi_a, np.cos(phi_a), np.sin(phi_a))


def plane_points(q: np.ndarray, body: Body, local: np.ndarray, part: np.ndarray,
                 pose: ChainPose | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plane positions of part-local points and what their Jacobian needs.

    Args:
        local: (S, 2) joint-local points, metres; part: (S,) their part index.
        pose: `chain_pose(q, body)` when the caller has it already.

    Returns:
        (P (S, 2) plane metres, joints (12, 2), phi (12,)).
    """
    pose = chain_pose(q, body) if pose is None else pose
    c, s = pose.cos[part], pose.sin[part]
    lx, ly = local[:, 0], local[:, 1]
    p = pose.joints[part] + np.stack([c * lx - s * ly, s * lx + c * ly], axis=1)
    return p, pose.joints, pose.phi


def plane_jacobian(p: np.ndarray, joints: np.ndarray, part: np.ndarray) -> np.ndarray:
    """(S, 2, 14) ∂P/∂q of plane points P (S, 2) of parts `part` (eq. 14)."""
    s = len(p)
    jac = np.zeros((s, 2, N_PARAMS))
    jac[:, 0, 0] = 1.0
    jac[:, 1, 1] = 1.0
    lever = p[:, None, :] - joints[None, :, :]  # (S, 12, 2)
    rot = np.stack([-lever[..., 1], lever[..., 0]], axis=-1)  # R90 · lever
    rot *= ANCESTORS[part][:, :, None]
    jac[:, :, 2:] = np.moveaxis(rot, 1, 2)
    return jac


def chain_homographies(
    camera: CameraTrack,
    root_world: np.ndarray,
    forward_world: np.ndarray,
    lateral_m: np.ndarray,
    scale_xy: tuple[float, float] = (1.0, 1.0),
    up: np.ndarray | None = None,
) -> np.ndarray:
    """(N, C, 3, 3) homographies from each chain plane's (u, v, 1) to processing-raster pixels.

    Args:
        camera: per-frame pinhole camera on its own raster.
        root_world: (N, 3) torso centre (world metres); forward_world: (N, 3) walking direction.
        lateral_m: (C,) offset of each chain's plane along the walker's right, metres.
        scale_xy: processing pixels per camera pixel.
    """
    up = np.array([0.0, 1.0, 0.0]) if up is None else np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    root = np.asarray(root_world, dtype=np.float64)
    fwd = np.asarray(forward_world, dtype=np.float64)
    fwd = fwd - (fwd @ up)[:, None] * up
    fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-12)
    right = np.cross(fwd, up)
    n = len(root)
    lateral = np.asarray(lateral_m, dtype=np.float64)
    out = np.empty((n, len(lateral), 3, 3))
    sx, sy = scale_xy
    for k in range(n):
        w2c = np.linalg.inv(camera.cam_to_world[k])
        f = float(camera.focal_px[k])
        # CameraTrack.project: x = cx + f·X/d, y = cy − f·Y/d with d = −Z (camera looks along −Z).
        kmat = np.array([[sx * f, 0.0, -sx * camera.cx], [0.0, -sy * f, -sy * camera.cy], [0.0, 0.0, -1.0]])
        p34 = kmat @ w2c[:3, :]
        for c, z in enumerate(lateral):
            basis = np.zeros((4, 3))
            basis[:3, 0] = fwd[k]
            basis[:3, 1] = up
            basis[:3, 2] = root[k] + z * right[k]
            basis[3, 2] = 1.0
            out[k, c] = p34 @ basis
    return out


def project(h: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (S, 2) and ∂x/∂P (S, 2, 2) of plane points P (S, 2) under per-point H (S, 3, 3)."""
    hx = h[:, :, 0] * p[:, 0:1] + h[:, :, 1] * p[:, 1:2] + h[:, :, 2]
    w = hx[:, 2:3]
    x = hx[:, :2] / w
    d = (h[:, :2, :2] - x[:, :, None] * h[:, 2:3, :2]) / w[:, :, None]
    return x, d


def chain_rule(dxdp: np.ndarray, jac_p: np.ndarray) -> np.ndarray:
    """(S, 2, K) ∂x/∂q = ∂x/∂P (S, 2, 2) · ∂P/∂q (S, 2, K), written out (two products per entry)."""
    return dxdp[:, :, 0:1] * jac_p[:, None, 0, :] + dxdp[:, :, 1:2] * jac_p[:, None, 1, :]


def image_points(
    q: np.ndarray, body: Body, local: np.ndarray, part: np.ndarray, h_parts: np.ndarray, jacobian: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Pixels (S, 2) of part-local points and, with `jacobian`, ∂x/∂q (S, 2, 14) (eqs. 13–16).

    `h_parts` is (12, 3, 3): the homography of each part's chain plane in this frame.
    """
    p, joints, _ = plane_points(q, body, local, part)
    x, dxdp = project(h_parts[part], p)
    if not jacobian:
        return x, None
    return x, chain_rule(dxdp, plane_jacobian(p, joints, part))


def planar_chain_batch(qs: np.ndarray, body: Body) -> tuple[np.ndarray, np.ndarray]:
    """`planar_chain` for a batch of parameter vectors qs (C, 14): joints (C, 12, 2), φ (C, 12)."""
    qs = np.asarray(qs, dtype=np.float64)
    theta = qs[:, 2:]
    offsets = body.rest_offsets[:, :2]
    c_n = len(qs)
    phi = np.empty((c_n, 12))
    pos = np.empty((c_n, 12, 2))
    for j, parent in enumerate(PARENTS):
        if parent < 0:
            pos[:, j] = qs[:, :2]
            phi[:, j] = theta[:, j] + REST_Z_ANGLES[j]
            continue
        c, s = np.cos(phi[:, parent]), np.sin(phi[:, parent])
        ox, oy = offsets[j]
        pos[:, j, 0] = pos[:, parent, 0] + c * ox - s * oy
        pos[:, j, 1] = pos[:, parent, 1] + s * ox + c * oy
        phi[:, j] = phi[:, parent] + theta[:, j] + REST_Z_ANGLES[j]
    return pos, phi


def image_points_batch(qs: np.ndarray, body: Body, local: np.ndarray, part: np.ndarray, h_parts: np.ndarray) -> np.ndarray:
    """(C, S, 2) pixels of part-local points (S, 2) under each of the poses qs (C, 14) (no Jacobian).

    Per part, its rigid motion and its plane's homography make one 3×3 per pose, applied to
    the part's points in one product (a limb search moves one chain: two or three parts)."""
    joints, phi = planar_chain_batch(qs, body)
    out = np.empty((len(qs), len(part), 2))
    for j in np.unique(part).tolist():
        sel = part == j
        c, s = np.cos(phi[:, j]), np.sin(phi[:, j])
        rigid = np.zeros((len(qs), 3, 3))
        rigid[:, 0, 0], rigid[:, 0, 1], rigid[:, 0, 2] = c, -s, joints[:, j, 0]
        rigid[:, 1, 0], rigid[:, 1, 1], rigid[:, 1, 2] = s, c, joints[:, j, 1]
        rigid[:, 2, 2] = 1.0
        pts = np.concatenate([local[sel].T, np.ones((1, int(sel.sum())))])
        x = (h_parts[j] @ rigid) @ pts  # (C, 3, S_j)
        out[:, sel, 0] = x[:, 0] / x[:, 2]
        out[:, sel, 1] = x[:, 1] / x[:, 2]
    return out


def plane_from_image(h: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(C, S, 2) plane coordinates of pixels x (S, 2) in each plane of h (C, 3, 3)."""
    hinv = np.linalg.inv(h)
    xh = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    ph = np.einsum("cab,sb->csa", hinv, xh)
    return ph[..., :2] / ph[..., 2:3]


__all__ = [
    "ANCESTORS",
    "N_PARAMS",
    "ROOT_PARAMS",
    "ChainPose",
    "chain_homographies",
    "chain_pose",
    "chain_rule",
    "image_points",
    "image_points_batch",
    "planar_chain",
    "planar_chain_batch",
    "plane_from_image",
    "plane_jacobian",
    "plane_points",
    "project",
]
