"""Capture a walker from a video into a USD run directory: `walkcap capture VIDEO -o OUT`.

Runs the capture stages that exist, in order, and writes OUT/walker.usda (root), OUT/layers/
(one layer per stage), OUT/textures/, OUT/masks/ and OUT/run.json (DESIGN §3).
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("video", metavar="VIDEO", help="input video (any format FFmpeg decodes)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="run directory")
    p.add_argument("--frames", default=None, metavar="A:B", help="frame range to capture (default: all)")
    p.add_argument("--max-size", type=int, default=None, metavar="PX",
                   help="downscale for processing so the long side is at most PX (default 640); "
                        "the stage still describes the full frame")
    p.add_argument("--resume", action="store_true", help="skip stages whose inputs and config are unchanged")
    p.add_argument("--config", default=None, metavar="FILE.toml", help="capture settings (see README)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one setting, e.g. --set preprocess.registration.max_corners=400")


def run(args: argparse.Namespace) -> int:
    from pipeline.capture_config import CaptureConfig, capture_stages
    from pipeline.config import load_config
    from pipeline.model_layer import MODEL_SPEC
    from pipeline.runner import capture

    overrides = list(args.overrides)
    if args.max_size is not None:
        overrides.append(f"max_size={args.max_size}")
    cfg = load_config(CaptureConfig, args.config, overrides)
    record = capture(
        args.video, args.output, cfg, capture_stages(), MODEL_SPEC,
        frames=args.frames, resume=args.resume, log=lambda line: print(f"walkcap capture: {line}", file=sys.stderr),
    )
    done = ", ".join(f"{k} {v['status']}" for k, v in record["stages"].items())
    print(f"walkcap capture: {done}", file=sys.stderr)
    print(f"{args.output}/walker.usda")
    return 0
