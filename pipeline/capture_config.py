"""`walkcap capture` settings: shared settings plus one table per stage (TOML, `--set KEY=VALUE`).

A config file holds any subset, e.g.

    max_size = 480
    [preprocess.registration]
    max_corners = 400
    [recognize]
    poses = 96

Every field is documented where it is defined (stages/<stage>/config.py); unknown keys are
refused with the valid ones listed.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.limits import Limits
from stages.preprocess.config import PreprocessConfig
from stages.recognize.config import RecognizeConfig
from stages.texture.config import TextureConfig
from stages.track.config import TrackConfig


@dataclass(frozen=True)
class CaptureConfig:
    """The whole capture: settings every stage shares, then one section per stage."""

    max_size: int = 640
    """Processing raster: the video is downscaled so its long side is at most this (pixels); the
    stage still describes the full frame. 0: process at full size."""
    walker_height_m: float = 1.70
    """The walker's standing height (metres). A monocular video fixes the scene only up to scale;
    this sets it (the walker's depth, the body model's size)."""
    preprocess: PreprocessConfig = PreprocessConfig()
    recognize: RecognizeConfig = RecognizeConfig()
    track: TrackConfig = TrackConfig()
    texture: TextureConfig = TextureConfig()
    limits: Limits = Limits()
    """Size caps on the input video (pipeline.limits): frame pixels, frame count. They decide
    only what is accepted, never an output, so resume digests leave them out."""

    def __post_init__(self) -> None:
        if self.max_size < 0 or 0 < self.max_size < 64:
            raise ValueError(f"max_size must be 0 (full size) or at least 64 pixels, got {self.max_size}")
        if not 0.5 <= self.walker_height_m <= 2.5:
            raise ValueError(f"walker_height_m must be between 0.5 and 2.5 m, got {self.walker_height_m}")


def capture_stages():
    """The capture stages that exist, weakest layer first."""
    from stages.preprocess import SPEC as PREPROCESS
    from stages.recognize import SPEC as RECOGNIZE
    from stages.texture import SPEC as TEXTURE
    from stages.track import SPEC as TRACK

    return [PREPROCESS, RECOGNIZE, TRACK, TEXTURE]
