"""Blender (bpy 5.0.1) imports a full capture's walker.usda, not only a synthetic truth stage.

A 60-frame synthetic panzoom shot is rendered, captured with `walkcap capture` (every stage
that exists), and the capture's root layer is imported by the same probe as
test_blender_import: bones against UsdSkel, lens, frame range, skinning, the background plane's
mosaic texture and each part's recovered texture (the texture stage's `textures/<part>.png`).
"""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from pipeline.usd import prims
from pipeline.usd.walker import joint_world_positions
from schemas.body import JOINT_NAMES

PROBE = Path(__file__).parent / "blender" / "import_probe.py"
FRAMES = 60

pytestmark = [pytest.mark.blender, pytest.mark.slow]


@pytest.fixture(scope="module")
def imported(tmp_path_factory, bpy_python):
    from pipeline.capture_config import CaptureConfig, capture_stages
    from pipeline.model_layer import MODEL_SPEC
    from pipeline.runner import capture
    from pipeline.synth import SynthConfig, synth

    out = tmp_path_factory.mktemp("blender_capture")
    synth(out / "shot", SynthConfig(frames=FRAMES, camera="panzoom", seed=5, spp=4))
    run = capture(out / "shot" / "video.mp4", out / "run", CaptureConfig(), capture_stages(), MODEL_SPEC)
    root = out / "run" / prims.ROOT_LAYER
    frames = [0, FRAMES // 2, FRAMES - 1]
    report = out / "probe.json"
    proc = subprocess.run([bpy_python, str(PROBE), str(root), str(report), *map(str, frames)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return root, frames, json.loads(report.read_text()), run


def test_capture_imports_with_the_contract_bones(imported):
    _, _, data, run = imported
    assert set(run["stages"]) >= {"model", "preprocess", "recognize"}
    assert data["result"] == ["FINISHED"]
    assert len(data["armatures"]) == 1
    assert data["bones"] == list(JOINT_NAMES)


def test_capture_bone_heads_match_usdskel(imported):
    root, frames, data, _ = imported
    usd = joint_world_positions(Usd.Stage.Open(str(root)), frames)
    for i, f in enumerate(frames):
        got = np.array([data["heads"][str(f)][n] for n in JOINT_NAMES])
        expected = np.stack([usd[i][:, 0], -usd[i][:, 2], usd[i][:, 1]], axis=1)  # Y-up → Z-up
        assert np.abs(got - expected).max() <= 1e-4, f"frame {f}"


def test_capture_camera_frame_range_parts_and_background(imported):
    root, frames, data, _ = imported
    stage = Usd.Stage.Open(str(root))
    cam = UsdGeom.Camera(stage.GetPrimAtPath(prims.CAMERA))
    for f in frames:
        assert abs(data["lens_mm"][str(f)] - cam.GetFocalLengthAttr().Get(Usd.TimeCode(f)) * 100.0) <= 0.01
    assert (data["frame_start"], data["frame_end"]) == (0, FRAMES - 1)
    for name in JOINT_NAMES:
        mesh = data["meshes"][name]
        assert "ARMATURE" in mesh["modifiers"] and mesh["vertex_groups"] == [name]
    bg = data["meshes"]["Background"]["materials"][0]["images"]
    assert Path(bg[0]).name == "background.png" and Path(bg[0]).is_file()


def test_capture_parts_carry_their_recovered_textures(imported):
    _, _, data, run = imported
    assert "texture" in run["stages"]
    for name in JOINT_NAMES:
        images = data["meshes"][name]["materials"][0]["images"]
        assert [Path(i).name for i in images] == [f"{name}.png"], name
        assert Path(images[0]).is_file()
