"""renders.silhouette.render_with_silhouettes: the stage's image and its walker silhouette from
one render per frame (what `walkcap compare` uses on the JIT variants) agree with the two
separate renders they replace."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import UsageError
from renders.render import render_frames
from renders.silhouette import render_silhouettes, render_with_silhouettes
from renders.variants import probe_variant
from tests.support.stages import make_stage

pytestmark = pytest.mark.skipif(not probe_variant("llvm_ad_rgb").works, reason="llvm_ad_rgb does not work here")

SPP = 8


@pytest.fixture(scope="module")
def stage(tmp_path_factory):
    return make_stage(tmp_path_factory.mktemp("one_pass") / "stage", frames=3, pan=True)


def test_one_pass_image_and_silhouette_match_the_two_renders(stage):
    report: dict = {}
    both = list(render_with_silhouettes(stage, spp=SPP, variant="llvm_ad_rgb", report=report))
    images = list(render_frames(stage, spp=SPP, variant="llvm_ad_rgb"))
    masks = list(render_silhouettes(stage, spp=SPP, variant="llvm_ad_rgb"))
    assert report["variant"] == "llvm_ad_rgb" and "UnlitCoverage" in report["integrator"]
    assert [k for k, _, _ in both] == [k for k, _ in images] == [0, 1, 2]
    for (_, image, silhouette), (_, want_image), (_, want_mask) in zip(both, images, masks):
        assert image.shape == want_image.shape and image.dtype == np.float32
        # Same samples, same texels: equal to a float rounding of the film's sum.
        np.testing.assert_allclose(image, want_image, rtol=0, atol=1e-6)
        assert silhouette.dtype == bool and silhouette.shape == want_mask.shape
        assert 0.01 < silhouette.mean() < 0.3  # the walker, not the background
        # The same threshold of the same hit fraction: the same pixels (the background never
        # hides this walker, so the two-pass silhouette's removing it changes nothing).
        np.testing.assert_array_equal(silhouette, want_mask)
    assert not (both[0][2] == both[2][2]).all()  # it walks


def test_scalar_variant_is_refused(stage):
    with pytest.raises(UsageError, match="JIT variant"):
        render_with_silhouettes(stage, frames=range(1), spp=1, variant="scalar_rgb")
