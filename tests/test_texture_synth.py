"""The texture stage on a synthetic shot (issue 6), slow tier: textures that reproduce the video.

The shot is one of the recognize acceptance shots (a BVH walk, panzoom camera; its truth
silhouettes as walker masks). The texture stage runs over the TRUTH pose, so what is measured is
texture recovery alone: the composed stage, rendered with the recovered textures in place of
the truth's, must reproduce the video's walker. (The whole capture, pose errors included, is
judged by tests/test_resynthesis.py.)
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from tests.test_recognize_synth import CASES, make_shot

pytestmark = pytest.mark.slow

CASE = next(c for c in CASES if c[0] == "bvh" and c[1] == "panzoom")
FRAMES = range(8, 120, 16)


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 10.0 * np.log10(255.0**2 / max(mse, 1e-12))


def test_textures_from_truth_pose_reproduce_the_walker(shot_root, shared_data, tmp_path):
    from pxr import Sdf

    from pipeline.colourspace import linear_to_srgb8
    from pipeline.frames import FrameSource
    from pipeline.mask_video import iter_masks
    from pipeline.progress import FrameProgress
    from pipeline.runner import StageContext, _stage_over
    from pipeline.usd.stage import save_layer
    from pipeline.validate import failing, validate_stage
    from renders.render import render_frames
    from stages.texture import SPEC
    from stages.texture.config import TextureConfig

    src = make_shot(shot_root, CASE, shared_data / "mocap")
    shot = tmp_path / "shot"  # the stage writes textures/<part>.png: keep the cached shot's truth ones
    shutil.copytree(src, shot, ignore=shutil.ignore_patterns("cache", "layers/texture.usda"))
    source = FrameSource.open(shot / "video.mp4", tmp_path / "cache")
    stage, layer = _stage_over(shot, ["truth", "model"], "texture", source.fps, source.frame_count)
    ctx = StageContext("texture", source, shot, stage, layer, TextureConfig(), None,
                       lambda label: FrameProgress(label, enabled=False))
    outcome = SPEC.run(ctx)
    save_layer(layer, shot / "layers" / "texture.usda")
    root = shot / "truth.usda"
    root_layer = Sdf.Layer.FindOrOpen(str(root))
    root_layer.subLayerPaths.insert(0, "./layers/texture.usda")
    root_layer.Save()

    assert outcome.quality["texture"] == 1.0  # every part textured from the video (near or mirrored)
    assert failing(validate_stage(root)) == []

    frames = list(source.frames())
    masks = list(iter_masks(shot / "masks" / "walker.mkv"))
    whole, box = [], []
    for k, image in render_frames(root, frames=range(FRAMES.start, FRAMES.stop), spp=4):
        if k not in FRAMES:
            continue
        ours, video = linear_to_srgb8(image), frames[k]
        whole.append(_psnr(ours, video))
        ys, xs = np.nonzero(masks[k])
        y0, y1, x0, x1 = max(ys.min() - 4, 0), ys.max() + 5, max(xs.min() - 4, 0), xs.max() + 5
        box.append(_psnr(ours[y0:y1, x0:x1], video[y0:y1, x0:x1]))
    print(f"\ntexture on truth pose: whole-frame PSNR median {np.median(whole):.2f} dB, "
          f"walker box median {np.median(box):.2f} dB (min {np.min(box):.2f})")
    # Measured 42.1 / 37.0 dB (the truth textures themselves give ~43 dB whole-frame); the
    # issue's bar for a whole capture, pose errors included, is 35 / 28.
    assert np.median(whole) >= 38.0
    assert np.median(box) >= 33.0
