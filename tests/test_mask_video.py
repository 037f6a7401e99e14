"""Lossless per-frame mask files."""

import hashlib

import numpy as np
import pytest

from pipeline.mask_video import MaskWriter, iter_masks


def test_masks_round_trip_exactly_and_deterministically(tmp_path):
    rng = np.random.default_rng(0)
    masks = [rng.random((36, 50)) > 0.7 for _ in range(7)]
    digests = []
    for name in ("a.mkv", "b.mkv"):
        with MaskWriter(tmp_path / name, 50, 36, 30.0) as mw:
            for m in masks:
                mw.write(m)
        digests.append(hashlib.sha256((tmp_path / name).read_bytes()).hexdigest())
    back = list(iter_masks(tmp_path / "a.mkv"))
    assert len(back) == 7 and all(np.array_equal(a, b) for a, b in zip(masks, back))
    assert digests[0] == digests[1]


def test_a_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(ValueError):
        with MaskWriter(tmp_path / "m.mkv", 10, 10, 25) as mw:
            mw.write(np.zeros((10, 10), bool))
            mw.write(np.zeros((5, 5), bool))
    assert list(tmp_path.iterdir()) == []
