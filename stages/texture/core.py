"""Texture recovery (Cheng & Moura §VII): each part's texture from the frames that see it.

The paper takes each part's 2-D template from the least occluded frames (anchors and complement
anchors) and unwarps it into the part's texture space. We do the same for every texel of every
part in every frame, with the visibility made explicit, and merge:

1. Each part's texels are surface points (`stages.texture.atlas`); per frame they move with the
   tracked joints and are projected through the camera onto the processing raster.
2. Visibility: a texel counts only if it faces the camera within `max_view_angle_deg`, is not
   hidden by another, nearer part (per-part z-buffers of the front-facing texels, splatted to
   pixels and closed by a 3×3 minimum filter so a one-pixel gap in a near part does not let a
   far texel show through it), falls inside the frame and inside the detected walker mask (eroded, so mixed
   edge pixels stay out; frames where the walker is hidden or absent thus add nothing).
3. Its colour is the frame bilinearly sampled there, in linear light, and the texture is the
   weighted mean over frames, weight cos(view angle)^power, times `anchor_weight` on anchor and
   complement-anchor frames. The weighted mean is the value that best reproduces all those
   frames in the least-squares sense, which is what rendering the asset back is judged on.
4. Texels no frame saw (the far side of a side view) take the colour of the nearest seen texel
   in texture space; a part never seen (or glimpsed at fewer than `min_observed_fraction` of
   its texels) takes its left/right counterpart's texture, else
   the walker's mean colour. The renderer never shows them from the capture camera, but a
   remix or a DCC user may turn the walker round.

Streaming: per frame O(texels) work and O(texels) accumulators; nothing grows with the shot.
Pure numpy + OpenCV; no pxr.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import ndimage

from pipeline.colourspace import linear_to_srgb8, srgb8_to_linear
from stages.texture.atlas import PartAtlas
from stages.texture.config import TextureConfig


@dataclass(frozen=True)
class TextureInputs:
    """What the core needs besides the frames and masks.

    Attributes:
        part_names: the parts, in joint order (schemas.body.JOINT_NAMES).
        atlases: one PartAtlas per part (joint-local texel points and normals).
        part_to_world: (T, P, 4, 4) float64 joint-local → world matrices per frame and part.
        world_to_camera: (T, 4, 4) float64 world → camera (USD camera: looks down −Z, +Y up).
        focal_px: (T, 2) float64 focal lengths (fx, fy) in PROCESSING pixels (the processing
            raster's sides are rounded, so its pixels are square only to ~0.1 %).
        principal_px: (cx, cy) principal point in processing pixels (origin: top-left corner).
        image_size: (width, height) of the processing raster.
        anchor_frames: frames (indices into T) whose samples get `anchor_weight`.
        mirror: part index → its left/right counterpart's index (itself for torso and head).
    """

    part_names: tuple[str, ...]
    atlases: tuple[PartAtlas, ...]
    part_to_world: np.ndarray
    world_to_camera: np.ndarray
    focal_px: np.ndarray
    principal_px: tuple[float, float]
    image_size: tuple[int, int]
    anchor_frames: frozenset[int] = frozenset()
    mirror: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        t = self.part_to_world.shape[0]
        p = len(self.part_names)
        if self.part_to_world.shape != (t, p, 4, 4):
            raise ValueError(f"part_to_world must be (T, {p}, 4, 4), got {self.part_to_world.shape}")
        if self.world_to_camera.shape != (t, 4, 4):
            raise ValueError(f"world_to_camera must be ({t}, 4, 4), got {self.world_to_camera.shape}")
        if self.focal_px.shape != (t, 2):
            raise ValueError(f"focal_px must be ({t}, 2), got {self.focal_px.shape}")
        if len(self.atlases) != p:
            raise ValueError(f"need one atlas per part ({p}), got {len(self.atlases)}")
        if self.mirror and len(self.mirror) != p:
            raise ValueError(f"mirror must name a counterpart for each of the {p} parts")

    @property
    def frame_count(self) -> int:
        return int(self.part_to_world.shape[0])


@dataclass(frozen=True)
class TextureResult:
    """Recovered textures and how well they are supported.

    Attributes:
        textures: part name → uint8 sRGB (S, S, 3) image (row 0 = top = v 1).
        observed_fraction: part name → fraction of the part's texels that some frame saw.
        frames_used: part name → number of frames that gave the part at least one sample.
        source: part name → 'video', 'mirrored from <part>' or 'walker mean colour'.
        samples_per_frame: (T,) number of texel samples each frame gave (all parts).
        notes: what the stage found, for the log.
    """

    textures: dict[str, np.ndarray]
    observed_fraction: dict[str, float]
    frames_used: dict[str, int]
    source: dict[str, str]
    samples_per_frame: np.ndarray
    notes: tuple[str, ...] = field(default=())


def _project(points_world: np.ndarray, w2c: np.ndarray, focal: np.ndarray, principal: tuple[float, float]):
    """(N, 3) world → (pixels (N, 2), depth (N,) metres in front of the camera)."""
    pc = points_world @ w2c[:3, :3].T + w2c[:3, 3]
    depth = -pc[:, 2]
    safe = np.where(depth > 1e-9, depth, 1e-9)
    x = principal[0] + focal[0] * pc[:, 0] / safe
    y = principal[1] - focal[1] * pc[:, 1] / safe
    return np.stack([x, y], axis=1), depth


class _Accumulator:
    """Weighted colour sums per texel of every part, in linear light."""

    def __init__(self, atlases: tuple[PartAtlas, ...]):
        self.weight = [np.zeros(len(a.texel)) for a in atlases]
        self.colour = [np.zeros((len(a.texel), 3)) for a in atlases]
        self.frames = [0] * len(atlases)


def _frame_samples(
    inputs: TextureInputs, k: int, cfg: TextureConfig, cos_min: float
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per part: (indices into the atlas, processing-pixel positions (n, 2), view cosines (n,))
    of the texels frame k shows: in view, facing the camera and not hidden by a nearer part."""
    w, h = inputs.image_size
    w2c = inputs.world_to_camera[k]
    cam_centre = np.linalg.inv(w2c)[:3, 3]
    focal = inputs.focal_px[k]
    front: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    for p, atlas in enumerate(inputs.atlases):
        m = inputs.part_to_world[k, p]
        pts = atlas.points @ m[:3, :3].T + m[:3, 3]
        nrm = atlas.normals @ m[:3, :3].T
        view = cam_centre - pts
        cos = np.einsum("na,na->n", nrm, view) / np.maximum(np.linalg.norm(view, axis=1), 1e-12)
        facing = np.flatnonzero(cos > 0.0)
        xy, depth = _project(pts[facing], w2c, focal, inputs.principal_px)
        inside = (depth > 0) & (xy[:, 0] >= 0) & (xy[:, 0] < w) & (xy[:, 1] >= 0) & (xy[:, 1] < h)
        facing, xy, depth = facing[inside], xy[inside], depth[inside]
        front.append((facing, xy, depth, cos[facing]))
    # Occlusion by OTHER parts only (a convex part's front-facing texels never hide each other,
    # and comparing a part with itself would make an obliquely seen part hide its own far
    # texels): one z-buffer per part over the walker's box, nearest and second-nearest part per
    # pixel, and each texel tested against the nearest part that is not its own.
    boxes = [xy for _, xy, _, _ in front if len(xy)]
    if not boxes:
        return [(f[0], f[1], f[3]) for f in front]
    allxy = np.concatenate(boxes)
    x0, y0 = (int(v) for v in np.floor(allxy.min(axis=0)))
    x1, y1 = (int(v) + 1 for v in np.floor(allxy.max(axis=0)))
    bw, bh = x1 - x0, y1 - y0
    zbuf = np.full((len(front), bh * bw), np.inf, dtype=np.float32)
    kernel = np.ones((3, 3), np.uint8)
    pixels = []
    for p, (_, xy, depth, _) in enumerate(front):
        pix = (xy[:, 1].astype(np.int64) - y0) * bw + (xy[:, 0].astype(np.int64) - x0)
        pixels.append(pix)
        if len(depth):
            np.minimum.at(zbuf[p], pix, depth.astype(np.float32))
            zbuf[p] = cv2.erode(zbuf[p].reshape(bh, bw), kernel, borderType=cv2.BORDER_REPLICATE).ravel()
    nearest_part = np.argmin(zbuf, axis=0)
    two = np.partition(zbuf, 1, axis=0) if len(front) > 1 else np.concatenate([zbuf, zbuf])
    out = []
    for p, ((facing, xy, depth, cos), pix) in enumerate(zip(front, pixels)):
        occluder = np.where(nearest_part[pix] == p, two[1, pix], two[0, pix])
        keep = (depth <= occluder + cfg.occlusion_tolerance_m) & (cos >= cos_min)
        out.append((facing[keep], xy[keep], cos[keep]))
    return out


def _bilinear(image: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Sample a float32 (H, W, 3) image at (n, 2) pixel positions (origin at the top-left
    corner of the top-left pixel, so pixel centres are at integers + ½)."""
    if len(xy) == 0:
        return np.zeros((0, 3), np.float32)
    mx = (xy[:, 0] - 0.5).astype(np.float32)[None, :]
    my = (xy[:, 1] - 0.5).astype(np.float32)[None, :]
    return cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]


def _fill_unseen(colour: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(S, S, 3) texture with the unseen texels set to their nearest seen texel's value."""
    if seen.all() or not seen.any():
        return colour
    _, (rows, cols) = ndimage.distance_transform_edt(~seen, return_indices=True)
    return colour[rows, cols]


def recover_textures(
    frames: Iterable[np.ndarray],
    masks: Iterable[np.ndarray] | None,
    inputs: TextureInputs,
    cfg: TextureConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> TextureResult:
    """Recover every part's texture from the shot.

    Args:
        frames: T uint8 sRGB (H, W, 3) frames at the processing size, in order.
        masks: T bool (H, W) walker masks (None: sample wherever the model is; a wrong pose then
            paints the background onto the walker).
        inputs: the tracked walker and camera (TextureInputs).
        cfg: the stage's settings (None: the defaults).
        progress: called as progress(done, total) after each frame.
    """
    cfg = cfg or TextureConfig()
    n = inputs.frame_count
    w, h = inputs.image_size
    cos_min = float(np.cos(np.radians(cfg.max_view_angle_deg)))
    acc = _Accumulator(inputs.atlases)
    samples = np.zeros(n, dtype=np.int64)
    erode = np.ones((2 * cfg.mask_erosion_px + 1,) * 2, np.uint8) if cfg.mask_erosion_px else None
    mask_iter: Iterator[np.ndarray] | None = iter(masks) if masks is not None else None
    walker_sum = np.zeros(3)
    walker_weight = 0.0
    k = -1
    for k, frame in enumerate(frames):
        if k >= n:
            raise ValueError(f"more frames than the {n} the stage describes")
        if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame {k}: expected uint8 ({h}, {w}, 3), got {frame.dtype} {frame.shape}")
        mask = None
        if mask_iter is not None:
            mask = next(mask_iter, None)
            if mask is None:
                raise ValueError(f"the walker masks end at frame {k}, before the {n} frames")
            if mask.shape != (h, w):
                raise ValueError(f"mask {k}: expected ({h}, {w}), got {mask.shape}")
            if erode is not None:
                mask = cv2.erode(mask.astype(np.uint8), erode).astype(bool)
            if not mask.any():  # walker absent or hidden: nothing to take from this frame
                if progress:
                    progress(k + 1, n)
                continue
        linear = srgb8_to_linear(frame)
        boost = cfg.anchor_weight if k in inputs.anchor_frames else 1.0
        for p, (idx, xy, cos) in enumerate(_frame_samples(inputs, k, cfg, cos_min)):
            if mask is not None and len(idx):
                inside = mask[xy[:, 1].astype(np.int64), xy[:, 0].astype(np.int64)]
                idx, xy, cos = idx[inside], xy[inside], cos[inside]
            if not len(idx):
                continue
            rgb = _bilinear(linear, xy).astype(np.float64)
            wgt = boost * cos**cfg.view_weight_power
            np.add.at(acc.weight[p], idx, wgt)
            np.add.at(acc.colour[p], idx, wgt[:, None] * rgb)
            acc.frames[p] += 1
            samples[k] += len(idx)
            walker_sum += (wgt[:, None] * rgb).sum(axis=0)
            walker_weight += float(wgt.sum())
        if progress:
            progress(k + 1, n)
    if k + 1 != n:
        raise ValueError(f"got {k + 1} frames, the stage describes {n}")
    return _finish(inputs, cfg, acc, samples, walker_sum / walker_weight if walker_weight > 0 else None)


def _finish(inputs: TextureInputs, cfg: TextureConfig, acc: _Accumulator, samples: np.ndarray,
            walker_mean: np.ndarray | None) -> TextureResult:
    size = cfg.size
    linear: dict[int, np.ndarray] = {}
    observed: dict[str, float] = {}
    source: dict[str, str] = {}
    notes: list[str] = []
    for p, (name, atlas) in enumerate(zip(inputs.part_names, inputs.atlases)):
        seen_texels = acc.weight[p] > 0
        observed[name] = float(seen_texels.sum()) / (size * size)
        if observed[name] < max(cfg.min_observed_fraction, 1e-12):
            continue
        colour = np.zeros((size * size, 3))
        seen = np.zeros(size * size, dtype=bool)
        colour[atlas.texel[seen_texels]] = acc.colour[p][seen_texels] / acc.weight[p][seen_texels, None]
        seen[atlas.texel[seen_texels]] = True
        linear[p] = _fill_unseen(colour.reshape(size, size, 3), seen.reshape(size, size))
        source[name] = "video"
    fallback = walker_mean if walker_mean is not None else np.full(3, 0.18)
    for p, name in enumerate(inputs.part_names):
        if p in linear:
            continue
        twin = inputs.mirror[p] if inputs.mirror else p
        if twin != p and twin in linear and source[inputs.part_names[twin]] == "video":
            linear[p] = linear[twin]
            source[name] = f"mirrored from {inputs.part_names[twin]}"
        else:
            linear[p] = np.broadcast_to(fallback, (size, size, 3)).copy()
            source[name] = "walker mean colour"
        seen_how = "no frame shows" if observed[name] == 0 else f"frames show {observed[name]:.1%} of"
        notes.append(f"texture: {seen_how} {name}; its texture is {source[name]}")
    textures = {name: linear_to_srgb8(linear[p]) for p, name in enumerate(inputs.part_names)}
    return TextureResult(
        textures=textures,
        observed_fraction=observed,
        frames_used=dict(zip(inputs.part_names, acc.frames)),
        source=source,
        samples_per_frame=samples,
        notes=tuple(notes),
    )
