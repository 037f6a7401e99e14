"""Remix a capture into a new stage by override layers only: `walkcap remix STAGE -o NEW.usda`.

    walkcap remix STAGE -o NEW.usda [--background IMAGE|STAGE] [--motion STAGE|FILE.bvh]
                  [--period FRAMES] [--texture PART=IMAGE ...]

NEW.usda goes next to STAGE (in the capture's run directory) and sublayers it; new images are
copied into RUN/textures/remix/ as sRGB PNG. Render the result with `walkcap render NEW.usda`.
The rules, and what each option overrides, are in pipeline/remix.py.
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    from schemas.body import JOINT_NAMES  # light: numpy only

    p.add_argument("stage", metavar="STAGE", help="the capture's root layer (RUN/walker.usda, SHOT/truth.usda) or its run directory")
    p.add_argument("-o", "--output", required=True, metavar="NEW.usda",
                   help="the remix's root layer, in the capture's run directory (next to STAGE)")
    p.add_argument("--background", metavar="IMAGE|STAGE",
                   help="new background texture: a PNG/JPEG/EXR image, or a walkcap stage whose background to use")
    p.add_argument("--motion", metavar="STAGE|FILE.bvh",
                   help="new walk: a BVH file (retargeted) or a walkcap stage whose joint animation to use")
    p.add_argument("--period", type=float, default=None, metavar="FRAMES",
                   help="retime the gait to this period in frames (stride length kept, speed scaled)")
    p.add_argument("--texture", action="append", default=[], metavar="PART=IMAGE",
                   help=f"new texture for one body part (repeatable); PART is one of: {', '.join(JOINT_NAMES)}")


def run(args: argparse.Namespace) -> int:
    from pipeline.remix import RemixRequest, parse_texture_arg, remix

    textures = tuple(parse_texture_arg(t) for t in args.texture)
    req = RemixRequest(stage=args.stage, output=args.output, background=args.background, motion=args.motion,
                       period_frames=args.period, textures=textures)
    result = remix(req)
    changed = [k for k in ("background",) if k in result.textures]
    changed += [f"texture {p}" for p in result.textures if p != "background"]
    if result.gait:
        changed.append("motion")
    detail = "; ".join(result.notes)
    print(f"walkcap remix: {result.output.name} overrides {', '.join(changed)}"
          f"{f' ({detail})' if detail else ''}; {len(result.created)} new texture file(s)", file=sys.stderr)
    print(result.output)
    return 0
