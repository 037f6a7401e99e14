"""`walkcap`: one entry point, one subcommand per job (DESIGN §6).

Each command lives in its own module exposing `add_arguments(parser)` and `run(args) -> int`;
this module only builds the parser, dispatches, and maps errors to exit codes:
0 ok, 1 internal error (traceback), 2 usage, 3 bad input, 4 validation failed. A user's mistake
prints one line, `walkcap: error: <what, where, what to do>`, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Sequence

from pipeline import __version__
from pipeline.errors import EXIT_INTERNAL, EXIT_USAGE, WalkcapError

COMMANDS: dict[str, tuple[str, str]] = {
    "capture": ("pipeline.capture_command", "capture a walker from a video into a USD run directory"),
    "synth": ("pipeline.synth_command", "make a synthetic walking shot with its ground-truth stage"),
    "render": ("renders.command", "render a stage with Mitsuba to a video or image frames"),
    "compare": ("renders.compare_command", "render a stage and score it against its video (PSNR, SSIM, IoU, ΔE)"),
    "remix": ("pipeline.remix_command", "make a new stage from a capture by override layers (background, motion, period, textures)"),
    "check": ("pipeline.validate_command", "validate a stage against the walkcap USD contract"),
    "package": ("pipeline.package_command", "package a stage as a flattened .usdz with its textures"),
    "report": ("pipeline.report_command", "write a self-contained HTML report (and report.json) of a capture run"),
    "demo": ("pipeline.demo_command", "capture, compare and report the embedded real clip; prints where the results are"),
}
"""Subcommand → (module, one-line help). Modules are imported only when their command runs."""


class _Parser(argparse.ArgumentParser):
    """argparse that exits with code 2 and one line (its default), never a traceback."""

    def error(self, message: str) -> None:  # noqa: D102
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="walkcap",
        description="Capture a walking person from a monocular video into an OpenUSD asset "
        "(camera, background, UsdSkel walker, textures) and render it back with Mitsuba.",
        epilog="Exit codes: 0 ok, 1 internal error, 2 usage, 3 bad input, 4 validation failed.",
    )
    parser.add_argument("--version", action="version", version=f"walkcap {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=(module.__doc__ or help_text).strip().splitlines()[0])
        module.add_arguments(p)
        p.set_defaults(_module=module_name)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Console-script entry point; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        module = importlib.import_module(args._module)
        return int(module.run(args) or 0)
    except WalkcapError as exc:
        print(f"walkcap: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("walkcap: interrupted", file=sys.stderr)
        return 130
    except Exception:  # a bug: say so, with the traceback a developer needs
        traceback.print_exc()
        print("walkcap: internal error (a bug; please report it with the traceback above)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
