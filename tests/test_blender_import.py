"""Blender (bpy 5.0.1, its own environment and USD) imports a synthetic truth stage correctly.

Run only when WALKCAP_BPY_PYTHON names a Python with bpy (`.ci/run` makes one); skipped
visibly otherwise. Blender is Z-up: a USD point (x, y, z) arrives as (x, -z, y).
"""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from pipeline.synth import SynthConfig, build_scene, write_truth_stage
from pipeline.usd import prims
from pipeline.usd.walker import joint_world_positions
from schemas.body import JOINT_NAMES

PROBE = Path(__file__).parent / "blender" / "import_probe.py"

pytestmark = pytest.mark.blender


@pytest.fixture(scope="module")
def imported(tmp_path_factory, bpy_python):
    out = tmp_path_factory.mktemp("blender")
    cfg = SynthConfig(frames=40, camera="panzoom", seed=3)
    root = write_truth_stage(out, cfg, build_scene(cfg))
    frames = [0, 20, 39]
    report = out / "probe.json"
    proc = subprocess.run([bpy_python, str(PROBE), str(root), str(report), *map(str, frames)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return root, frames, json.loads(report.read_text())


def test_bones_have_the_contract_names(imported):
    _, _, data = imported
    assert data["result"] == ["FINISHED"]
    assert len(data["armatures"]) == 1
    assert data["bones"] == list(JOINT_NAMES)
    assert data["action_fcurves"] == 12 * 10  # location, quaternion, scale per bone


def test_bone_heads_match_usdskel_joint_positions(imported):
    root, frames, data = imported
    stage = Usd.Stage.Open(str(root))
    usd = joint_world_positions(stage, frames)
    for i, f in enumerate(frames):
        heads = data["heads"][str(f)]
        got = np.array([heads[n] for n in JOINT_NAMES])
        expected = np.stack([usd[i][:, 0], -usd[i][:, 2], usd[i][:, 1]], axis=1)  # Y-up → Z-up
        assert np.abs(got - expected).max() <= 1e-4, f"frame {f}"
    moved = np.abs(np.array(list(data["heads"]["0"].values())) - np.array(list(data["heads"]["20"].values()))).max()
    assert moved > 0.05  # the animation plays


def test_camera_lens_and_frame_range(imported):
    root, frames, data = imported
    stage = Usd.Stage.Open(str(root))
    cam = UsdGeom.Camera(stage.GetPrimAtPath(prims.CAMERA))
    for f in frames:
        usd_mm = cam.GetFocalLengthAttr().Get(Usd.TimeCode(f)) * 100.0  # tenths of a metre → mm
        assert abs(data["lens_mm"][str(f)] - usd_mm) <= 0.01
    assert abs(data["sensor_width_mm"] - cam.GetHorizontalApertureAttr().Get() * 100.0) <= 0.01
    assert len(set(round(v, 3) for v in data["lens_mm"].values())) > 1  # zoom is animated
    assert (data["frame_start"], data["frame_end"]) == (0, 39)
    # Blender keeps its scene at 24 fps (the importer has no fps option): documented in README.
    assert data["fps"] in (24.0, 30.0)


def test_every_part_is_textured_and_skinned(imported):
    root, _, data = imported
    for name in JOINT_NAMES:
        mesh = data["meshes"][name]
        assert "ARMATURE" in mesh["modifiers"] and mesh["vertex_groups"] == [name]
        images = [img for m in mesh["materials"] for img in m["images"]]
        assert images and all(Path(p).is_file() for p in images), name
        assert Path(images[0]).name == f"{name}.png"
    bg = data["meshes"]["Background"]["materials"][0]["images"]
    assert Path(bg[0]).name == "background.png"
