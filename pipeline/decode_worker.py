"""Decode an untrusted video in a child process into a raw frame cache (the only decoder of input).

FFmpeg and PyAV can crash the whole interpreter on some damaged files (PyAV #2344: SIGSEGV on a
stream truncated inside its first frame) or exhaust memory on forged headers. walkcap therefore
never decodes an input video in its own process: `decode_to_cache` runs this module as a child
with address-space and CPU-time limits, and the child

1. probes the file (codec, size, declared frame count, fps) and refuses oversize frames,
2. decodes the requested frame range, converting each frame to RGB at the processing raster
   (swscale area averaging, in one step) and appends it to a raw uint8 cache file (H × W × 3 per frame),
3. counts what it decoded against what the container declares (a short decode is an error),
4. prints one JSON line per 25 frames (progress) and a final JSON result.

The parent maps the outcome to walkcap errors: a decode problem is a BadInputError (exit 3)
with the child's one-line reason; a child killed by a signal is reported as a decoder crash on
that file, also exit 3. The cache is written to a temporary name and renamed when complete.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

from pipeline.errors import BadInputError, UsageError
from pipeline.video import VideoInfo

DEFAULT_ADDRESS_SPACE_BYTES = 8 << 30
"""Address-space limit of the decoder child (8 GiB: FFmpeg's threads reserve a lot of virtual
memory; a forged header that asks for more is refused by the kernel, not by us)."""


@dataclass(frozen=True)
class DecodedCache:
    """A raw cache of processing-size frames and what the decoder learned about the video."""

    path: Path
    info: VideoInfo
    start: int
    stop: int
    width: int
    height: int

    @property
    def frame_count(self) -> int:
        return self.stop - self.start


def _limit(address_space: int, cpu_seconds: int) -> Callable[[], None]:
    def apply() -> None:  # runs in the child between fork and exec
        resource.setrlimit(resource.RLIMIT_AS, (address_space, address_space))
        resource.setrlimit(resource.RLIMIT_CPU, (cpu_seconds, cpu_seconds + 5))
    return apply


def decode_to_cache(
    video: Path,
    cache: Path,
    frames: str | None,
    max_size: int | None,
    max_frame_pixels: int,
    max_frames: int,
    progress: Callable[[int, int], None] | None = None,
    cpu_seconds: int = 3600,
    address_space: int = DEFAULT_ADDRESS_SPACE_BYTES,
    on_spawned: Callable[[], None] | None = None,
) -> DecodedCache:
    """Probe `video` and decode its frame range `frames` ('A:B' or None for all) into `cache`,
    resized so the long side is at most `max_size`, all in a limited child process.

    `on_spawned` is called once the child runs: from then on this process may start threads
    (the child is spawned with a preexec_fn, which must not run while another thread may hold
    the import lock), and it only waits for the child's messages."""
    cmd = [sys.executable, "-m", "pipeline.decode_worker", str(video), str(cache),
           "--frames", frames or ":", "--max-size", str(max_size or 0),
           "--max-frame-pixels", str(max_frame_pixels), "--max-frames", str(max_frames)]
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=_limit(address_space, cpu_seconds))
    if on_spawned is not None:
        on_spawned()
    info = result = None
    assert proc.stdout is not None
    for line in proc.stdout:
        try:
            msg = json.loads(line)
        except ValueError:
            continue
        if "info" in msg:
            info = msg["info"]
        if "done" in msg and progress is not None and info is not None:
            progress(int(msg["done"]), int(info["stop"]) - int(info["start"]))
        if "result" in msg:
            result = msg["result"]
    stderr = proc.stderr.read() if proc.stderr else ""
    rc = proc.wait()
    if rc < 0:
        raise BadInputError(
            f"{video}: the video decoder crashed on this file (signal {-rc}); it is damaged or hostile, re-export it"
        )
    if rc != 0 or result is None or info is None:
        lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
        reason = lines[-1] if lines else f"decoder exited with status {rc}"
        for prefix, error in (("walkcap-usage: ", UsageError), ("walkcap-error: ", BadInputError)):
            if reason.startswith(prefix):
                raise error(reason[len(prefix):])
        if "MemoryError" in stderr or rc == 137:
            raise BadInputError(f"{video}: decoding needs more memory than allowed; the file is oversize or forged")
        raise BadInputError(f"{video}: could not decode ({reason[:200]}); re-export the video")
    vi = VideoInfo(int(info["width"]), int(info["height"]), float(info["fps"]), int(info["declared_frames"]),
                   str(info["codec"]), Fraction(info["fps_rational"]), bool(info["frame_count_exact"]))
    return DecodedCache(cache, vi, int(info["start"]), int(info["stop"]), int(info["proc_width"]), int(info["proc_height"]))


def _child(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("video")
    ap.add_argument("cache")
    ap.add_argument("--frames", default=":")
    ap.add_argument("--max-size", type=int, default=0)
    ap.add_argument("--max-frame-pixels", type=int, required=True)
    ap.add_argument("--max-frames", type=int, required=True)
    args = ap.parse_args(argv)

    from pipeline.atomic import atomic_path
    from pipeline.errors import UsageError
    from pipeline.frames import parse_frame_range, processing_size
    from pipeline.video import iter_frames, probe_video

    try:
        info = probe_video(args.video)
        if info.width <= 0 or info.height <= 0:
            raise BadInputError(
                f"{args.video}: the video stream declares no usable frame size ({info.width}x{info.height}); "
                "the file is damaged or forged, re-export it"
            )
        if info.width * info.height > args.max_frame_pixels:
            raise BadInputError(
                f"{args.video}: frames are {info.width}x{info.height}, more than the {args.max_frame_pixels}-pixel "
                "limit (limits.max_frame_pixels); downscale the video first"
            )
        if info.frame_count > args.max_frames:
            raise BadInputError(
                f"{args.video}: declares {info.frame_count} frames, more than the limit of {args.max_frames} "
                "(limits.max_frames); cut the clip or raise the limit"
            )
        if info.frame_count < 2:
            raise BadInputError(f"{args.video}: declares {info.frame_count} frame(s); walkcap needs a clip")
        start, stop = parse_frame_range(args.frames if args.frames != ":" else None, info.frame_count)
        width, height = processing_size(info.width, info.height, args.max_size or None)
        print(json.dumps({"info": {
            "width": info.width, "height": info.height, "fps": info.fps, "fps_rational": str(info.fps_rational),
            "declared_frames": info.frame_count, "frame_count_exact": info.frame_count_exact, "codec": info.codec,
            "start": start, "stop": stop, "proc_width": width, "proc_height": height}}), flush=True)
        count = 0
        with atomic_path(args.cache) as tmp, open(tmp, "wb") as fh:
            frames = iter_frames(args.video, args.max_frame_pixels, max_frames=args.max_frames, size=(width, height))
            for k, frame in enumerate(frames):
                if k >= stop:
                    break
                if k < start:
                    continue
                fh.write(frame.tobytes())
                count += 1
                if count % 25 == 0:
                    print(json.dumps({"done": count}), flush=True)
            print(json.dumps({"done": count}), flush=True)
            if count < stop - start:
                raise BadInputError(
                    f"{args.video}: only {start + count} frames decode but frames {start}..{stop - 1} were asked for "
                    "(the file is truncated or damaged); re-export it"
                )
    except UsageError as exc:
        print(f"walkcap-usage: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except BadInputError as exc:
        print(f"walkcap-error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 3
    print(json.dumps({"result": {"decoded": count}}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
