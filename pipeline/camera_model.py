"""Pinhole camera tracks: pixels ↔ USD camera attributes, and projection (pure numpy).

Conventions (DESIGN §4):
- Pixel coordinates: x right, y down, origin at the top-left corner of the top-left pixel (so
  pixel (i, j)'s centre is (i + 0.5, j + 0.5)). Square pixels.
- Camera frame (USD): looks along -Z, +Y up, +X right. `cam_to_world` matrices act on column
  vectors; USD's Gf matrices are their transpose (row vectors), converted at the USD edge.
- USD lens and filmback are in tenths of a scene unit; with metersPerUnit = 1 a 36 mm
  aperture is 0.36. Zoom is a time-sampled focal length with constant apertures.

USD ↔ pixels (checked numerically against Gf.Camera in tests):
    focalLength = f_px / W · hAperture,   vAperture = hAperture · H / W
    horizontalApertureOffset = (W/2 − cx) / W · hAperture
    verticalApertureOffset   = (cy − H/2) / H · vAperture
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_H_APERTURE = 0.36
"""36 mm (full-frame width) in tenths of a metre: USD's filmback unit at metersPerUnit = 1."""


@dataclass(frozen=True)
class CameraTrack:
    """A pinhole camera per frame.

    Attributes:
        width, height: raster in pixels.
        cam_to_world: (T, 4, 4) float64 camera-to-world matrices (USD camera frame, column
            vectors), metres.
        focal_px: (T,) float64 focal length in pixels (zoom).
        cx, cy: principal point in pixels (constant over the shot).
        h_aperture: horizontal aperture in USD units (tenths of a scene unit).
        clipping: (near, far) clipping distances, metres.
    """

    width: int
    height: int
    cam_to_world: np.ndarray
    focal_px: np.ndarray
    cx: float
    cy: float
    h_aperture: float = DEFAULT_H_APERTURE
    clipping: tuple[float, float] = (0.05, 1000.0)

    def __post_init__(self) -> None:
        m = np.asarray(self.cam_to_world)
        f = np.asarray(self.focal_px)
        if m.ndim != 3 or m.shape[1:] != (4, 4):
            raise ValueError(f"cam_to_world must be (T, 4, 4), got {m.shape}")
        if f.shape != (m.shape[0],):
            raise ValueError(f"focal_px must be ({m.shape[0]},), got {f.shape}")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"bad raster {self.width}x{self.height}")
        if not (np.all(f > 0) and np.isfinite(m).all()):
            raise ValueError("focal lengths must be positive and matrices finite")

    @property
    def frame_count(self) -> int:
        return int(self.focal_px.shape[0])

    @property
    def v_aperture(self) -> float:
        return self.h_aperture * self.height / self.width

    def focal_length_usd(self) -> np.ndarray:
        """(T,) focalLength in USD units (tenths of a scene unit)."""
        return np.asarray(self.focal_px) / self.width * self.h_aperture

    def aperture_offsets_usd(self) -> tuple[float, float]:
        """(horizontalApertureOffset, verticalApertureOffset) in USD units."""
        h_off = (self.width / 2.0 - self.cx) / self.width * self.h_aperture
        v_off = (self.cy - self.height / 2.0) / self.height * self.v_aperture
        return float(h_off), float(v_off)

    def intrinsics(self, frame: int) -> np.ndarray:
        """(3, 3) OpenCV-style intrinsic matrix of `frame` (y down, z forward)."""
        f = float(self.focal_px[frame])
        return np.array([[f, 0.0, self.cx], [0.0, f, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points_world: np.ndarray, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Project (N, 3) world points at `frame`.

        Returns:
            (pixels (N, 2) float64, depth (N,) metres in front of the camera; ≤ 0 is behind).
        """
        pts = np.asarray(points_world, dtype=np.float64)
        w2c = np.linalg.inv(self.cam_to_world[frame])
        pc = pts @ w2c[:3, :3].T + w2c[:3, 3]
        depth = -pc[:, 2]
        safe = np.where(np.abs(depth) < 1e-12, 1e-12, depth)
        f = float(self.focal_px[frame])
        x = self.cx + f * pc[:, 0] / safe
        y = self.cy - f * pc[:, 1] / safe
        return np.stack([x, y], axis=1), depth

    def slice(self, start: int, stop: int) -> CameraTrack:
        return CameraTrack(self.width, self.height, self.cam_to_world[start:stop], self.focal_px[start:stop],
                           self.cx, self.cy, self.h_aperture, self.clipping)


def camera_from_usd(
    width: int,
    height: int,
    cam_to_world: np.ndarray,
    focal_length: np.ndarray,
    h_aperture: float,
    h_offset: float,
    v_offset: float,
    clipping: tuple[float, float] = (0.05, 1000.0),
) -> CameraTrack:
    """Inverse of `CameraTrack`'s USD conversions (apertures and focal length in USD units)."""
    v_aperture = h_aperture * height / width
    cx = width / 2.0 - h_offset / h_aperture * width
    cy = height / 2.0 + v_offset / v_aperture * height
    focal_px = np.asarray(focal_length, dtype=np.float64) / h_aperture * width
    return CameraTrack(width, height, np.asarray(cam_to_world, dtype=np.float64), focal_px, cx, cy,
                       h_aperture, clipping)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 1.0, 0.0])) -> np.ndarray:
    """(4, 4) USD camera-to-world matrix at `eye` looking at `target` (camera -Z towards it)."""
    eye = np.asarray(eye, dtype=np.float64)
    fwd = np.asarray(target, dtype=np.float64) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, fwd)
    m = np.eye(4)
    m[:3, 0] = right
    m[:3, 1] = true_up
    m[:3, 2] = -fwd
    m[:3, 3] = eye
    return m


def rotation_yaw_pitch_roll(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """(3, 3) rotation: yaw about +Y, then pitch about the camera's +X, then roll about its -Z."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return ry @ rx @ rz
