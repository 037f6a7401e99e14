"""The sandboxed decoder: frames into a cache, one clear error for bad input, crashes contained."""

import numpy as np
import pytest

from pipeline.errors import BadInputError, UsageError
from pipeline.frames import FrameSource
from pipeline.video import VideoWriter


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("clip") / "clip.mp4"
    y, x = np.mgrid[0:120, 0:160]
    with VideoWriter(path, 160, 120, 24.0) as vw:
        for k in range(30):
            vw.write(np.stack([(x + 3 * k) % 256, y * 2, np.full_like(x, 128)], axis=2).astype(np.uint8))
    return path


def test_decodes_a_range_at_processing_size(tmp_path, clip):
    seen = []
    src = FrameSource.open(clip, tmp_path / "cache", frames="5:25", max_size=80, progress=lambda d, t: seen.append((d, t)))
    assert src.size == (80, 60) and src.frame_count == 20 and src.fps == 24.0
    frames = list(src.frames())
    assert len(frames) == 20 and frames[0].shape == (60, 80, 3)
    assert list(src.frames(start=18)) and len(list(src.frames(start=18))) == 2
    assert seen and seen[-1][1] == 20
    src.close()
    assert not (tmp_path / "cache" / "frames.rgb8").exists()


@pytest.mark.parametrize("cut", [0.3, 0.6, 0.9])
def test_truncated_video_is_bad_input(tmp_path, clip, cut):
    data = clip.read_bytes()
    bad = tmp_path / "cut.mp4"
    bad.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(BadInputError) as err:
        FrameSource.open(bad, tmp_path / "cache")
    assert "\n" not in str(err.value) and str(bad) in str(err.value)
    assert not list((tmp_path / "cache").glob("*"))


@pytest.mark.parametrize("content", [b"", b"this is not a video" * 100])
def test_empty_and_non_video_files(tmp_path, content):
    bad = tmp_path / "x.mp4"
    bad.write_bytes(content)
    with pytest.raises(BadInputError):
        FrameSource.open(bad, tmp_path / "cache")


def test_bad_frame_range_is_a_usage_error(tmp_path, clip):
    with pytest.raises(UsageError, match="--frames"):
        FrameSource.open(clip, tmp_path / "cache", frames="10:99")


def test_limits_from_config(tmp_path, clip):
    with pytest.raises(BadInputError, match="limits.max_frame_pixels"):
        FrameSource.open(clip, tmp_path / "cache", max_frame_pixels=100 * 100)
    with pytest.raises(BadInputError, match="limits.max_frames"):
        FrameSource.open(clip, tmp_path / "cache", max_frames=10)
