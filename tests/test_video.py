"""pipeline.video: H.264 writing (atomic, deterministic, BT.709-tagged) and streaming reading."""

from __future__ import annotations

import tracemalloc
from fractions import Fraction

import av
import numpy as np
import pytest

from pipeline.errors import BadInputError
from pipeline.video import fps_fraction, iter_frames, open_video_writer, probe_video, write_video

W, H = 96, 64


def smooth_frames(n: int, width: int = W, height: int = H):
    """Smooth moving gradients: what H.264 at the default CRF keeps above 40 dB."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float64)
    for k in range(n):
        r = 128 + 90 * np.sin((x + 2 * k) / 17.0)
        g = 128 + 90 * np.cos((y - k) / 13.0)
        b = 128 + 60 * np.sin((x + y + 3 * k) / 23.0)
        yield np.clip(np.stack([r, g, b], axis=-1), 0, 255).astype(np.uint8)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("video") / "clip.mp4"
    assert write_video(path, smooth_frames(24), 30000 / 1001) == 24
    return path


def test_probe_reports_size_exact_rate_count_and_codec(clip):
    info = probe_video(clip)
    assert (info.width, info.height, info.frame_count, info.codec) == (W, H, 24, "h264")
    assert info.fps_rational == Fraction(30000, 1001) and info.fps == 30000 / 1001
    assert info.frame_count_exact


def test_frames_read_back_with_count_and_content(clip):
    frames = list(iter_frames(clip))
    assert len(frames) == 24 and frames[0].shape == (H, W, 3) and frames[0].dtype == np.uint8
    for got, want in zip(frames, smooth_frames(24)):
        assert psnr(got, want) >= 40.0


def test_stream_is_tagged_bt709_and_colours_survive_the_matrix(tmp_path):
    """Flat saturated patches come back within a few code values only if the writer's and the
    reader's Y'CbCr matrices agree (a BT.601 decode of BT.709 data shifts them by ~10)."""
    patches = [(230, 30, 30), (30, 200, 40), (20, 40, 220), (240, 240, 30)]
    frame = np.zeros((H, W, 3), np.uint8)
    for i, c in enumerate(patches):
        frame[:, i * W // 4:(i + 1) * W // 4] = c
    path = tmp_path / "flat.mp4"
    write_video(path, [frame] * 3, 25.0, crf=10)
    with av.open(str(path)) as container:
        cc = container.streams.video[0].codec_context
        assert (int(cc.colorspace), int(cc.color_primaries), int(cc.color_trc), int(cc.color_range)) == (1, 1, 13, 1)  # BT.709 matrix/primaries, sRGB transfer, limited range
    got = next(iter_frames(path))
    for i, c in enumerate(patches):
        centre = got[H // 2, i * W // 4 + W // 8].astype(int)
        assert np.abs(centre - c).max() <= 3, (c, centre)


def test_fps_is_preserved(tmp_path):
    for fps, expected in ((25.0, Fraction(25)), (24000 / 1001, Fraction(24000, 1001)), (12.5, Fraction(25, 2))):
        path = tmp_path / f"r{float(fps):.3f}.mp4"
        write_video(path, smooth_frames(3), fps)
        assert probe_video(path).fps_rational == expected
    assert fps_fraction(29.97002997002997) == Fraction(30000, 1001)


def test_same_frames_give_identical_bytes(tmp_path):
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    write_video(a, smooth_frames(12), 30.0)
    write_video(b, smooth_frames(12), 30.0)
    assert a.read_bytes() == b.read_bytes()


def test_truncated_file_is_bad_input(clip, tmp_path):
    data = clip.read_bytes()
    short_reads = 0
    for fraction in (0.02, 0.2, 0.5, 0.8, 0.97):
        cut = tmp_path / f"cut{fraction}.mp4"
        cut.write_bytes(data[: int(len(data) * fraction)])
        with pytest.raises(BadInputError) as err:
            for _ in iter_frames(cut):
                short_reads += 1
        message = str(err.value)
        assert str(cut) in message and "\n" not in message
    assert short_reads > 0  # some cuts did decode frames "fine" before the count check caught them


def _mp4_with_leading_edit(path, frames: int, skipped: int) -> None:
    """An MP4 whose first `skipped` frames have negative timestamps: the muxer writes an edit
    list that starts the presentation after them, and the sample table keeps all `frames`
    (written at the front, so that a cut file still opens)."""
    with av.open(str(path), "w", options={"movflags": "+faststart"}) as out:
        stream = out.add_stream("mpeg4", rate=25)
        stream.width, stream.height, stream.pix_fmt = W, H, "yuv420p"
        stream.codec_context.time_base = Fraction(1, 25)
        for i, rgb in enumerate(smooth_frames(frames)):
            frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
            frame.pts, frame.time_base = i - skipped, Fraction(1, 25)
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)


def test_frames_an_edit_list_leaves_out_are_not_declared(tmp_path):
    path = tmp_path / "edit.mp4"
    _mp4_with_leading_edit(path, 12, 2)
    with av.open(str(path)) as c:
        assert c.streams.video[0].frames == 12  # the sample table counts the frames left out
    assert probe_video(path).frame_count == 10
    assert sum(1 for _ in iter_frames(path)) == 10  # and no "truncated" error at the end


def test_edit_listed_file_cut_short_is_still_bad_input(tmp_path):
    path = tmp_path / "edit.mp4"
    _mp4_with_leading_edit(path, 60, 2)
    data = path.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    assert probe_video(cut).frame_count == 58  # the cut file still declares every frame the edit list keeps
    with pytest.raises(BadInputError, match="truncated or damaged"):
        list(iter_frames(cut))


@pytest.mark.realdata
def test_phone_recording_with_a_trailing_edit_decodes_whole(shared_data):
    # Its sample table holds 443 samples; its edit list ends before the last one, which the
    # demuxer flags discard (the data README: "442 frames decode (header 443)").
    path = shared_data / "video" / "opentracker_oneperson.mp4"
    assert probe_video(path).frame_count == 442
    assert sum(1 for _ in iter_frames(path, size=(62, 37))) == 442


def test_unreadable_inputs_are_bad_input(tmp_path):
    with pytest.raises(BadInputError, match="no such video"):
        probe_video(tmp_path / "missing.mp4")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"\x00garbage" * 100)
    with pytest.raises(BadInputError, match="not a readable video"):
        list(iter_frames(junk))
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    with pytest.raises(BadInputError):
        probe_video(empty)


def test_oversize_frames_are_refused_before_decoding(clip):
    with pytest.raises(BadInputError, match="pixel"):
        next(iter_frames(clip, max_frame_pixels=W * H - 1))


def test_reading_streams_without_holding_frames(tmp_path):
    path = tmp_path / "long.mp4"
    write_video(path, smooth_frames(60, 160, 120), 30.0)
    frame_bytes = 160 * 120 * 3
    tracemalloc.start()
    try:
        count = 0
        for _ in iter_frames(path):
            count += 1
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert count == 60
    assert peak < 10 * frame_bytes, f"peak {peak} B while reading 60 frames of {frame_bytes} B"


def test_writer_is_atomic_and_checks_its_input(tmp_path):
    path = tmp_path / "out.mp4"
    with pytest.raises(RuntimeError):
        with open_video_writer(path, W, H, 30.0) as vw:
            vw.write(next(smooth_frames(1)))
            raise RuntimeError("stop half-way")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="even"):
        with open_video_writer(path, 95, 64, 30.0):
            pass
    with pytest.raises(ValueError, match="uint8"):
        with open_video_writer(path, W, H, 30.0) as vw:
            vw.write(np.zeros((H, W, 3), np.float32))
    assert list(tmp_path.iterdir()) == []


def test_untagged_sd_video_is_read_as_bt601_like_players_do(tmp_path):
    """A lossless FFV1 file written with FFmpeg's untagged default (BT.601) reads back exactly
    (up to the 8-bit conversions) because SD material without tags is taken as BT.601."""
    path = tmp_path / "untagged.avi"
    frames = list(smooth_frames(4))
    with av.open(str(path), "w", format="avi") as container:
        stream = container.add_stream("ffv1", rate=Fraction(25))
        stream.width, stream.height, stream.pix_fmt = W, H, "yuv444p"
        for k, f in enumerate(frames):
            yuv = av.VideoFrame.from_ndarray(f, format="rgb24").reformat(format="yuv444p")
            yuv.pts = k
            for packet in stream.encode(yuv):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    got = list(iter_frames(path))
    assert len(got) == 4 and min(psnr(a, b) for a, b in zip(got, frames)) >= 45.0
