"""walkcap render: render a stage through its camera with Mitsuba, to an MP4 or a frames directory.

    walkcap render STAGE -o OUT.mp4|DIR [--frames A:B] [--size WxH] [--spp N]
                   [--variant auto|scalar_rgb|llvm_ad_rgb|cuda_ad_rgb] [--format png|exr]
                   [--threads N] [--crf N]

`--frames A:B` renders time codes A … B-1 (either end may be left out: `:10`, `5:`; a single
`K` is frame K). `--size` defaults to the shot's resolution and must keep the camera's aspect
ratio. A directory gets `frame_%05d.png` (sRGB 8-bit) or, with `--format exr`, linear
half-float EXR. Progress (frames) is drawn on stderr only when it is a terminal; one summary
line with the Mitsuba variant and the timing goes to stderr at the end.

Only argparse and light modules are imported at the top: USD, Mitsuba and PyAV load when the
command runs, so `walkcap --help` stays fast.
"""

from __future__ import annotations

import argparse
import re
import sys
import time

from pipeline.errors import UsageError
from renders.variants import CHOICES

SPP_DEFAULT = 4
"""Must equal renders.render.DEFAULT_SPP (kept here so --help needs no heavy import; tested)."""
CRF_DEFAULT = 16
"""Must equal pipeline.video.DEFAULT_CRF (same reason)."""

_SIZE = re.compile(r"^\s*(\d+)\s*[xX×]\s*(\d+)\s*$")
_FRAMES = re.compile(r"^\s*(\d*)\s*:\s*(\d*)\s*$")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("stage", metavar="STAGE", help="root layer of a walkcap stage (e.g. RUN/walker.usda)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.mp4|DIR",
                        help="an .mp4 video (H.264, BT.709) or a directory for frame files")
    parser.add_argument("--frames", metavar="A:B", help="time codes A..B-1 (default: the whole shot)")
    parser.add_argument("--size", metavar="WxH", help="raster size (default: the shot's resolution)")
    parser.add_argument("--spp", type=int, default=None, metavar="N",
                        help=f"samples per pixel (default: {SPP_DEFAULT})")
    parser.add_argument("--variant", choices=CHOICES, default="auto",
                        help="Mitsuba variant (default: auto = the fastest that works here)")
    parser.add_argument("--format", choices=("png", "exr"), default=None, dest="format",
                        help="frame files in a directory: png (sRGB 8-bit, default) or exr (linear half)")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="render threads (default: all cores); the output does not depend on it")
    parser.add_argument("--crf", type=int, default=None, metavar="N",
                        help=f"H.264 quality, 0 (lossless) .. 51 (default: {CRF_DEFAULT})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="limits.KEY=VALUE",
                        help="raise or lower a size cap, e.g. --set limits.max_image_pixels=268435456 "
                             "(keys: see pipeline/limits.py)")


def parse_size(text: str) -> tuple[int, int]:
    """'640x360' → (640, 360); UsageError for anything else."""
    m = _SIZE.match(text)
    if not m or int(m.group(1)) < 1 or int(m.group(2)) < 1:
        raise UsageError(f"--size {text!r}: give WIDTHxHEIGHT in pixels, e.g. 640x360")
    return int(m.group(1)), int(m.group(2))


def parse_frames(text: str, available: range) -> range:
    """'A:B' (either end optional) or 'K' → a range of time codes (checked later against the stage)."""
    if text.strip().isdigit():
        k = int(text)
        return range(k, k + 1)
    m = _FRAMES.match(text)
    if not m:
        raise UsageError(f"--frames {text!r}: give A:B (frames A..B-1), A:, :B or a single frame K, all ≥ 0")
    start = int(m.group(1)) if m.group(1) else available.start
    stop = int(m.group(2)) if m.group(2) else available.stop
    if stop <= start:
        raise UsageError(f"--frames {text!r} selects no frame (B must be greater than A)")
    return range(start, stop)


def _limits(overrides: list[str]):
    """pipeline.limits.Limits from `--set limits.KEY=VALUE` (the only section render takes)."""
    from pipeline.config import ConfigError, from_dict, merge, parse_override
    from pipeline.limits import Limits

    data: dict = {}
    for text in overrides:
        item = parse_override(text)
        if set(item) != {"limits"}:
            raise ConfigError(f"--set {text!r}: walkcap render takes only limits.KEY=VALUE")
        data = merge(data, item["limits"])
    return from_dict(Limits, data, "limits")


def run(args: argparse.Namespace) -> int:
    from pipeline.progress import FrameProgress
    from pipeline.usd.stage import open_stage, usd_diagnostics_captured, usd_read_errors
    from renders import output
    from renders.render import render_frames, stage_frames

    started = time.perf_counter()
    kind = output.output_kind(args.output, args.format)
    if args.crf is not None and kind != "mp4":
        raise UsageError("--crf is for .mp4 output; frames are written losslessly")
    crf = CRF_DEFAULT if args.crf is None else args.crf
    if not 0 <= crf <= 51:
        raise UsageError(f"--crf {crf}: give a value in 0..51 (lower is better quality)")
    spp = SPP_DEFAULT if args.spp is None else args.spp
    size = parse_size(args.size) if args.size is not None else None
    limits = _limits(args.overrides)

    # Untrusted input: its sublayers and references are confined to its directory before USD
    # reads any of them; a value USD cannot decode later (a damaged .usdc) is bad input too.
    stage = open_stage(args.stage, confine=True)
    frames = parse_frames(args.frames, stage_frames(stage)) if args.frames is not None else None
    fps = float(stage.GetTimeCodesPerSecond())
    del stage  # render_frames opens it again, through the same checks

    with usd_diagnostics_captured(), usd_read_errors(args.stage), FrameProgress("render") as bar:
        job = render_frames(args.stage, frames=frames, size=size, spp=spp, variant=args.variant,
                            threads=args.threads, progress=bar.update, limits=limits)
        if kind == "mp4":
            output.check_video_size(job.width, job.height)
        count = output.write_output(job, args.output, kind, fps, crf, total=len(job))
    elapsed = time.perf_counter() - started
    rate = count / job.render_seconds if job.render_seconds > 0 else float("inf")
    print(
        f"walkcap render: {count} frames {job.width}x{job.height} at {job.spp} spp with Mitsuba {job.variant} "
        f"in {elapsed:.2f} s ({rate:.1f} frames/s rendering, {job.setup_seconds:.2f} s scene setup) -> {args.output}",
        file=sys.stderr,
    )
    return 0
