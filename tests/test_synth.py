"""Synthetic shots: the derived scene (fast) and the whole `walkcap synth` (slow tier)."""

import hashlib
import json

import numpy as np
import pytest
from pxr import Usd

from pipeline.synth import SynthConfig, anchor_frames, build_scene
from pipeline.usd.walker import walker_points_world


@pytest.mark.parametrize("camera", ["static", "pan", "zoom", "panzoom", "handheld"])
@pytest.mark.parametrize("direction", ["left", "right"])
def test_walker_stays_in_view_and_walks_the_right_way(camera, direction):
    cfg = SynthConfig(frames=90, camera=camera, direction=direction, seed=1)
    scene = build_scene(cfg)
    pts = walker_points_world(scene.body, scene.motion)
    x = scene.motion.translations[:, 0, 0]
    assert np.sign(x[-1] - x[0]) == (1 if direction == "right" else -1)
    in_view = 0
    for k in range(cfg.frames):
        px, depth = scene.camera.project(pts[k], k)
        assert (depth > 0).all()
        inside = (px[:, 0] >= 0) & (px[:, 0] <= cfg.width) & (px[:, 1] >= 0) & (px[:, 1] <= cfg.height)
        in_view += inside.all()
        height_px = px[:, 1].max() - px[:, 1].min()
        assert height_px > 0.25 * cfg.height
    assert in_view >= 0.9 * cfg.frames
    # Feet on the ground: the lowest point of the walker touches y = 0 every frame.
    np.testing.assert_allclose(pts[..., 1].min(axis=1), 0.0, atol=1e-9)


def test_background_covers_every_view():
    scene = build_scene(SynthConfig(frames=60, camera="handheld"))
    c = scene.background_corners
    for k in range(60):
        px, _ = scene.camera.project(c, k)
        assert px[:, 0].min() < 0 and px[:, 0].max() > 320 and px[:, 1].min() < 0 and px[:, 1].max() > 240


def test_anchor_frames_are_where_the_pose_wraps():
    assert anchor_frames(0.0, 30.0, 100, 0.0) == [0, 30, 60, 90]
    assert anchor_frames(0.25, 30.0, 100, 0.0) == [22, 52, 82]  # p = 0 at k = 22.5 → nearest
    assert anchor_frames(0.0, 30.0, 100, 0.5) == [15, 45, 75]


def test_scene_is_deterministic_in_the_seed():
    a, b = build_scene(SynthConfig(seed=5)), build_scene(SynthConfig(seed=5))
    assert a.phase == b.phase and np.array_equal(a.motion.rotations, b.motion.rotations)
    assert all(np.array_equal(a.textures[n], b.textures[n]) for n in a.textures)
    assert build_scene(SynthConfig(seed=6)).phase != a.phase


@pytest.mark.slow
def test_synth_writes_a_valid_shot_that_renders_back(tmp_path):
    from pipeline.cli import main
    from pipeline.validate import validate_stage
    from pipeline.video import iter_frames, probe_video
    from renders.render import render_frames

    out = tmp_path / "shot"
    assert main(["synth", "-o", str(out), "--frames", "24", "--camera", "panzoom", "--seed", "2"]) == 0
    root = out / "truth.usda"
    assert [f for f in validate_stage(root) if f.severity == "error"] == []
    info = probe_video(out / "video.mp4")
    assert (info.width, info.height, info.frame_count) == (320, 240, 24)
    manifest = json.loads((out / "synth.json").read_text())
    assert manifest["config"]["camera"] == "panzoom"
    # Rendering truth.usda again reproduces the video (only encoding loss between them).
    from pipeline.colourspace import linear_to_srgb8

    psnrs = []
    for (k, linear), decoded in zip(render_frames(root, spp=16), iter_frames(out / "video.mp4")):
        ref = linear_to_srgb8(linear).astype(np.float64)
        mse = np.mean((ref - decoded.astype(np.float64)) ** 2)
        psnrs.append(10 * np.log10(255.0**2 / max(mse, 1e-12)))
    assert len(psnrs) == 24 and min(psnrs) >= 40.0
    stage = Usd.Stage.Open(str(root))
    assert stage.GetEndTimeCode() == 23


@pytest.mark.slow
def test_synth_is_byte_identical_for_the_same_seed(tmp_path):
    from pipeline.cli import main

    digests = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert main(["synth", "-o", str(out), "--frames", "8", "--size", "160x120", "--camera", "handheld"]) == 0
        digests.append({p.relative_to(out).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
                        for p in sorted(out.rglob("*")) if p.is_file()})
    assert digests[0] == digests[1]


@pytest.mark.parametrize("camera", ["static", "pan", "zoom", "panzoom", "handheld"])
def test_walkcap_check_passes_on_every_synth_truth_stage(tmp_path, camera):
    from pipeline.synth import write_truth_stage
    from pipeline.validate import validate_stage

    cfg = SynthConfig(frames=30, camera=camera, seed=4, direction="left")
    root = write_truth_stage(tmp_path, cfg, build_scene(cfg))
    assert [str(f) for f in validate_stage(root)] == []


def test_walkcap_check_passes_on_a_bvh_driven_truth_stage(tmp_path, shared_data):
    from pipeline.synth import write_truth_stage
    from pipeline.validate import validate_stage

    cfg = SynthConfig(frames=150, camera="pan", motion=str(shared_data / "mocap/xia/neutral_01_000.bvh"), period_frames=34)
    scene = build_scene(cfg)
    assert scene.period_frames == pytest.approx(34.0)
    root = write_truth_stage(tmp_path, cfg, scene)
    assert [str(f) for f in validate_stage(root)] == []
