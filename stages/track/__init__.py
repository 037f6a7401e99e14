"""The track stage (Cheng & Moura §VI): the walker's own posture, chain by chain.

Starts from the layer below (recognize's Θ_fit on the preprocess root track) and refines the
torso centre and all 12 in-plane joint angles frame by frame: per limb chain (head+torso, front
arm, front leg, back arm, back leg) a Gauss-Newton step on brightness constancy with the
planar-manipulator Jacobian (eqs. 13–27), coarse to fine, with robust weights, joint limits,
the posture prior, and a silhouette term against the walker mask (brightness alone drifts).
Before the refinement, discrete hypotheses (the gait model at nearby phases, each limb on a
grid of angles) are scored against the mask, so a limb hidden in the torso's silhouette is
found again. The parts' widths are measured on the mask as tracking goes. Anchors are refined
by AR(1) prediction and SSD search (eq. 10). Writes `layers/track.usda` (the refined
SkelAnimation, the part meshes at the measured widths, anchors, fit:track, per-frame
residuals).

Modules: `config` (TrackConfig), `parts` (sample points, part shapes), `manipulator` (planar FK,
Jacobian eq. 14, chain-plane homographies eq. 16), `images` (blur levels, signed distance,
bilinear sampling), `kernel` (the per-iteration point arithmetic, structure of arrays), `raster`
(the model's silhouette), `search` (pose hypotheses before the refinement), `shape` (the
walker's own part widths), `solver` (robust GN step, limits), `anchors` (eq. 10), `core` (the
pure pipeline), `usd` (the stage's USD edge).
"""

from __future__ import annotations

from pipeline.runner import StageContext, StageOutcome, StageSpec

STAGE_VERSION = 6
"""2: hypothesis search (local phase, limb grids) before the refinement; part widths measured
on the mask and authored as the part meshes. 3: part widths capped at 1.5×. 4: brightness
weight 0.1. 5: Gauss-Newton stops once a step moves no outline point by 0.3 px. 6: one pass over the
chains at the finest level."""


def run(ctx: StageContext) -> StageOutcome:
    """Track the walker in `ctx.source` and author this stage's layer into `ctx.stage`."""
    import numpy as np

    from pipeline.errors import BadInputError
    from pipeline.mask_video import iter_stage_masks
    from pipeline.read_ahead import read_ahead
    from pipeline.threads import opencv_threads
    from pipeline.usd.prims import WALKER_MASKS
    from stages.track.config import TrackConfig
    from stages.track.core import track
    from stages.track.shape import PART_GROUP, WIDTH_GROUPS
    from stages.track.usd import author_track_layer, read_inputs, track_quality

    cfg = ctx.config if isinstance(ctx.config, TrackConfig) else TrackConfig()
    source = ctx.source
    n = source.frame_count
    warnings: list[str] = []
    inputs = read_inputs(ctx.stage, range(n), source.scale_xy, source.size)
    mask_path = ctx.run_dir / WALKER_MASKS
    masks = None
    if mask_path.is_file():
        masks = read_ahead(iter_stage_masks(mask_path, source.size), name="track-masks")
    else:
        warnings.append(f"no walker masks at {WALKER_MASKS}: tracking on brightness alone (it drifts)")
    # Frames and masks read by threads of their own (the mask video's decoding and the cache
    # reads release the GIL), ahead of the tracking on the other core.
    frames = read_ahead(source.frames(), name="track-frames")
    bar = ctx.progress("track")
    try:
        # The tracking's OpenCV calls are small (a remap of a few thousand points): OpenCV's
        # pool would only add handovers.
        with opencv_threads(1):
            result = track(frames, masks, inputs.core, cfg, progress=bar.update)
    except ValueError as exc:
        raise BadInputError(f"track: {exc}") from None
    finally:
        bar.close()
        frames.close()
        if masks is not None:
            masks.close()
    author_track_layer(ctx.stage, inputs, result)
    warnings.extend(result.notes)
    t = result.tracked
    iou = result.iou[t]
    iou0 = result.iou_initial[t]
    quality = {
        "track": track_quality(result),
        "tracked_fraction": float(t.mean()) if n else 0.0,
        "iou_median": float(np.nanmedian(iou)) if t.any() else 0.0,
        "iou_before_median": float(np.nanmedian(iou0)) if t.any() else 0.0,
        "residual_px_median": float(np.nanmedian(result.residual_px[t])) if t.any() else 0.0,
        "anchors": float(len(result.anchors)),
        "complement_anchors": float(len(result.complement_anchors)),
    }
    # The measured part widths over the body model's (shape.WIDTH_GROUPS; left = right), as
    # authored in the part meshes. Rounded like every figure here: a rerun is byte-identical.
    for name, scale in zip(WIDTH_GROUPS, result.width_scales[[PART_GROUP.tolist().index(g) for g in range(len(WIDTH_GROUPS))]]):
        quality[f"width_scale_{name}"] = round(float(scale), 4)

    # Rounded like the per-frame figures: their last bits vary from run to run.
    quality = {k: round(v, 6) for k, v in quality.items()}

    def col(a):
        return [None if not np.isfinite(v) else round(float(v), 4) for v in a]

    per_frame = {
        "tracked": [bool(v) for v in t],
        "residual_px": col(result.residual_px),
        "iou": col(result.iou),
        "iou_before": col(result.iou_initial),
        "brightness_rms": col(result.brightness_rms),
        "phase_offset": col(result.phase_offset if result.phase_offset is not None else np.zeros(n)),
    }
    return StageOutcome(quality=quality, per_frame=per_frame, warnings=tuple(warnings))


SPEC = StageSpec("track", STAGE_VERSION, run, "track")

__all__ = ["SPEC", "STAGE_VERSION", "run"]
