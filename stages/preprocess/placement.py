"""The walker's 3-D placement: its walking plane, the ground, and the root track (paper §IV).

A monocular video fixes the walker's position only up to scale, so walkcap assumes the
walker's standing height H (config, default 1.70 m) and the camera's reference focal length
(camera_fit). Then, per frame where the walker is fully in view:

1. depth along camera k's optical axis Z_k = f_k · (a·H) / h_k, with h_k the silhouette's
   height in pixels and a the fraction of standing height a walker's silhouette spans
   (legs apart, knees bent, feet rolling: 0.985, the median over the gait prior's cycle of the
   model walker's vertical extent; a test keeps the constant in step with the model);
2. the torso centre P_k = C_k + Z_k · R_k · ((u − cx)/f, −(v − cy)/f, −1) from its pixel (u, v);
3. a vertical walking plane fitted to the P_k seen from above (robust line fit); it is snapped
   to the front-parallel plane of the paper (perpendicular to the reference camera's axis) when
   it is within `snap_angle_deg` of it or the walk is too short to tell;
4. every frame's torso ray intersected with that plane gives the root track (frames where the
   walker is absent are interpolated in time and flagged by the caller);
5. the ground: the feet's lowest pixel of each frame back-projected onto the plane; world y = 0
   is their median height, so the reference camera sits at the height that implies.

World frame (the same layout as a synthetic truth stage): +Y up (the reference camera's up),
the walking plane is z = 0 with the cameras on its +Z side, the walker walks along ±X, the
ground is y = 0, and the reference camera (frame 0) sits at x = 0. It is the reference
camera's frame turned about +Y and shifted; `reference_to_world` is that transform.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.camera_model import CameraTrack

APPARENT_HEIGHT_FRACTION = 0.985
"""Median silhouette height of a walking person over standing height (the gait prior's cycle)."""


@dataclass(frozen=True)
class PlacementConfig:
    """Settings of the walker's 3-D placement."""

    apparent_height_fraction: float = APPARENT_HEIGHT_FRACTION
    """Silhouette height of a walking person as a fraction of their standing height."""
    snap_angle_deg: float = 8.0
    """A fitted walking plane within this angle of front-parallel is snapped to it (paper §III)."""
    min_path_m: float = 0.8
    """Shorter walks (in the fitted plane) are taken as front-parallel: too short to tell."""
    smooth_frames: float = 1.0
    """Gaussian smoothing (sigma, frames) of the root track against detection jitter; 0 = off."""


@dataclass(frozen=True)
class Placement:
    """Where the walker is, in the world frame (reference camera frame, ground at y = 0).

    Attributes:
        reference_to_world: (4, 4) transform from the reference camera frame to the world.
        plane_point: (3,) a point of the walking plane (world; z = 0).
        plane_normal: (3,) its unit normal towards the cameras (world: +Z).
        walk_direction: (3,) unit vector the walker moves along (world: ±X).
        heading_rad: rotation about +Y that turns the body's +X (forward) into walk_direction.
        root: (T, 3) torso-centre position per frame (world, metres).
        depth_m: distance from the reference camera centre to the plane, metres.
        front_parallel: the plane was snapped to front-parallel.
    """

    reference_to_world: np.ndarray
    plane_point: np.ndarray
    plane_normal: np.ndarray
    walk_direction: np.ndarray
    heading_rad: float
    root: np.ndarray
    depth_m: float
    front_parallel: bool


def _ray(camera: CameraTrack, k: int, px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centre (3,), direction (3,)) of the ray through pixel px in frame k; direction has
    camera-space z = -1, so scaling it by a depth Z gives the point at that depth."""
    m = camera.cam_to_world[k]
    f = camera.focal_px[k]
    d_cam = np.array([(px[0] - camera.cx) / f, -(px[1] - camera.cy) / f, -1.0])
    return m[:3, 3].copy(), m[:3, :3] @ d_cam


def _intersect(c: np.ndarray, d: np.ndarray, point: np.ndarray, normal: np.ndarray) -> np.ndarray:
    denom = float(d @ normal)
    if abs(denom) < 1e-9:
        return c + d  # grazing: no stable intersection; keep the point at unit depth
    s = float((point - c) @ normal) / denom
    return c + s * d


def _gaussian_smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0 or len(x) < 3:
        return x
    r = int(np.ceil(3 * sigma))
    kernel = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(x, ((r, r),) + ((0, 0),) * (x.ndim - 1), mode="edge")
    return np.stack([np.convolve(padded[:, i], kernel, mode="valid") for i in range(x.shape[1])], axis=1)


def _interpolate_missing(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill rows where `known` is False by linear interpolation in time (constant at the ends)."""
    out = values.copy()
    idx = np.flatnonzero(known)
    if len(idx) == 0:
        return out
    k = np.arange(len(values))
    for c in range(values.shape[1]):
        out[:, c] = np.interp(k, idx, values[idx, c])
    return out


def place_walker(
    camera: CameraTrack,
    bbox: np.ndarray,
    present: np.ndarray,
    fully_visible: np.ndarray,
    torso_px: np.ndarray,
    direction: int,
    height_m: float,
    config: PlacementConfig = PlacementConfig(),
) -> Placement:
    """Place the walker in 3-D (see the module docstring).

    Args:
        camera: per-frame cameras on the processing raster, reference frame at the origin.
        bbox: (T, 4) silhouette boxes (x0, y0, x1, y1), processing pixels; NaN where absent.
        present: (T,) bool, the walker is detected.
        fully_visible: (T,) bool, detected and not cut by the frame edge.
        torso_px: (T, 2) torso-centre pixel per frame (NaN where absent).
        direction: +1 if the walker moves towards +x in the reference image, -1 otherwise.
        height_m: the walker's assumed standing height.
    """
    n = camera.frame_count
    good = np.asarray(fully_visible, bool) & np.isfinite(bbox).all(axis=1) & np.isfinite(torso_px).all(axis=1)
    if good.sum() < 2:
        raise ValueError("the walker is fully in view in fewer than 2 frames: cannot place it in 3-D")
    heights = bbox[:, 3] - bbox[:, 1]
    points = []
    for k in np.flatnonzero(good):
        depth = camera.focal_px[k] * config.apparent_height_fraction * height_m / max(heights[k], 1.0)
        c, d = _ray(camera, k, torso_px[k])
        points.append(c + depth * d)
    points = np.asarray(points)

    # Walking plane seen from above: a robust line through the (x, z) torso positions.
    xz = points[:, [0, 2]]
    centre = np.median(xz, axis=0)
    weights = np.ones(len(xz))
    axis = np.array([1.0, 0.0])
    for _ in range(5):  # iteratively reweighted PCA (Cauchy weights on the distance to the line)
        mean = (weights[:, None] * xz).sum(0) / weights.sum()
        cov = ((xz - mean) * weights[:, None]).T @ (xz - mean) / weights.sum()
        evals, evecs = np.linalg.eigh(cov)
        axis = evecs[:, 1]
        resid = (xz - mean) @ evecs[:, 0]
        scale = 1.4826 * np.median(np.abs(resid)) + 1e-6
        weights = 1.0 / (1.0 + (resid / (2.0 * scale)) ** 2)
        centre = mean
    along = (xz - centre) @ axis
    path_len = float(np.percentile(along, 95) - np.percentile(along, 5))
    angle = np.degrees(np.arctan2(axis[1], axis[0]))
    angle = (angle + 90.0) % 180.0 - 90.0  # in (-90, 90]: 0 is parallel to the reference image
    front_parallel = abs(angle) <= config.snap_angle_deg or path_len < config.min_path_m
    depth_ref = float(-np.median(points[:, 2]))
    if front_parallel:
        walk = np.array([1.0, 0.0, 0.0])
        plane_point = np.array([0.0, 0.0, -depth_ref])
    else:
        walk = np.array([axis[0], 0.0, axis[1]])
        plane_point = np.array([centre[0], 0.0, centre[1]])
    if walk[0] * direction < 0:
        walk = -walk
    normal = np.cross(walk, [0.0, 1.0, 0.0])
    normal /= np.linalg.norm(normal)
    if normal @ (-plane_point) < 0:  # face the reference camera (at the origin)
        normal = -normal

    root = np.full((n, 3), np.nan)
    feet_y = []
    for k in range(n):
        if not (present[k] and np.isfinite(torso_px[k]).all()):
            continue
        c, d = _ray(camera, k, torso_px[k])
        root[k] = _intersect(c, d, plane_point, normal)
        if good[k]:
            foot_px = np.array([0.5 * (bbox[k, 0] + bbox[k, 2]), bbox[k, 3]])
            c, d = _ray(camera, k, foot_px)
            feet_y.append(_intersect(c, d, plane_point, normal)[1])
    known = np.isfinite(root).all(axis=1)
    root = _gaussian_smooth(_interpolate_missing(root, known), config.smooth_frames)
    ground = float(np.median(feet_y))

    # World: turn about +Y so the plane's normal (towards the cameras) is +Z, then shift so the
    # plane is z = 0 and the ground y = 0; the reference camera stays at x = 0.
    yaw = np.arctan2(normal[0], normal[2])  # R_y(-yaw) · normal = +Z
    c, s = np.cos(-yaw), np.sin(-yaw)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    to_world = np.eye(4)
    to_world[:3, :3] = rot
    to_world[:3, 3] = [0.0, -ground, -(rot @ plane_point)[2]]
    root_world = root @ rot.T + to_world[:3, 3]
    walk_world = rot @ walk
    return Placement(
        reference_to_world=to_world,
        plane_point=rot @ plane_point + to_world[:3, 3],
        plane_normal=rot @ normal,
        walk_direction=walk_world,
        heading_rad=float(np.arctan2(-walk_world[2], walk_world[0])),
        root=root_world,
        depth_m=float(abs(plane_point @ normal)),
        front_parallel=bool(front_parallel),
    )
