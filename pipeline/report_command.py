"""Write an HTML report of a capture run: `walkcap report OUT [--video VIDEO] [--no-compare]`.

Writes OUT/report/index.html (one self-contained page: summary, contact sheet, skeleton
overlay video, joint-angle and camera plots, recognize similarity, compare metrics, validation,
timings) and OUT/report/report.json (the figures it shows). Runs `walkcap compare` first when
OUT/compare/compare.json is missing, unless --no-compare. Sections that cannot be made (no
video found, no compare) say so on the page. `pipeline.report` documents every section and key.
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("output", metavar="OUT", help="a capture run directory (what `walkcap capture VIDEO -o OUT` wrote)")
    p.add_argument("--video", default=None, metavar="VIDEO",
                   help="the captured video (default: found by name next to OUT, in OUT, or in the current "
                        "directory, and checked against run.json's digest)")
    p.add_argument("--no-compare", action="store_true",
                   help="do not run compare when OUT/compare/compare.json is missing (those sections say so)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from pipeline.report import REPORT_DIR, write_report

    def log(line: str) -> None:
        print(f"walkcap report: {line}", file=sys.stderr)

    data = write_report(args.output, video=args.video, run_compare=not args.no_compare, log=log)
    missing = [v["title"] for v in data["sections"].values() if not v["available"]]
    if missing:
        log(f"{len(missing)} section(s) unavailable: {', '.join(missing)}")
    print(Path(args.output) / REPORT_DIR / "index.html")
    return 0
