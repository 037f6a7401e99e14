"""renders.srgb8: the fast 8-bit sRGB encode gives exactly colour-science's codes."""

from __future__ import annotations

import numpy as np

from pipeline.colourspace import linear_to_srgb8
from renders.srgb8 import code_thresholds, encode_srgb8


def test_thresholds_are_colour_sciences():
    # The module finds its thresholds from the standard's formula without colour-science; found
    # the same way from pipeline.colourspace's encode they must be the same floats.
    ours = code_thresholds()
    theirs = code_thresholds(linear_to_srgb8)
    np.testing.assert_array_equal(ours, theirs)
    assert np.all(np.diff(ours) > 0) and 0.0 < ours[0] < 0.001 and 0.99 < ours[-1] < 1.0


def test_encode_equals_linear_to_srgb8_everywhere_it_steps():
    t = code_thresholds(linear_to_srgb8)
    # Both are monotone step functions: equal at every step and just below it means equal everywhere.
    probes = np.concatenate([t, np.nextafter(t, np.float32(0)), np.nextafter(t, np.float32(2)),
                             np.float32([0.0, -0.0, 1.0, -1.0, 2.0, 1e-30, 1e-45, np.inf, -np.inf])]).astype(np.float32)
    np.testing.assert_array_equal(encode_srgb8(probes), linear_to_srgb8(probes))
    assert encode_srgb8(np.float32([0.5]))[0] == 188  # sRGB encode of mid-grey linear 0.5


def test_encode_of_a_frame():
    rng = np.random.default_rng(0)
    frame = (rng.random((90, 160, 3), dtype=np.float32) ** 2.4 * 1.2 - 0.05).astype(np.float32)
    out = encode_srgb8(frame)
    assert out.dtype == np.uint8 and out.shape == frame.shape
    np.testing.assert_array_equal(out, linear_to_srgb8(frame))
