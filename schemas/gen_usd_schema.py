"""Regenerate `schemas/usd/generatedSchema.usda` and `plugInfo.json` from `schema.usda`.

Runs usd-core's own usdGenSchema (it needs jinja2) in a subprocess, then fills in the path
placeholders that a codeless, resource-only plugin needs. `--check` exits 1 if the committed
files differ from what generation gives (used by the schema-drift test).

    python -m schemas.gen_usd_schema [--check]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

USD_DIR = Path(__file__).resolve().parent / "usd"
OUTPUTS = ("generatedSchema.usda", "plugInfo.json")
PLACEHOLDERS = {
    "@PLUG_INFO_LIBRARY_PATH@": "",
    "@PLUG_INFO_RESOURCE_PATH@": ".",
    "@PLUG_INFO_ROOT@": ".",
}


def generate(out_dir: Path) -> dict[str, str]:
    """Run usdGenSchema into `out_dir`; return {file name: text} with placeholders filled."""
    # usdGenSchema warns about C++ build files that a codeless schema does not have; keep its
    # output only for a failure.
    proc = subprocess.run(
        [sys.executable, "-m", "pxr.Usd.usdGenSchema", "-q", str(USD_DIR / "schema.usda"), str(out_dir)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"usdGenSchema failed:\n{proc.stdout}{proc.stderr}")
    texts = {}
    for name in OUTPUTS:
        text = (out_dir / name).read_text(encoding="utf-8")
        for key, value in PLACEHOLDERS.items():
            text = text.replace(key, value)
        texts[name] = text
    return texts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the committed files only")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        texts = generate(Path(tmp))
    stale = [n for n, t in texts.items() if not (USD_DIR / n).exists() or (USD_DIR / n).read_text(encoding="utf-8") != t]
    if args.check:
        for name in stale:
            print(f"{USD_DIR / name} is stale: run `python -m schemas.gen_usd_schema`", file=sys.stderr)
        return 1 if stale else 0
    for name, text in texts.items():
        (USD_DIR / name).write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
