"""Hostile asset paths (issue 7): every path a stage names, as a material's texture file or as a
sublayer, stays inside the run directory; `walkcap render`, `walkcap package` and `walkcap check`
refuse the others with exit 3 (check may report them as its AssetPaths rule, exit 4) and one line,
and write nothing.

Twelve forms, each pointing at a real file outside the run directory (so only confinement can
refuse it): `..` escapes (plain and behind an anchor), absolute, `file://`, a symlink out of the
run directory, a Windows drive and a UNC path, NUL, more than 4096 characters, look-alike Unicode
(fullwidth solidus, one-dot leader), and a FIFO inside the run directory (which would block any
reader forever). Cases run in children forked from a warm server (tests.support.forkrun), so a
hang is caught; one goes through the real CLI.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from pxr import Sdf

from tests.support import usd_corpus
from tests.support.forkrun import REPO, run_cases

TEXTURE_PROP = f"{usd_corpus.HEAD_TEXTURE}.inputs:file"
FORMS = ("dotdot", "dotdot-behind-anchor", "absolute", "file-uri", "symlink-out", "windows-drive", "unc", "nul",
         "very-long", "fullwidth-solidus", "one-dot-leader", "fifo")


def hostile(form: str, run: Path, outside: Path, kind: str) -> str:
    """The hostile path of `form` for a texture (authored in layers/shot.usda) or a sublayer
    (authored in walker.usda), naming `outside` (an existing file beyond the run directory)."""
    anchor = run / "layers" if kind == "texture" else run  # the directory of the authoring layer
    rel = os.path.relpath(outside, anchor)  # ../../../outside/secret.png: leaves the run directory
    name = outside.name
    if form == "symlink-out":
        link = run / "textures" / f"evil{outside.suffix}"
        os.symlink(outside, link)
        return f"{'..' if kind == 'texture' else '.'}/textures/{link.name}"
    if form == "fifo":
        fifo = run / "textures" / f"fifo{outside.suffix}"
        os.mkfifo(fifo)
        return f"{'..' if kind == 'texture' else '.'}/textures/{fifo.name}"
    return {
        "dotdot": rel,
        "dotdot-behind-anchor": f"./textures/../{rel}",
        "absolute": str(outside),
        "file-uri": f"file://{outside}",
        "windows-drive": f"C:\\outside\\{name}",
        "unc": f"\\\\server\\share\\{name}",
        "nul": f"./{name}\x00{rel}",
        "very-long": "./" + "a/../" * 1000 + rel,
        "fullwidth-solidus": rel.replace("/", "\uff0f"),
        "one-dot-leader": rel.replace("..", "\u2024\u2024"),
    }[form]


@pytest.fixture(scope="module")
def cases(tmp_path_factory) -> list[dict]:
    root = tmp_path_factory.mktemp("hostile")
    base = usd_corpus.make_bases(root / "bases")["usda"]
    outside_dir = root / "outside"
    outside_dir.mkdir()
    outside_png = outside_dir / "secret.png"
    shutil.copyfile(base / "textures/head.png", outside_png)
    outside_layer = outside_dir / "secret.usda"
    shutil.copyfile(base / usd_corpus.MODEL, outside_layer)
    out = []
    for kind in ("texture", "sublayer"):
        for form in FORMS:
            cid = f"{kind}:{form}"
            run = usd_corpus.new_case(base, root / "cases" / cid.replace(":", "-"))
            if kind == "texture":
                path = hostile(form, run, outside_png, kind)
                layer = Sdf.Layer.FindOrOpen(str(run / usd_corpus.SHOT))
                layer.GetAttributeAtPath(TEXTURE_PROP).default = Sdf.AssetPath(path)
                layer.Save()
            else:
                path = hostile(form, run, outside_layer, kind)
                layer = Sdf.Layer.FindOrOpen(str(run / usd_corpus.ROOT))
                layer.subLayerPaths.insert(0, path)
                layer.Save()
            del layer
            listing = sorted(p.relative_to(run).as_posix() for p in run.rglob("*"))
            out.append({"id": cid, "run": run, "form": form, "listing": listing, "scratch": root / "out" / cid})
    return out


def _argv(command: str, case: dict) -> list[str]:
    root = str(case["run"] / usd_corpus.ROOT)
    if command == "render":
        return ["render", root, "-o", str(case["scratch"] / "render.mp4"), "--spp", "1", "--variant", "scalar_rgb"]
    if command == "package":
        return ["package", root, "-o", str(case["scratch"] / "walker.usdz")]
    return ["check", root]


def _problems(command: str, case: dict, rec: dict) -> list[str]:
    if rec["timeout"] or rec["signal"] is not None:
        return [f"hang or crash: timeout={rec['timeout']} signal={rec['signal']}"]
    lines = [ln for ln in rec["stderr"].splitlines() if ln.strip()]
    problems = []
    allowed = (3, 4) if command == "check" else (3,)
    if rec["rc"] not in allowed:
        problems.append(f"exit {rec['rc']} (want {allowed}): {lines[-3:]}")
    if len(lines) != 1:
        problems.append(f"{len(lines)} stderr lines: {lines[:3]}")
    if command == "check" and rec["rc"] == 4 and "walkcap:AssetPaths" not in rec["stdout"]:
        problems.append("check failed without naming the AssetPaths rule")
    if sorted(p.relative_to(case["run"]).as_posix() for p in case["run"].rglob("*")) != case["listing"]:
        problems.append("the run directory changed")
    if any(case["scratch"].iterdir()):
        problems.append(f"wrote {sorted(p.name for p in case['scratch'].iterdir())}")
    return problems


def test_hostile_paths_are_refused_with_one_line_and_nothing_written(cases: list[dict], tmp_path: Path) -> None:
    jobs, by_id = [], {}
    for command in ("render", "package", "check"):
        for case in cases:
            case["scratch"].mkdir(parents=True, exist_ok=True)
            jid = f"{command}:{case['id']}"
            jobs.append({"id": jid, "argv": _argv(command, case), "timeout": 60})
            by_id[jid] = (command, case)
    records = run_cases("pipeline.cli:main", jobs, tmp_path / "forkrun",
                        preload=("pipeline.cli", "pipeline.validate", "pipeline.validate_command", "renders.command",
                                 "renders.render", "renders.output", "pipeline.package", "pipeline.package_command",
                                 "tests.support.forkrun:warm_render"),
                        commands=("render", "package", "check"))
    problems = {jid: p for jid, rec in records.items() if (p := _problems(*by_id[jid], rec))}
    codes = {}
    for jid, rec in records.items():
        codes.setdefault(jid.split(":")[0], []).append(rec["rc"])
    print(f"\nhostile paths: {len(cases)} stages ({len(FORMS)} forms x texture/sublayer) x 3 commands = "
          f"{len(records)} runs, {len(records) - len(problems)} refused as required, {len(problems)} failures; "
          + ", ".join(f"{c}: exit {sorted(set(v))}" for c, v in codes.items()))
    assert len(FORMS) >= 10 and len(records) == 3 * len(cases)
    assert not problems, "\n".join(f"{k}: {v}" for k, v in sorted(problems.items()))


def test_one_case_through_the_real_cli(cases: list[dict]) -> None:
    case = next(c for c in cases if c["id"] == "sublayer:absolute")
    case["scratch"].mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", *_argv("render", case)], check=False, cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    rec = {"rc": proc.returncode, "signal": None, "timeout": False, "stderr": proc.stderr, "stdout": proc.stdout}
    assert _problems("render", case, rec) == [], proc.stderr
    assert "outside the run directory" in proc.stderr or "is absolute" in proc.stderr
