"""walkcap compare: render a stage and score it against its video, frame by frame.

    walkcap compare STAGE VIDEO [-o DIR] [--frames A:B] [--size WxH] [--spp N] [--masks DIR]
                    [--variant auto|scalar_rgb|llvm_ad_rgb|cuda_ad_rgb] [--threads N]

Writes DIR/compare.json (per-frame PSNR, SSIM, silhouette IoU, ΔE2000 and their summaries),
DIR/compare_metrics.png and DIR/contact_sheet.png; DIR defaults to `<run dir>/compare` for a
capture's walker.usda, else `<stage dir>/compare`. A capture's processing size, masks and
fully-visible flags are used by default (`renders.compare_run` says how). Prints a summary
table (medians) and the output path on stdout; progress (frames) on stderr on a terminal.

Only argparse and light modules are imported at the top, so `walkcap --help` stays fast.
"""

from __future__ import annotations

import argparse
import sys

from renders.command import parse_frames, parse_size
from renders.variants import CHOICES

SPP_DEFAULT = 16
"""Must equal renders.compare_run.DEFAULT_SPP (kept here so --help needs no heavy import; tested)."""

_ROWS = (
    ("PSNR whole frame (dB)", "psnr", ".2f"),
    ("PSNR background (dB)", "psnr_background", ".2f"),
    ("PSNR walker box (dB)", "psnr_walker_box", ".2f"),
    ("SSIM whole frame", "ssim", ".4f"),
    ("SSIM walker box", "ssim_walker_box", ".4f"),
    ("silhouette IoU", "iou", ".3f"),
    ("walker ΔE2000", "delta_e", ".2f"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("stage", metavar="STAGE", help="root layer of a walkcap stage (e.g. RUN/walker.usda)")
    parser.add_argument("video", metavar="VIDEO", help="the video the stage describes")
    parser.add_argument("-o", "--output", metavar="DIR", default=None,
                        help="output directory (default: RUN/compare for a capture, else STAGE_DIR/compare)")
    parser.add_argument("--frames", metavar="A:B", help="stage time codes A..B-1 (default: the whole shot)")
    parser.add_argument("--size", metavar="WxH",
                        help="compare size (default: the capture's processing size, else the shot's resolution "
                             "with the long side at most 640)")
    parser.add_argument("--spp", type=int, default=None, metavar="N",
                        help=f"samples per pixel of the renders (default: {SPP_DEFAULT})")
    parser.add_argument("--masks", metavar="DIR", default=None,
                        help="directory with walker.mkv (and movers.mkv) masks (default: RUN/masks of a capture)")
    parser.add_argument("--variant", choices=CHOICES, default="auto",
                        help="Mitsuba variant (default: auto = the fastest that works here)")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="render threads (default: all cores); the scores do not depend on it")


def summary_table(result: dict) -> str:
    """The medians of a compare result as a small text table (all frames, fully visible frames)."""
    s_all = result["summary"]["all"]
    s_vis = result["summary"]["fully_visible"]

    def cell(s: dict | None, key: str, fmt: str) -> str:
        if s is None or s[key]["median"] is None:
            return "n/a"
        return format(s[key]["median"], fmt)

    n_vis = sum(result["per_frame"]["fully_visible"]) if result["per_frame"]["fully_visible"] is not None else None
    n = len(result["per_frame"]["frame"])
    head2 = f"fully visible ({n_vis})" if n_vis is not None else "fully visible"
    lines = [f"{'median':<24}{f'all frames ({n})':>18}{head2:>22}"]
    for label, key, fmt in _ROWS:
        lines.append(f"{label:<24}{cell(s_all, key, fmt):>18}{cell(s_vis, key, fmt):>22}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from pipeline.errors import UsageError
    from pipeline.progress import FrameProgress
    from pipeline.usd.stage import open_stage
    from renders.compare_run import compare_stage
    from renders.render import stage_frames

    spp = SPP_DEFAULT if args.spp is None else args.spp
    size = parse_size(args.size) if args.size is not None else None
    frames = None
    if args.frames is not None:
        frames = parse_frames(args.frames, stage_frames(open_stage(args.stage)))
    if args.masks is not None and not Path(args.masks).is_dir():
        raise UsageError(f"--masks {args.masks}: not a directory; give a capture's masks directory (RUN/masks)")
    with FrameProgress("compare") as bar:
        result = compare_stage(args.stage, args.video, out_dir=args.output, frames=frames, size=size, spp=spp,
                               masks_dir=args.masks, progress=bar.update, variant=args.variant,
                               threads=args.threads)
    w, h = result["size"]
    a, b = result["frames"]
    print(f"walkcap compare: {result['stage']} vs {result['video']}: frames {a}..{b - 1} at {w}x{h}, "
          f"{result['render']['spp']} spp, Mitsuba {result['render']['variant']}, "
          f"{result['seconds']['total']:.1f} s")
    print(summary_table(result))
    print(f"-> {Path(result['out_dir']) / 'compare.json'}")
    sys.stdout.flush()
    return 0
