"""The texture layer's light on the walker: per-frame gains become time samples of
walkcap:walker:lightGain on /Shot/Walker, which the renderer's shot reader applies to every part;
a shot in steady light leaves the attribute's fallback (1, 1, 1)."""

from __future__ import annotations

import numpy as np
from pxr import Usd

from pipeline.usd import prims
from pipeline.usd.shot_info import read_gait
from renders.shot_reader import _colour_scale_bias
from schemas.body import JOINT_NAMES
from stages.texture.core import TextureResult
from stages.texture.usd import author_texture_layer


def _result(gain: np.ndarray) -> TextureResult:
    names = JOINT_NAMES
    return TextureResult(
        textures={n: np.zeros((4, 4, 3), np.uint8) for n in names},
        observed_fraction={n: 0.5 for n in names}, frames_used={n: 3 for n in names},
        source={n: "video" for n in names}, samples_per_frame=np.full(len(gain), 10), frame_gain=gain,
    )


def test_gains_are_authored_on_the_walker_and_apply_to_every_part():
    stage = Usd.Stage.CreateInMemory()
    gain = np.array([[1.0, 1.0, 1.0], [0.8, 0.9, 1.1], [1.25, 1.2, 1.15]], np.float32)
    author_texture_layer(stage, _result(gain))
    np.testing.assert_allclose(read_gait(stage, range(3))["light_gain"], gain, atol=1e-4)
    attr = stage.GetPrimAtPath(prims.WALKER).GetAttribute("walkcap:walker:lightGain")
    assert attr.GetTimeSamples() == [0.0, 1.0, 2.0]
    for part in JOINT_NAMES:
        scale, bias = _colour_scale_bias(stage.GetPrimAtPath(prims.part_mesh_path(part)), range(3), {})
        np.testing.assert_allclose(scale, gain, atol=1e-4)
        assert not bias.any()


def test_steady_light_authors_no_samples_and_a_rerun_drops_old_ones():
    stage = Usd.Stage.CreateInMemory()
    author_texture_layer(stage, _result(np.array([[1.0, 1.0, 1.0], [0.5, 0.5, 0.5]], np.float32)))
    author_texture_layer(stage, _result(np.array([[1.0, 1.0, 1.0], [0.7, 0.7, 0.7]], np.float32)))
    np.testing.assert_allclose(read_gait(stage, range(2))["light_gain"][1], 0.7, atol=1e-4)
    fresh = Usd.Stage.CreateInMemory()
    author_texture_layer(fresh, _result(np.ones((2, 3), np.float32)))
    assert not fresh.GetPrimAtPath(prims.WALKER).GetAttribute("walkcap:walker:lightGain").HasAuthoredValue()
    np.testing.assert_allclose(read_gait(fresh, range(2))["light_gain"], 1.0)
    assert _colour_scale_bias(fresh.GetPrimAtPath(prims.part_mesh_path("torso")), range(2), {}) is None
