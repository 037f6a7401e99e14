"""Asset-path confinement (10 hostile forms) and atomic outputs."""

import os

import pytest

from pipeline.atomic import atomic_dir, sweep_leftovers, write_text
from pipeline.errors import UnsafePathError
from pipeline.usd.assets import resolve_asset

HOSTILE = [
    "../../outside/evil.png",         # .. escape
    "/etc/hosts",                     # absolute
    "file:///etc/hosts",              # URI scheme
    "C:\\textures\\x.png",            # Windows drive
    "\\\\host\\share\\x.png",         # UNC
    "./tex\x00tures/x.png",           # NUL
    "./" + "a/" * 600 + "x.png",      # very long
    "./textures\u2215x.png",          # look-alike Unicode slash
    "\u2024\u2024/x.png",             # look-alike one-dot leaders for '..'
    "textures/x.png",                 # unanchored search path
]


@pytest.mark.parametrize("asset", HOSTILE, ids=range(len(HOSTILE)))
def test_hostile_asset_paths_are_rejected(tmp_path, asset):
    run = tmp_path / "run"
    (run / "layers").mkdir(parents=True)
    with pytest.raises(UnsafePathError):
        resolve_asset(asset, run / "layers", run)


def test_symlink_out_of_the_run_directory_is_rejected(tmp_path):
    run = tmp_path / "run"
    (run / "textures").mkdir(parents=True)
    secret = tmp_path / "secret.png"
    secret.write_bytes(b"x")
    os.symlink(secret, run / "textures" / "x.png")
    with pytest.raises(UnsafePathError, match="outside the run directory"):
        resolve_asset("./textures/x.png", run, run)


def test_inside_paths_resolve(tmp_path):
    (tmp_path / "textures").mkdir()
    (tmp_path / "layers").mkdir()
    assert resolve_asset("../textures/x.png", tmp_path / "layers", tmp_path) == (tmp_path / "textures" / "x.png").resolve()


def test_atomic_dir_replaces_as_a_whole_or_not_at_all(tmp_path):
    out = tmp_path / "out"
    with atomic_dir(out) as d:
        write_text(d / "a.txt", "1")
    with pytest.raises(RuntimeError):
        with atomic_dir(out) as d:
            write_text(d / "b.txt", "2")
            raise RuntimeError("killed")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_sweep_removes_leftover_temporaries(tmp_path):
    (tmp_path / ".walkcap-tmp-abc.usda").write_text("x")
    (tmp_path / ".walkcap-tmp-dir").mkdir()
    (tmp_path / "keep.usda").write_text("x")
    assert sweep_leftovers(tmp_path) == 2
    assert [p.name for p in tmp_path.iterdir()] == ["keep.usda"]
