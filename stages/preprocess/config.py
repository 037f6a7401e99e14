"""Configs of the preprocess stage's cores (paper §IV), one frozen dataclass per component,
gathered in `PreprocessConfig` (the `[preprocess]` section of a capture's settings).

Camera motion (`registration.py` → `RegistrationConfig`), the physical camera fitted to it
(`camera_fit.py` → `CameraFitConfig`) and the background mosaic (`mosaic.py` →
`MosaicConfig`) are here; movers, walker selection and pursuit are in `walker_config.py`, the
3-D placement's in `placement.py`. Pixel quantities are processing-raster pixels (the video downscaled so that its
long side is at most the stage's max size); the defaults are tuned for 240 to 720 lines.
"""

from __future__ import annotations

from dataclasses import dataclass

from stages.preprocess.placement import PlacementConfig
from stages.preprocess.walker_config import MoverConfig, PursuitConfig, WalkerSelectConfig


@dataclass(frozen=True)
class RegistrationConfig:
    """Background registration: frame k → frame 0 homographies (stages.preprocess.registration)."""

    max_corners: int = 250
    """Corners (Shi-Tomasi) detected in each keyframe and tracked into every frame that is
    registered against it; a few hundred fix 8 parameters with large redundancy."""
    corner_quality: float = 0.003
    """goodFeaturesToTrack quality level (fraction of the strongest corner's response)."""
    corner_spacing_frac: float = 0.02
    """Minimum distance between corners, as a fraction of the raster's long side: spreads
    them over the frame so the homography is not fixed by one textured patch."""
    klt_window: int = 11
    """Lucas-Kanade window (pixels, odd). The keyframe is pre-warped into the predicted view,
    so the residual motion is small and a small window suffices."""
    prewarp_tolerance_px: float = 0.5
    """The keyframe is pre-warped into the predicted view when its predicted deformation
    (departure from a translation) moves a tracker window's edge by more than this (px);
    otherwise it is tracked as it is, from the predicted positions."""
    klt_levels: int = 2
    """Pyramid levels of the tracker above the base (2 → residual motions up to ~±20 px around
    the constant-velocity prediction: a hand-held jerk; larger jumps go to the ORB fallback)."""
    klt_iterations: int = 10
    """Lucas-Kanade iterations per level (the pre-warp leaves sub-pixel residuals)."""
    prediction_gate_px: float = 4.0
    """Tracked corners that land within this distance of where the motion prediction puts them
    are fitted first (the background moves smoothly; a large rigid mover must not win the
    consensus); all corners are used when too few pass (a jolt the prediction missed)."""
    ransac_threshold_px: float = 1.5
    """MAGSAC++ inlier threshold (reprojection distance, px)."""
    min_inliers: int = 16
    """Fewest inlier correspondences that make a registration acceptable."""
    keyframe_overlap: float = 0.75
    """A new keyframe is made when the frame's footprint overlaps the current keyframe by less
    than this fraction (of the frame's area). Larger: more keyframes, less extrapolation per
    keyframe hand-off; smaller: fewer hand-offs (each one adds a little drift)."""
    keyframe_scale_change: float = 1.25
    """A new keyframe is made when the frame's scale relative to the keyframe leaves
    [1/x, x] (zoom): beyond that the keyframe's detail no longer matches the frame's."""
    keyframe_min_inliers: int = 60
    """... or when fewer of its corners than this are inliers in the frame (its view is
    blocked by movers or has changed): then it no longer pins the frame well."""
    fallback_keyframes: int = 3
    """Keyframes (best overlapping the last view) tried by the ORB fallback of a lost frame."""
    max_keyframes: int = 48
    """Keyframes kept for drift control (the working mosaic); the least recently used one is
    dropped beyond that (memory: one grey image plus a few thousand samples each)."""
    direct_refinement: bool = True
    """Refine each homography directly on intensities (robust forward-compositional
    Gauss-Newton over high-gradient keyframe pixels, gain and bias per keyframe)."""
    direct_keyframes: int = 2
    """Keyframes whose pixels constrain the direct refinement of a frame (the one it is
    tracked against plus the next best overlapping ones): several views of the mosaic."""
    direct_secondary_overlap: float = 0.85
    """Frames that overlap their keyframe by less than this (approaching a hand-off) are also
    refined against the other keyframes that see them; others use their keyframe alone."""
    direct_pixels: int = 3000
    """Most keyframe pixels (strongest gradient, one per grid cell) used per keyframe."""
    direct_iterations: int = 6
    """Most Gauss-Newton iterations of the direct refinement."""
    direct_converge_px: float = 0.02
    """The direct refinement stops when an iteration moves the frame's corners by less than
    this (px): a fifth of a static real clip's jitter; from 0.005 it saves a quarter of the
    iterations (the estimates move by 0.004 px median, 0.02 px at most there)."""
    direct_start_agreement_px: float = 0.5
    """The direct refinement starts from the motion prediction instead of the features'
    estimate when the two agree within this (px at the frame corners)."""
    direct_max_change_px: float = 3.0
    """A direct refinement that moves a frame corner by more than this from the feature-based
    estimate is rejected (it diverged, e.g. on a frame dominated by movers)."""
    adjust_keyframes: bool = True
    """After the pass, re-register every overlapping pair of kept keyframes and adjust them
    all together (least squares), then carry each frame along with its keyframe."""
    dense_pixels: int = 20_000
    """Most keyframe pixels (at most one in four) of the dense direct refinements: each pair
    measurement of the keyframe adjustment (a frame's pose far along a pan is the chain of
    these few measurements: with `direct_pixels` a 56° pan drifts about three times as much)
    and the frames beyond `far_magnification`."""
    dense_iterations: int = 12
    """Most Gauss-Newton iterations of the dense refinements."""
    dense_converge_px: float = 0.005
    """Convergence of the dense refinements (as `direct_converge_px`): these carry the far
    frames and the keyframe chain, where 0.02 doubled the synthetic pan's worst frame-0 error."""
    far_magnification: float = 2.0
    """A frame whose pixels stretch to more than this many frame-0 pixels somewhere (a wide
    pan, a zoom-out) is refined with the dense pixel set: its error is magnified as much in
    its mapping to frame 0."""
    adjust_min_overlap: float = 0.25
    """Keyframe pairs overlapping less than this are not measured in the adjustment."""
    adjust_max_change_px: float = 2.0
    """A keyframe pair whose measurement disagrees with the pass's chain by more than this at
    the corners (px) is left out of the adjustment (a false consensus, not a correction)."""
    poor_residual_px: float = 1.0
    """A frame whose residual (robust RMS of inlier reprojection distances) exceeds this is
    flagged poor."""
    poor_inlier_fraction: float = 0.25
    """A frame whose inlier fraction is below this is flagged poor."""


@dataclass(frozen=True)
class CameraFitConfig:
    """Physical camera per frame from the homographies (stages.preprocess.camera_fit)."""

    horizontal_fov_deg: float = 50.0
    """Assumed horizontal field of view of frame 0 (sets the reference focal length
    f0 = W / 2 / tan(fov / 2)) when it is not estimated or cannot be."""
    estimate_focal: bool = True
    """Estimate f0 from the homographies when the chosen model rotates the camera (a rotating,
    zooming camera with known principal point and square pixels determines its focal
    length); the assumed value is kept when the shot's rotation is too small to tell."""
    focal_search_fov_deg: tuple[float, float] = (15.0, 110.0)
    """Range of horizontal fields of view searched when estimating f0."""
    models: tuple[str, ...] = ("static", "translation", "rotation", "full")
    """Camera models tried, simplest first: 'static' (no motion), 'translation' (centre moves
    parallel to the background plane + zoom: a moving crop window), 'rotation' (pan, tilt,
    roll + zoom about a fixed centre: a tripod), 'full' (rotation + translation + zoom)."""
    tolerance_px: float = 0.5
    """The simplest model whose per-frame corner residual has its 90th percentile below this
    (px) is chosen; if none qualifies, the one with the smallest such percentile is."""
    max_tolerance_px: float = 2.0
    """... and whose worst frame stays below this (px): a model that fails a whole passage
    of the shot is not simpler, it is wrong."""
    static_tolerance_px: float = 1.0
    """The 'static' model is taken only when no frame's corners move more than this from
    frame 0's (px, and the 90th percentile stays under `tolerance_px`): a static shot gets
    exactly one camera, without the registration's sub-pixel jitter."""


@dataclass(frozen=True)
class MosaicConfig:
    """Background mosaic from the registered frames (stages.preprocess.mosaic)."""

    scale: float | None = None
    """Mosaic pixels per frame-0 pixel; None: the finest sampling any frame gives at its
    centre (a zoom-in keeps its detail), between 1 and `max_scale`."""
    max_scale: float = 2.0
    """Largest automatic scale."""
    max_pixels: int = 16_000_000
    """Largest mosaic (width × height); the scale is reduced to fit (very wide pans)."""
    max_extent_frames: float = 12.0
    """Largest extent of the mosaic, in frame-0 widths/heights around frame 0: frames whose
    footprint runs off towards a horizon are clipped there instead of growing it unbounded."""
    samples_per_pixel: int = 25
    """Target samples per mosaic pixel, spread evenly over the frames that see it."""
    reservoir_frames: int = 60
    """Most frames kept (processing raster, uint8) for the robust statistic: the memory bound."""
    reservoir_bytes: int = 400_000_000
    """Memory bound of the reservoir in bytes; lowers `reservoir_frames` for large rasters."""
    inlier_tolerance: float = 10.0
    """Samples within this many sRGB code values of the per-pixel median (in every channel) are
    averaged (in linear light); others (movers, glints, misregistration) are rejected. About
    five times the noise of clean 8-bit video."""
    selection_cell_px: int = 16
    """Side (mosaic pixels) of the cells in which frame coverage is counted when choosing the
    reservoir's frames."""
    mask_dilation_px: int = 2
    """Mover masks are dilated by this radius before use (their borders are uncertain)."""
    border_px: float = 1.0
    """Frame pixels within this distance of the frame border are not used (resampling there
    reads outside the frame)."""
    fill_value: int = 128
    """sRGB code value of mosaic pixels that no frame saw without a mover on them."""
    edge_fill_px: float = 4.0
    """Unseen mosaic pixels within this distance (mosaic px) of seen ones take the nearest seen
    value: the frames' `border_px` ring and the thin slivers between footprints, which the
    rendered plane still shows, get the background's continuation instead of `fill_value`."""
    interpolation: str = "cubic"
    """Resampling of the frames into the mosaic: 'cubic' (keeps the texture's detail: about
    2 dB PSNR over 'linear' on the synthetic pans) or 'linear' (about twice as fast)."""
    tile: int = 256
    """Side of the tiles the robust statistic is computed in (bounds the working set)."""


@dataclass(frozen=True)
class PreprocessConfig:
    """The preprocess stage's `[preprocess]` section: one table per component."""

    registration: RegistrationConfig = RegistrationConfig()
    camera_fit: CameraFitConfig = CameraFitConfig()
    mosaic: MosaicConfig = MosaicConfig()
    movers: MoverConfig = MoverConfig()
    walker: WalkerSelectConfig = WalkerSelectConfig()
    pursuit: PursuitConfig = PursuitConfig()
    placement: PlacementConfig = PlacementConfig()
    background_behind_walker_m: float = 4.0
    """Distance of the background plane behind the walker's walking plane, metres. A monocular
    shot does not fix it; it only scales the camera's translations (a moving crop, a dolly),
    never its rotations or zoom, and the plane is rendered to fill the same pixels at any
    depth. The synthetic shots use the same default."""
    exclude_movers_from_mosaic: bool = True
    """Build the final mosaic with every detected mover masked out (a second statistic); off,
    the first pass's plain robust statistic is kept (faster; a mover that stands still for
    more than half the time it is seen then enters the background)."""
