"""Malformed USD (issue 7): every damaged or semantically broken stage fed to `walkcap check`,
`walkcap render` and `walkcap remix` ends in success, exit 3 or exit 4 with one line on stderr:
never a traceback, a crash of the interpreter, a hang, or a partial output.

The corpus (tests.support.usd_corpus), from one small valid stage (12 frames, 160x120):
- byte-level damage (truncation, header and body bit flips, zeroed, duplicated and random
  spans; seeded) of the .usda layers and of the same layers as .usdc crate files, root included;
- crate files whose points array claims 2^40, 2^62, 2^64-1 elements or more than the file holds;
- the semantic breakages of DESIGN §4 and their neighbours: missing prims and properties, wrong
  prim and value types, missing `scales`, an untyped prim between SkelRoot and mesh, `constant`
  joint indices, NaN/inf/zero values, bad metadata (timeCodesPerSecond, frame range, up axis),
  bad topology, unanchored, missing, truncated, oversize (a PNG header claiming 100000x100000),
  non-regular (directory, FIFO) textures, cyclic, missing and non-USD sublayers, bad references.

Each command runs once per case in a child forked from a warm server (tests.support.forkrun:
a crash or hang is contained and counted); a sample also goes through the real CLI in a fresh
interpreter. Counts are printed (`pytest -s`).
"""

from __future__ import annotations

import importlib.util
import random
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from tests.support import corrupt, usd_corpus
from tests.support.forkrun import REPO, run_cases

SEED = 7071
CASE_TIMEOUT_S = 60.0
PRELOAD = ("pipeline.cli", "pipeline.validate", "pipeline.validate_command", "renders.render", "renders.command",
           "renders.output", "pipeline.package", "pipeline.package_command", "tests.support.forkrun:warm_render")
BYTE_CASES = (  # (base, file, damaged copies)
    ("usda", "layers/model.usda", 20), ("usda", "layers/shot.usda", 20), ("usda", "walker.usda", 8),
    ("usdc", "layers/model.usdc", 14), ("usdc", "layers/shot.usdc", 14), ("usdc", "walker.usdc", 6),
)
"""Crate cases cost a sandbox child each (pipeline.usd.sandbox, ~0.4-0.8 s here): fewer of them."""
HAS_REMIX = importlib.util.find_spec("pipeline.remix_command") is not None


def snapshot(directory: Path) -> dict[str, tuple[int, int]]:
    """rel path → (size, mtime_ns) of every file under `directory`; folders as (-1, 0) (a command
    may make and remove a scratch folder inside one: its mtime changes, nothing is left)."""
    out = {}
    for p in sorted(directory.rglob("*")):
        st = p.lstat()
        out[p.relative_to(directory).as_posix()] = (-1, 0) if p.is_dir() else (st.st_size, st.st_mtime_ns)
    return out


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> list[dict]:
    root = tmp_path_factory.mktemp("bad_usd")
    bases = usd_corpus.make_bases(root / "bases")
    rng = random.Random(SEED)
    cases: list[dict] = []

    def add(cid: str, base: str, edit, root_name: str = usd_corpus.ROOT) -> None:
        run = usd_corpus.new_case(bases[base], root / "cases" / cid)
        edit(run)
        cases.append({"id": cid, "run": run, "root": run / root_name, "kind": cid.split(":")[0]})

    for base, rel, n in BYTE_CASES:
        data = (bases[base] / rel).read_bytes()
        root_name = rel if "/" not in rel else usd_corpus.ROOT
        for i, (kind, bad) in enumerate(corrupt.mutations(data, rng, n)):
            add(f"bytes:{base}:{rel}:{kind}:{i:02d}", base,
                lambda run, rel=rel, bad=bad: usd_corpus.write_file(run, rel, bad), root_name)
    for cid, bad in usd_corpus.crate_huge_array_cases(bases["usdc"]):
        add(f"crate:{cid}", "usdc", lambda run, bad=bad: usd_corpus.write_file(run, "layers/model.usdc", bad))
    for cid, edit in usd_corpus.CASES:
        add(f"semantic:{cid}", "usda", edit)
    add("clean:usda", "usda", lambda run: None)
    add("clean:usdc", "usdc", lambda run: None)
    add("clean:usdc-root", "usdc", lambda run: None, "walker.usdc")
    for c in cases:
        c["before"] = snapshot(c["run"])
    background = root / "new_background.png"
    background.write_bytes(corrupt.png_bytes(32, 16))
    for c in cases:
        c["background"] = background
    return cases


def _argv(command: str, case: dict, out: Path) -> list[str]:
    if command == "check":
        return ["check", str(case["root"])]
    if command == "render":
        return ["render", str(case["root"]), "-o", str(out / "render.mp4"), "--spp", "1",
                "--variant", "scalar_rgb", "--threads", "1"]
    if command == "remix":
        return ["remix", str(case["root"]), "-o", str(case["run"] / "remix.usda"),
                "--background", str(case["background"])]
    raise ValueError(command)


ALLOWED = {"check": (0, 3, 4), "render": (0, 3), "remix": (0, 3, 4)}


def _problems(command: str, case: dict, rec: dict, out: Path) -> list[str]:
    if rec["timeout"]:
        return [f"hang (killed after {CASE_TIMEOUT_S:.0f} s)"]
    if rec["signal"] is not None:
        return [f"the interpreter died of signal {rec['signal']}"]
    problems = []
    lines = [ln for ln in rec["stderr"].splitlines() if ln.strip()]
    if rec["rc"] not in ALLOWED[command]:
        problems.append(f"exit {rec['rc']}: {lines[-4:]}")
    if len(lines) != 1:
        problems.append(f"{len(lines)} stderr lines: {lines[:4]}")
    elif rec["rc"] != 0 and not lines[0].startswith("walkcap: error: ") and command != "check":
        problems.append(f"error line is not walkcap's: {lines[0][:200]}")
    after = snapshot(case["run"])
    if command == "remix" and rec["rc"] == 0:
        new = set(after) - set(case["before"])
        if "remix.usda" not in new or any(not (n == "remix.usda" or n.startswith("textures/remix")) for n in new):
            problems.append(f"remix wrote more than its layer and textures: {sorted(new)}")
        changed = [k for k, v in case["before"].items() if after.get(k) != v and k != "textures"]
        if changed:
            problems.append(f"remix changed the capture's files: {changed[:5]}")
    elif after != case["before"]:
        changed = sorted(set(after) ^ set(case["before"]) | {k for k in after if after[k] != case["before"].get(k)})
        problems.append(f"{command} (exit {rec['rc']}) changed the run directory: {changed[:5]}")
    written = sorted(p.name for p in out.iterdir())
    if command == "render" and rec["rc"] == 0 and written != ["render.mp4"]:
        problems.append(f"render succeeded but wrote {written}")
    if command == "render" and rec["rc"] != 0 and written:
        problems.append(f"render failed but left {written}")
    return problems


def _run_corpus(command: str, corpus: list[dict], work: Path, minimum: int = 200) -> dict[str, dict]:
    outs = {c["id"]: work / "out" / str(i) for i, c in enumerate(corpus)}
    for o in outs.values():
        o.mkdir(parents=True)
    cases = [{"id": c["id"], "argv": _argv(command, c, outs[c["id"]]), "timeout": CASE_TIMEOUT_S} for c in corpus]
    preload = PRELOAD + (("pipeline.remix", "pipeline.remix_command") if command == "remix" else ())
    records = run_cases("pipeline.cli:main", cases, work / "forkrun", preload=preload,
                        commands=(command,), timeout=3000)
    by_id = {c["id"]: c for c in corpus}
    problems = {cid: p for cid, rec in records.items() if (p := _problems(command, by_id[cid], rec, outs[cid]))}
    if command == "remix":  # a remix that succeeded added its layer and texture: put the case back
        for cid, rec in records.items():
            if rec["rc"] == 0:
                (by_id[cid]["run"] / "remix.usda").unlink(missing_ok=True)
                shutil.rmtree(by_id[cid]["run"] / "textures" / "remix", ignore_errors=True)
    codes = Counter(rec["rc"] for rec in records.values())
    by_kind = Counter((by_id[cid]["kind"], rec["rc"]) for cid, rec in records.items())
    print(f"\nbad-USD corpus, walkcap {command}: {len(records)} cases run, {codes.get(0, 0)} ok, "
          f"{codes.get(3, 0)} exit 3, {codes.get(4, 0)} exit 4, {len(problems)} failures "
          f"({sum(r['seconds'] for r in records.values()):.1f} s in the children)")
    for (kind, rc), n in sorted(by_kind.items(), key=str):
        print(f"  {kind:9s} exit {rc}: {n}")
    assert len(records) == len(corpus) >= minimum
    assert not problems, "\n".join(f"{k}: {v}" for k, v in sorted(problems.items())[:25])
    for cid in ("clean:usda", "clean:usdc", "clean:usdc-root"):
        if cid in records:
            assert records[cid]["rc"] == 0, records[cid]["stderr"]
    return records


@pytest.mark.slow
def test_check_corpus(corpus: list[dict], tmp_path: Path) -> None:
    records = _run_corpus("check", corpus, tmp_path)
    # The DESIGN §4 breakages that stock validators miss are reported as the contract's rules.
    for cid, rule in (("no-scales", "walkcap:AnimationSamples"), ("geom-untyped", "walkcap:SkelStructure"),
                      ("joint-indices-constant", "walkcap:RigidBinding"), ("texture-unanchored", "walkcap:AssetPaths"),
                      ("sublayer-tcps-25", "walkcap:LayerMetadata"), ("untyped-parent-of-head", "walkcap:SkelStructure")):
        rec = records[f"semantic:{cid}"]
        assert rec["rc"] == 4 and rule in rec["stdout"], (cid, rec["stdout"][-500:], rec["stderr"])
    for cid in ("sublayer-cycle-root", "sublayer-text", "root-zero-bytes", "sublayer-is-directory"):
        assert records[f"semantic:{cid}"]["rc"] == 3, (cid, records[f"semantic:{cid}"]["stderr"])


@pytest.mark.slow
def test_render_corpus(corpus: list[dict], tmp_path: Path) -> None:
    records = _run_corpus("render", corpus, tmp_path)
    # Oversize and truncated images as textures and backgrounds: exit 3, before any pixel is decoded.
    for cid in ("texture-truncated-png", "texture-png-100000x100000", "background-png-100000x100000",
                "background-truncated-png", "texture-png-9000x9000", "texture-zero-bytes", "texture-jpeg-truncated",
                "texture-is-fifo", "resolution-100000x75000", "end-time-1e9", "sublayer-missing",
                "sublayer-cycle-two", "crate-points-count-2^40"):
        key = f"semantic:{cid}" if not cid.startswith("crate") else f"crate:{cid}"
        assert records[key]["rc"] == 3, (cid, records[key]["stderr"])
    assert "limit" in records["semantic:texture-png-100000x100000"]["stderr"]


@pytest.mark.slow
@pytest.mark.skipif(not HAS_REMIX, reason="walkcap remix (pipeline/remix_command.py) has not landed")
def test_remix_corpus(corpus: list[dict], tmp_path: Path) -> None:
    records = _run_corpus("remix", corpus, tmp_path)
    assert records["semantic:no-scales"]["rc"] in (3, 4)


QUICK = ("clean:usda", "clean:usdc", "crate:crate-points-count-2^40", "semantic:no-scales", "semantic:geom-untyped",
         "semantic:joint-indices-constant", "semantic:texture-unanchored", "semantic:sublayer-tcps-25",
         "semantic:root-tcps-0", "semantic:end-time-1e9", "semantic:resolution-100000x75000",
         "semantic:texture-png-100000x100000", "semantic:background-truncated-png", "semantic:texture-is-fifo",
         "semantic:sublayer-cycle-two", "semantic:sublayer-text", "semantic:camera-matrix-zero",
         "semantic:focal-length-as-string", "semantic:scales-zero", "semantic:no-skeleton",
         "bytes:usdc:layers/model.usdc:flip-body:02", "bytes:usda:layers/model.usda:truncate:00")
"""The default tier's slice of the corpus (the full one is the slow tier: ~1-2 min per command here)."""


@pytest.mark.parametrize("command", ["check", "render"] + (["remix"] if HAS_REMIX else []))
def test_quick_slice_of_the_corpus(corpus: list[dict], tmp_path: Path, command: str) -> None:
    cases = [c for c in corpus if c["id"] in QUICK]
    assert len(cases) == len(QUICK)
    _run_corpus(command, cases, tmp_path, minimum=len(QUICK))


CLI_SAMPLE = ("semantic:no-scales", "semantic:sublayer-text", "semantic:texture-png-100000x100000",
              "crate:crate-points-count-2^62", "bytes:usdc:layers/shot.usdc:flip-header:01")


@pytest.mark.parametrize("cid", CLI_SAMPLE)
def test_sample_through_the_real_cli(corpus: list[dict], tmp_path: Path, cid: str) -> None:
    """A fresh interpreter per command, as a user runs it (default threads, no fork)."""
    case = next(c for c in corpus if c["id"] == cid)
    for command in ("check", "render"):
        out = tmp_path / command
        out.mkdir()
        argv = _argv(command, case, out)
        proc = subprocess.run([sys.executable, "-m", "pipeline.cli", *argv], check=False, cwd=REPO, capture_output=True,
                              text=True, timeout=300)
        rec = {"rc": proc.returncode, "signal": None, "timeout": False, "stderr": proc.stderr, "stdout": proc.stdout}
        if proc.returncode < 0:
            rec["signal"] = -proc.returncode
        assert _problems(command, case, rec, out) == [], (command, proc.stderr[-800:])


def test_size_caps_are_settings(corpus: list[dict], tmp_path: Path) -> None:
    """limits.* (pipeline/limits.py) lower or raise the caps: a valid stage is refused, exit 3,
    with a line that names the setting, and nothing is written."""
    clean = next(c for c in corpus if c["id"] == "clean:usda")
    jobs, outs = [], {}
    for key, value in (("max_image_pixels", 64 * 64 - 1), ("max_render_pixels", 160 * 120 - 1),
                       ("max_render_frames", 11)):
        out = tmp_path / key
        out.mkdir()
        outs[key] = out
        jobs.append({"id": key, "timeout": CASE_TIMEOUT_S, "argv": [*_argv("render", clean, out), "--set",
                                                                     f"limits.{key}={value}"]})
    records = run_cases("pipeline.cli:main", jobs, tmp_path / "forkrun", preload=PRELOAD, commands=("render",))
    for key, rec in records.items():
        lines = [ln for ln in rec["stderr"].splitlines() if ln.strip()]
        assert rec["rc"] == 3 and len(lines) == 1 and f"limits.{key}" in lines[0], (key, rec["stderr"])
        assert not any(outs[key].iterdir())
