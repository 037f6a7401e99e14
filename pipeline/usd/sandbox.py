"""Read an untrusted crate (.usdc / .usdz) stage in a child process first (the only reader of it).

usd-core maps a .usdc file and decodes its values lazily: a damaged file opens cleanly and fails
later, at the first read of a broken value, and on the way it can print to the process's stderr
(a `posix_madvise` failure on a forged offset, Boost.Python's "No to_python converter found for
VtBackgroundType" on an undecodable value) or, in principle, crash. Text layers (.usda) have no
such hazard: they are parsed completely when they open.

So before a stage whose layer graph holds a crate file is composed in walkcap's own process,
`check_in_child` runs this module as a child with address-space and CPU limits; the child opens
the stage with the same checks (`pipeline.usd.stage.open_stage`) and reads every field and time
sample of every layer it uses. The parent maps the outcome: exit 0 → go on; a one-line
`walkcap-error:` or `walkcap-unsafe:` → BadInputError / UnsafePathError (exit 3); a signal, a
timeout or an exhausted address space → BadInputError naming the file. Whatever the child printed
stays in the child.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
from pathlib import Path

from pipeline.errors import BadInputError, UnsafePathError

ADDRESS_SPACE_BYTES = 8 << 30
"""The child's address-space limit (a crate array that claims terabytes fails there, not here)."""
TIMEOUT_S = 300.0
"""Wall-clock limit of the child: reading every value of a large capture takes well under a second."""
_PREFIXES = (("walkcap-unsafe: ", UnsafePathError), ("walkcap-error: ", BadInputError))


def _lower(which: int, soft: int, hard: int) -> None:
    """Set a limit no higher than the one this process already has (it cannot be raised)."""
    _, current = resource.getrlimit(which)
    if current != resource.RLIM_INFINITY:
        soft, hard = min(soft, current), min(hard, current)
    resource.setrlimit(which, (soft, hard))


def _limits() -> None:  # runs in the child between fork and exec
    _lower(resource.RLIMIT_AS, ADDRESS_SPACE_BYTES, ADDRESS_SPACE_BYTES)
    _lower(resource.RLIMIT_CPU, int(TIMEOUT_S), int(TIMEOUT_S) + 5)


def check_in_child(path: str | os.PathLike, confine: bool, missing_sublayers_ok: bool) -> None:
    """Open the stage at `path` and read all of its values in a limited child; raise what it found."""
    cmd = [sys.executable, "-m", "pipeline.usd.sandbox", str(path)]
    if confine:
        cmd.append("--confine")
    if missing_sublayers_ok:
        cmd.append("--missing-sublayers-ok")
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    try:
        proc = subprocess.run(cmd, check=False, capture_output=True, text=True, errors="replace", env=env,
                              timeout=TIMEOUT_S, preexec_fn=_limits)
    except subprocess.TimeoutExpired:
        raise BadInputError(f"{path}: USD did not finish reading the stage in {TIMEOUT_S:.0f} s; the file is "
                            "damaged or forged") from None
    if proc.returncode == 0:
        return
    lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
    for line in reversed(lines):
        for prefix, error in _PREFIXES:
            if line.startswith(prefix):
                raise error(line[len(prefix):])
    if proc.returncode < 0:
        raise BadInputError(f"{path}: USD crashed reading the stage (signal {-proc.returncode}); the file is "
                            "damaged or hostile, regenerate it")
    reason = "it needs more memory than allowed" if "MemoryError" in proc.stderr else (
        lines[-1][:200] if lines else f"status {proc.returncode}")
    raise BadInputError(f"{path}: USD could not read the stage ({reason}); the file is damaged, regenerate it")


def read_every_value(layer) -> int:
    """Read every field of every spec and every time sample of `layer` (forces a crate file to
    decode all of its values; a value it cannot decode raises Tf.ErrorException); returns the
    number of values read."""
    from pxr import Sdf

    count = 0

    def visit(spec_path) -> None:
        nonlocal count
        spec = layer.GetObjectAtPath(spec_path)
        if spec is None:
            return
        for key in spec.ListInfoKeys():
            try:
                spec.GetInfo(key)
            except TypeError:  # decoded, but a C++ type Python has no converter for (subLayerOffsets)
                pass
            count += 1
        if spec_path.IsPropertyPath():
            for t in layer.ListTimeSamplesForPath(spec_path):
                layer.QueryTimeSample(spec_path, t)
                count += 1

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return count


def _child(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("stage")
    ap.add_argument("--confine", action="store_true")
    ap.add_argument("--missing-sublayers-ok", action="store_true")
    args = ap.parse_args(argv)

    from pxr import Tf

    from pipeline.usd.stage import open_stage, usd_error_summary

    try:
        stage = open_stage(args.stage, confine=args.confine, missing_sublayers_ok=args.missing_sublayers_ok,
                           sandbox=False)
        for layer in stage.GetUsedLayers():
            try:
                read_every_value(layer)
            except Tf.ErrorException as exc:
                raise BadInputError(f"{layer.identifier}: a value cannot be decoded ({usd_error_summary(exc)}); "
                                    "the file is damaged, regenerate it") from None
    except UnsafePathError as exc:
        print(f"walkcap-unsafe: {' '.join(str(exc).split())}", file=sys.stderr)
        return 3
    except BadInputError as exc:
        print(f"walkcap-error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 3
    return 0


def is_crate_or_package(path: Path) -> bool:
    """Whether `path` is a crate (.usdc) or a zip (.usdz) file, by its first bytes."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError:
        return False
    return head.startswith((b"PXR-USDC", b"PK\x03\x04"))


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
