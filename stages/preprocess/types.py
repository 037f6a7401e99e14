"""Data the preprocess stage's cores exchange (frozen dataclasses of numpy arrays).

All pixel coordinates are walkcap's (stages.preprocess.pixels: origin at the top-left corner,
pixel centres at +0.5) on the PROCESSING raster (the video downscaled by `scale` so that its
long side is at most `max_size`); the stage's USD edge lifts them to the full frame.
Frame index k is the decoded frame k of the processed range (0-based).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Raster:
    """The full video raster and the processing raster derived from it."""

    full_width: int
    full_height: int
    scale: float
    """processing pixels per full-resolution pixel (≤ 1)."""

    @property
    def width(self) -> int:
        return int(round(self.full_width * self.scale))

    @property
    def height(self) -> int:
        return int(round(self.full_height * self.scale))


@dataclass(frozen=True)
class CameraMotion:
    """Background registration of every frame to the reference frame (frame 0).

    Attributes:
        to_reference: (T, 3, 3) float64 homographies mapping frame-k pixels to frame-0 pixels
            (to_reference[0] = I), for points on the background.
        residual_px: (T,) float64 registration residual of each frame (robust RMS distance, in
            processing pixels, between matched background points after registration).
        inlier_fraction: (T,) float64 fraction of tracked background points that fit.
        refined: (T,) bool, whether the frame was refined against the mosaic (drift control).
    """

    to_reference: np.ndarray
    residual_px: np.ndarray
    inlier_fraction: np.ndarray
    refined: np.ndarray

    @property
    def frame_count(self) -> int:
        return int(self.to_reference.shape[0])


@dataclass(frozen=True)
class Mosaic:
    """The background reconstructed across the shot, in mosaic pixels.

    Attributes:
        image: (Hm, Wm, 3) uint8 sRGB code values; uncovered pixels hold a neutral fill.
        covered: (Hm, Wm) bool, pixels seen in at least one frame with no mover on them.
        reference_to_mosaic: (3, 3) float64 mapping frame-0 pixels to mosaic pixels (a
            translation, possibly a scale).
    """

    image: np.ndarray
    covered: np.ndarray
    reference_to_mosaic: np.ndarray

    def frame_to_mosaic(self, motion: CameraMotion, k: int) -> np.ndarray:
        """(3, 3) homography from frame-k pixels to mosaic pixels."""
        return self.reference_to_mosaic @ motion.to_reference[k]


@dataclass(frozen=True)
class Blob:
    """One connected foreground region of one frame (a mover candidate)."""

    frame: int
    bbox: tuple[float, float, float, float]
    """(x0, y0, x1, y1), processing pixels."""
    area: float
    centroid: tuple[float, float]
    touches_edge: bool
    """True when the region reaches the frame border (cut by the frame)."""


@dataclass(frozen=True)
class WalkerTrack:
    """The one mover chosen as the walker, per frame.

    Attributes:
        present: (T,) bool, the walker is detected in the frame.
        fully_visible: (T,) bool, detected and not cut by the frame edge.
        bbox: (T, 4) float64 (x0, y0, x1, y1) processing pixels; NaN where absent.
        centroid: (T, 2) float64 mask centroid; NaN where absent.
        direction: +1 if the walker moves towards +x in the reference frame, -1 towards -x.
        walking_score: how walking-like the chosen track is (higher is more), for run.json.
        other_tracks: number of other mover tracks seen (distractors).
    """

    present: np.ndarray
    fully_visible: np.ndarray
    bbox: np.ndarray
    centroid: np.ndarray
    direction: int
    walking_score: float
    other_tracks: int = 0
    notes: tuple[str, ...] = field(default=())


@dataclass(frozen=True)
class Pursuit:
    """Head-and-torso pursuit: a 4-parameter similarity per frame (paper §IV).

    Attributes:
        angle_rad: (T,) rotation of the head+torso region relative to the template, radians
            (counter-clockwise in the image, i.e. with y down a positive angle turns x
            towards -y).
        scale: (T,) scale relative to the template.
        translation: (T, 2) position of the template's reference point (the torso centre) in
            the frame, processing pixels.
        torso_height_px: (T,) apparent head+torso height in processing pixels (scale × the
            template's), the cue for the walker's distance.
        score: (T,) normalised correlation of the match in [−1, 1]; NaN where absent.
    """

    angle_rad: np.ndarray
    scale: np.ndarray
    translation: np.ndarray
    torso_height_px: np.ndarray
    score: np.ndarray
