"""Make a synthetic walking shot with its ground-truth stage: `walkcap synth -o DIR`.

Writes DIR/truth.usda (+ layers/, textures/), DIR/video.mp4 rendered from it with Mitsuba, and
DIR/synth.json. Same options and seed, same bytes.
"""

from __future__ import annotations

import argparse
import sys
import time

from pipeline.errors import UsageError


def parse_size(text: str) -> tuple[int, int]:
    """'WxH' → (W, H); UsageError otherwise."""
    try:
        w, h = text.lower().split("x")
        return int(w), int(h)
    except ValueError:
        raise UsageError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 320x240") from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory (replaced atomically)")
    p.add_argument("--frames", type=int, default=120, help="number of frames (default 120)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate (default 30)")
    p.add_argument("--size", default="320x240", metavar="WxH", help="raster (default 320x240)")
    p.add_argument("--camera", default="static", choices=["static", "pan", "zoom", "panzoom", "handheld"],
                   help="camera path (default static)")
    p.add_argument("--motion", default="prior", metavar="prior|FILE.bvh",
                   help="'prior' (the gait prior) or a walking BVH file (default prior)")
    p.add_argument("--period", type=float, default=None, metavar="FRAMES",
                   help="gait period in frames (default: the prior's mean, or the BVH's own timing)")
    p.add_argument("--direction", default="right", choices=["left", "right"], help="walking direction (default right)")
    p.add_argument("--background", default=None, metavar="IMAGE",
                   help="background photograph (default: the shipped Sports2D plate)")
    p.add_argument("--seed", type=int, default=0, help="seed for textures, phase and camera shake (default 0)")
    p.add_argument("--spp", type=int, default=16, help="samples per pixel of the render (default 16)")
    p.add_argument("--variant", default="auto", choices=["auto", "scalar_rgb", "llvm_ad_rgb", "cuda_ad_rgb"],
                   help="Mitsuba variant (default auto: cuda, then llvm, then scalar)")


def run(args: argparse.Namespace) -> int:
    from pipeline.progress import FrameProgress
    from pipeline.synth import SynthConfig, synth

    width, height = parse_size(args.size)
    cfg = SynthConfig(
        frames=args.frames, fps=args.fps, width=width, height=height, camera=args.camera,
        motion=args.motion, period_frames=args.period, direction=args.direction,
        background=args.background, seed=args.seed, spp=args.spp, variant=args.variant,
    )
    start = time.monotonic()
    with FrameProgress("synth") as bar:
        manifest = synth(args.output, cfg, progress=bar.update)
    variant = manifest.get("render", {}).get("variant", "?")
    print(
        f"walkcap synth: {cfg.frames} frames {width}x{height} ({cfg.camera} camera, {cfg.motion} motion, "
        f"period {manifest['scene']['period_frames']:.2f} frames) rendered with {variant} "
        f"in {time.monotonic() - start:.1f} s",
        file=sys.stderr,
    )
    print(f"{args.output}/truth.usda")
    print(f"{args.output}/video.mp4")
    return 0
