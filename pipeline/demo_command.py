"""Run the whole pipeline on the embedded real clip: `walkcap demo [-o DIR]`.

capture → compare → report on `pipeline/assets/demo_walk.mp4` (a 4 s, 640×360 cut of the
Sports2D demo video, BSD-3-Clause; `python -m pipeline.make_demo_clip` says how it was made),
through the same functions `walkcap capture`, `walkcap compare` and `walkcap report` run, with
the same progress bars and errors. DIR (default `./walkcap-demo`) becomes a capture run
directory with compare/ and report/ in it; at the end the paths of the results and the
commands to look at them are printed on stdout.
"""

from __future__ import annotations

import argparse
import sys
import time

DEFAULT_DIR = "walkcap-demo"
CLIP = "demo_walk.mp4"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", default=DEFAULT_DIR, metavar="DIR",
                   help=f"run directory to write (default ./{DEFAULT_DIR}); an earlier demo there is replaced")


def run(args: argparse.Namespace) -> int:
    from importlib import resources
    from pathlib import Path

    from pipeline.capture_config import CaptureConfig, capture_stages
    from pipeline.config import load_config
    from pipeline.errors import BadInputError
    from pipeline.model_layer import MODEL_SPEC
    from pipeline.progress import FrameProgress
    from pipeline.report import REPORT_DIR, write_report
    from pipeline.runner import capture
    from renders.compare_command import summary_table
    from renders.compare_run import compare_stage

    def log(step: str):
        return lambda line: print(f"walkcap demo: {step}: {line}", file=sys.stderr)

    out = Path(args.output)
    t0 = time.monotonic()
    with resources.as_file(resources.files("pipeline").joinpath("assets", CLIP)) as clip:
        if not clip.is_file():
            raise BadInputError(f"{clip}: the embedded demo clip is missing from this install; reinstall walkcap")
        print(f"walkcap demo: capturing {clip.name} (120 frames, 640x360, 30 fps) into {out}", file=sys.stderr)
        cfg = load_config(CaptureConfig, None, [])
        capture(clip, out, cfg, capture_stages(), MODEL_SPEC, log=log("capture"))
        t_capture = time.monotonic() - t0
        stage = out / "walker.usda"
        print("walkcap demo: comparing the stage's render with the clip", file=sys.stderr)
        with FrameProgress("compare") as bar:
            result = compare_stage(stage, clip, out_dir=out / "compare", progress=bar.update)
        t_compare = time.monotonic() - t0 - t_capture
        print("walkcap demo: writing the report", file=sys.stderr)
        report = write_report(out, video=clip, run_compare=False, log=log("report"))
    total = time.monotonic() - t0
    missing = [v["title"] for v in report["sections"].values() if not v["available"]]
    print(f"walkcap demo: done in {total:.0f} s (capture {t_capture:.0f} s, compare {t_compare:.0f} s, "
          f"report {total - t_capture - t_compare:.0f} s)", file=sys.stderr)
    print(summary_table(result), file=sys.stderr)
    if missing:
        print(f"walkcap demo: report sections unavailable: {', '.join(missing)}", file=sys.stderr)
    html = out / REPORT_DIR / "index.html"
    print("\n".join([
        f"stage    {stage}    (open in usdview, or Blender: File > Import > Universal Scene Description)",
        f"report   {html}    (open in a web browser: one self-contained page)",
        f"compare  {out / 'compare' / 'compare.json'}    (+ contact_sheet.png, compare_metrics.png)",
        f"render   walkcap render {stage} -o {out / 'render.mp4'}",
        f"check    walkcap check {stage}",
    ]))
    return 0
