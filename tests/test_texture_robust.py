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


def test_each_frames_light_is_fitted_as_a_gain_and_the_texture_stays_exact():
    """A frame in shade (every walker pixel darker by one factor per channel) gets that factor as
    its gain, relative to the typical frame (gain 1), and its samples then agree with the others:
    the texture is exact. Without gains the robust merge can only discount that frame."""
    from pipeline.colourspace import srgb8_to_linear

    p2w, w2c = _scene(frames=6)
    frames, masks = _paint(p2w, w2c, np.full((12, 3), 150))
    shade = np.array([0.6, 0.7, 0.8])
    frames[2] = np.where(masks[2][..., None], (frames[2] * shade).round().astype(np.uint8), frames[2])
    inputs = _inputs(p2w, w2c)
    cfg = replace(EXACT, frame_weight_power=4.0, gain_prior_samples=0.0)
    lit = recover_textures(frames, masks, inputs, cfg)
    want = srgb8_to_linear((150 * shade).round().astype(np.uint8)) / srgb8_to_linear(np.array([150], np.uint8))
    np.testing.assert_allclose(lit.frame_gain[2], want, rtol=0.02)
    np.testing.assert_allclose(np.delete(lit.frame_gain, 2, axis=0), 1.0, atol=0.01)
    assert _torso_error(lit, 150) <= 1
    unlit = recover_textures(frames, masks, inputs, replace(cfg, frame_gain=False))
    assert np.all(unlit.frame_gain == 1.0)
    # A prior of many samples holds every gain near 1 (a frame showing little of the walker).
    held = recover_textures(frames, masks, inputs, replace(cfg, gain_prior_samples=1e9))
    np.testing.assert_allclose(held.frame_gain, 1.0, atol=1e-3)
    # A plain mean (no reweighting) measures the gains too: the shaded frame's, on a texture
    # its darker samples pulled down a little (a sixth of the weight), so the others are just above 1.
    plain = recover_textures(frames, masks, inputs, replace(cfg, frame_weight_power=0.0))
    assert np.all(plain.frame_gain[2] < 0.9)
    assert np.all(np.delete(plain.frame_gain, 2, axis=0) > 1.0)


def test_reweighting_reads_the_shot_once_and_closes_its_spill(monkeypatch):
    """The reweighted passes read the first pass's samples back from a temporary file: the frames
    and masks stream once (one-shot iterators do), and the file is closed (so deleted)
    afterwards, also when the shot turns out bad half-way."""
    from stages.texture import core

    spills = []

    class Recorded(core._SampleSpill):
        def __init__(self):
            super().__init__()
            spills.append(self)

    monkeypatch.setattr(core, "_SampleSpill", Recorded)
    p2w, w2c = _scene(frames=3)
    frames, masks = _paint(p2w, w2c, np.full((12, 3), 100))
    frames[1] = np.where(masks[1][..., None], (frames[1] * 0.7).astype(np.uint8), frames[1])
    inputs = _inputs(p2w, w2c)
    cfg = replace(EXACT, frame_weight_power=4.0, reweight_passes=2)
    read = []

    def once(items):
        for i, item in enumerate(items):
            read.append(i)
            yield item

    streamed = recover_textures(once(frames), iter(masks), inputs, cfg)
    assert read == [0, 1, 2]
    more = recover_textures(frames, masks, inputs, replace(cfg, reweight_passes=4))
    one = recover_textures(frames, masks, inputs, replace(cfg, reweight_passes=1))
    plain = recover_textures(frames, masks, inputs, replace(cfg, frame_weight_power=0.0))
    torso = JOINT_NAMES[JOINT_INDEX["torso"]]
    # Each pass moves the texture further from the dark frame: the passes did use the samples.
    errors = [_torso_error(r, 100) for r in (plain, one, streamed, more)]
    assert errors[0] > errors[1] >= errors[2] >= errors[3] and errors[0] > errors[3] + 2, errors
    assert not np.array_equal(plain.textures[torso], streamed.textures[torso])
    with pytest.raises(ValueError, match="masks end"):
        recover_textures(frames, masks[:2], inputs, cfg)
    assert len(spills) == 5 and all(sp._file.closed for sp in spills)  # the plain merge's: for the gains
    recover_textures(frames, masks, inputs, replace(cfg, frame_weight_power=0.0, frame_gain=False))
    assert len(spills) == 5  # a plain merge without gains reads the samples once: no spill


def test_the_merge_does_not_depend_on_how_frames_are_batched(monkeypatch):
    """The merge works on batches of consecutive frames' samples; each frame's robust weight is
    its own, whether it shares a batch with others or not (a batch per frame vs one batch)."""
    from stages.texture import core

    p2w, w2c = _scene(frames=5)
    frames, masks = _paint(p2w, w2c, np.full((12, 3), 120))
    frames[1] = np.where(masks[1][..., None], (frames[1] * 0.6).astype(np.uint8), frames[1])
    frames[3] = np.where(masks[3][..., None], np.minimum(frames[3] * 1.3, 255).astype(np.uint8), frames[3])
    inputs = _inputs(p2w, w2c)
    cfg = replace(EXACT, frame_weight_power=4.0, reweight_passes=3)
    one_batch = recover_textures(frames, masks, inputs, cfg)
    monkeypatch.setattr(core, "_BATCH_SAMPLES", 1)
    per_frame = recover_textures(frames, masks, inputs, cfg)
    assert one_batch.frames_used == per_frame.frames_used
    assert np.array_equal(one_batch.samples_per_frame, per_frame.samples_per_frame)
    assert (one_batch.samples_per_frame > 0).sum() == 5
    for name, tex in one_batch.textures.items():
        assert np.abs(tex.astype(int) - per_frame.textures[name]).max() <= 1, name
