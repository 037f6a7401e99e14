"""Config of the texture stage (Cheng & Moura §VII): one frozen dataclass, a docstring per field.

Pixel quantities are pixels of the PROCESSING raster (the frames the stage sees).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TextureConfig:
    """Per-part texture recovery from the tracked walker."""

    size: int = 128
    """Side of each part's square texture, texels. At the default processing size (640 px) a
    1.7 m walker is ~250 px tall, and a torso's visible half-circumference is ~70 px, so 128
    texels around the whole section already sample it finer than the video does."""

    max_view_angle_deg: float = 75.0
    """A texel contributes from a frame only if its surface normal is within this angle of the
    direction to the camera: grazing views smear one pixel over many texels, and mix a thin
    part's flank with its neighbours'. 85° measured 0.06 dB more walker-box PSNR on the real
    clip, but on exactly painted parts (tests/test_texture_core.py) the forearms' texels went
    wrong: re-rendering the shot's own views does not see that, a remix would."""

    view_weight_power: float = 0.0
    """A sample's weight is cos(view angle) to this power (> 0: frontal views count most). 0,
    equal weights, makes each texel the least-squares fit to every frame that shows it, which is
    what re-rendering the shot is judged on (power 2 measured ≤ 0.05 dB lower walker-box PSNR
    on the synthetic panzoom BVH capture)."""

    anchor_weight: float = 1.0
    """Weight of samples from anchor and complement-anchor frames relative to the others. The
    paper takes the templates from those frames only (the limbs are spread apart there, so
    least occluded); here every frame counts and the occlusion test decides, so the default
    is 1 (2 made no measurable difference)."""

    frame_weight_power: float = 4.0
    """Robust merge across frames: after a first, plain pass, each frame's samples weigh
    (RMS of their residuals against the merged texture)^−power, and the merge is redone
    `reweight_passes` times. A frame whose walker departs from the texture as a whole (a pose
    off by a few pixels smears every part; the light on her changes as she walks from sun to
    shade, ±10 % per channel on the real clip) then pulls the texture less than the frames
    that agree. Real clip walker-box PSNR (fully visible frames), 3 passes: power 0 (the plain
    mean) 23.76 dB, 2 (inverse variance) 23.98, 3 24.02, 4 24.07 (whole frame 30.67 → 30.61);
    synthetic panzoom BVH capture 28.08 → 28.21 dB at 4. Per-part instead of per-frame
    residuals did worse (23.91 at power 2): the light changes the whole walker at once. 0: the
    plain mean, one pass."""

    reweight_passes: int = 3
    """How many reweighted merges follow the plain one when `frame_weight_power` > 0 (each
    reads back the samples the first pass kept in a temporary file, not the shot: memory stays
    O(texels)). Real clip at power 4: 1 pass 24.00 dB, 3 passes 24.07."""

    frame_gain: bool = True
    """Measure each frame's light on the walker as a gain per channel on the merged texture
    (the median ratio of its samples to their texels) and author the gains as time samples of
    walkcap:walker:lightGain, which the renderer applies to her parts, so a render shows her in
    each frame's own light (sun and shade). Real clip, fully visible frames (`pytest -s
    tests/test_resynthesis.py`): walker box 24.10 → 24.22 dB median, +0.25 dB mean, better in
    84 of 89 frames; whole frame 30.66 → 30.73 dB; ΔE2000 7.20 → 6.63. Synthetic panzoom BVH
    capture (steady light, gains 0.96–1.01): walker box 28.007 → 28.016 dB. The samples are
    read back from the merge's temporary file (kept for this pass even without reweighting)."""

    gain_prior_samples: float = 2000.0
    """A frame's light gain is shrunk towards 1 as if this many more of its samples had matched
    the texture exactly: a frame that shows a few thousand texels (the walker entering, or
    mostly hidden) fits its gain to little, and mostly to what misregistration puts there. A
    whole walker gives 30 000–40 000 samples a frame at 640×360."""

    gain_interior_px: int = 2
    """A frame's light gain is measured on the samples at least this many pixels inside the
    walker mask: at the silhouette a pose a little off samples the background, whose colour is
    not the light on her."""

    occlusion_tolerance_m: float = 0.005
    """A texel is hidden when another part's surface lies in front of it on the same pixel by
    more than this (metres). Small: where two parts meet (hip, shoulder) their surfaces cross,
    and either may show. Larger tolerances (2 cm) let a limb lying against the torso paint its
    colour into the torso's texels behind it (exactly painted parts: the torso's exact texels
    fell from ≥ 80 % to 77 %), though the shot's own views hide it (+0.04 dB on the real clip)."""

    min_observed_fraction: float = 0.02
    """A part whose seen texels are fewer than this fraction of its texture counts as unseen
    (it takes its left/right counterpart's texture): a part glimpsed at a few texels along an
    occluder's edge would otherwise spread those mixed pixels over its whole texture."""

    mask_erosion_px: int = 0
    """Samples are taken only inside the walker mask eroded by this many pixels (a pixel at
    the mask's edge mixes walker and background). 0: the texels at the silhouette then fit the
    frames they are drawn over. Eroding by 1 px cost 0.2 dB of walker-box PSNR on the synthetic
    panzoom BVH capture, and 0.4 dB on the real clip together with power 2 and anchor weight 2."""

    def __post_init__(self) -> None:
        if not 8 <= self.size <= 2048:
            raise ValueError(f"texture.size must be 8 … 2048 texels, got {self.size}")
        if not 0.0 < self.max_view_angle_deg < 90.0:
            raise ValueError(f"texture.max_view_angle_deg must be in (0, 90), got {self.max_view_angle_deg}")
        if self.view_weight_power < 0:
            raise ValueError(f"texture.view_weight_power must be ≥ 0, got {self.view_weight_power}")
        if self.anchor_weight < 1.0:
            raise ValueError(f"texture.anchor_weight must be ≥ 1, got {self.anchor_weight}")
        if self.frame_weight_power < 0:
            raise ValueError(f"texture.frame_weight_power must be ≥ 0, got {self.frame_weight_power}")
        if self.gain_prior_samples < 0:
            raise ValueError(f"texture.gain_prior_samples must be ≥ 0, got {self.gain_prior_samples}")
        if not 0 <= self.gain_interior_px <= 10:
            raise ValueError(f"texture.gain_interior_px must be 0 … 10, got {self.gain_interior_px}")
        if not 0 <= self.reweight_passes <= 10:
            raise ValueError(f"texture.reweight_passes must be 0 … 10, got {self.reweight_passes}")
        if self.occlusion_tolerance_m < 0:
            raise ValueError(f"texture.occlusion_tolerance_m must be ≥ 0, got {self.occlusion_tolerance_m}")
        if not 0.0 <= self.min_observed_fraction < 1.0:
            raise ValueError(f"texture.min_observed_fraction must be in [0, 1), got {self.min_observed_fraction}")
        if not 0 <= self.mask_erosion_px <= 10:
            raise ValueError(f"texture.mask_erosion_px must be 0 … 10, got {self.mask_erosion_px}")
