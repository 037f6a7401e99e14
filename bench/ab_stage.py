"""A/B of one capture stage between two source trees, alternating in one command (bench helper).

    python bench/ab_stage.py STAGE RUN VIDEO --base TREE [--new TREE] [--pairs N]
                             [--set KEY=VALUE ...] [--set-new KEY=VALUE ...]

Runs this checkout's `bench/stage_alone.py STAGE RUN VIDEO --reps 1` over the base tree's stages
and the new tree's in turn (base, new, base, new, ...; `--tree`), N pairs, and prints every
run's wall and CPU seconds, the medians, the new/base ratios of the medians, the load, and
whether the two trees' last layers are byte-identical. On a shared machine whose speed drifts
from minute to minute only such alternating pairs give a ratio that means something (the
2026-12-22 notes). TREE is a checkout of walkcap, e.g. `git worktree add /tmp/base 8891deb`;
--new defaults to this checkout. `--set` applies to both trees, `--set-new` to the new one
only (an A/B of a setting: the same tree twice).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(tree: Path, args: argparse.Namespace, sets: list[str], out: Path) -> dict:
    """One run of the stage from `tree`'s code (this checkout's harness, so both sides are timed alike)."""
    cmd = [sys.executable, str(REPO / "bench" / "stage_alone.py"), args.stage, str(args.run), str(args.video),
           "--reps", "1", "--json", str(out.with_suffix(".json")), "--tree", str(tree)]
    for kv in sets:
        cmd += ["--set", kv]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"WALKCAP_STAGE_OUT": str(out)}
    done = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        last = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
        raise SystemExit(f"ab_stage: {tree}: stage_alone.py failed ({done.returncode}): {last[0]}")
    return json.loads(out.with_suffix(".json").read_text())


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("stage", choices=("preprocess", "recognize", "track", "texture"))
    ap.add_argument("run", type=Path)
    ap.add_argument("video", type=Path)
    ap.add_argument("--base", type=Path, required=True, help="the base tree (a walkcap checkout)")
    ap.add_argument("--new", type=Path, default=REPO, help="the new tree (default: this checkout)")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--set-new", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    for tree in (args.base, args.new):
        if not (tree / "stages" / args.stage / "__init__.py").is_file():
            print(f"ab_stage: {tree}: not a walkcap checkout (no stages/{args.stage}); give --base a checkout, "
                  "e.g. `git worktree add /tmp/base HEAD~5`", file=sys.stderr)
            return 2
    args.run, args.video = args.run.resolve(), args.video.resolve()
    runs: dict[str, list[dict]] = {"base": [], "new": []}
    with tempfile.TemporaryDirectory(prefix="walkcap-ab-") as tmp:
        layers = {name: Path(tmp) / f"{name}.usda" for name in runs}
        for i in range(args.pairs):
            for name, tree, sets in (("base", args.base, args.set), ("new", args.new, args.set + args.set_new)):
                r = _run(tree.resolve(), args, sets, layers[name])
                runs[name].append(r)
                print(f"pair {i + 1} {name}: wall {r['wall_s'][0]:.2f} s, CPU {r['cpu_s'][0]:.2f} s, "
                      f"load {r['load'][0]:.2f}", flush=True)
        same = layers["base"].read_bytes() == layers["new"].read_bytes()
    med = {name: {k: statistics.median(r[k][0] for r in rs) for k in ("wall_s", "cpu_s")} for name, rs in runs.items()}
    frames = runs["new"][0]["frames"]
    for name in runs:
        print(f"{name}: median wall {med[name]['wall_s']:.2f} s ({frames / med[name]['wall_s']:.1f} fps), "
              f"CPU {med[name]['cpu_s']:.2f} s")
    print(f"new/base: wall {med['new']['wall_s'] / med['base']['wall_s']:.3f}, "
          f"CPU {med['new']['cpu_s'] / med['base']['cpu_s']:.3f}; layers {'byte-identical' if same else 'differ'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
