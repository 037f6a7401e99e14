"""Size caps for untrusted input: one frozen config section, `limits`, shared by the commands.

A forged header (a video or PNG claiming 100000x100000 pixels, a stage claiming 10^9 frames)
is refused from the header, before anything is decoded or allocated, with exit 3 and a line
naming the setting to raise. The defaults are generous for real footage and assets:

    [limits]                      # walkcap capture --config FILE / --set limits.KEY=VALUE
    max_frame_pixels = 67108864   # video frames: 8192 x 8192
    max_frames = 108000           # an hour at 30 fps
    max_image_pixels = 67108864   # textures and backgrounds: 8192 x 8192

`walkcap render` takes the same section through `--set limits.KEY=VALUE` (and its own
`max_render_pixels`, `max_render_frames`). Changing a limit never changes an output, only what
is accepted, so the capture runner leaves `limits` out of its resume digests.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.frames import DEFAULT_MAX_FRAME_PIXELS, DEFAULT_MAX_FRAMES
from pipeline.images import DEFAULT_MAX_IMAGE_PIXELS


@dataclass(frozen=True)
class Limits:
    """What walkcap accepts from a file before it decodes any of it."""

    max_frame_pixels: int = DEFAULT_MAX_FRAME_PIXELS
    """Largest video frame (width x height, pixels) the decoder accepts."""
    max_frames: int = DEFAULT_MAX_FRAMES
    """Most frames a video may declare (and decode)."""
    max_image_pixels: int = DEFAULT_MAX_IMAGE_PIXELS
    """Largest image (width x height) read as a texture or background."""
    max_render_pixels: int = 8192 * 8192
    """Largest raster `walkcap render` makes (a stage's resolution or --size)."""
    max_render_frames: int = 108_000
    """Most frames `walkcap render` renders without --frames (a forged endTimeCode otherwise
    starts a render that never ends)."""

    def __post_init__(self) -> None:
        for name in ("max_frame_pixels", "max_frames", "max_image_pixels", "max_render_pixels", "max_render_frames"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
