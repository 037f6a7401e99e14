"""Config of the track stage (Cheng & Moura §VI): one frozen dataclass, a docstring per field.

Angles are in degrees here (radians inside the cores); pixel quantities are pixels of the
PROCESSING raster (the frames the stage sees). θ follows schemas.kinematics: the in-plane
angle of each joint relative to its rest pose, counter-clockwise seen from the walker's right.
"""

from __future__ import annotations

from dataclasses import dataclass

ROBUST_LOSSES = ("huber", "tukey")
TEMPLATE_REFRESH = ("frame", "anchor", "first")


@dataclass(frozen=True)
class TrackConfig:
    """Articulated tracking of every body part by chain-wise Gauss-Newton (paper §VI)."""

    levels: int = 2
    """Coarse-to-fine levels. Level l samples the frame blurred by a Gaussian of σ = 2^l − ½
    pixels (level 0 is the frame itself): a blur-pyramid without resampling, so sample points
    keep full-resolution coordinates and Jacobians at every level."""

    iterations: int = 3
    """Gauss-Newton iterations per chain stage and level (eq. 27 iterated)."""

    converge_px: float = 0.3
    """A chain stage's Gauss-Newton iterations stop early once the last step moved none of its
    outline points by more than this (pixels, either coordinate). The torso's steps, and most
    at the fine level, fall below it within one or two iterations; the limbs' (ICP-like, each
    step about half the last) mostly do not. On the Sports2D clip 22 % fewer iterations; the
    rendered-silhouette IoU 0.758 → 0.774, walker box 24.05 → 24.08 dB; the four synthetic BVH
    shots' median joint error 45.2–47.1 % → 44.6–47.3 % below recognition's."""

    outer_passes: int = 2
    """Passes over the chain order (torso+head, front limbs, back limbs) per frame at each coarse
    level (level ≥ 1): the torso is re-solved once the limbs have moved (the chains share the
    hips and shoulders)."""

    fine_passes: int = 1
    """The same at the finest level (level 0), which starts from the coarse levels' pose: there
    the torso has settled (its steps are a tenth of a pixel) and one pass refines the limbs.
    2 → 1 on the Sports2D clip: walker box 24.08 → 24.10 dB, rendered-silhouette IoU 0.774 →
    0.760, a sixth less CPU; the four synthetic BVH shots' median joint error 44.6–47.3 % →
    43.0–47.6 % below recognition's."""

    sample_spacing_px: float = 1.5
    """Spacing of the sample points on and inside each part, in pixels at the shot's median
    walker scale (the points are laid out once in part-local metres)."""

    interior_margin_px: float = 1.0
    """Brightness samples stay this far inside a part's outline, so a small pose error does not
    put them on the background."""

    occlusion_margin_px: float = 1.0
    """A brightness sample counts as hidden when it lies within this distance of (or inside) a
    nearer part's outline."""

    template_refresh: str = "anchor"
    """When a brightness template (each interior point's grey value) is renewed: 'frame' (every
    frame the point is visible: the paper's frame-to-frame constancy, which lets errors add up
    from frame to frame), 'anchor' (when first seen and at every anchor frame of the layer
    below: the paper's refreshed templates; between anchors errors cannot accumulate), or
    'first' (only when first seen)."""

    brightness_weight: float = 0.1
    """Weight of the brightness-constancy residuals (eqs. 21–26), each divided by the frame's
    robust intensity spread (MAD) so that the weight is contrast-free. There are about twice
    as many interior points as outline points; at weight 1 brightness dominates and its
    frame-to-frame errors add up (on the synthetic BVH shots the median joint error rose from
    0.96 % to 1.35 % of the leg), at 0 the arms lose the texture that places them in front of
    the torso (arm angle error 2.3° → 3.8°). Between, 0.2 → 0.1: the four synthetic BVH shots'
    median joint error 38.8–47.2 % → 45.2–47.1 % below recognition's (their templates, renewed
    from frames whose pose is a little off, had pulled the whole walker ~0.5 px down on the
    panzoom shot); the real clip's rendered-silhouette IoU 0.767 → 0.777, walker box 24.07 →
    24.05 dB."""

    silhouette_weight: float = 1.0
    """Weight of the silhouette residuals (model outline → mask contour by the mask's signed
    distance, and mask contour → nearest model outline point), each in units of
    `silhouette_scale_px`. Brightness constancy alone drifts: errors add up frame to frame and
    a uniformly coloured limb has no interior texture to lock on to. The walker mask from
    preprocess is an absolute, drift-free measurement of where the outline is."""

    silhouette_scale_px: float = 1.0
    """Pixels of silhouette distance that weigh as much as one intensity spread."""

    max_contour_px: float = 12.0
    """Mask-contour points farther than this from every model outline point are ignored (mask
    noise, a bag, a shadow, another mover touching the mask)."""

    contour_points: int = 400
    """At most this many mask-contour points per frame (evenly subsampled)."""

    robust: str = "huber"
    """Robust loss of the image residuals (IRLS weights): 'huber' or 'tukey'."""

    huber_k: float = 1.5
    """Huber threshold, in robust spreads."""

    tukey_c: float = 4.685
    """Tukey biweight cut-off, in robust spreads."""

    prior_sigma_deg: tuple[float, ...] = (3.0, 6.0, 10.0, 12.0, 10.0, 12.0, 6.0, 7.0, 10.0, 6.0, 7.0, 10.0)
    """Per joint (joint order), σ of the Gaussian prior that pulls θ towards Θ_fit(k) (the layer
    below: recognize's posture at the fitted pose). Small for the torso, whose lean the prior
    knows well; large for the arms and feet, whose swing differs most between walkers."""

    smooth_sigma_deg: float = 3.0
    """σ of the temporal prior: the deviation θ(k) − Θ_fit(k) stays close to the previous
    frame's (a walker's own style persists), which also carries occluded limbs through."""

    root_sigma_m: float = 0.08
    """σ of the prior on the torso-centre correction (u, v) in the walker's plane, metres."""

    root_smooth_m: float = 0.01
    """σ of the change of the torso-centre correction from one frame to the next, metres."""

    step_limit_deg: float = 12.0
    """Largest change of any joint angle in one Gauss-Newton step (a trust region)."""

    joint_limits_deg: tuple[tuple[float, float], ...] = (
        (-25.0, 25.0),    # torso: lean back (+) / forward (−)
        (-35.0, 35.0),    # head
        (-70.0, 90.0),    # l_upper_arm: shoulder extension / flexion
        (-5.0, 150.0),    # l_forearm: elbow flexion (no hyperextension)
        (-70.0, 90.0),    # r_upper_arm
        (-5.0, 150.0),    # r_forearm
        (-40.0, 80.0),    # l_thigh: hip extension / flexion
        (-140.0, 5.0),    # l_shank: knee flexion is negative θ
        (-45.0, 35.0),    # l_foot: plantar / dorsiflexion
        (-40.0, 80.0),    # r_thigh
        (-140.0, 5.0),    # r_shank
        (-45.0, 35.0),    # r_foot
    )
    """Joint limits (degrees, θ convention), enforced by projecting every Gauss-Newton step:
    anatomical ranges of motion, wide enough for any walk."""

    min_mask_px: int = 50
    """Frames whose walker mask has fewer pixels are not tracked (the posture is carried over
    from the neighbours as Θ_fit plus the last deviation)."""

    skip_cut_masks: bool = True
    """Do not measure frames whose walker mask touches the image border: the walker is cut by
    the frame edge, and the chains of the missing side get pulled onto the part that shows
    (seen on the Sports2D clip as she leaves the frame). Such frames carry the posture. Frames
    that preprocess flags as not fully visible for other reasons (a tree in front) are still
    measured: the robust weights and the priors carry them."""

    mask_area_ratio: tuple[float, float] = (0.35, 3.0)
    """Frames are measured only where the mask's area over the model silhouette's (at the
    initial posture) lies in this range: a fragment of the walker or a merge with another mover
    is not a silhouette to fit."""

    carry_decay: float = 0.9
    """Per unmeasured frame, the deviation from Θ_fit carried over is multiplied by this: after
    a gap the posture fades back to the prior's instead of freezing the last measurement."""

    search_phase: bool = True
    """Before the refinement, try the whole posture at nearby phases of the gait model,
    Θ_M(p(k) + δ) for δ on a grid (search.phase_search), scored by silhouette IoU: a walker's
    steps drift from the recognised straight-line phase. Needs the layer below to be
    recognize's (Θ_fit = Θ_M(p)); otherwise skipped."""

    phase_search_range: float = 0.12
    """Largest |δ| tried, cycles."""

    phase_search_step: float = 0.02
    """Grid step of δ, cycles."""

    phase_sigma: float = 0.06
    """σ of the prior on δ (cycles): the recognised phase is usually right to a few percent."""

    phase_smooth_sigma: float = 0.04
    """σ of the change of δ from the previous frame, cycles."""

    phase_weight: float = 0.02
    """Weight of the two phase priors against the IoU (an IoU of 0.02 per σ²)."""

    search_limbs: bool = True
    """Before the refinement, move each limb chain to the best of a grid of proximal (shoulder,
    hip) and middle (elbow, knee) joint offsets, scored by the region gain of its area against
    the mask (search.limb_search): Gauss-Newton cannot pull a limb out of the torso's
    silhouette, where no outline of it is seen."""

    search_proximal_deg: tuple[float, ...] = (-40.0, -32.0, -24.0, -16.0, -8.0, 0.0, 8.0, 16.0, 24.0, 32.0, 40.0)
    """Offsets of the proximal joint tried, degrees."""

    search_middle_deg: tuple[float, ...] = (-30.0, -15.0, 0.0, 15.0, 30.0)
    """Offsets of the middle joint tried (with every proximal one), degrees."""

    search_outside_cost: float = 1.0
    """λ: the cost of a model pixel outside the mask against the gain of covering a mask pixel
    (1 keeps the score the change of |model ∩ mask| − |model \\ mask|, an IoU proxy)."""

    search_prior_deg: float = 15.0
    """σ of the limb search's prior towards the prior mean, degrees."""

    search_prior_px: float = 30.0
    """Pixels of area one σ² of the limb search's prior costs."""

    search_spacing_px: float = 2.0
    """Spacing of the limb search's area sample points, pixels at the median walker scale."""

    search_blur_px: float = 1.0
    """σ of the blur of the limb search's gain map (smooths the score over candidates)."""

    estimate_widths: bool = True
    """Measure each part's in-plane width on the mask while tracking and scale the model's
    parts to it (shape): clothes and build differ from the body model's. The scales are
    authored as the part meshes of this stage's layer."""

    width_limits: tuple[float, float] = (0.7, 1.5)
    """Every width scale is clipped to this range. A scale widens a whole tapered part, while
    clothes widen one end (a T-shirt sleeve the shoulder, not the elbow): on the real Sports2D
    clip the upper arm's measurement ran to 1.8, where its elbow end covers background. At a
    cap of 1.5 the silhouette IoU rose 0.761 → 0.778 and the walker-box PSNR 23.76 → 23.88 dB
    (the torso's 1.45 and the head's 1.20 stay below it)."""

    width_frames: int = 60
    """Measurements kept per width group; then its scale is final."""

    width_min_frames: int = 3
    """A width group keeps the body model's width until it has this many measurements."""

    width_min_points: int = 3
    """Fewest union-boundary outline points on each flank of a part for it to be measured."""

    alpha0_frames: float = 2.0
    """α0: the anchor search radius around each AR(1)-predicted anchor (eq. 10), frames."""

    anchor_patch_px: int = 48
    """Height of the walker-centred silhouette patch compared (SSD) in the anchor search."""

    def __post_init__(self) -> None:
        if self.robust not in ROBUST_LOSSES:
            raise ValueError(f"robust {self.robust!r}; valid: {', '.join(ROBUST_LOSSES)}")
        if self.template_refresh not in TEMPLATE_REFRESH:
            raise ValueError(f"template_refresh {self.template_refresh!r}; valid: {', '.join(TEMPLATE_REFRESH)}")
        if self.levels < 1 or self.iterations < 1 or self.outer_passes < 1 or self.fine_passes < 1:
            raise ValueError("levels, iterations, outer_passes and fine_passes must be >= 1")
        if len(self.prior_sigma_deg) != 12 or min(self.prior_sigma_deg) <= 0:
            raise ValueError("prior_sigma_deg needs 12 positive values (joint order)")
        if len(self.joint_limits_deg) != 12 or any(lo >= hi for lo, hi in self.joint_limits_deg):
            raise ValueError("joint_limits_deg needs 12 (low, high) pairs with low < high")
        if self.sample_spacing_px <= 0 or self.silhouette_scale_px <= 0:
            raise ValueError("sample_spacing_px and silhouette_scale_px must be positive")
        if not 0 <= self.carry_decay <= 1:
            raise ValueError("carry_decay must be in [0, 1]")
        if not 0 < self.mask_area_ratio[0] < self.mask_area_ratio[1]:
            raise ValueError("mask_area_ratio must be (low, high) with 0 < low < high")
        if self.alpha0_frames < 0:
            raise ValueError("alpha0_frames must be >= 0")
        if self.phase_search_step <= 0 or self.phase_search_range < 0 or min(self.phase_sigma, self.phase_smooth_sigma) <= 0:
            raise ValueError("phase_search_step, phase_sigma and phase_smooth_sigma must be > 0, phase_search_range >= 0")
        if not self.search_proximal_deg or not self.search_middle_deg:
            raise ValueError("search_proximal_deg and search_middle_deg need at least one offset each")
        if self.search_spacing_px <= 0 or self.search_prior_deg <= 0:
            raise ValueError("search_spacing_px and search_prior_deg must be positive")
        if not 0 < self.width_limits[0] <= 1.0 <= self.width_limits[1]:
            raise ValueError("width_limits must be (low, high) with 0 < low <= 1 <= high")
        if self.width_frames < 1 or self.width_min_frames < 1 or self.width_min_points < 1:
            raise ValueError("width_frames, width_min_frames and width_min_points must be >= 1")
