"""Texture recovery's robust merge across frames: a frame that departs from the others as a
whole (here: the light on the walker drops) pulls the texture less than in a plain mean.

Frames painted by test_texture_core's independent rasteriser."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from stages.texture.core import recover_textures
from tests.test_texture_core import (
    EXACT,
    JOINT_INDEX,
    JOINT_NAMES,
    _inputs,
    _paint,
    _scene,
)


def _torso_error(result, colour) -> float:
    tex = result.textures[JOINT_NAMES[JOINT_INDEX["torso"]]].reshape(-1, 3).astype(float)
    return float(np.median(np.abs(tex - colour).max(axis=1)))


def test_a_darker_frame_pulls_the_robust_merge_less():
    colours = np.full((12, 3), 150)
    p2w, w2c = _scene(frames=6)
    frames, masks = _paint(p2w, w2c, colours)
    # Frame 2 in shade: every walker pixel at 60 % (sRGB codes, about 30 % in linear light).
    frames[2] = np.where(masks[2][..., None], (frames[2] * 0.6).astype(np.uint8), frames[2])
    inputs = _inputs(p2w, w2c)
    plain = recover_textures(frames, masks, inputs, replace(EXACT, frame_weight_power=0.0))
    robust = recover_textures(frames, masks, inputs, replace(EXACT, frame_weight_power=4.0))
    assert _torso_error(plain, 150) >= 5  # the mean of 5 good frames and a dark one
    assert _torso_error(robust, 150) <= 1


def test_reweighting_reads_the_shot_again():
    p2w, w2c = _scene(frames=2)
    frames, masks = _paint(p2w, w2c, np.full((12, 3), 100))
    inputs = _inputs(p2w, w2c)
    cfg = replace(EXACT, frame_weight_power=4.0, reweight_passes=2)
    calls = []

    def frames_fn():
        calls.append(1)
        return iter(frames)

    as_callable = recover_textures(frames_fn, lambda: iter(masks), inputs, cfg)
    assert len(calls) == 3
    as_lists = recover_textures(frames, masks, inputs, cfg)
    for name in JOINT_NAMES:
        np.testing.assert_array_equal(as_callable.textures[name], as_lists.textures[name])
    with pytest.raises(ValueError, match="one-shot iterator"):
        recover_textures(iter(frames), masks, inputs, cfg)
    # One pass (no reweighting) still streams a one-shot iterator.
    recover_textures(iter(frames), iter(masks), inputs, replace(cfg, frame_weight_power=0.0))
