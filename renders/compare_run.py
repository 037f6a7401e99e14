"""Render a stage and score it against its video, frame by frame: `compare_stage`.

    result = compare_stage("run/walker.usda", "clip.mp4")   # writes run/compare/…

Inputs and defaults:
- STAGE in a capture run directory (a `run.json` next to it): the compare size is the
  capture's processing size (`input.processing_size`), the detected walker and movers masks
  are `masks/walker.mkv` and `masks/movers.mkv`, the per-frame "walker fully visible" flags
  are `stages.preprocess.per_frame.walker_fully_visible` (else the stage's own, as below),
  stage time code k is video frame `input.frames[0] + k`, and the output goes to
  `<run dir>/compare/`. The video must be the one the capture was made from: its size and
  frame count must be run.json's.
- Any other stage (a synth's truth.usda, a remix): the compare size is the stage's shot
  resolution brought down to 640 px on the long side (`pipeline.frames.processing_size`), there
  is no detected mask (the walker box comes from the rendered silhouette alone, IoU is null),
  the fully-visible flags are the stage's `walkcap:walker:fullyVisible` samples when
  authored, time code k is video frame k, and the output goes to `<stage dir>/compare/`. The
  video must match the stage's shot resolution (or, without one, the camera's aspect ratio)
  and have exactly the stage's frames 0 … endTimeCode.
Anything that does not fit is a BadInputError (exit 3) raised before anything renders.

Per frame: the stage and the walker's silhouette render (on the JIT variants in one pass,
`renders.silhouette.render_with_silhouettes`; in scalar_rgb as two renders,
`renders.render.render_frames` and `renders.silhouette.render_silhouettes`), the video frame
is decoded (`pipeline.video`, streamed), linearised and resized to the compare size with area
averaging in linear light, the masks are read (streamed, resized the same way and thresholded at ½ if their size
differs), and `renders.compare.frame_metrics` scores it. Only per-frame numbers and the few
contact-sheet frames are kept: memory does not grow with the number of frames.

Outputs (each written atomically; compare.json last, so its presence means the set is whole):
- `compare_metrics.png`, `contact_sheet.png` (`renders.compare_figures`);
- `compare.json`, the dict `compare_stage` returns. Keys (schema `version` 1, stable):
    format              "walkcap-compare"
    version             1
    stage, video        absolute paths as given
    run_dir             the capture run directory, or null
    out_dir             where these files were written
    size                [width, height] compared at
    frames              [start, stop) stage time codes compared
    video_frame_offset  video frame of time code 0
    render              the renderer's settings (variant, spp, integrator, …)
    masks               {"walker": path|null, "movers": path|null}
    fully_visible_source "run.json" | "stage" | null
    settings            {"background_margin_px", "box_pad_px", "psnr_max_db", "diff_gain",
                         "psnr", "ssim", "delta_e"} (the conventions, in words where needed)
    per_frame           {"frame": [k…], "fully_visible": [bool…]|null, and one array per
                         metric: "psnr", "psnr_background", "psnr_walker_box" (dB), "ssim",
                         "ssim_background", "ssim_walker_box", "iou", "delta_e" (null where
                         undefined); "walker_box": [[x0, y0, x1, y1]|null…] (x1, y1 exclusive);
                         "rendered_px", "detected_px" (null without masks), "background_px",
                         "walker_px" pixel counts}
    summary             {"all": {metric: {"median", "p10", "p90", "min", "max", "mean",
                         "count"}}, "fully_visible": same over the fully visible frames | null}
    outputs             {"metrics_plot": "compare_metrics.png", "contact_sheet":
                         "contact_sheet.png", "contact_frames": [k…]}
    seconds             {"total", "render", "silhouette"} wall-clock ("silhouette": 0 when it came
                         from the stage render's pass)
  PSNR is capped at `PSNR_MAX_DB` (identical images would be +inf, which JSON cannot hold).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.errors import BadInputError, UsageError
from pipeline.progress import ProgressFn, no_progress

FORMAT = "walkcap-compare"
VERSION = 1
PSNR_MAX_DB = 100.0
"""PSNR written to compare.json is capped here (identical images: +inf)."""
DEFAULT_MAX_SIZE = 640
"""Compare size of a stage outside a run directory: its resolution, long side at most this."""
DEFAULT_SPP = 16
"""Samples per pixel of the stage render. Mitsuba's independent sampler leaves per-pixel noise
that counts as error against the video: on the synthetic panzoom shot (320x240, rendered at
16 spp) the truth stage scores 37.5 dB at 4 spp, 39.5 dB at 8 and 41.6 dB at 32, so at the
renderer's default of 4 the noise alone would sit near the 35 dB acceptance line.
A stratified sampler is closer to the converged image with fewer samples (real clip's capture,
640x360, frames 60/100/140, PSNR against a 256-sample render: independent 16 spp 46.2 dB,
multijitter 4 spp 48.5 dB, 8 spp 53.1 dB), but the synthetic resynthesis figures
(tests/test_resynthesis.py) came out lower with it (multijitter 4: 34.96 / 28.03 dB, 8:
35.03 / 28.13 dB, against 35.16 / 28.18 dB with independent 16; that video was rendered with
the independent sampler, seeded by frame like this render), so the default stays."""
DEFAULT_SAMPLER = "independent"
"""Mitsuba sampler of the stage render (`renders.scene.SAMPLERS`)."""
SILHOUETTE_SPP = 4
"""Samples per pixel of the silhouette render (at most the stage render's): a silhouette is
thresholded at half coverage, more samples only move its edge pixels."""
CONTACT_ROWS = 6
ASPECT_TOLERANCE = 0.005

METRICS = ("psnr", "psnr_background", "psnr_walker_box", "ssim", "ssim_background", "ssim_walker_box",
           "iou", "delta_e")
"""The per-frame scores summarised in compare.json."""


@dataclass(frozen=True)
class _Plan:
    """Everything `compare_stage` resolved before rendering."""

    stage: Path
    video: Path
    out_dir: Path
    run_dir: Path | None
    frames: range
    size: tuple[int, int]
    video_offset: int
    walker_masks: Path | None
    movers_masks: Path | None
    fully_visible: np.ndarray | None  # indexed by time code
    fully_visible_source: str | None


def _load_run_json(run_dir: Path) -> dict:
    path = run_dir / "run.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInputError(f"{path}: not a readable run record ({exc}); rerun walkcap capture") from None
    if not isinstance(data, dict) or not isinstance(data.get("input"), dict):
        raise BadInputError(f"{path}: no 'input' section; this is not a walkcap capture's run.json")
    return data


def _int_pair(value, what: str, where: Path) -> tuple[int, int]:
    try:
        a, b = (int(v) for v in value)
    except (TypeError, ValueError):
        raise BadInputError(f"{where}: {what} is not a pair of integers") from None
    return a, b


def _stage_fully_visible(stage, frames: range) -> np.ndarray | None:
    from pipeline.usd import prims

    walker = stage.GetPrimAtPath(prims.WALKER)
    attr = walker.GetAttribute("walkcap:walker:fullyVisible") if walker else None
    if not attr or attr.GetNumTimeSamples() == 0:
        return None
    return np.array([bool(attr.Get(k)) for k in range(frames.stop)], dtype=bool)


def _count_fits(have: int, exact: bool, want: int) -> bool:
    return have == want or (not exact and abs(have - want) <= 1)


def _plan(stage_path, video_path, out_dir, frames, size, masks_dir) -> _Plan:
    from pipeline.frames import processing_size
    from pipeline.usd.shot_info import read_resolution
    from pipeline.usd.stage import open_stage
    from pipeline.video import probe_video
    from renders.render import camera_aspect, stage_frames

    stage_path = Path(stage_path).absolute()
    video_path = Path(video_path).absolute()
    stage = open_stage(stage_path)
    available = stage_frames(stage)
    aspect = camera_aspect(stage)
    info = probe_video(video_path)
    if info.frame_count <= 0:
        raise BadInputError(f"{video_path}: the video declares no frame count or duration; re-mux it")

    run_dir = stage_path.parent if (stage_path.parent / "run.json").is_file() else None
    fully_visible, visible_source = None, None
    if run_dir is not None:
        record = _load_run_json(run_dir)
        inp = record["input"]
        where = run_dir / "run.json"
        w0, h0 = _int_pair([inp.get("width"), inp.get("height")], "input width/height", where)
        if (info.width, info.height) != (w0, h0):
            raise BadInputError(
                f"{video_path}: the video is {info.width}x{info.height}, the capture in {run_dir} was made from "
                f"a {w0}x{h0} video ({inp.get('file')}); give the video the capture was made from")
        declared = int(inp.get("declared_frames") or 0)
        if declared and not _count_fits(info.frame_count, info.frame_count_exact, declared):
            raise BadInputError(
                f"{video_path}: the video has {info.frame_count} frames, the capture in {run_dir} was made from "
                f"one with {declared} ({inp.get('file')}); give the video the capture was made from")
        first, stop = _int_pair(inp.get("frames", [0, available.stop]), "input frames", where)
        offset = first
        if stop - first != available.stop:
            raise BadInputError(
                f"{stage_path}: the stage has time codes 0..{available.stop - 1} but run.json says the capture "
                f"covered video frames {first}..{stop - 1}; the run directory is inconsistent, recapture")
        default_size = _int_pair(inp.get("processing_size", [w0, h0]), "input processing_size", where)
        per_frame = (record.get("stages", {}).get("preprocess", {}) or {}).get("per_frame", {}) or {}
        flags = per_frame.get("walker_fully_visible")
        if isinstance(flags, list) and len(flags) == available.stop:
            fully_visible, visible_source = np.array([bool(f) for f in flags]), "run.json"
        else:
            fully_visible = _stage_fully_visible(stage, available)
            visible_source = "stage" if fully_visible is not None else None
        if masks_dir is None and (run_dir / "masks").is_dir():
            masks_dir = run_dir / "masks"
        default_out = run_dir / "compare"
    else:
        resolution = read_resolution(stage)
        if resolution is not None and resolution != (info.width, info.height):
            raise BadInputError(
                f"{video_path}: the video is {info.width}x{info.height}, the stage {stage_path.name} describes a "
                f"{resolution[0]}x{resolution[1]} shot; give the video the stage was made from")
        if abs((info.width / info.height) / aspect - 1.0) > ASPECT_TOLERANCE:
            raise BadInputError(
                f"{video_path}: the video's aspect ratio {info.width / info.height:.4f} is not the stage camera's "
                f"{aspect:.4f}; give the video the stage was made from")
        if available.start != 0 or not _count_fits(info.frame_count, info.frame_count_exact, available.stop):
            raise BadInputError(
                f"{video_path}: the video has {info.frame_count} frames, the stage has time codes "
                f"{available.start}..{available.stop - 1} (frame k of the video is time code k); give the video "
                "the stage was made from")
        offset = 0
        w0, h0 = resolution or (info.width, info.height)
        default_size = processing_size(w0, h0, DEFAULT_MAX_SIZE)
        fully_visible = _stage_fully_visible(stage, available)
        visible_source = "stage" if fully_visible is not None else None
        default_out = stage_path.parent / "compare"

    walker_masks = movers_masks = None
    if masks_dir is not None:
        masks_dir = Path(masks_dir).absolute()
        walker_masks = masks_dir / "walker.mkv"
        if not walker_masks.is_file():
            raise BadInputError(f"{masks_dir}: no walker.mkv; give the masks directory of a capture (RUN/masks)")
        movers_masks = masks_dir / "movers.mkv" if (masks_dir / "movers.mkv").is_file() else None
        for path in (walker_masks, movers_masks):
            if path is None:
                continue
            minfo = probe_video(path)
            if minfo.frame_count and not _count_fits(minfo.frame_count, minfo.frame_count_exact, available.stop):
                raise BadInputError(
                    f"{path}: {minfo.frame_count} masks for a stage of {available.stop} frames; give the masks "
                    "of the capture this stage came from")

    out = Path(out_dir).absolute() if out_dir is not None else default_out
    if out.exists() and not out.is_dir():
        raise UsageError(f"-o {out}: an existing file; give a directory for the compare outputs")
    return _Plan(
        stage=stage_path, video=video_path, out_dir=out, run_dir=run_dir,
        frames=available if frames is None else frames,
        size=tuple(size) if size is not None else tuple(default_size),
        video_offset=offset, walker_masks=walker_masks, movers_masks=movers_masks,
        fully_visible=fully_visible, fully_visible_source=visible_source,
    )


def _resize_linear(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    if (image.shape[1], image.shape[0]) == tuple(size):
        return image
    return cv2.resize(image, tuple(size), interpolation=cv2.INTER_AREA)


def _window(items: Iterator, first: int, count: int, short: Callable[[int], str]) -> Iterator:
    """Items first … first+count-1 of a stream (closed afterwards); BadInputError(short(n)) if it
    ends after n items, before the last one."""
    try:
        index = 0
        for item in items:
            if index >= first:
                yield item
                if index + 1 >= first + count:
                    return
            index += 1
        raise BadInputError(short(index))
    finally:
        items.close()


def _video_frames(path: Path, first: int, count: int, size: tuple[int, int]) -> Iterator[np.ndarray]:
    """Linear float32 (h, w, 3) frames first … first+count-1 of the video, at `size`."""
    from pipeline.colourspace import srgb8_to_linear
    from pipeline.video import iter_frames

    frames = _window(iter_frames(path), first, count, lambda n: (
        f"{path}: the video ended after {n} frames, before frame {first + count - 1}; "
        "give the video the stage was made from"))
    try:
        for rgb8 in frames:
            yield _resize_linear(srgb8_to_linear(rgb8), size)
    finally:
        frames.close()


def _mask_frames(path: Path | None, first: int, count: int, size: tuple[int, int]) -> Iterator[np.ndarray | None]:
    """bool (h, w) masks first … first+count-1 of a mask video, at `size` (None forever without one)."""
    from pipeline.mask_video import iter_masks

    if path is None:
        while True:
            yield None
    masks = _window(iter_masks(path), first, count, lambda n: (
        f"{path}: only {n} masks, the comparison needs frame {first + count - 1}; "
        "give the masks of the capture this stage came from"))
    try:
        for mask in masks:
            if (mask.shape[1], mask.shape[0]) != tuple(size):
                mask = cv2.resize(mask.astype(np.float32), tuple(size), interpolation=cv2.INTER_AREA) >= 0.5
            yield mask
    finally:
        masks.close()


def _json_value(v):
    if isinstance(v, float):
        return None if math.isnan(v) else v
    return v


def _cap_psnr(v: float) -> float:
    return min(v, PSNR_MAX_DB) if not math.isnan(v) else v


def contact_frames(frames: range, rows: int = CONTACT_ROWS) -> list[int]:
    """About `rows` evenly spaced frames of `frames` (first and last included)."""
    n = len(frames)
    picks = np.unique(np.linspace(0, n - 1, min(rows, n)).round().astype(int))
    return [frames[i] for i in picks]


def compare_stage(
    stage_path: str | os.PathLike,
    video_path: str | os.PathLike,
    out_dir: str | os.PathLike | None = None,
    frames: range | None = None,
    size: tuple[int, int] | None = None,
    spp: int = DEFAULT_SPP,
    masks_dir: str | os.PathLike | None = None,
    progress: ProgressFn | None = None,
    variant: str = "auto",
    threads: int | None = None,
    sampler: str = DEFAULT_SAMPLER,
) -> dict:
    """Render `stage_path`, score it against `video_path` per frame and write the results.

    Args:
        stage_path: root layer of a walkcap stage (a capture's walker.usda, a synth's truth.usda…).
        video_path: the video the stage describes.
        out_dir: output directory (default: `<run dir>/compare`, else `<stage dir>/compare`).
        frames: consecutive stage time codes to compare (default: all).
        size: (width, height) to compare at (default: see the module docstring); it must have
            the camera's aspect ratio within 0.5 %.
        spp: samples per pixel of both renders.
        masks_dir: a directory with `walker.mkv` (and optionally `movers.mkv`) masks, one per
            stage frame (default: the run directory's `masks/`).
        progress: called as progress(done, total) after each frame.
        variant, threads: Mitsuba variant and Dr.Jit threads (`renders.render.render_frames`).
        sampler: Mitsuba sampler of the stage render (`renders.scene.SAMPLERS`).

    Returns:
        The compare.json content (keys in the module docstring).

    Raises:
        UsageError: bad frames, size, spp or output directory.
        BadInputError: a missing or unreadable stage, video or mask file, or a video that does not
            fit the stage (size, frame count).
    """
    from pipeline.atomic import write_bytes, write_text
    from pipeline.colourspace import linear_to_srgb8
    from pipeline.images import write_rgb8
    from renders import compare, compare_figures, variants
    from renders.render import render_frames
    from renders.silhouette import render_silhouettes, render_with_silhouettes

    started = time.perf_counter()
    progress = progress or no_progress
    plan = _plan(stage_path, video_path, out_dir, frames, size, masks_dir)
    settings: dict = {}
    variant = variants.choose_variant(variant)
    if variant.startswith(("llvm", "cuda")):  # image and silhouette from one render per frame
        both = render_with_silhouettes(plan.stage, frames=plan.frames, size=plan.size, spp=spp, variant=variant,
                                       threads=threads, report=settings, sampler=sampler)
        job, sil_render = both.render, None
        rendered = iter(both)
    else:  # scalar: a Python integrator per ray would be far slower than a second render
        job = render_frames(plan.stage, frames=plan.frames, size=plan.size, spp=spp, variant=variant,
                            threads=threads, report=settings, sampler=sampler)
        sil = render_silhouettes(plan.stage, frames=job.frames, size=(job.width, job.height),
                                 spp=min(spp, SILHOUETTE_SPP), variant=job.variant, threads=threads)
        sil_render = sil.render
        rendered = ((k, image, silhouette) for (k, image), (_, silhouette) in zip(job, sil))
    wh = (job.width, job.height)
    n = len(job.frames)
    first = plan.video_offset + job.frames.start
    videos = _video_frames(plan.video, first, n, wh)
    walkers = _mask_frames(plan.walker_masks, job.frames.start, n, wh)
    movers = _mask_frames(plan.movers_masks, job.frames.start, n, wh)
    sheet_frames = set(contact_frames(job.frames))
    rows: list[compare_figures.SheetRow] = []
    per_frame: dict[str, list] = {key: [] for key in (
        "frame", *METRICS, "walker_box", "rendered_px", "detected_px", "background_px", "walker_px")}
    try:
        for done, ((k, render, silhouette), video, detected, mover) in enumerate(
                zip(rendered, videos, walkers, movers), start=1):
            m = compare.frame_metrics(video, render, silhouette, detected, mover)
            per_frame["frame"].append(int(k))
            for key in METRICS:
                value = getattr(m, key)
                per_frame[key].append(_json_value(_cap_psnr(value) if key.startswith("psnr") else value))
            per_frame["walker_box"].append(list(m.walker_box) if m.walker_box is not None else None)
            per_frame["rendered_px"].append(m.rendered_px)
            per_frame["detected_px"].append(m.detected_px if detected is not None else None)
            per_frame["background_px"].append(m.background_px)
            per_frame["walker_px"].append(m.walker_px)
            if k in sheet_frames:
                rows.append(compare_figures.SheetRow(int(k), linear_to_srgb8(video), linear_to_srgb8(render)))
            progress(done, n)
    finally:
        for it in (videos, walkers, movers):
            it.close()
    if len(per_frame["frame"]) != n:  # zip stopped early: one of the streams ran short
        raise BadInputError(f"{plan.video}: only {len(per_frame['frame'])} of {n} frames could be compared")

    visible = None
    if plan.fully_visible is not None:
        visible = [bool(plan.fully_visible[k]) for k in per_frame["frame"]]

    def summaries(select) -> dict:
        return {key: compare.summarize([np.nan if v is None else v for v in per_frame[key]], select)
                for key in METRICS}

    result = {
        "format": FORMAT,
        "version": VERSION,
        "stage": str(plan.stage),
        "video": str(plan.video),
        "run_dir": str(plan.run_dir) if plan.run_dir is not None else None,
        "out_dir": str(plan.out_dir),
        "size": [job.width, job.height],
        "frames": [job.frames.start, job.frames.stop],
        "video_frame_offset": plan.video_offset,
        "render": settings,
        "masks": {"walker": str(plan.walker_masks) if plan.walker_masks else None,
                  "movers": str(plan.movers_masks) if plan.movers_masks else None},
        "fully_visible_source": plan.fully_visible_source,
        "settings": {
            "background_margin_px": compare.BACKGROUND_MARGIN_PX,
            "box_pad_px": compare.BOX_PAD_PX,
            "psnr_max_db": PSNR_MAX_DB,
            "diff_gain": compare_figures.DIFF_GAIN,
            "psnr": "sRGB-encoded values in [0, 1], MSE over R', G', B'",
            "ssim": "Wang et al. 2004 on Rec.709 luma of sRGB-encoded values, Gaussian 11x11 sigma 1.5, "
                    "mean of the SSIM map over the region",
            "delta_e": "CIEDE2000, Lab (D65) from linear Rec.709, mean over rendered (eroded 1 px) & detected",
            "video_resize": "area average in linear light",
        },
        "per_frame": {**per_frame, "fully_visible": visible},
        "summary": {
            "all": summaries(None),
            "fully_visible": summaries(np.array(visible)) if visible is not None else None,
        },
        "outputs": {"metrics_plot": "compare_metrics.png", "contact_sheet": "contact_sheet.png",
                    "contact_frames": [r.frame for r in rows]},
        "seconds": {
            "total": round(time.perf_counter() - started, 3),
            "render": round(job.render_seconds, 3),
            "silhouette": round(sil_render.render_seconds, 3) if sil_render is not None else 0.0,
        },
    }
    out = plan.out_dir
    out.mkdir(parents=True, exist_ok=True)
    write_bytes(out / "compare_metrics.png", compare_figures.metrics_figure_png(result))
    write_rgb8(out / "contact_sheet.png", compare_figures.contact_sheet(rows))
    result["seconds"]["total"] = round(time.perf_counter() - started, 3)
    write_text(out / "compare.json", json.dumps(result, indent=1, allow_nan=False) + "\n")
    return result


__all__ = ["DEFAULT_SAMPLER", "DEFAULT_SPP", "FORMAT", "METRICS", "PSNR_MAX_DB", "VERSION", "compare_stage", "contact_frames"]
