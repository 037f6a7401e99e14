"""A second, independent USD reader (issue 7): tinyusdz reads what walkcap writes.

tinyusdz (PyPI `tinyusdz`, 0.9.4 here: a C++ USDA/USDC/USDZ loader with its own parser, no
usd-core code) is not a project dependency: the tests skip visibly where it is not installed
(`pip install tinyusdz`). What its Python API gives, as measured on 0.9.4:
- a .usdz package (flattened by `walkcap package`): every prim with its type, the stage
  metadata, the Skeleton's joints, every time sample of the SkelAnimation's translations,
  rotations (as x, y, z, w) and scales, mesh points and joint-index interpolation. It exposes
  none of a Camera's attributes (`property_names()` raises "failed to read property names"),
  so the camera is not compared.
- a layered root (walker.usda): `load` reads that one layer and does not compose its
  sublayers (no prims); the sublayer list appears in `export_to_string()`. Each sublayer is
  read on its own and compared with usd-core's reading of the same file.
Everything is compared with usd-core's reading of the same bytes.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd

from pipeline.package import package_stage
from pipeline.usd import prims
from tests.support.forkrun import REPO
from tests.support.stages import make_stage

tinyusdz = pytest.importorskip("tinyusdz", reason="second-parser tier: `pip install tinyusdz` (not a dependency)")

META = ("upAxis", "metersPerUnit", "timeCodesPerSecond", "startTimeCode", "endTimeCode", "defaultPrim")
ANIM_ARRAYS = ("translations", "rotations", "scales")


def _tiny_paths(stage) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    stage.visit_prims(lambda prim, path, depth: out.__setitem__(str(path), prim.type_name) or True)
    return out


def _as_array(value, columns: int) -> np.ndarray:
    data = memoryview(value)
    return np.asarray(data, dtype=np.float64).reshape(-1, columns)


def _pxr_array(value, columns: int, quat: bool = False) -> np.ndarray:
    if quat:  # tinyusdz gives the stored order (imaginary x, y, z, then real w)
        return np.array([[*q.GetImaginary(), q.GetReal()] for q in value], dtype=np.float64)
    return np.asarray(value, dtype=np.float64).reshape(-1, columns)


def _compare_animation(tiny_prim, pxr_attr_of, frames: int) -> int:
    """Every sample of the SkelAnimation arrays equal to usd-core's; returns the samples compared."""
    compared = 0
    for name, columns in (("translations", 3), ("rotations", 4), ("scales", 3)):
        samples = tiny_prim.get_attribute_timesamples(name)
        assert [t for t, _ in samples] == [float(k) for k in range(frames)], name
        attr = pxr_attr_of(name)
        for t, value in samples:
            ours = _pxr_array(attr(t), columns, quat=name == "rotations")
            np.testing.assert_array_equal(_as_array(value, columns), ours)  # the same stored floats/halves
            compared += 1
    return compared


def check_package(usdz: Path, frames: int) -> dict[str, int]:
    tiny = tinyusdz.load(str(usdz))
    stage = Usd.Stage.Open(str(usdz))
    ours = {str(p.GetPath()): p.GetTypeName() for p in stage.Traverse()}
    theirs = _tiny_paths(tiny)
    assert theirs == ours
    root = stage.GetRootLayer()
    assert tiny.get_metadata("upAxis") == "Y" and tiny.get_metadata("metersPerUnit") == 1.0
    assert tiny.get_metadata("timeCodesPerSecond") == root.timeCodesPerSecond
    assert (tiny.get_metadata("startTimeCode"), tiny.get_metadata("endTimeCode")) == (0.0, float(frames - 1))
    assert tiny.get_metadata("defaultPrim") == "Shot"
    joints = tiny.get_prim_at_path(prims.SKELETON).get_attribute("joints").value.to_string()
    assert re.findall(r'"([^"]+)"', joints) == [str(j) for j in stage.GetPrimAtPath(prims.SKELETON)
                                                 .GetAttribute("joints").Get()]
    anim = stage.GetPrimAtPath(prims.ANIMATION)
    samples = _compare_animation(tiny.get_prim_at_path(prims.ANIMATION),
                                 lambda n: lambda t: anim.GetAttribute(n).Get(Usd.TimeCode(t)), frames)
    head = f"{prims.GEOM}/head"
    tiny_head = tiny.get_prim_at_path(head)
    np.testing.assert_array_equal(_as_array(tiny_head.get_attribute("points").value, 3),
                                  np.asarray(stage.GetPrimAtPath(head).GetAttribute("points").Get(), np.float64))
    assert tiny_head.get_attribute_metadata("primvars:skel:jointIndices", "interpolation") == "vertex"
    return {"prims": len(theirs), "joints": len(re.findall(r'"([^"]+)"', joints)), "samples": samples}


def _prim_specs(layer: Sdf.Layer) -> set[str]:
    found: set[str] = set()
    layer.Traverse(Sdf.Path.absoluteRootPath, lambda p: found.add(str(p)) if p.IsPrimPath() else None)
    return found


def check_layered_root(root_path: Path, frames: int) -> dict[str, int]:
    tiny = tinyusdz.load(str(root_path))
    root = Sdf.Layer.FindOrOpen(str(root_path))
    for key in META:
        value = tiny.get_metadata(key)
        expected = {"upAxis": "Y", "metersPerUnit": 1.0, "timeCodesPerSecond": root.timeCodesPerSecond,
                    "startTimeCode": root.startTimeCode, "endTimeCode": root.endTimeCode,
                    "defaultPrim": root.defaultPrim}[key]
        assert value == expected, key
    text = tiny.export_to_string()
    listed = re.findall(r"@([^@]+)@", re.search(r"subLayers = \[(.*?)\]", text, re.DOTALL).group(1))
    assert listed == list(root.subLayerPaths)
    assert _tiny_paths(tiny) == {}  # tinyusdz's load does not compose: the prims live in the sublayers
    layers, samples = 0, 0
    for sub in root.subLayerPaths:
        path = (root_path.parent / sub).resolve()
        tiny_layer = tinyusdz.load(str(path))
        sdf = Sdf.Layer.FindOrOpen(str(path))
        specs = _prim_specs(sdf)
        assert set(_tiny_paths(tiny_layer)) == specs, sub
        if sdf.GetPrimAtPath(prims.ANIMATION) and sdf.GetAttributeAtPath(f"{prims.ANIMATION}.rotations"):
            samples += _compare_animation(
                tiny_layer.get_prim_at_path(prims.ANIMATION),
                lambda n, sdf=sdf: lambda t: sdf.QueryTimeSample(f"{prims.ANIMATION}.{n}", t), frames)
        layers += 1
    return {"layers": layers, "samples": samples}


def test_tinyusdz_reads_a_package_and_a_layered_root(tmp_path: Path) -> None:
    frames = 12
    root = make_stage(tmp_path / "run", frames=frames)
    usdz = tmp_path / "walker.usdz"
    package_stage(root, usdz)
    got = check_package(usdz, frames)
    layered = check_layered_root(root, frames)
    print(f"\ntinyusdz {tinyusdz.__version__ if hasattr(tinyusdz, '__version__') else ''}: package {got}; "
          f"layered root {layered}")
    assert got["joints"] == 12 and got["samples"] == 3 * frames and layered["samples"] == 3 * frames


@pytest.mark.slow
def test_tinyusdz_reads_a_real_capture(tmp_path: Path) -> None:
    shot, run = tmp_path / "shot", tmp_path / "run"
    for argv in (["synth", "-o", str(shot), "--frames", "40", "--size", "160x120", "--spp", "2"],
                 ["capture", str(shot / "video.mp4"), "-o", str(run)]):
        subprocess.run([sys.executable, "-m", "pipeline.cli", *argv], cwd=REPO, check=True, capture_output=True,
                       timeout=900)
    usdz = tmp_path / "capture.usdz"
    package_stage(run / "walker.usda", usdz)
    got = check_package(usdz, 40)
    layered = check_layered_root(run / "walker.usda", 40)
    print(f"\ntinyusdz on a capture: package {got}; layered root {layered}")
    assert layered["layers"] == 5 and got["samples"] == 120
