"""The preprocess stage's passes over the shot, in order (paper §IV): a pure orchestration of the
cores, with frames and masks coming in and going out through callables (no files, no USD).

Passes (each streams the frames once; memory is bounded by the cores' own budgets, never by
the number of frames):

1. registration: frame k → frame 0 homographies (`registration.register_frames`), replaced by
   the homographies of the physical camera fitted to them wherever it explains them
   (`model_motion`);
2. first mosaic: the robust temporal statistic of the registered frames, no masks yet (the
   per-pixel median already rejects a walker that covers a pixel less than half the time);
3. movers: each frame against the first mosaic warped into it, plus the registered previous
   frame (`movers.mover_mask_and_blobs`); the masks stream out (`masks/movers.mkv`) and their blobs into
   the mover tracker, which then chooses THE walker by walking-like motion; the frames the
   final mosaic samples are kept with their masks (`mosaic.MosaicBuilder`);
4. walker: the walker's mask of every frame (the mover regions of its track), streamed out
   (`masks/walker.mkv`), and the head-and-torso similarity pursuit;
5. final mosaic: the statistic again over the samples pass 3 kept, every mover masked out
   (overlapped with pass 4; it reads no frames of its own);
6. the camera: a physical camera fitted to the homographies (`camera_fit.fit_camera`), the
   walker placed in 3-D (`placement.place_walker`), and the background plane put
   `background_behind_walker_m` behind the walking plane (the fit is repeated once at that
   depth: depth only scales camera translations).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import AbstractContextManager
from dataclasses import dataclass, field

import numpy as np

from stages.preprocess.camera_fit import CameraFit, background_plane_corners, fit_camera
from stages.preprocess.config import PreprocessConfig
from stages.preprocess.mosaic import MosaicBuilder, build_mosaic, mosaic_in_frame
from stages.preprocess.movers import (
    background_spread,
    mover_mask_and_blobs,
    previous_in_frame,
)
from stages.preprocess.placement import Placement, place_walker
from stages.preprocess.pursuit import HeadTorsoPursuit
from stages.preprocess.registration import poor_frames, register_frames
from stages.preprocess.silhouette import solid_silhouette
from stages.preprocess.types import CameraMotion, Mosaic, Pursuit, WalkerTrack
from stages.preprocess.walker_select import (
    MoverTracker,
    mark_partial_views,
    mark_shrunken_views,
    walker_mask,
)

Progress = Callable[[int, int], None]
_WORKERS = 2
PROVISIONAL_DEPTH_M = 10.0
"""Background depth of the first camera fit: its homographies (all the passes use) do not depend
on it; only camera translations scale with it, which the placement then fixes."""


class NoWalkerError(ValueError):
    """No mover in the shot moves like a walker (or too few frames show it whole)."""


@dataclass(frozen=True)
class PreprocessResult:
    """Everything the preprocess passes measured, on the processing raster.

    Attributes:
        motion: background homographies (frame k → frame 0) and their per-frame quality.
        mosaic: the final background mosaic (movers excluded).
        track: the chosen walker per frame (present, fully visible, box).
        pursuit: head-and-torso similarity per frame.
        fit: the physical camera fitted to `motion`, in the reference camera's frame.
        placement: the walker's walking plane, root track and the reference → world transform.
        plane_depth_m: depth of the background plane in front of the reference camera.
        background_corners_world: (4, 3) world corners of the mosaic image on that plane.
        poor: (T,) frames whose registration is not to be trusted.
        seconds: wall time of each pass (run.json), by pass name.
    """

    motion: CameraMotion
    mosaic: Mosaic
    track: WalkerTrack
    pursuit: Pursuit
    fit: CameraFit
    placement: Placement
    plane_depth_m: float
    background_corners_world: np.ndarray
    poor: np.ndarray
    seconds: dict = field(default_factory=dict)


def detect_movers(
    frames: Iterable[np.ndarray],
    motion: CameraMotion,
    mosaic: Mosaic,
    fps: float,
    cfg: PreprocessConfig,
    write_mask: Callable[[np.ndarray], None],
    progress: Progress | None = None,
    final_mosaic: MosaicBuilder | None = None,
) -> tuple[WalkerTrack, list[list]]:
    """Pass 3: every frame's mover mask (handed to `write_mask`), and the walker chosen among
    them; also every frame's blobs (`movers.blobs` of its mask: a few small records a frame), which pass 4
    needs again for the same masks. Every frame is offered with its mask to `final_mosaic`
    (the mosaic with the movers left out), so that it needs no pass of its own."""
    tracker = MoverTracker(fps, cfg.walker)
    found_blobs: list[list] = []
    n = motion.frame_count

    # The background of the last homography seen, with its spread once a second frame shares
    # it: a static camera's background (and its morphological spread, a third of the mask's
    # cost) is the same in every frame.
    last: list = [None]
    lock = threading.Lock()

    def background(k: int, shape: tuple[int, int]):
        key = motion.to_reference[k].tobytes()
        with lock:
            hit = last[0]
        if hit is not None and hit[0] == key:
            if hit[3] is None:
                hit = (*hit[:3], background_spread(hit[1], cfg.movers))
                with lock:
                    last[0] = hit
            return hit[1:]
        bg, valid = mosaic_in_frame(mosaic, motion, k, shape)
        with lock:
            last[0] = (key, bg, valid, None)
        return bg, valid, None

    def mask_of(k: int, frame: np.ndarray, previous: np.ndarray | None):
        bg, valid, spread = background(k, frame.shape[:2])
        prev = pvalid = None
        if previous is not None:
            prev, pvalid = previous_in_frame(previous, np.linalg.inv(motion.to_reference[k]) @ motion.to_reference[k - 1])
        return mover_mask_and_blobs(frame, bg, k, valid, prev, cfg.movers, previous_valid=pvalid, spread=spread)

    # The masks are independent per frame (OpenCV and numpy release the GIL): two workers
    # compute them ahead of the tracker, which takes them in order. At most `ahead` frames are
    # in flight, so memory stays flat in the number of frames.
    ahead = 2 * _WORKERS
    pending: deque = deque()
    previous = None

    def take_one() -> None:
        k, frame, future = pending.popleft()
        mask, found = future.result()
        write_mask(mask)
        if final_mosaic is not None:
            final_mosaic.offer(frame, mask)
        found_blobs.append(found)
        tracker.update(k, found, motion.to_reference[k])
        if progress is not None:
            progress(k + 1, n)

    with ThreadPoolExecutor(_WORKERS) as pool:
        for k, frame in enumerate(frames):
            pending.append((k, frame, pool.submit(mask_of, k, frame, previous)))
            previous = frame
            if len(pending) >= ahead:
                take_one()
        while pending:
            take_one()
    return mark_partial_views(tracker.select(n), fps), found_blobs


def pursue_walker(
    frames: Iterable[np.ndarray],
    mover_masks: Iterable[np.ndarray],
    track: WalkerTrack,
    mover_blobs: list[list],
    cfg: PreprocessConfig,
    write_mask: Callable[[np.ndarray], None],
    progress: Progress | None = None,
) -> tuple[Pursuit, np.ndarray]:
    """Pass 4: the walker's own mask of every frame (to `write_mask`), the head+torso pursuit,
    and the (T,) mask areas in pixels. `mover_blobs[k]`: the blobs of mover mask k (pass 3's)."""
    pursuit = HeadTorsoPursuit(track, cfg.pursuit)
    n = len(track.present)
    areas = np.zeros(n, np.int64)
    masks = iter(mover_masks)

    def mask_of(k: int) -> np.ndarray:
        # The mover mask is read (decoded) here too, not by the pursuit's thread: a fifth of
        # the pass's time there. One worker takes the jobs in order, so it reads them in order.
        movers = next(masks, None)
        if movers is None:
            raise ValueError(f"pursue_walker: {k} mover masks for {n} frames")
        if not track.present[k]:
            return np.zeros_like(movers)
        return solid_silhouette(walker_mask(movers, mover_blobs[k], track, k),
                                cfg.walker.solid_close_frac, cfg.walker.solid_hole_frac)

    # The pursuit is sequential; the walker's masks are not: a worker computes them a few
    # frames ahead (OpenCV and the mask decoder release the GIL), and the pursuit takes them in
    # order.
    ahead = 4
    pending: deque = deque()

    def take_one() -> None:
        k, frame, future = pending.popleft()
        mine = future.result()
        areas[k] = np.count_nonzero(mine)
        write_mask(mine)
        pursuit.update(k, frame, mine)
        if progress is not None:
            progress(k + 1, n)

    try:
        with ThreadPoolExecutor(1) as pool:
            for k, frame in enumerate(frames):
                pending.append((k, frame, pool.submit(mask_of, k)))
                if len(pending) >= ahead:
                    take_one()
            while pending:
                take_one()
        if next(masks, None) is not None:
            raise ValueError(f"pursue_walker: more mover masks than the {n} frames")
    finally:
        close = getattr(masks, "close", None)
        if close is not None:
            close()  # the mask reader's file, also when the pass stops early
    return pursuit.result(), areas


def _torso_pixels(track: WalkerTrack, pursuit: Pursuit, torso_centre: float) -> np.ndarray:
    """(T, 2) torso centre per frame: the pursuit's where it held, else the box's point at
    `torso_centre` of its height from the top (the pursuit template's own reference point)."""
    torso = np.asarray(pursuit.translation, dtype=np.float64).copy()
    box = track.bbox
    fallback = np.stack([0.5 * (box[:, 0] + box[:, 2]), box[:, 1] + torso_centre * (box[:, 3] - box[:, 1])], axis=1)
    bad = ~np.isfinite(torso).all(axis=1) & track.present
    torso[bad] = fallback[bad]
    torso[~track.present] = np.nan
    return torso


def place(
    motion: CameraMotion,
    provisional: CameraFit,
    mosaic: Mosaic,
    track: WalkerTrack,
    pursuit: Pursuit,
    size: tuple[int, int],
    height_m: float,
    cfg: PreprocessConfig,
) -> tuple[CameraFit, Placement, float, np.ndarray]:
    """Pass 6: camera fit, walker placement, background plane (see the module docstring).
    `provisional` is `motion`'s camera fitted at `PROVISIONAL_DEPTH_M`."""
    width, height = size
    if track.fully_visible.sum() < 2:
        raise NoWalkerError("the walker is fully in view in fewer than 2 frames: cannot place it in 3-D")
    torso = _torso_pixels(track, pursuit, cfg.pursuit.torso_centre)
    depth = PROVISIONAL_DEPTH_M
    fit = placement = None
    for _ in range(2):
        fit = provisional if depth == PROVISIONAL_DEPTH_M else fit_camera(motion, width, height, depth, cfg.camera_fit)
        placement = place_walker(fit.track, track.bbox, track.present, track.fully_visible, torso,
                                 track.direction, height_m, cfg.placement)
        new_depth = placement.depth_m + cfg.background_behind_walker_m
        if abs(new_depth - depth) < 1e-6 * depth:
            break
        depth = new_depth
    if fit.plane_depth_m != depth:
        fit = fit_camera(motion, width, height, depth, cfg.camera_fit)
    corners_ref = background_plane_corners(fit.track, mosaic, depth)
    to_world = placement.reference_to_world
    corners_world = corners_ref @ to_world[:3, :3].T + to_world[:3, 3]
    return fit, placement, depth, corners_world


@dataclass(frozen=True)
class MaskChannels:
    """Where the mover and walker masks go and come back from (the stage's mask videos)."""

    movers_writer: Callable[[], AbstractContextManager]
    """() → context manager with `.write(mask)`: the mover masks, frame by frame."""
    movers_reader: Callable[[], Iterator[np.ndarray]]
    """() → the mover masks written, in order."""
    walker_writer: Callable[[], AbstractContextManager]
    """() → context manager with `.write(mask)`: the walker masks."""


def preprocess(
    frames: Callable[[], Iterator[np.ndarray]],
    frame_count: int,
    size: tuple[int, int],
    fps: float,
    height_m: float,
    cfg: PreprocessConfig,
    masks: MaskChannels,
    progress: Callable[[str], Progress] | None = None,
) -> PreprocessResult:
    """All passes (module docstring). `frames()` yields the processing-raster uint8 frames anew
    on every call; `progress(label)` gives a callback per pass. Raises NoWalkerError."""
    bar = progress or (lambda label: None)
    seconds: dict[str, float] = {}
    clock = time.monotonic()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.monotonic()
        seconds[name] = round(now - clock, 3)
        clock = now

    measured = register_frames(frames(), cfg.registration, bar("registration"), frame_count)
    provisional = fit_camera(measured, size[0], size[1], PROVISIONAL_DEPTH_M, cfg.camera_fit)
    motion = model_motion(measured, provisional, cfg)
    lap("registration")
    first = build_mosaic(frames(), motion, cfg.mosaic, None, bar("mosaic"), frame_size=size)
    lap("mosaic")
    # The final mosaic leaves the movers out: pass 3 hands it the frames with their masks.
    overlap = cfg.exclude_movers_from_mosaic
    final = MosaicBuilder(motion, size, cfg.mosaic) if overlap else None
    with masks.movers_writer() as out:
        track, mover_blobs = detect_movers(frames(), motion, first, fps, cfg, out.write, bar("movers"), final)
    lap("movers")
    if not track.present.any():
        raise NoWalkerError("; ".join(track.notes) or "no walker found")

    def walker_pass() -> tuple[Pursuit, np.ndarray]:
        with masks.walker_writer() as out:
            return pursue_walker(frames(), masks.movers_reader(), track, mover_blobs, cfg, out.write,
                                 bar("pursuit and final mosaic" if overlap else "pursuit"))

    # The pursuit and the final mosaic's statistic need nothing of each other: overlap them.
    with ThreadPoolExecutor(1) as pool:
        pursuit_job = pool.submit(walker_pass)
        # One thread: the pursuit (the longer of the two) has the other core.
        mosaic = final.finish(workers=1) if final is not None else first
        pursuit, areas = pursuit_job.result()
    lap("pursuit and final mosaic")
    track = mark_shrunken_views(track, areas, fps)
    fit, placement, depth, corners = place(measured, provisional, mosaic, track, pursuit, size, height_m, cfg)
    lap("camera and placement")
    return PreprocessResult(measured, mosaic, track, pursuit, fit, placement, depth, corners,
                            poor_frames(measured, cfg.registration), seconds)


def model_motion(measured: CameraMotion, fit: CameraFit, cfg: PreprocessConfig) -> CameraMotion:
    """The registration replaced by the fitted camera's homographies where the camera explains
    it (corner residual within `camera_fit.tolerance_px`): the passes then see exactly the
    background the written stage renders, smoothed by the camera model, and a static shot is
    exactly static (its warps become window copies)."""
    if fit.model == "static":
        model = np.tile(np.eye(3), (measured.frame_count, 1, 1))
    else:
        model = fit.homographies()
    use = (fit.residual_px <= cfg.camera_fit.tolerance_px)[:, None, None]
    to_ref = np.where(use, model, measured.to_reference)
    to_ref[0] = np.eye(3)
    return CameraMotion(to_ref, measured.residual_px, measured.inlier_fraction, measured.refined)
