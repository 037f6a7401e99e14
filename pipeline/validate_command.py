"""`walkcap check STAGE`: validate a stage against the walkcap USD contract (DESIGN §4, §6).

Runs every registered UsdValidation validator and walkcap's own rules (pipeline.validate) and
prints one line per finding on stdout, `SEVERITY rule  path  message`, then a one-line summary
on stderr (diagnostics go to stderr, results to stdout). With `--json`, stdout carries one JSON
object instead: {"stage", "ok", "strict", "partial", "exit_code", "errors", "warnings",
"findings": [{"rule", "severity", "path", "message"}, …]} (also for an unreadable stage, with
"error" set).

Exit codes: 0 no errors (warnings allowed), 4 any error (or any warning with --strict),
3 the stage cannot be opened or parsed, 2 usage. STAGE may also be a run directory; its root
layer (walker.usda, or truth.usda for a synthetic shot) is checked.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

# pxr and the rules load only when the command runs: `walkcap --help` stays fast.

EXIT_OK = 0
EXIT_VALIDATION = 4


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("stage", metavar="STAGE", help="root layer of the stage (.usda/.usdc/.usdz) or a run directory")
    parser.add_argument("--strict", action="store_true", help="fail (exit 4) on warnings too")
    parser.add_argument("--json", action="store_true", help="print a machine-readable JSON report on stdout")
    parser.add_argument(
        "--partial",
        action="store_true",
        help="check a stage that is not a full shot (a walker-only asset, a capture after an early stage): "
        "absent prims are not errors, present ones are checked in full",
    )


def _stage_path(arg: str) -> Path:
    """STAGE as given, or the root layer inside a run directory."""
    path = Path(arg)
    if path.is_dir():
        from pipeline.usd import prims

        for name in (prims.ROOT_LAYER, prims.SYNTH_ROOT_LAYER):
            if (path / name).is_file():
                return path / name
    return path


def run(args: argparse.Namespace) -> int:
    from pipeline.errors import BadInputError
    from pipeline.validate import failing, validate_stage

    path = _stage_path(args.stage)
    try:
        findings = validate_stage(path, partial=args.partial)
    except BadInputError as exc:
        if not args.json:
            raise  # pipeline.cli prints the one line and returns 3
        print(json.dumps({"stage": str(path), "ok": False, "strict": args.strict, "partial": args.partial,
                          "exit_code": exc.exit_code, "error": str(exc), "errors": 0, "warnings": 0,
                          "findings": []}, indent=2))
        print(f"walkcap: error: {exc}", file=sys.stderr)
        return exc.exit_code
    bad = failing(findings, args.strict)
    code = EXIT_VALIDATION if bad else EXIT_OK
    n_err = sum(f.severity == "error" for f in findings)
    n_warn = len(findings) - n_err
    if args.json:
        report = {"stage": str(path), "ok": code == EXIT_OK, "strict": args.strict, "partial": args.partial,
                  "exit_code": code, "errors": n_err, "warnings": n_warn,
                  "findings": [f.to_dict() for f in findings]}
        print(json.dumps(report, indent=2))
    else:
        for f in findings:
            print(f)
    verdict = "fails" if code else "passes"
    detail = " (--strict: warnings fail)" if args.strict and n_warn and not n_err else ""
    print(f"walkcap check: {path}: {n_err} error{'s' if n_err != 1 else ''}, {n_warn} warning"
          f"{'s' if n_warn != 1 else ''}; {verdict}{detail}", file=sys.stderr)
    return code
