"""Package a stage as one USDZ for hand-off: `walkcap package STAGE -o X.usdz`.

Flattened (one layer, so importers that skip sublayers see everything), with its textures
inside and only files from the stage's run directory; a failure leaves no file behind.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("stage", metavar="STAGE", help="root layer (RUN/walker.usda, SHOT/truth.usda) or a run directory")
    p.add_argument("-o", "--output", required=True, metavar="X.usdz", help="the package to write")


def run(args: argparse.Namespace) -> int:
    from pipeline.package import package_stage

    stage = Path(args.stage)
    if stage.is_dir():
        for name in ("walker.usda", "truth.usda"):
            if (stage / name).is_file():
                stage = stage / name
                break
    names = package_stage(stage, args.output)
    print(f"walkcap package: {len(names)} files, {Path(args.output).stat().st_size / 1e6:.1f} MB", file=sys.stderr)
    print(args.output)
    return 0
