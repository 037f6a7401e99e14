"""The recognize stage (Cheng & Moura §V): gait period, phase and pose by contour matching.

The walker of every frame is compared with P model walkers (the body model driven by the gait
prior) through the phase-filtered, distance-weighted similarity of eq. 8; the per-frame best
poses are fitted by a robust, wrap-aware line (eq. 9) whose left/right ambiguity is resolved
from occlusion contours and perspective. Writes `layers/recognize.usda` (gait period, phase,
per-frame pose, anchors, fit quality, the joint animation Θ_fit on the preprocess root track
moved by the torso-centre correction, and the part meshes at the walker's own widths) and
`report/recognize_similarity.png`.

Modules: `config` (RecognizeConfig), `model_walker` (canonical raster, analytic rasterisation),
`maps` (Γ_M eq. 5, Φ_M eq. 6, data edges and phase), `similarity` (eq. 8), `posture_fit`
(p_sim, eq. 9, left/right), `shape_fit` (the walker's part widths and torso-centre corrections
from its mask), `core` (the pure pipeline), `plot`, `usd` (the stage's USD edge).
"""

from __future__ import annotations

from pipeline.runner import StageContext, StageOutcome, StageSpec

STAGE_VERSION = 3
"""2: the walker's part widths fitted to the mask; 3: the similarity plot's ticks and titles."""
PLOT_FILE = "report/recognize_similarity.png"


def run(ctx: StageContext) -> StageOutcome:
    """Recognize the walker's gait in `ctx.source` and author this stage's layer into `ctx.stage`."""
    import numpy as np

    from pipeline.errors import BadInputError
    from pipeline.mask_video import iter_stage_masks
    from pipeline.read_ahead import read_ahead
    from pipeline.usd.prims import WALKER_MASKS
    from schemas.gait import load_gait_prior
    from stages.recognize.config import RecognizeConfig
    from stages.recognize.core import recognize
    from stages.recognize.plot import write_similarity_plot
    from stages.recognize.shape_fit import PART_GROUP, WIDTH_GROUPS
    from stages.recognize.usd import (
        author_recognize_layer,
        read_inputs,
        recognize_quality,
    )

    cfg = ctx.config if isinstance(ctx.config, RecognizeConfig) else RecognizeConfig()
    source = ctx.source
    n = source.frame_count
    warnings: list[str] = []
    inputs = read_inputs(ctx.stage, range(n), source.scale_xy)
    mask_path = ctx.run_dir / WALKER_MASKS
    masks = None
    if cfg.use_masks:
        if mask_path.is_file():
            masks = read_ahead(iter_stage_masks(mask_path, source.size), name="recognize-masks")
        else:
            warnings.append(f"no walker masks at {WALKER_MASKS}: data edges are taken inside the model walkers' "
                            "support region instead (more clutter)")
    # Frames and masks read by threads of their own, ahead of the matching (pipeline.read_ahead).
    frames = read_ahead(source.frames(), name="recognize-frames")
    bar = ctx.progress("recognize")
    try:
        result = recognize(frames, inputs.geometry, inputs.body, load_gait_prior(), inputs.fps, cfg,
                           masks=masks, progress=bar.update)
    except ValueError as exc:
        raise BadInputError(f"recognize: {exc}") from None
    finally:
        bar.close()
        frames.close()
        if masks is not None:
            masks.close()
    author_recognize_layer(ctx.stage, inputs, result)
    write_similarity_plot(ctx.run_dir / PLOT_FILE, result)
    fit = result.fit
    warnings.extend(result.notes)
    quality = {
        "recognize": recognize_quality(result),
        "period_frames": fit.period_frames,
        "period_s": fit.period_frames / inputs.fps,
        "phase": fit.phase,
        "fit_residual": fit.residual_rms,
        "inlier_fraction": fit.inlier_fraction,
        "lr_confidence": fit.lr_confidence,
        "lr_margin": fit.lr_margin,
        "lr_agreement": fit.lr_agreement,
        "shape_iou_before": result.shape_iou[0],
        "shape_iou": result.shape_iou[1],
    }
    for i, group in enumerate(WIDTH_GROUPS):  # left and right parts share a group's scale
        quality[f"width_scale_{group}"] = float(result.width_scales[int(np.argmax(PART_GROUP == i))])
    per_frame = {
        "p_sim": [round(float(v), 5) for v in result.p_sim],
        "p_fit": [round(float(v), 5) for v in fit.p_fit],
        "similarity_peak": [round(float(v), 5) for v in result.peak],
        "fit_weight": [round(float(v), 4) for v in fit.weight],
        "root_offset_forward_m": [round(float(v), 5) for v in result.root_offset[:, 0]],
        "root_offset_up_m": [round(float(v), 5) for v in result.root_offset[:, 1]],
    }
    return StageOutcome(files=(PLOT_FILE,), quality={k: float(v) for k, v in quality.items()},
                        per_frame=per_frame, warnings=tuple(warnings))


def warm_up() -> None:
    """Import torch and kornia (the similarity core) and matplotlib (the plot): ~2.5 s on this
    stage's clock otherwise (pipeline.runner.StageSpec.warm_up)."""
    import importlib

    for name in ("stages.recognize.core", "stages.recognize.plot", "matplotlib.figure",
                 "matplotlib.backends.backend_agg"):
        importlib.import_module(name)


SPEC = StageSpec("recognize", STAGE_VERSION, run, "recognize", warm_up)

__all__ = ["SPEC", "STAGE_VERSION", "run"]
