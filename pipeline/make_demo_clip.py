"""Build the embedded demo clip `pipeline/assets/demo_walk.mp4` from the Sports2D demo video.

    python -m pipeline.make_demo_clip            # writes pipeline/assets/demo_walk.mp4
    python -m pipeline.make_demo_clip --check    # re-encodes and compares with the committed file

Source: `../shared/data/video/sports2d_demo.mp4` (1768×994, 30 fps, 230 frames, VP9; from the
Sports2D project, BSD-3-Clause, notice in `pipeline/assets/LICENSE-Sports2D.txt`). The cut keeps
frames `FIRST_FRAME`..`STOP_FRAME - 1` (120 frames, 4 s, about 3.3 gait cycles): the woman walks
from right to left in full view, clear of the tree trunk on the right (it hides her up to
about frame 47). She stays in full view up to about frame 186, but from frame 168 the man on
the box behind her flips in front of the sun, the flare and the exposure jump from frame to
frame, and the capture's walker pursuit loses her in frames 172-186 of a cut that keeps them
(measured: `walkcap capture` of a 48..186 cut warned "walker not detected" there); the demo
stops before that. The man (a distractor that jumps and waves) stays in the cut on purpose.

Each frame is downscaled to 640×360 in one step by swscale's area filter while it is converted
to R'G'B' (`pipeline.video.iter_frames`, the same path `walkcap capture` decodes with); 640×360
is 16:9, and 1768/994 = 1.7787, so the aspect changes by 0.05 % (no crop). It is encoded by
`pipeline.video.VideoWriter`: H.264 (libx264), yuv420p, CRF `CRF`, preset medium, BT.709 tags,
fixed thread count, no mbtree and a bit-exact muxer, which makes the bytes deterministic for
one PyAV/libx264 build (checked with libx264 core 165 in PyAV 18.1.1: `--check` passes).
Another libx264 build may produce different, equally valid bytes; `--check` then says so.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SOURCE = REPO.parent / "shared" / "data" / "video" / "sports2d_demo.mp4"
OUTPUT = Path(__file__).resolve().parent / "assets" / "demo_walk.mp4"

FIRST_FRAME = 48
"""First source frame kept (0-based): the walker has just cleared the tree trunk."""
STOP_FRAME = 168
"""One past the last source frame kept: from here the sun flare flickers (see above)."""
SIZE = (640, 360)
"""Output width × height in pixels (16:9, the source's aspect within 0.05 %)."""
CRF = 18
"""x264 constant rate factor: about 0.5 MB, close to transparent, so the render-vs-video check measures the capture, not the encoder."""
FPS = 30


def make_clip(source: Path, out: Path) -> int:
    """Cut, downscale and encode `source` into `out` (atomically); returns the frame count."""
    from pipeline.errors import BadInputError
    from pipeline.video import VideoWriter, iter_frames, probe_video

    info = probe_video(source)
    if (info.width, info.height, info.frame_count) != (1768, 994, 230) or info.fps != FPS:
        raise BadInputError(
            f"{source}: expected the Sports2D demo (1768x994, 30 fps, 230 frames), got "
            f"{info.width}x{info.height}, {info.fps} fps, {info.frame_count} frames"
        )
    n = 0
    with VideoWriter(out, SIZE[0], SIZE[1], FPS, crf=CRF) as vw:
        for k, rgb in enumerate(iter_frames(source, size=SIZE)):
            if k >= STOP_FRAME:
                break
            if k >= FIRST_FRAME:
                vw.write(rgb)
                n += 1
    return n


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.make_demo_clip", description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, default=SOURCE, help=f"the Sports2D demo video (default {SOURCE})")
    parser.add_argument("-o", "--output", type=Path, default=OUTPUT, help=f"where to write (default {OUTPUT})")
    parser.add_argument("--check", action="store_true", help="encode to a temporary file and compare with --output")
    args = parser.parse_args(argv)
    if not args.source.is_file():
        print(f"make_demo_clip: {args.source}: not found (the shared data folder is needed)", file=sys.stderr)
        return 3
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            fresh = Path(tmp) / "demo_walk.mp4"
            make_clip(args.source, fresh)
            same = args.output.is_file() and _sha(fresh) == _sha(args.output)
            print(f"make_demo_clip: {'identical to' if same else 'DIFFERS from'} {args.output} "
                  f"(sha256 {_sha(fresh)[:16]})")
            return 0 if same else 1
    n = make_clip(args.source, args.output)
    print(f"make_demo_clip: wrote {args.output} ({n} frames, {args.output.stat().st_size} bytes, "
          f"sha256 {_sha(args.output)[:16]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
