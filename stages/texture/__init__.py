"""The texture stage (Cheng & Moura §VII): each body part's texture from the tracked walker.

Reads the composed stage (track over recognize over preprocess over model), the frames and the
walker masks of preprocess; unwarps every frame's visible walker pixels into each part's texture
space through the tracked pose and merges them with visibility weights (`core`). Writes
`textures/<part>.png` (sRGB) and `layers/texture.usda` (the part materials, the light on the
walker per frame as walkcap:walker:lightGain on /Shot/Walker, fit:texture).

Modules: `config` (TextureConfig), `atlas` (texel → surface point of each part), `core` (the
pure recovery), `usd` (the stage's USD edge).

Not done here: the paper's refinement of the background with the final walker masks. The
preprocess mosaic already excludes every mover by its motion mask, and on the real clip its plate
matches the frames at 33 dB outside the movers; the remaining error there is the sun flare and
exposure drift, which a re-median with other masks would not remove.
"""

from __future__ import annotations

from pipeline.runner import StageContext, StageOutcome, StageSpec

STAGE_VERSION = 5
"""4: the robust merge across frames (each frame weighted by its residual against the texture).
5: each frame's light on the walker measured and authored (walkcap:walker:lightGain)."""


def run(ctx: StageContext) -> StageOutcome:
    """Recover the part textures of `ctx.source`'s walker and author this stage's layer."""
    from pipeline.errors import BadInputError
    from pipeline.images import write_rgb8
    from pipeline.mask_video import iter_stage_masks
    from pipeline.read_ahead import read_ahead
    from pipeline.usd.prims import WALKER_MASKS
    from stages.texture.config import TextureConfig
    from stages.texture.core import recover_textures
    from stages.texture.usd import (
        author_texture_layer,
        read_inputs,
        texture_file,
        texture_quality,
    )

    cfg = ctx.config if isinstance(ctx.config, TextureConfig) else TextureConfig()
    source = ctx.source
    n = source.frame_count
    warnings: list[str] = []
    inputs = read_inputs(ctx.stage, range(n), source.scale_xy, source.size, cfg)
    mask_path = ctx.run_dir / WALKER_MASKS
    masks = None
    if mask_path.is_file():
        masks = read_ahead(iter_stage_masks(mask_path, source.size), name="texture-masks")
    else:
        warnings.append(f"no walker masks at {WALKER_MASKS}: textures sampled wherever the model is "
                        "(a pose error paints the background onto the walker)")
    # The frames and masks are read by threads of their own (cache reads and FFmpeg decoding
    # release the GIL), ahead of the sampling.
    frames = read_ahead(source.frames(), name="texture-frames")
    bar = ctx.progress("texture")
    try:
        result = recover_textures(frames, masks, inputs, cfg, progress=bar.update)
    except ValueError as exc:
        raise BadInputError(f"texture: {exc}") from None
    finally:
        bar.close()
        frames.close()
        if masks is not None:
            masks.close()
    (ctx.run_dir / "textures").mkdir(exist_ok=True)
    files = []
    for name, image in result.textures.items():
        write_rgb8(ctx.run_dir / texture_file(name), image)
        files.append(texture_file(name))
    author_texture_layer(ctx.stage, result)
    warnings.extend(result.notes)
    quality = {
        "texture": texture_quality(result),
        "observed_fraction_median": float(sorted(result.observed_fraction.values())[len(result.observed_fraction) // 2]),
        "frames_with_samples": float(int((result.samples_per_frame > 0).sum())),
    }
    quality.update({f"observed_fraction_{k}": round(v, 4) for k, v in result.observed_fraction.items()})
    quality.update({f"frames_used_{k}": float(v) for k, v in result.frames_used.items()})
    gain = result.frame_gain
    quality["light_gain_min"] = round(float(gain.min()), 4) if gain.size else 1.0
    quality["light_gain_max"] = round(float(gain.max()), 4) if gain.size else 1.0
    per_frame = {"samples": [int(v) for v in result.samples_per_frame],
                 "light_gain": [[round(float(c), 4) for c in g] for g in gain]}
    return StageOutcome(files=tuple(files), quality=quality, per_frame=per_frame, warnings=tuple(warnings))


SPEC = StageSpec("texture", STAGE_VERSION, run, "texture")

__all__ = ["SPEC", "STAGE_VERSION", "run"]
