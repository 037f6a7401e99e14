"""The preprocess stage (Cheng & Moura §IV): camera motion, background mosaic, walker detection,
selection, pursuit and 3-D placement, from the video alone.

Writes `layers/preprocess.usda` (/Shot/Camera, /Shot/Background, the walker's root track, the
shot's raster and the walker's per-frame visibility), `textures/background.png` (the mosaic,
sRGB), `masks/movers.mkv` (every mover, per frame) and `masks/walker.mkv` (the walker alone),
both at the processing raster, lossless. Per-frame fit figures go to run.json.

Modules: `config` (PreprocessConfig and one table per component), `registration`, `mosaic`,
`movers`, `walker_select`, `pursuit`, `camera_fit`, `placement` (the cores), `core` (their
passes, in order), `usd` (the stage's USD edge).
"""

from __future__ import annotations

import os
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from pipeline.runner import StageContext, StageOutcome, StageSpec
from pipeline.threads import opencv_threads
from pipeline.usd.prims import MOVER_MASKS, WALKER_MASKS

STAGE_VERSION = 5
"""5: the direct refinement of each frame stops at 0.02 px (was 0.005; the dense ones keep it)
and starts from the motion prediction where the features agree with it."""
BACKGROUND_FILE = "textures/background.png"
MOVERS_FILE = MOVER_MASKS
WALKER_FILE = WALKER_MASKS
WEAK_WALKING_SCORE = 0.1
"""Below this walking score (stages.preprocess.walker_select) the choice gets a warning: the
synthetic and real walkers score 0.18-0.8, a 17-pixel blob on a crop that mostly misses the
walker 0.03."""


def _ranges(flags) -> str:
    """'3-7, 12' for the True entries of `flags`."""
    import numpy as np

    idx = np.flatnonzero(flags)
    parts, start = [], None
    for i, k in enumerate(idx):
        if start is None:
            start = k
        if i + 1 == len(idx) or idx[i + 1] != k + 1:
            parts.append(f"{start}" if start == k else f"{start}-{k}")
            start = None
    return ", ".join(parts)


def run(ctx: StageContext) -> StageOutcome:
    """Preprocess `ctx.source` and author this stage's layer into `ctx.stage`."""
    from pipeline.errors import BadInputError
    from pipeline.images import write_rgb8
    from pipeline.mask_video import MaskWriter, iter_masks
    from stages.preprocess.config import PreprocessConfig
    from stages.preprocess.core import MaskChannels, NoWalkerError, preprocess

    cfg = ctx.config if isinstance(ctx.config, PreprocessConfig) else PreprocessConfig()
    source = ctx.source
    n, (w, h), fps = source.frame_count, source.size, source.fps
    height_m = float(ctx.capture.walker_height_m)
    (ctx.run_dir / "textures").mkdir(exist_ok=True)
    # The masks are written aside and moved into place only when the stage succeeds, so a
    # failed rerun leaves the previous run's masks with the previous run's layers.
    pending = ctx.run_dir / "masks" / ".pending"
    shutil.rmtree(pending, ignore_errors=True)
    pending.mkdir(parents=True)
    channels = MaskChannels(
        movers_writer=lambda: MaskWriter(pending / Path(MOVERS_FILE).name, w, h, fps),
        movers_reader=lambda: iter_masks(pending / Path(MOVERS_FILE).name),
        walker_writer=lambda: MaskWriter(pending / Path(WALKER_FILE).name, w, h, fps),
    )
    bars = []

    def progress(label: str):
        bar = ctx.progress(f"preprocess: {label}")
        bars.append(bar)
        return bar.update

    try:
        with opencv_threads(1):
            result = preprocess(source.frames, n, (w, h), fps, height_m, cfg, channels, progress)
    except NoWalkerError as exc:
        shutil.rmtree(pending, ignore_errors=True)
        raise BadInputError(f"{source.path}: frames {source.start}:{source.stop}: {exc}; "
                            "walkcap needs one person walking across the view (try another --frames range)") from None
    except BaseException:
        shutil.rmtree(pending, ignore_errors=True)
        raise
    finally:
        for bar in bars:
            bar.close()
    for rel in (MOVERS_FILE, WALKER_FILE):
        os.replace(pending / Path(rel).name, ctx.run_dir / rel)
    pending.rmdir()

    # The PNG encoder (OpenImageIO, without the GIL) runs while the layer is authored.
    with ThreadPoolExecutor(1) as pool:
        background = pool.submit(write_rgb8, ctx.run_dir / BACKGROUND_FILE, result.mosaic.image)
        outcome = _author_and_report(ctx, cfg, result, fps, height_m)
        background.result()
    return outcome


def _author_and_report(ctx: StageContext, cfg, result, fps: float, height_m: float) -> StageOutcome:
    """Author this stage's layer into `ctx.stage` from `result` (core.PreprocessResult); the
    stage's quality figures, per-frame records, warnings and notes."""
    import numpy as np

    from schemas.body import Body
    from stages.preprocess.usd import author_preprocess_layer, full_raster_camera

    source = ctx.source
    full = source.info
    camera = full_raster_camera(result.fit.track, full.width, full.height, result.placement.reference_to_world)
    track, motion = result.track, result.motion
    fit_ok = ~result.poor & (result.fit.residual_px <= cfg.camera_fit.max_tolerance_px)
    fit_quality = float(np.mean(fit_ok))
    author_preprocess_layer(
        ctx.stage,
        camera=camera,
        background_corners=result.background_corners_world,
        root=result.placement.root,
        heading_rad=result.placement.heading_rad,
        direction=track.direction,
        fully_visible=track.fully_visible,
        body=Body(height_m),
        fps=fps,
        source_name=source.path.name,
        source_digest=ctx.video_digest,
        fit_quality=fit_quality,
    )
    passes = {f"seconds_{name.replace(' ', '_')}": s for name, s in result.seconds.items()}

    warnings = []
    if result.poor.any():
        warnings.append(f"registration is poor (residual > {cfg.registration.poor_residual_px} px or few inliers) "
                        f"in frames {_ranges(result.poor)}")
    bad_fit = result.fit.residual_px > cfg.camera_fit.max_tolerance_px
    if bad_fit.any():
        warnings.append(f"the '{result.fit.model}' camera misses the registration by more than "
                        f"{cfg.camera_fit.max_tolerance_px} px in frames {_ranges(bad_fit)}")
    if (~track.present).any():
        warnings.append(f"walker not detected in frames {_ranges(~track.present)} (its root is interpolated there)")
    cut = track.present & ~track.fully_visible
    if cut.any():
        warnings.append(f"walker cut by the frame edge or partly hidden in frames {_ranges(cut)}")
    if track.walking_score < WEAK_WALKING_SCORE:
        warnings.append(f"the chosen mover walks only weakly (walking score {track.walking_score:.3f} < "
                        f"{WEAK_WALKING_SCORE}): check that it is the walker (masks/walker.mkv)")

    def rounded(values, digits=4):
        return [None if not np.isfinite(v) else round(float(v), digits) for v in np.asarray(values, float)]

    quality = {
        "preprocess": fit_quality,
        "registration_residual_px_median": float(np.nanmedian(motion.residual_px)),
        "registration_residual_px_max": float(np.nanmax(motion.residual_px)),
        "camera_residual_px_median": float(np.median(result.fit.residual_px)),
        "camera_residual_px_max": float(np.max(result.fit.residual_px)),
        "reference_focal_px": result.fit.reference_focal_px,
        "plane_depth_m": result.plane_depth_m,
        "walker_depth_m": result.placement.depth_m,
        "walking_score": track.walking_score,
        "walker_present_fraction": float(np.mean(track.present)),
        "walker_fully_visible_fraction": float(np.mean(track.fully_visible)),
        "other_movers": float(track.other_tracks),
        "mosaic_covered_fraction": float(np.mean(result.mosaic.covered)),
        **passes,
    }
    per_frame = {
        "registration_residual_px": rounded(motion.residual_px),
        "inlier_fraction": rounded(motion.inlier_fraction, 3),
        "camera_residual_px": rounded(result.fit.residual_px),
        "registration_poor": [bool(v) for v in result.poor],
        "walker_present": [bool(v) for v in track.present],
        "walker_fully_visible": [bool(v) for v in track.fully_visible],
        "pursuit_score": rounded(result.pursuit.score, 3),
    }
    summary = (f"camera model '{result.fit.model}', reference focal {result.fit.reference_focal_px:.1f} px "
             f"({'estimated' if result.fit.focal_estimated else 'assumed'}); walking "
             f"{'right' if track.direction > 0 else 'left'} at {result.placement.depth_m:.2f} m"
             + (" (front-parallel)" if result.placement.front_parallel else ""))
    return StageOutcome(files=(BACKGROUND_FILE, MOVERS_FILE, WALKER_FILE), quality=quality,
                        per_frame=per_frame, warnings=tuple(warnings), notes=(summary, *track.notes))


def warm_up() -> None:
    """Import the stage's cores (~0.2 s) and scipy.optimize (the mover tracker's assignment,
    0.3-0.8 s of CPU): the runner does it while the video decodes (pipeline.runner.StageSpec.warm_up)."""
    import scipy.optimize  # noqa: F401

    import stages.preprocess.core  # noqa: F401


SPEC = StageSpec("preprocess", STAGE_VERSION, run, "preprocess", warm_up)

__all__ = ["SPEC", "STAGE_VERSION", "run"]
