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

    max_view_angle_deg: float = 85.0
    """A texel contributes from a frame only if its surface normal is within this angle of the
    direction to the camera: grazing views smear one pixel over many texels. The flanks of the
    thin parts are seen mostly at grazing angles, though: on the real Sports2D clip 85° gave
    0.06 dB more walker-box PSNR than 75° (60°: 0.10 dB less, 89°: the same as 85°), and on
    the synthetic panzoom capture 0.07 dB more (both measured as tests/test_resynthesis.py does)."""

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

    occlusion_tolerance_m: float = 0.02
    """A texel is hidden when another part's surface lies in front of it on the same pixel by
    more than this (metres). Where two parts meet (hip, shoulder) their surfaces cross and
    either may show; the tracked pose is also a few centimetres off in depth. On the real clip
    0.005, 0.01, 0.02 and 0.04 m gave walker-box PSNR 23.94, 23.97, 23.98 and 23.99 dB: 2 cm is
    about an arm's radius, past which a texel behind a limb would take the limb's colour."""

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
        if self.occlusion_tolerance_m < 0:
            raise ValueError(f"texture.occlusion_tolerance_m must be ≥ 0, got {self.occlusion_tolerance_m}")
        if not 0.0 <= self.min_observed_fraction < 1.0:
            raise ValueError(f"texture.min_observed_fraction must be in [0, 1), got {self.min_observed_fraction}")
        if not 0 <= self.mask_erosion_px <= 10:
            raise ValueError(f"texture.mask_erosion_px must be 0 … 10, got {self.mask_erosion_px}")
