"""Measurement (not a test): how well a capture's rendered walker covers the detected walker.

    python bench/silhouette_iou.py RUN_DIR [--layers track,recognize,preprocess,model]

Renders the walker of RUN_DIR/walker.usda (or of the given layers only, strongest first, e.g.
`recognize,preprocess,model` to judge recognize alone) as a flat silhouette with the Mitsuba
bridge at the processing size (tests/support/truth.walker_masks), and compares it with
masks/walker.mkv over the frames where run.json marks the walker fully visible. Prints the
median, 10th percentile and minimum IoU and the median area ratio (model / detected).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--layers", default=None, help="comma-separated layer names, strongest first (default: the root's)")
    args = ap.parse_args()

    from pipeline.mask_video import iter_masks
    from pipeline.usd.stage import set_root_metadata
    from tests.support.truth import walker_masks

    run = json.loads((args.run_dir / "run.json").read_text())
    visible = run["stages"]["preprocess"]["per_frame"]["walker_fully_visible"]
    w, h = run["input"]["processing_size"]
    detected = list(iter_masks(args.run_dir / "masks" / "walker.mkv"))
    with tempfile.TemporaryDirectory() as tmp:
        root = args.run_dir / "walker.usda"
        if args.layers:
            from pxr import Sdf

            work = Path(tmp) / "run"
            shutil.copytree(args.run_dir, work, ignore=shutil.ignore_patterns("*.mkv"))
            root = work / "judged.usda"
            layer = Sdf.Layer.CreateNew(str(root))
            set_root_metadata(layer, run["input"]["fps"], len(visible))
            layer.subLayerPaths = [f"./layers/{name}.usda" for name in args.layers.split(",")]
            layer.Save()
        rows = []
        for k, model in walker_masks(root, Path(tmp) / "masks", size=(w, h)):
            if visible[k]:
                d = detected[k]
                rows.append(((model & d).sum() / max(1, (model | d).sum()), model.sum() / max(1, d.sum())))
    iou, area = np.array(rows).T
    print(f"silhouette IoU over {len(iou)} fully visible frames: median {np.median(iou):.3f}, "
          f"p10 {np.percentile(iou, 10):.3f}, min {iou.min():.3f}; area model/detected median {np.median(area):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
