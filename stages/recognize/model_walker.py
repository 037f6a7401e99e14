"""Model walkers: the body model driven by the gait prior, rasterised analytically (paper §V).

Cheng & Moura render the model walker at every pose p of the gait cycle and compare its
contours with the video's edges. We render P templates once per shot, in a CANONICAL raster in
which the walker stands upright, faces +x and is `canonical_body_px` pixels tall, with its torso
centre (the root joint) at a fixed pixel; every video frame is resampled into the same raster
(stages.recognize.core), so each template is compared with every frame without re-rendering.

Canonical raster
----------------
Canonical pixel (X, Y) (walkcap convention: x right, y down, origin at the top-left corner,
pixel centres at +0.5) shows the point (u, v) of the walker's sagittal plane, u metres forward
of the torso centre along the walking direction and v metres above it:
u = (X − X0) / s, v = −(Y − Y0) / s, with s = canonical_body_px / height_m pixels per metre.
A frame maps into it by the affine map built from the torso centre's pixel and the image
directions of the walker's forward and world-up axes (`canonical_to_image`): that carries
the walker's scale (f_k / depth), the camera's roll and the walking direction (a walker going
left is mirrored into the canonical +x facing) in one 2×3 matrix.

Rasterisation
-------------
Each part (schemas.body.PARTS: a truncated cone of elliptical section with half-ellipsoid caps)
is seen from its side, along the lateral axis: its outline is exactly the set of points whose
distance from the part's axis is at most the section's in-plane semi-axis a(t) at that point
of the axis, a(t) interpolating linearly along the cone and as an ellipse over each cap
(a0·√(1 − (t/c0)²) before the start, likewise after the end). No meshes and no ray tracing:
the outline polygon (cone flanks and cap arcs) is computed in closed form for every pose at
once and scan-converted with sub-pixel vertices (cv2.fillPoly) on a 2× finer grid, whose area
average gives each pixel's fractional coverage. 64 poses take a few tens of milliseconds.

Occlusion and perspective
-------------------------
Parts are drawn far to near (painter's order by their lateral offset towards the camera: the
near arm over the near leg over the torso and head over the far leg over the far arm), so near
limbs cover far ones and the contour of a near limb shows across the torso or the far leg. With
`ViewGeometry` from the shot, each part is also scaled about the camera's eye by its own depth
(weak perspective per part, exact for the part's plane): near parts are slightly larger, a
near foot sits lower in the image than a far one when the camera is above the feet, and when
the camera is ahead of or behind the walker (`forward_m`, the obliquity) near limbs shift
against far ones along the walking direction. With the occlusion order, these are the cues
that separate pose p from its mirror p + ½ (stages.recognize.posture_fit). Every part is
assumed to lie in a plane parallel to the sagittal plane at its chain's lateral offset (true
of the front-parallel 14-DOF model); the parts' own thickness is not drawn (seen from the
side it adds nothing to the outline).

Regions are labelled by limb CHAIN (schemas.body.CHAINS: head+torso, each arm, each leg):
boundaries between parts of one chain (thigh–shank, upper arm–forearm) are joints, not
occlusion contours, and are not model edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from schemas.body import CHAINS, JOINT_INDEX, JOINT_NAMES, Body, scaled_part_spec
from schemas.gait import GaitPrior
from schemas.kinematics import (
    part_lateral_offsets,
    planar_joint_positions,
    segment_angles,
)

CHAIN_NAMES: tuple[str, ...] = tuple(CHAINS)
"""Region labels 1..5 of a template (0 is background): head_torso, l_arm, r_arm, l_leg, r_leg."""

PART_CHAIN: tuple[int, ...] = tuple(
    next(i for i, parts in enumerate(CHAINS.values()) if name in parts) for name in JOINT_NAMES
)
"""Chain index (0-based into CHAIN_NAMES) of each part, in joint order."""

# Canonical box around the torso centre, in multiples of the walker's height: feet reach
# 0.674 H below the root (plus the vertical bob), the crown 0.326 H above; a stride with the
# foot spans about ±0.35 H. The margins leave room for the translation search.
BOX_U = (-0.47, 0.47)
BOX_V = (-0.75, 0.37)


@dataclass(frozen=True)
class CanonicalFrame:
    """The canonical raster: size, scale and where the torso centre is.

    Attributes:
        width, height: raster size in pixels.
        px_per_m: s, canonical pixels per metre of the walker's sagittal plane.
        root_px: (X0, Y0), walkcap pixel coordinates of the torso centre.
    """

    width: int
    height: int
    px_per_m: float
    root_px: tuple[float, float]

    def plane_coords(self, supersample: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """(u, v), each (height·ss, width·ss) float64 metres, of the (sub-)pixel centres."""
        ss = int(supersample)
        x = (np.arange(self.width * ss) + 0.5) / ss
        y = (np.arange(self.height * ss) + 0.5) / ss
        u = (x - self.root_px[0]) / self.px_per_m
        v = -(y - self.root_px[1]) / self.px_per_m
        return np.broadcast_to(u[None, :], (len(y), len(x))).copy(), np.broadcast_to(v[:, None], (len(y), len(x))).copy()

    def canonical_to_image(self, root_image_px: np.ndarray, axes_px_per_m: np.ndarray) -> np.ndarray:
        """(2, 3) affine map from canonical to image pixels (walkcap coordinates, both).

        Args:
            root_image_px: (2,) the torso centre's image pixel.
            axes_px_per_m: (2, 2) columns: image displacement (pixels) per metre along the
                walker's forward axis and along world up, at the torso centre.
        """
        a = np.asarray(axes_px_per_m, dtype=np.float64) @ np.diag([1.0 / self.px_per_m, -1.0 / self.px_per_m])
        t = np.asarray(root_image_px, dtype=np.float64) - a @ np.asarray(self.root_px)
        return np.concatenate([a, t[:, None]], axis=1)


def canonical_frame(body: Body, body_px: float) -> CanonicalFrame:
    """The canonical raster for a walker of `body.height_m` shown `body_px` pixels tall."""
    s = float(body_px) / body.height_m
    h = body.height_m
    width = math.ceil((BOX_U[1] - BOX_U[0]) * h * s)
    height = math.ceil((BOX_V[1] - BOX_V[0]) * h * s)
    return CanonicalFrame(width, height, s, (-BOX_U[0] * h * s, BOX_V[1] * h * s))


@dataclass(frozen=True)
class ViewGeometry:
    """Where the camera is relative to the walker, in the walker's own axes (metres).

    Attributes:
        near_side: +1 when the walker's right side faces the camera, -1 the left.
        distance_m: camera centre's distance from the torso centre along the walker's lateral
            axis (towards the near side); math.inf for an orthographic side view.
        height_m: camera centre above the torso centre (world up).
        forward_m: camera centre ahead of the torso centre along the walking direction.
    """

    near_side: int = 1
    distance_m: float = math.inf
    height_m: float = 0.0
    forward_m: float = 0.0

    def __post_init__(self) -> None:
        if self.near_side not in (1, -1):
            raise ValueError(f"near_side must be +1 or -1, got {self.near_side!r}")
        if not self.distance_m > 0:
            raise ValueError(f"distance_m must be positive, got {self.distance_m!r}")


def chain_depth_rank(body: Body, view: ViewGeometry) -> np.ndarray:
    """(6,) nearness rank of background (−inf) and the 5 chains: larger is nearer the camera."""
    z = part_lateral_offsets(body) * view.near_side
    rank = np.full(len(CHAIN_NAMES) + 1, -np.inf)
    for c in range(len(CHAIN_NAMES)):
        rank[c + 1] = max(z[j] for j in range(12) if PART_CHAIN[j] == c)
    return rank


@dataclass(frozen=True)
class ModelWalkers:
    """P rasterised model walkers in the canonical raster.

    Attributes:
        poses: (P,) float64 poses p.
        theta: (P, 12) float64 radians, the prior's joint angles at those poses.
        coverage: (P, 5, H, W) float32 in [0, 1]: fraction of each pixel where chain c is the
            front-most surface (CHAIN_NAMES order).
        labels: (P, H, W) int64: 0 background (walker coverage under ½), else 1 + c for the
            chain covering most of the pixel.
        depth_rank: (6,) float64, nearness of label 0..5 (background −inf).
    """

    poses: np.ndarray
    theta: np.ndarray
    coverage: torch.Tensor
    labels: torch.Tensor
    depth_rank: np.ndarray

    @property
    def silhouette(self) -> torch.Tensor:
        """(P, H, W) bool: pixels covered by the walker."""
        return self.labels > 0


def template_poses(count: int) -> np.ndarray:
    """(count,) poses i / count, i = 0..count-1."""
    return np.arange(int(count), dtype=np.float64) / int(count)


def part_outline(spec, arc_segments: int = 8) -> np.ndarray:
    """(V, 2) outline of a part seen from its side, in its joint's local X-Y plane (metres).

    The set of points within a(t) of the axis (t along it): straight cone flanks between the
    sections at `start` (semi-axis a0) and `end` (a1), half-ellipse caps of lengths c0, c1.
    """
    start = np.asarray(spec.start, dtype=np.float64)
    end = np.asarray(spec.end, dtype=np.float64)
    axis = end - start
    length = float(np.linalg.norm(axis))
    d = axis / length
    nrm = np.array([d[1], -d[0]])
    a0, a1 = spec.start_radii[0], spec.end_radii[0]
    c0, c1 = spec.cap_lengths
    psi = np.linspace(-0.5 * np.pi, 0.5 * np.pi, arc_segments + 1)
    t0, r0 = -c0 * np.cos(psi), a0 * np.sin(psi)  # proximal cap, from −a0 round to +a0
    t1, r1 = length + c1 * np.cos(psi[::-1]), a1 * np.sin(psi[::-1])  # distal cap, +a1 to −a1
    t = np.concatenate([t0, t1])
    r = np.concatenate([r0, r1])
    return start[None, :] + t[:, None] * d[None, :] + r[:, None] * nrm[None, :]


SUBPIXEL_BITS = 8
"""Fractional bits of the polygon vertices handed to cv2.fillPoly (sub-pixel placement)."""


class PartPlacement:
    """Where the parts of postures `theta` lie in the canonical raster: the planar forward
    kinematics, each part's depth scale and the painter's order, computed once; `polygon` places
    one part's outline at a given width (the width fit re-places a group's parts, not the body).

    Args:
        theta: (P, 12) in-plane joint angles, radians.
        supersample: the polygons' raster is `supersample`× finer than the canonical one.
    """

    def __init__(self, theta: np.ndarray, body: Body, frame: CanonicalFrame, view: ViewGeometry = ViewGeometry(),
                 supersample: int = 1) -> None:
        theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
        if theta.shape[1:] != (12,):
            raise ValueError(f"theta must be (P, 12), got {theta.shape}")
        self.body, self.frame, self.supersample = body, frame, int(supersample)
        self.count = theta.shape[0]
        self._joints = planar_joint_positions(np.zeros((theta.shape[0], 2)), theta, body, facing=1)  # (P, 12, 2)
        self._angles = segment_angles(theta)  # (P, 12)
        z = part_lateral_offsets(body) * view.near_side  # > 0: towards the camera
        if math.isfinite(view.distance_m):
            self._k = (view.distance_m - z) / view.distance_m  # plane metres per canonical metre, per part
        else:
            self._k = np.ones(12)
        self.order = np.argsort(z, kind="stable")
        """(12,) part indices far to near: the painter's order."""
        self._eye = np.array([view.forward_m, view.height_m])

    def polygon(self, j: int, width_scale: float = 1.0) -> np.ndarray:
        """(P, V, 2) int32 cv2 sub-pixel vertices (`SUBPIXEL_BITS` fractional bits, pixel centres
        at integers) of part `j`'s outline, its in-plane semi-axis times `width_scale`."""
        spec = self.body.part(j)
        if width_scale != 1.0:
            spec = scaled_part_spec(spec, float(width_scale))
        loc = part_outline(spec)
        c, s = np.cos(self._angles[:, j]), np.sin(self._angles[:, j])
        joints, eye, k, frame, ss = self._joints, self._eye, self._k, self.frame, self.supersample
        # Joint-local X maps to (cos φ, sin φ), local Y to (−sin φ, cos φ) (schemas.kinematics).
        px = joints[:, j, None, 0] + c[:, None] * loc[None, :, 0] - s[:, None] * loc[None, :, 1]
        py = joints[:, j, None, 1] + s[:, None] * loc[None, :, 0] + c[:, None] * loc[None, :, 1]
        # A point of part j's depth plane appears at eye + (point − eye) / k in the root's plane.
        u = eye[0] + (px - eye[0]) / k[j]
        v = eye[1] + (py - eye[1]) / k[j]
        # walkcap pixel (centre at +½) → cv2 sub-pixel grid (centres at integers) at ss×.
        gx = (frame.root_px[0] + u * frame.px_per_m) * ss - 0.5
        gy = (frame.root_px[1] - v * frame.px_per_m) * ss - 0.5
        return np.rint(np.stack([gx, gy], axis=-1) * (1 << SUBPIXEL_BITS)).astype(np.int32)


def _width_scales(width_scales: np.ndarray | None) -> np.ndarray:
    scales = np.ones(12) if width_scales is None else np.asarray(width_scales, dtype=np.float64)
    if scales.shape != (12,):
        raise ValueError(f"width_scales must be (12,), got {scales.shape}")
    return scales


def part_polygons(
    theta: np.ndarray,
    body: Body,
    frame: CanonicalFrame,
    view: ViewGeometry = ViewGeometry(),
    supersample: int = 1,
    width_scales: np.ndarray | None = None,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Every part's side outline placed in the canonical raster, for cv2.fillPoly.

    The torso centre sits at `frame.root_px`; the walker faces +x (canonical forward). Each
    part's exact side outline (`part_outline`, caps as 8-segment arcs) is placed by the planar
    forward kinematics and scaled about the camera's eye for its depth (weak perspective per
    part).

    Args:
        theta: (P, 12) in-plane joint angles, radians.
        supersample: the polygons' raster is `supersample`× finer than the canonical one.
        width_scales: optional (12,) factors on each part's in-plane semi-axis (caps' lengths
            kept), joint order.

    Returns:
        (order (12,) int: part indices far to near, the painter's order; polygons: per part in
        joint order, (P, V, 2) int32 cv2 sub-pixel vertices with `SUBPIXEL_BITS` fractional
        bits, pixel centres at integers).
    """
    placement = PartPlacement(theta, body, frame, view, supersample)
    scales = _width_scales(width_scales)
    return placement.order, [placement.polygon(j, float(scales[j])) for j in range(12)]


class SilhouetteRaster:
    """Silhouettes of fixed postures at changing part widths: the same pixels as
    `render_silhouettes`, for the width fit's inner loop (stages.recognize.shape_fit).

    A trial there changes the widths of one group of parts: the polygons of each (part, width)
    are kept, and `fine` rasterises a subset of the parts once so that `render` adds only the
    changed ones to it (the silhouette is the union of the parts on the fine grid, so the order
    of filling does not matter).
    """

    SUPERSAMPLE = 2

    def __init__(self, theta: np.ndarray, body: Body, frame: CanonicalFrame, view: ViewGeometry = ViewGeometry()) -> None:
        self._placement = PartPlacement(theta, body, frame, view, self.SUPERSAMPLE)
        self._polygons: dict[tuple[int, float], np.ndarray] = {}
        self.frame = frame
        self.count = self._placement.count

    def _polygon(self, j: int, scale: float) -> np.ndarray:
        key = (j, float(scale))
        poly = self._polygons.get(key)
        if poly is None:
            poly = self._polygons[key] = self._placement.polygon(j, float(scale))
        return poly

    def fine(self, width_scales: np.ndarray | None, parts=range(12), base: np.ndarray | None = None) -> np.ndarray:
        """(P, 2H, 2W) uint8, 255 where any of `parts` (at `width_scales`, (12,)) covers a
        sub-pixel, added to a copy of `base` (an earlier `fine`) when given."""
        scales = _width_scales(width_scales)
        ss = self.SUPERSAMPLE
        shape = (self.count, self.frame.height * ss, self.frame.width * ss)
        out = np.zeros(shape, np.uint8) if base is None else base.copy()
        for j in parts:  # one call per part: fillPoly's even-odd rule would cut overlaps out
            poly = self._polygon(j, scales[j])
            for i in range(self.count):
                cv2.fillPoly(out[i], [poly[i]], 255, lineType=cv2.LINE_8, shift=SUBPIXEL_BITS)
        return out

    def render(self, width_scales: np.ndarray | None, parts=range(12), base: np.ndarray | None = None) -> np.ndarray:
        """(P, H, W) bool silhouettes of `base` plus `parts` (see `fine`): a pixel is the
        walker's where more than half its sub-pixels are (3 of 4: an exact half counts as
        background, as in `render_model_walkers`)."""
        fine = self.fine(width_scales, parts, base)
        h, w = self.frame.height, self.frame.width
        # One area average over the stacked frames: the 2× blocks never straddle two frames.
        area = cv2.resize(fine.reshape(-1, w * self.SUPERSAMPLE), (w, self.count * h), interpolation=cv2.INTER_AREA)
        return area.reshape(self.count, h, w) > 128


def render_silhouettes(
    theta: np.ndarray,
    body: Body,
    frame: CanonicalFrame,
    view: ViewGeometry = ViewGeometry(),
    width_scales: np.ndarray | None = None,
) -> np.ndarray:
    """(P, H, W) bool walker silhouettes, the same pixels as `render_model_walkers`' silhouette.

    The cheap sibling of `render_model_walkers` for silhouette comparisons: no chain labels, one
    fillPoly per part and pose on a 2× finer grid (fillPoly also fills the sub-pixels its
    outline crosses, which at the canonical resolution would fatten a forearm by a third), one
    area average per pose; a pixel is the walker's where more than half its sub-pixels are
    (3 of 4: as there, an exact half counts as background).
    """
    scales = _width_scales(width_scales)
    return SilhouetteRaster(theta, body, frame, view).render(scales)


def render_model_walkers(
    theta: np.ndarray,
    body: Body,
    frame: CanonicalFrame,
    view: ViewGeometry = ViewGeometry(),
    supersample: int = 2,
    device: torch.device | str = "cpu",
    poses: np.ndarray | None = None,
) -> ModelWalkers:
    """Rasterise the 12-part walker at in-plane joint angles `theta` (P, 12), radians.

    The torso centre sits at `frame.root_px`; the walker faces +x (canonical forward). Each
    part's exact side outline (`part_outline`, caps as 8-segment arcs) is placed by the planar
    forward kinematics, scaled about the camera's eye for its depth (weak perspective per
    part), and scan-converted with sub-pixel vertices on a `supersample`× finer grid, far parts
    first; chain coverage is the area fraction of each pixel.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
    count = theta.shape[0]
    device = torch.device(device)
    ss = int(supersample)
    order, polys = part_polygons(theta, body, frame, view, ss)
    hs, ws = frame.height * ss, frame.width * ss
    labels_ss = np.zeros((count, hs, ws), np.uint8)
    for j in order:
        value = PART_CHAIN[j] + 1
        for i in range(count):
            cv2.fillPoly(labels_ss[i], [polys[j][i]], value, lineType=cv2.LINE_8, shift=SUBPIXEL_BITS)
    n_chain = len(CHAIN_NAMES)
    cov_np = np.empty((count, n_chain + 1, frame.height, frame.width), np.float32)
    size = (frame.width, frame.height)
    scale = 1.0 / 255.0
    for i in range(count):  # area average of the fine grid (layer 0 is the background)
        for c in range(n_chain + 1):
            hit = (labels_ss[i] == c).view(np.uint8) * np.uint8(255)
            cov_np[i, c] = cv2.resize(hit, size, interpolation=cv2.INTER_AREA) * scale
    # A pixel belongs to the walker when the walker covers at least half of it (so the
    # silhouette depends on the union of the parts only, whichever limb is in front); it is
    # labelled with the chain covering most of it (running arg-max: numpy's argmax over a
    # strided axis is several times slower).
    best = np.zeros_like(cov_np[:, 0])
    lab_np = np.zeros((count, frame.height, frame.width), np.uint8)
    for c in range(1, n_chain + 1):
        better = cov_np[:, c] > best
        best = np.where(better, cov_np[:, c], best)
        lab_np[better] = c
    lab_np[cov_np[:, 0] > 0.5] = 0
    labels = torch.as_tensor(lab_np, device=device).long()
    cov = torch.as_tensor(cov_np[:, 1:], device=device)
    return ModelWalkers(
        poses=template_poses(count) if poses is None else np.asarray(poses, dtype=np.float64),
        theta=theta,
        coverage=cov,
        labels=labels,
        depth_rank=chain_depth_rank(body, view),
    )


def prior_model_walkers(
    prior: GaitPrior,
    body: Body,
    frame: CanonicalFrame,
    count: int,
    view: ViewGeometry = ViewGeometry(),
    device: torch.device | str = "cpu",
    symmetric_trunk: bool = True,
) -> ModelWalkers:
    """The P = `count` model walkers of the gait prior at poses i / P (paper §V).

    With `symmetric_trunk`, the torso and head angles are replaced by their half-cycle average
    (θ(p) + θ(p + ½)) / 2, so that pose p + ½ is exactly pose p with the sides swapped. The
    prior's mean trunk lean is not quite half-periodic (it differs by about a degree between
    the two steps), which tilts the whole upper body and would let the left/right decision rest
    on an artefact of the mocap average rather than on what is visibly in front.
    """
    poses = template_poses(count)
    theta = prior.theta(poses)
    if symmetric_trunk:
        mirror = prior.theta(np.mod(poses + 0.5, 1.0))
        for j in (JOINT_INDEX["torso"], JOINT_INDEX["head"]):
            theta[:, j] = 0.5 * (theta[:, j] + mirror[:, j])
    return render_model_walkers(theta, body, frame, view, device=device, poses=poses)


def model_edges(walkers: ModelWalkers, internal: bool = True) -> torch.Tensor:
    """(P, H, W) bool model edge pixels: the walker's contours in each template.

    A pixel is an edge where a 4-neighbour shows something BEHIND it: the background
    (silhouette contour) or, with `internal`, a farther limb chain (occlusion contour: the
    near leg's outline across the far leg, the near arm's across the torso). The edge is
    marked on the occluding side, where the visible surface's boundary is.
    """
    lab = walkers.labels
    rank = torch.as_tensor(np.nan_to_num(walkers.depth_rank, neginf=-1e9), dtype=torch.float32, device=lab.device)
    here = rank[lab]
    padded = torch.nn.functional.pad(lab, (1, 1, 1, 1), value=0)
    h, w = lab.shape[-2:]
    edge = torch.zeros_like(lab, dtype=torch.bool)
    for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        nb = padded[:, 1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
        behind = rank[nb] < here
        if not internal:
            behind = behind & (nb == 0)
        edge |= (lab > 0) & (nb != lab) & behind
    return edge


__all__ = [
    "CHAIN_NAMES",
    "CanonicalFrame",
    "ModelWalkers",
    "PartPlacement",
    "SilhouetteRaster",
    "ViewGeometry",
    "canonical_frame",
    "chain_depth_rank",
    "model_edges",
    "part_lateral_offsets",
    "part_polygons",
    "prior_model_walkers",
    "render_model_walkers",
    "render_silhouettes",
    "template_poses",
]
