"""Config of the recognize stage (Cheng & Moura §V): one frozen dataclass, a docstring per field.

Pixel quantities are CANONICAL pixels: every frame's walker region is resampled to a fixed
raster in which the walker stands `canonical_body_px` pixels tall (see
`stages.recognize.model_walker.CanonicalFrame`), so one set of model templates serves every
frame whatever the camera's zoom, distance or roll. Pose p is the normalized gait cycle
position of the gait prior (p = 0 left heel strike; schemas.gait).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RecognizeConfig:
    """Gait period and phase by contour matching against the model walker (paper §V)."""

    poses: int = 64
    """P, the number of model walkers, at poses p = i / P (paper §V renders the model walker
    over p ∈ [0, 1)). With sub-pose (parabolic) interpolation of the similarity peak, 64
    poses put the quantisation error (< 0.2 % of a cycle) well below what the fit needs."""

    canonical_body_px: float = 80.0
    """Height of the walker (its assumed standing height) in canonical pixels. The paper
    matches at the video's own resolution; we resample every frame's walker to this size so
    that the P templates are rendered once. 80 px keeps a leg ~40 px long: edges localise to
    a pixel, and a frame costs ~7000 canonical pixels."""

    alpha_px: float = 1.5
    """α: decay length of the distance map Γ_M (eq. 5), canonical pixels. Γ_M(x) =
    exp(-d(x) / α) where d is the distance from x to the nearest model edge: a data edge
    exactly on a model edge counts 1, one α away counts 1/e. Small α discriminates poses
    sharply; large α tolerates a model whose shape differs from the walker's."""

    delta_gamma_px: float = 4.0
    """δΓ: truncation radius of the distance map (eq. 5), canonical pixels: Γ_M = 0 beyond it,
    so data edges farther than δΓ from every model edge (clutter, texture) add nothing."""

    beta_px: float = 1.2
    """β: standard deviation of the Gaussian that blurs the model walker before its gradient
    orientation is taken (phase map Φ_M, eq. 6), canonical pixels; the data image is blurred
    the same way for Φ_D so that both orientations are measured at the same scale."""

    delta_phi_deg: float = 30.0
    """δΦ: phase-filter tolerance (eq. 8), degrees. A data edge pixel counts only where its
    gradient orientation is within δΦ of the model's, modulo 180° (the contrast polarity
    between walker and background is unknown and may change along the contour)."""

    orientation_bins: int = 12
    """Data orientations are quantised into this many bins over [0°, 180°) so that the
    phase-filtered similarity becomes a table look-up (bin width 15°, well under δΦ)."""

    canny_low: float = 0.35
    """Canny hysteresis low threshold, as a fraction of the frame's reference gradient
    magnitude (the 90th percentile inside the walker's region): contrast-invariant."""

    canny_high: float = 0.7
    """Canny hysteresis high threshold, same unit as `canny_low`."""

    shift_radius_px: int = 3
    """Translation search (eq. 8 is maximised over small shifts of the model walker): every
    integer shift within this radius, canonical pixels, to absorb errors in the projected
    root (torso centre) of the preprocess root track."""

    coarse_poses: int = 8
    """First stage of the translation search: every shift is tried against this many evenly
    spaced poses to find each frame's best shift; then only its 3×3 neighbourhood is searched
    against all P poses (the walker's position hardly depends on its pose)."""

    use_masks: bool = True
    """Restrict data edges to the walker's mask from preprocess (dilated by
    `mask_dilate_px`); when false or absent, to the union of all model silhouettes."""

    mask_dilate_px: int = 3
    """Dilation of the walker mask, canonical pixels: the silhouette edge lies on the mask's
    border and must stay inside the region."""

    clutter_correction: bool = True
    """Subtract from s the similarity that the frame's own edge density would give by chance
    (edge density in the region × the template's Γ mass × the phase filter's pass rate).
    Without it poses with long contours (legs apart) collect more clutter and win."""

    internal_edges: bool = True
    """Model edges include occlusion contours between limb chains (the near arm over the
    torso, the near leg over the far leg), not only the silhouette. These are what tell pose
    p from its mirror p + 0.5 (left/right ambiguity); see stages.recognize.posture_fit."""

    symmetric_trunk: bool = True
    """Match against model walkers whose trunk lean is averaged over the two steps, so pose
    p + ½ is exactly pose p with the sides swapped and the left/right choice rests on the
    occlusion and perspective cues only (the prior's mean trunk lean differs by ~1° between
    the steps: an artefact of the mocap average, not something a walker shows reliably). The
    fitted animation still uses the prior's own curves."""

    perspective: bool = True
    """Render templates with the shot's perspective: the near side's parts are slightly
    larger and, seen from above the hips, their feet lower in the image than the far side's
    (a second left/right cue). False: orthographic side view."""

    obliquity_step: float = 0.15
    """Templates are rendered for the walker seen obliquely: frames are grouped by their
    obliquity (tan of the angle between the line of sight and the walker's lateral axis, i.e.
    how far ahead or behind the camera is per metre of distance) rounded to this step, and
    each group gets its own P templates. Seen obliquely, near limbs shift forward or back
    against far ones (≈ 1 px per 0.1 at the arms): without this, a static camera's view of a
    walker near the frame edges biases the pose. 0 renders one set for the median view."""

    period_range_s: tuple[float, float] = (0.7, 2.0)
    """Gait periods (one full cycle, two steps) searched by the line fit (eq. 9), seconds.
    Adult walking cycles last about 0.9–1.3 s; the margin admits slow and brisk walks."""

    fit_tolerance: float = 0.06
    """Robust line fit (eq. 9): Tukey biweight cut-off on the residual p_sim - p_fit, in
    cycles. Frames off by more (occlusion, a wrong similarity peak) get zero weight."""

    min_edges: int = 40
    """Frames with fewer data edge pixels in the walker's region are not used in the fit
    (the walker is absent, hidden or too small)."""

    shape_fit: bool = True
    """Fit, once per shot, what the gait prior does not say and the posture does not change
    (stages.recognize.shape_fit): each part group's in-plane width (the walker's clothes and
    build; left and right share one) and, per frame, a small correction of the torso centre
    (the root track's error), both maximising the model silhouette's overlap with the walker
    mask. The posture stays Θ_M(p_fit(k)). Needs the walker masks; off without them."""

    shape_frames: int = 48
    """Frames (evenly spaced over those the gait line fitted) the width fit uses: bounds its
    cost and memory, not its result much (the widths are one set per shot)."""

    width_range: tuple[float, float] = (0.7, 2.0)
    """Admissible in-plane width scales of a part (1: the body model's)."""

    root_search_px: int = 2
    """Placement in the shape fit: each frame's model translation is searched within this
    radius (canonical pixels) of eq. 8's translation at p_fit(k), maximising the silhouette
    overlap (so that the widths are not made to cover the root track's errors); 0 keeps eq. 8's
    translation."""

    root_correction: str = "off"
    """What the shape fit's model translations move in the root track: "off" (the root track
    stays preprocess's), "shot" (one constant offset, the median over the fitted frames),
    "frame" (every frame's own translation, interpolated over frames without a usable mask).
    On the Sports2D clip they raise recognition's own silhouette IoU (0.62 off, 0.64 shot,
    0.66 frame) but the track stage, whose own torso-centre correction is regularised towards
    this root, ends lower from them (0.761 off, 0.755 shot, 0.757 frame): off by default."""

    batch_frames: int = 32
    """Frames processed together (one tensor batch); bounds memory, not results."""

    device: str = "auto"
    """torch device: auto (cuda when present, else cpu), cpu, or cuda[:N]."""

    threads: int = 1
    """CPU threads for torch while the stage runs (restored afterwards); 0 keeps torch's own
    setting. A batch is small (~200 k canonical pixels): intra-op threading gains little and,
    when other processes share the cores, its synchronisation costs tens of times more than it
    saves (measured here)."""

    def __post_init__(self) -> None:
        if self.poses < 8:
            raise ValueError(f"poses {self.poses}: need at least 8")
        if not 24.0 <= self.canonical_body_px <= 400.0:
            raise ValueError(f"canonical_body_px {self.canonical_body_px}: need 24..400")
        if self.alpha_px <= 0 or self.delta_gamma_px <= 0 or self.beta_px <= 0:
            raise ValueError("alpha_px, delta_gamma_px and beta_px must be positive")
        if not 0.0 < self.delta_phi_deg <= 90.0:
            raise ValueError(f"delta_phi_deg {self.delta_phi_deg}: need 0 < δΦ ≤ 90")
        if self.orientation_bins < 4:
            raise ValueError(f"orientation_bins {self.orientation_bins}: need at least 4")
        if not 0.0 < self.canny_low < self.canny_high:
            raise ValueError("need 0 < canny_low < canny_high")
        if self.shift_radius_px < 0 or self.mask_dilate_px < 0:
            raise ValueError("shift_radius_px and mask_dilate_px must be >= 0")
        lo, hi = self.period_range_s
        if not 0.1 <= lo < hi:
            raise ValueError(f"period_range_s {self.period_range_s}: need 0.1 <= low < high")
        if not 0.0 < self.fit_tolerance < 0.25:
            raise ValueError(f"fit_tolerance {self.fit_tolerance}: need 0 < t < 0.25 cycles")
        if self.obliquity_step < 0:
            raise ValueError("obliquity_step must be >= 0")
        if self.coarse_poses < 1 or self.threads < 0:
            raise ValueError("coarse_poses must be >= 1 and threads >= 0")
        if self.shape_frames < 3 or self.root_search_px < 0:
            raise ValueError("shape_frames must be >= 3 and root_search_px >= 0")
        if self.root_correction not in ("off", "shot", "frame"):
            raise ValueError(f"root_correction {self.root_correction!r}: one of 'off', 'shot', 'frame'")
        if not 0.0 < self.width_range[0] <= 1.0 <= self.width_range[1]:
            raise ValueError(f"width_range {self.width_range}: need 0 < low <= 1 <= high")
        if self.batch_frames < 1:
            raise ValueError("batch_frames must be >= 1")
