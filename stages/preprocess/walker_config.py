"""Configs of walker detection, selection and pursuit (paper §IV, preprocessing).

One frozen dataclass per component (movers → `MoverConfig`, walker selection →
`WalkerSelectConfig`, head-and-torso pursuit → `PursuitConfig`), a docstring under every field.
Lengths are given as fractions of the processing raster's height (or of the walker's height)
wherever they should not depend on the resolution, so the defaults hold from 240 to 720 lines.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MoverConfig:
    """Foreground (mover) mask from the difference to the background and to the previous frame."""

    blur_sigma_px: float = 0.0
    """Gaussian pre-blur of frame, background and previous frame (processing px), for noisy
    video; 0 (the default) disables it: the edge-coverage step needs sharp edges, and the
    downscale to the processing raster already averages noise away."""
    tolerance_px: float = 0.3
    """Small-displacement tolerance (px): each channel's difference is reduced by this fraction
    of the background's local range (its 3×3 max − min), the most a shift of this many pixels
    can change a value across a sharp edge (twice that across a smooth ramp). It absorbs
    sub-pixel misregistration and resampling at background edges; 0 disables it. 0.3 kept
    the synthetic shots' silhouette IoU within 0.002 of no tolerance (0.5: 0.01 lower)."""
    high_sigmas: float = 5.0
    """Seed threshold, in robust noise sigmas of the difference image."""
    low_sigmas: float = 2.5
    """Growth threshold (hysteresis), in robust noise sigmas."""
    high_floor: float = 18.0
    """Lowest seed threshold, code values: noise estimates of clean video come out near zero."""
    low_floor: float = 7.0
    """Lowest growth threshold, code values."""
    edge_floor_fraction: float = 0.6
    """At the silhouette's edge a pixel may join it with a difference down to this fraction of
    the growth threshold, when it reaches half the local foreground contrast."""
    motion_sigmas: float = 4.0
    """Threshold on the difference to the (registered) previous frame, in its noise sigmas;
    motion seeds foreground inside the growth mask, and alone marks movers where the
    background is unknown."""
    motion_floor: float = 14.0
    """Lowest motion threshold, code values."""
    gain_compensation: bool = True
    """Scale the background by the frame's global gain (median ratio over background pixels)
    before differencing: absorbs slow global lighting change and auto exposure."""
    shadow_suppression: bool = False
    """Drop pixels that look like a cast shadow (darker than the background by a ratio in
    [shadow_min_ratio, shadow_max_ratio] in every channel alike). Off by default: on the
    Sports2D clip it also removed the walker's grey trousers."""
    shadow_min_ratio: float = 0.45
    """Darkest mean channel ratio (frame / background) still taken for a shadow."""
    shadow_max_ratio: float = 0.92
    """Brightest mean channel ratio taken for a shadow."""
    shadow_chroma_tolerance: float = 6.0
    """Largest deviation (code values) of any channel from the background dimmed by the mean
    ratio, for a shadow (a shadow dims all channels alike)."""
    close_radius_frac: float = 0.004
    """Radius of the morphological closing that joins the silhouette's pieces, as a fraction
    of the raster height (at least 1 px)."""
    max_hole_frac: float = 0.0015
    """Holes (background regions enclosed by foreground) smaller than this fraction of the
    raster area are filled; larger ones (between arm and torso, between the legs) are real."""
    min_blob_frac: float = 0.0004
    """Connected regions smaller than this fraction of the raster area are dropped (specks)."""
    sample_step: int = 8
    """Sampling step (pixels) for the robust noise and gain estimates."""


@dataclass(frozen=True)
class WalkerSelectConfig:
    """Linking blobs into tracks and choosing the walker by walking-like motion (not by size)."""

    gate_heights: float = 0.6
    """Largest distance between a track's predicted centroid and a blob's, in track heights."""
    max_gap_s: float = 0.5
    """A track not seen for longer than this (seconds) is closed."""
    velocity_window: int = 8
    """Observations used to estimate a track's velocity (reference pixels per frame)."""
    fragment_overlap: float = 0.5
    """An unmatched blob with at least this fraction of its bbox inside a track's predicted
    (slightly enlarged) bbox is a fragment of that track and is merged into it."""
    stack_gap: float = 0.1
    """Pieces of one silhouette: boxes overlapping in x with a vertical gap of at most this
    fraction of their joint height (legs split from the torso by a low-contrast stretch)."""
    merge_area_ratio: float = 1.4
    """A blob with more than this multiple of its track's usual area (and at least 80 % of the
    two tracks' areas together), also predicted to hold another track that was seen on its
    own just before, is taken as two movers that touch (shared by both tracks)."""
    min_track_s: float = 0.6
    """Tracks shorter than this (seconds of observations) are never the walker."""
    min_travel_heights: float = 1.0
    """Travel (in walker heights, reference frame) that earns full progression credit."""
    speed_range_hps: tuple[float, float] = (0.2, 1.6)
    """Plausible walking speeds, walker heights per second (a 1.7 m walker at 0.35–2.7 m/s)."""
    step_band_hz: tuple[float, float] = (1.2, 3.0)
    """Band of the step frequency (two steps per gait cycle) for the leg-width oscillation."""
    linearity_tolerance: float = 0.12
    """Scale of the RMS deviation from straight, steady progression, in heights."""
    vertical_tolerance: float = 0.06
    """Scale of the walker's head (box top) wobble: robust detrended spread, in heights."""
    size_tolerance: float = 0.2
    """Scale of the relative variation of the walker's height (robust detrended spread / height):
    loose, because a low-contrast part of the silhouette may come and go."""
    full_duration_s: float = 4.0
    """A track seen whole for this long earns full duration credit (√ of the fraction below)."""
    upright_aspect: tuple[float, float] = (0.9, 1.5)
    """Median box height/width below the first value scores 0, above the second 1 (a walking
    person is upright even with legs apart; a car is wide)."""
    periodic_weight: float = 0.5
    """Share of the walking score that the leg periodicity can take away when absent."""
    stitch_heights: float = 0.5
    """Largest gap (heights) between the walker's extrapolated line and another track's
    positions for that track to be joined to the walker (a walker split by an occlusion)."""
    solid_close_frac: float = 0.013
    """Radius of the closing that joins the walker's own mask into one silhouette, as a fraction
    of its height (`silhouette.solid_silhouette`): 2 px for a walker 157 px tall. Her grey shirt
    in front of the grey wall breaks the real Sports2D mask into pieces with cracks; a closing
    cannot tell a crack from a true concavity (armpit, crotch), so the radius is a trade:
    measured after the whole capture (`bench/silhouette_iou.py`, tests/test_resynthesis.py),
    real silhouette IoU / synthetic walker-box PSNR are 0.722 / 28.38 dB at 0 (no closing),
    0.766 / 28.04 dB at 0.013 and 0.777 / 27.68 dB at 0.018 (the 0 and 0.018 synthetic figures
    with the texture limits then at 85° / 2 cm, which moved them by under 0.1 dB). Reproduce
    with `walkcap capture VIDEO -o RUN --set preprocess.walker.solid_close_frac=F`. 0 turns
    it off."""
    solid_hole_frac: float = 0.05
    """Holes in the walker's silhouette smaller than this fraction of its area are filled
    (camouflage); larger ones (between the legs, between an arm and the torso) stay open."""


@dataclass(frozen=True)
class PursuitConfig:
    """Head-and-torso pursuit: one 4-parameter similarity per frame (rotation, scale, shift)."""

    region_top: float = 0.0
    """Top of the head+torso region, as a fraction of the silhouette height from its top."""
    region_bottom: float = 0.47
    """Bottom of the head+torso region (the hip line of a standing adult is 0.47 H from the
    top of the head), fraction of the silhouette height from its top."""
    region_half_width: float = 0.16
    """Half width of the region about the torso axis, fraction of the silhouette height:
    wide enough for the shoulders and the back/chest outline, narrow enough to leave out
    most of the swinging arms' reach."""
    margin_px: int = 3
    """Band outside the silhouette kept in the template (processing px), so that its outline
    (the strongest cue on plain clothing) constrains the fit."""
    torso_centre: float = 0.326
    """The reference point (torso centre: midway between shoulder and hip lines) below the top
    of the head, fraction of the silhouette height."""
    mask_weight: float = 0.6
    """Weight of the silhouette channel against the intensity channel (both in [0, 1])."""
    scale_prior: float = 0.5
    """Weight of the pull of the scale towards the silhouette's height ratio (fully visible
    frames), relative to the image data's own information on the scale; 0 disables it."""
    levels: int = 2
    """Pyramid levels of the coarse-to-fine fit."""
    iterations: int = 12
    """Gauss–Newton iterations per level, at most."""
    converge_px: float = 0.05
    """Stop when the region's corners move less than this (px at that level)."""
    min_score: float = 0.6
    """Below this normalised correlation the fit is rejected and the silhouette fallback used."""
    refresh_score: float = 0.7
    """The template is refreshed from a frame whose match scored below this (but was kept),
    when the silhouette confirms the pose (`refresh_agreement`); 0 never refreshes."""
    refresh_agreement: float = 0.05
    """A refresh needs the fit's scale within this fraction of the silhouette's height ratio
    and its reference point within this fraction of the walker's height of the silhouette's."""
    drift_px: float = 1.5
    """A refreshed template's answer is replaced by the first template's refinement of it when
    the two differ by at most this much (region corners, px)."""
    refresh_every: int = 0
    """Also refresh every this many frames (0: only on a low score)."""
    stable_frames: int = 5
    """The template frame is the first of this many consecutive fully visible frames whose
    height is within `stable_height_tolerance` of the track's median height."""
    stable_height_tolerance: float = 0.1
    """Relative height tolerance for the template frame."""
    template_skip: float = 0.15
    """The template frame is looked for after this fraction of the walker's visible span (its
    entry, often from behind scenery); frames before it are pursued backwards."""
    template_search: int = 30
    """Frames after the first clear one among which the template frame is chosen (the most
    solid head+torso silhouette); they are buffered (cropped) meanwhile."""
    backfill_frames: int = 90
    """Frames before the template frame kept (cropped around the walker) and pursued backwards
    once the template exists; older ones are dropped (bounded memory)."""
    robust_c: float = 3.0
    """Tukey-like down-weighting of residuals beyond this many robust sigmas (the swinging arms
    and passing distractors)."""
    min_sigma: float = 0.02
    """Floor of the robust residual scale (channel units, 0–1)."""
