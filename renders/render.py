"""Render a stage's frames with Mitsuba: load the scene once, then update it per frame.

`render_frames` opens the stage, checks the request (frames inside the stage's range, a size
with the camera's aspect ratio), picks the Mitsuba variant (`renders.variants`), reads the
shot (`renders.shot_reader`) and loads the scene once (`renders.scene`). Per frame it changes
only what moves, through `mi.traverse` + `params.update()`: the sensor's `to_world`, `x_fov`
and principal-point offsets, and the vertex positions of every moving mesh (rigid parts move
by one matrix each, so this is a (V, 3) matrix product per part), then renders.

Determinism: the film uses a box reconstruction filter, so each sample lands in exactly the
pixel it was drawn in and image blocks do not overlap; a pixel's samples are then summed in a
fixed order by whichever thread renders that pixel, and the result is bit-identical between
runs and across thread counts (checked for scalar_rgb and llvm_ad_rgb with 1, 2, 3 and 8
threads at 3–16 spp, and kept by the tests). The jitter seen before (1 ULP between identical
multi-threaded renders) came from the default Gaussian filter, whose block borders overlap
and are added into the film in thread-completion order; with that filter the same renders
differed run to run. Seed = frame index, so frame k renders the same alone or in a range.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

from pipeline.errors import BadInputError, UsageError
from pipeline.limits import Limits
from pipeline.progress import ProgressFn, no_progress
from pipeline.usd import prims
from pipeline.usd.shot_info import read_resolution
from pipeline.usd.stage import frame_range, open_stage
from renders import variants
from renders.scene import (
    SAMPLERS,
    camera_params,
    emitter_data_key,
    linear_pixels,
    load_scene,
    mesh_layout,
    relit_pixels,
    scene_dict,
    shape_key,
)
from renders.shot_reader import ShotData, read_shot

DEFAULT_SPP = 4
"""Samples per pixel: the look is unlit, so samples only antialias edges and texture detail."""

MAX_SPP = 4096
MAX_RENDER_PIXELS = Limits.max_render_pixels
MAX_RENDER_FRAMES = Limits.max_render_frames
"""Defaults of limits.max_render_pixels / max_render_frames (pipeline.limits)."""
ASPECT_TOLERANCE = 0.005
"""A requested size's aspect ratio may differ from the camera's (hAperture / vAperture) by 0.5 %."""


def _mitsuba_reason(exc: BaseException) -> str:
    """Mitsuba's message without its source-file prefixes ('[parser.cpp:1718] …')."""
    import re

    return " ".join(re.sub(r"\[[\w.]+:\d+\]\s*", "", str(exc)).split())[:300]


def stage_frames(stage: Usd.Stage) -> range:
    """All frames of a stage: startTimeCode … endTimeCode (time code k = frame k)."""
    first, last = frame_range(stage)
    return range(first, last + 1)


def camera_aspect(stage: Usd.Stage) -> float:
    """hAperture / vAperture of /Shot/Camera (BadInputError if there is no usable camera)."""
    prim = stage.GetPrimAtPath(prims.CAMERA)
    where = stage.GetRootLayer().realPath or stage.GetRootLayer().identifier
    if not prim or not prim.IsA(UsdGeom.Camera):
        raise BadInputError(f"{where}: no Camera at {prims.CAMERA}; the stage cannot be rendered")
    cam = UsdGeom.Camera(prim)
    h = cam.GetHorizontalApertureAttr().Get()
    v = cam.GetVerticalApertureAttr().Get()
    numbers = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (h, v))
    if not numbers or not (np.isfinite([h, v]).all() and h > 0 and v > 0):
        raise BadInputError(f"{where}: {prims.CAMERA} has no positive horizontal/vertical aperture")
    return float(h) / float(v)


def resolve_size(stage: Usd.Stage, size: tuple[int, int] | None,
                 max_pixels: int = MAX_RENDER_PIXELS) -> tuple[int, int]:
    """The raster to render: `size`, else the shot's resolution; its aspect must be the camera's
    and it has at most `max_pixels` pixels (limits.max_render_pixels)."""
    where = stage.GetRootLayer().realPath or stage.GetRootLayer().identifier
    aspect = camera_aspect(stage)
    if size is None:
        found = read_resolution(stage)
        if found is None:
            raise BadInputError(f"{where} has no usable shot resolution (WalkcapShotAPI walkcap:shot:resolution, "
                                "two positive integers); fix the stage or give --size WxH")
        width, height = found
        if width * height > max_pixels:
            raise BadInputError(
                f"{where}: the shot resolution {width}x{height} is more than {max_pixels} pixels "
                "(limits.max_render_pixels); the stage is damaged or forged (give --size WxH to render it smaller)"
            )
        if abs((width / height) / aspect - 1.0) > ASPECT_TOLERANCE:
            raise BadInputError(
                f"{where}: the shot resolution {width}x{height} does not have the camera's aspect ratio "
                f"{aspect:.4f} (hAperture/vAperture); fix the stage or give --size WxH"
            )
        return width, height
    width, height = (int(size[0]), int(size[1]))
    if width < 1 or height < 1 or width * height > max_pixels:
        raise UsageError(
            f"size {width}x{height} is out of range; give a size of at least 1x1 and at most {max_pixels} pixels "
            "(limits.max_render_pixels)"
        )
    if abs((width / height) / aspect - 1.0) > ASPECT_TOLERANCE:
        suggestion = f"{width}x{max(1, round(width / aspect))}"
        raise UsageError(
            f"size {width}x{height} (aspect {width / height:.4f}) does not match the camera's aspect ratio "
            f"{aspect:.4f} within {ASPECT_TOLERANCE:.1%}; try {suggestion}"
        )
    return width, height


def resolve_frames(stage: Usd.Stage, frames: range | None, max_frames: int = MAX_RENDER_FRAMES) -> range:
    """`frames` checked against the stage's range (None: all of them, at most `max_frames`)."""
    available = stage_frames(stage)
    where = stage.GetRootLayer().realPath or stage.GetRootLayer().identifier
    if len(available) == 0:
        raise BadInputError(f"{where}: the stage has no frames (startTimeCode {available.start}, endTimeCode "
                            f"{available.stop - 1}); fix its frame range")
    if frames is None:
        if len(available) > max_frames:
            raise BadInputError(
                f"{where}: the stage claims {len(available)} frames, more than {max_frames} "
                "(limits.max_render_frames); the stage is damaged or forged (give --frames A:B to render part of it)"
            )
        return available
    if frames.step != 1:
        raise UsageError(f"frames must be consecutive (step 1), got step {frames.step}")
    if len(frames) == 0:
        raise UsageError(f"frame range {frames.start}:{frames.stop} is empty")
    if frames.start < available.start or frames.stop > available.stop:
        raise UsageError(
            f"frames {frames.start}:{frames.stop} are outside the stage's frames "
            f"{available.start}:{available.stop} (time codes {available.start}..{available.stop - 1})"
        )
    return frames


class FrameRender:
    """An iterator of `(frame index, linear float32 (H, W, 3))` (made by `render_frames`).

    Attributes (known before the first frame renders):
        variant: the Mitsuba variant in use.
        width, height: the raster.
        frames: the time codes rendered, in order.
        spp: samples per pixel.
        threads: the Dr.Jit thread count (None: Dr.Jit's default, every core).
        setup_seconds: time to open the stage, read it and load the scene.
        render_seconds: time spent rendering the frames yielded so far.
        shot: the data the scene was built from.
    """

    def __init__(
        self,
        stage_path: str | os.PathLike,
        frames: range | None = None,
        size: tuple[int, int] | None = None,
        spp: int = DEFAULT_SPP,
        variant: str = "auto",
        threads: int | None = None,
        progress: ProgressFn | None = None,
        report: dict | None = None,
        limits: Limits | None = None,
        sampler: str = "independent",
    ):
        start = time.perf_counter()
        limits = limits or Limits()
        if not isinstance(spp, int) or not 1 <= spp <= MAX_SPP:
            raise UsageError(f"spp must be an integer in 1..{MAX_SPP}, got {spp}")
        if sampler not in SAMPLERS:
            raise UsageError(f"unknown sampler {sampler!r}; valid: {', '.join(SAMPLERS)}")
        self.sampler = sampler
        if threads is not None and (not isinstance(threads, int) or threads < 1):
            raise UsageError(f"threads must be a positive integer, got {threads}")
        stage = open_stage(Path(stage_path))
        self.frames = resolve_frames(stage, frames, limits.max_render_frames)
        self.width, self.height = resolve_size(stage, size, limits.max_render_pixels)
        self.spp = spp
        self.threads = threads
        self.variant = variants.choose_variant(variant)
        self.shot: ShotData = read_shot(stage, self.frames, self.width, self.height,
                                        max_texture_pixels=limits.max_image_pixels)
        self._progress = progress or no_progress
        self._mi = variants.activate(self.variant)
        self._apply_threads()
        try:
            self._scene = load_scene(scene_dict(self.shot, 0, sampler))
        except RuntimeError as exc:  # Mitsuba's own checks of what the stage held (its plugins' messages)
            raise BadInputError(f"{stage_path}: Mitsuba cannot build a scene from the stage ({_mitsuba_reason(exc)})") \
                from None
        self._params = self._mi.traverse(self._scene)
        self._layouts = [mesh_layout(s) if s.animated else None for s in self.shot.surfaces]
        # Surfaces whose texture's scale or bias changes over the frames (the light on the
        # walker): their linear texture values, relit per frame.
        self._relit = {i: linear_pixels(s.texture) for i, s in enumerate(self.shot.surfaces)
                       if s.colour_scale_bias is not None
                       and not all(np.all(a == a[:1]) for a in s.colour_scale_bias)}
        self.setup_seconds = time.perf_counter() - start
        self.render_seconds = 0.0
        self._iter = self._generate()
        if report is not None:
            report.update(self.settings())

    def settings(self) -> dict:
        """What was rendered and how, as JSON-ready values that do not change between runs
        (no timings: callers write this into files that must be byte-identical)."""
        return {
            "renderer": f"mitsuba {self._mi.__version__}",
            "variant": self.variant,
            "width": self.width,
            "height": self.height,
            "spp": self.spp,
            "sampler": self.sampler,
            "frames": [self.frames.start, self.frames.stop],
            "seed": "frame index",
            "integrator": "direct, emitter samples 0 (unlit: emitted texture only)",
        }

    def _apply_threads(self) -> None:
        if self.threads is not None:
            import drjit as dr

            if dr.thread_count() != self.threads:
                dr.set_thread_count(self.threads)

    def _update(self, index: int) -> None:
        """Move the sensor and every moving mesh to frame number `index` of the range, and relight
        the textures whose scale changes."""
        p = self._params
        cam = camera_params(self.shot.camera, index)
        p["sensor.to_world"] = type(p["sensor.to_world"])(cam["to_world"].tolist())
        p["sensor.x_fov"] = cam["fov"]
        p["sensor.principal_point_offset_x"] = cam["principal_point_offset_x"]
        p["sensor.principal_point_offset_y"] = cam["principal_point_offset_y"]
        for i, (surface, layout) in enumerate(zip(self.shot.surfaces, self._layouts)):
            if layout is None:
                continue
            key = f"{shape_key(i)}.vertex_positions"
            p[key] = type(p[key])(layout.positions_at(surface, self.shot.camera, index).ravel())
        for i, linear in self._relit.items():
            key = emitter_data_key(i)
            p[key] = type(p[key])(relit_pixels(linear, self.shot.surfaces[i], index))
        try:
            p.update()
        except RuntimeError as exc:
            raise BadInputError(f"{self.shot.stage_path}: Mitsuba cannot render frame {self.frames[index]} of the "
                                f"stage ({_mitsuba_reason(exc)})") from None

    def _render(self, frame: int) -> np.ndarray:
        image = self._mi.render(self._scene, spp=self.spp, seed=frame % (1 << 32))
        return np.array(image, dtype=np.float32)[:, :, :3]

    def _generate(self) -> Iterator[tuple[int, np.ndarray]]:
        total = len(self.frames)
        for index, frame in enumerate(self.frames):
            start = time.perf_counter()
            # Mitsuba's variant and thread count are process-wide: re-assert ours per frame.
            self._mi = variants.activate(self.variant)
            self._apply_threads()
            self._update(index)
            image = self._render(frame)
            self.render_seconds += time.perf_counter() - start
            self._progress(index + 1, total)
            yield frame, image

    def __iter__(self) -> FrameRender:
        return self

    def __next__(self) -> tuple[int, np.ndarray]:
        return next(self._iter)

    def __len__(self) -> int:
        return len(self.frames)


def render_frames(
    stage_path: str | os.PathLike,
    frames: range | None = None,
    size: tuple[int, int] | None = None,
    spp: int = DEFAULT_SPP,
    variant: str = "auto",
    threads: int | None = None,
    progress: ProgressFn | None = None,
    report: dict | None = None,
    limits: Limits | None = None,
    sampler: str = "independent",
) -> FrameRender:
    """Render `stage_path` through /Shot/Camera, one frame at a time.

    Args:
        stage_path: the root layer of a walkcap stage.
        frames: consecutive time codes to render (None: the stage's whole range).
        size: (width, height) in pixels; None: the shot's resolution (WalkcapShotAPI). It must
            have the camera's aspect ratio (hAperture / vAperture) within 0.5 %.
        spp: samples per pixel (1 … 4096).
        variant: 'auto' (fastest working) or a Mitsuba variant name (`renders.variants.CHOICES`).
        threads: Dr.Jit worker threads (None: all cores). Output does not depend on it.
        progress: called as progress(done, total) after each frame.
        report: a dict to fill with `FrameRender.settings()` (variant, size, spp, frames…).
        limits: size caps (pipeline.limits.Limits: raster, frames, texture pixels); None: defaults.
        sampler: Mitsuba sampler, one of `renders.scene.SAMPLERS` (default: independent).

    Returns:
        An iterator of (frame index, linear Rec.709 RGB float32 (H, W, 3)) whose `.variant`
        says which Mitsuba variant renders. Everything is checked, and the scene loaded,
        before this returns: a bad request fails here, not at the first frame.

    Raises:
        UsageError: bad frames, size, spp, threads or variant.
        BadInputError: a missing or unreadable stage, or one that cannot be rendered.
    """
    return FrameRender(stage_path, frames, size, spp, variant, threads, progress, report, limits, sampler)
