"""Forward kinematics of the 12-joint walker: full 3-D rotations and the 14-DOF planar model.

Quaternions are numpy arrays (..., 4) in (w, x, y, z) order, unit length, Hamilton product;
rotation matrices act on column vectors. Everything here is pure numpy and batched over any
leading shape (usually frames).

The 3-D chain: a joint's skeleton-space transform is its parent's times its local transform
(rotation `R_local`, translation `t_local`, unit scale). The planar (front-parallel) chain of
Cheng & Moura §III is the special case where every local rotation is the rest rotation times a
rotation about local Z by an in-plane angle θ_j and the torso also carries a heading about +Y
(0 walks towards +X, π towards -X); `sagittal_to_local_rotations` builds that case.
"""

from __future__ import annotations

import numpy as np

from schemas.body import PARENTS, REST_Z_ANGLES, Body

# ---------------------------------------------------------------------------- quaternions


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (..., 4) quaternions (w, x, y, z); rotation b first, then a."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternion (..., 4) rotating by `angle` (radians, (...)) about unit `axis` ((3,) or (..., 3))."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)
    half = 0.5 * angle[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def quat_about_z(angle: np.ndarray) -> np.ndarray:
    """Quaternion (..., 4) for a rotation by `angle` (radians) about +Z."""
    return quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), angle)


def quat_about_y(angle: np.ndarray) -> np.ndarray:
    """Quaternion (..., 4) for a rotation by `angle` (radians) about +Y."""
    return quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), angle)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), w ≥ 0, of rotation matrices (..., 3, 3) (Shepperd's method)."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    out = np.empty((m.shape[0], 4))
    tr = np.trace(m, axis1=1, axis2=2)
    for i in range(m.shape[0]):  # branchy and cold: only used on import, not per pixel
        r = m[i]
        if tr[i] > 0:
            s = np.sqrt(tr[i] + 1.0) * 2
            out[i] = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            out[i] = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        elif r[1, 1] > r[2, 2]:
            s = np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
            out[i] = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
        else:
            s = np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
            out[i] = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    out[out[:, 0] < 0] *= -1.0
    return out.reshape(*shape, 4)


def quat_slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation between unit quaternions a and b ((..., 4)) at t ∈ [0, 1] ((...))."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0, -b, b)  # take the short way round
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-8
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(small, 1.0, sin_theta))
    wb = np.where(small, t, np.sin(t * theta) / np.where(small, 1.0, sin_theta))
    q = wa * a + wb * b
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# ---------------------------------------------------------------------------- 3-D chain


def rest_local_rotations(body: Body) -> np.ndarray:
    """(12, 4) rest rotations of each joint relative to its parent."""
    return quat_about_z(body.rest_z_angles)


def forward_kinematics(
    local_rotations: np.ndarray, local_translations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Skeleton-space joint frames from joint-local ones.

    Args:
        local_rotations: (..., 12, 4) unit quaternions, each joint relative to its parent
            (the root relative to skeleton space).
        local_translations: (..., 12, 3) metres, each joint's origin in its parent's frame.

    Returns:
        (rotations (..., 12, 3, 3), positions (..., 12, 3)) in skeleton space.
    """
    local_r = quat_to_matrix(local_rotations)
    local_t = np.asarray(local_translations, dtype=np.float64)
    if local_r.shape[:-2] != local_t.shape[:-1]:
        raise ValueError(
            f"rotations {local_rotations.shape} and translations {local_translations.shape} "
            "must share their leading shape (..., 12)"
        )
    world_r = np.empty_like(local_r)
    world_t = np.empty_like(local_t)
    for j, parent in enumerate(PARENTS):  # 12 joints, vectorized over frames
        if parent < 0:
            world_r[..., j, :, :] = local_r[..., j, :, :]
            world_t[..., j, :] = local_t[..., j, :]
        else:
            world_r[..., j, :, :] = world_r[..., parent, :, :] @ local_r[..., j, :, :]
            world_t[..., j, :] = world_t[..., parent, :] + np.einsum(
                "...ab,...b->...a", world_r[..., parent, :, :], local_t[..., j, :]
            )
    return world_r, world_t


def local_to_world_matrices(local_rotations: np.ndarray, local_translations: np.ndarray) -> np.ndarray:
    """(..., 12, 4, 4) skeleton-space joint matrices (column-vector convention)."""
    r, t = forward_kinematics(local_rotations, local_translations)
    m = np.zeros(r.shape[:-2] + (4, 4))
    m[..., :3, :3] = r
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def rest_pose(body: Body) -> tuple[np.ndarray, np.ndarray]:
    """Joint-local rest rotations (12, 4) and translations (12, 3) of `body`."""
    return rest_local_rotations(body), body.rest_offsets


# ---------------------------------------------------------------------------- planar model


def root_heading(rotations: np.ndarray) -> np.ndarray:
    """(...) heading (radians about +Y; 0 faces +X) of root rotations (..., 4): the yaw of the
    rotated local +X axis (the walker's forward), whatever tilt the rotation also holds. The
    inverse of the heading `sagittal_to_local_rotations` puts on the root."""
    fwd = quat_to_matrix(rotations)[..., :, 0]
    return np.arctan2(-fwd[..., 2], fwd[..., 0])


def part_lateral_offsets(body: Body) -> np.ndarray:
    """(12,) metres along the walker's right (+Z): the sagittal plane each part moves in (left
    parts < 0), from the rest offsets down the chain."""
    z = np.zeros(12)
    offsets = body.rest_offsets
    for j, parent in enumerate(PARENTS):
        z[j] = offsets[j, 2] + (z[parent] if parent >= 0 else 0.0)
    z[0] = 0.0  # the root's offset is its skeleton-space position, not a lateral offset
    return z


def sagittal_to_local_rotations(theta: np.ndarray, heading: np.ndarray | float = 0.0) -> np.ndarray:
    """Joint-local rotations of the front-parallel model.

    Args:
        theta: (..., 12) in-plane joint angles, radians, in joint order: rotation of each joint
            about its local Z relative to the rest pose (counter-clockwise seen from the
            walker's right side). θ_0 is the torso's tilt (positive leans back).
        heading: (...) or scalar, radians about +Y: 0 walks towards +X, π towards -X.

    Returns:
        (..., 12, 4) local rotations: rest ⊗ Rz(θ_j), and Ry(heading) ⊗ Rz(θ_0) at the root.
    """
    theta = np.asarray(theta, dtype=np.float64)
    q = quat_about_z(theta + np.asarray(REST_Z_ANGLES))
    heading = np.broadcast_to(np.asarray(heading, dtype=np.float64), theta.shape[:-1])
    q[..., 0, :] = quat_multiply(quat_about_y(heading), q[..., 0, :])
    return q


def planar_joint_positions(
    root_xy: np.ndarray, theta: np.ndarray, body: Body, facing: int = 1
) -> np.ndarray:
    """Joint positions of the 14-DOF model in the walking plane (paper §III).

    Args:
        root_xy: (..., 2) torso centre (u, v) in the plane, metres; x along the camera's right,
            y up.
        theta: (..., 12) in-plane joint angles, radians (as in `sagittal_to_local_rotations`).
        body: the walker's dimensions.
        facing: +1 if the walker faces +x (walks to the right), -1 if it faces -x.

    Returns:
        (..., 12, 2) joint origins in the plane, metres. Equal to the x, y of the 3-D chain
        with heading 0 (facing +1) or π (facing -1), because that chain's rotations stay in
        the plane.
    """
    if facing not in (1, -1):
        raise ValueError(f"facing must be +1 or -1, got {facing!r}")
    theta = np.asarray(theta, dtype=np.float64)
    root_xy = np.asarray(root_xy, dtype=np.float64)
    offsets = body.rest_offsets[:, :2]
    absolute = np.empty_like(theta)
    pos = np.empty(theta.shape + (2,))
    rest = body.rest_z_angles
    for j, parent in enumerate(PARENTS):
        if parent < 0:
            absolute[..., j] = theta[..., j] + rest[j]
            pos[..., j, :] = root_xy
            continue
        phi = absolute[..., parent]
        ox, oy = offsets[j]
        c, s = np.cos(phi), np.sin(phi)
        # Facing -x mirrors the plane: the walker's forward is -x, so x components flip.
        pos[..., j, 0] = pos[..., parent, 0] + facing * (c * ox - s * oy)
        pos[..., j, 1] = pos[..., parent, 1] + (s * ox + c * oy)
        absolute[..., j] = phi + theta[..., j] + rest[j]
    return pos


def segment_angles(theta: np.ndarray) -> np.ndarray:
    """Absolute in-plane angle of each part's local +Y axis, radians, measured from +Y up.

    (..., 12) → (..., 12). For a limb hanging straight down this is π; forward swing is
    counter-clockwise in the walker's own right-side view.
    """
    theta = np.asarray(theta, dtype=np.float64)
    rest = np.asarray(REST_Z_ANGLES)
    out = np.empty_like(theta)
    for j, parent in enumerate(PARENTS):
        base = 0.0 if parent < 0 else out[..., parent]
        out[..., j] = base + theta[..., j] + rest[j]
    return out
