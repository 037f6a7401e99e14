"""`walkcap remix`: override layers over a capture, checked on pixels and by `walkcap check`.

Captures are stand-ins made here: synthetic truth stages (`pipeline.synth.write_truth_stage`,
the same contract as a capture, written without rendering a video) and tests/support/stages.
- background swap: renders of the capture and the remix agree on the walker's pixels, and a
  flat-colour background shows that colour everywhere else;
- motion swap with a BVH walk (one written here from the gait prior; the Xia walk in the
  real-data tier): in stance the lowest sole point of each foot projects within 3 px of the
  ground line below it, the walker starts where the captured one does and goes its way;
- period × 1.25: the period measured from the remix's joint-angle curves is 1.25 × the one
  measured from the capture's, and a stride covers the same ground;
- bad inputs: one line, the right exit code, nothing written.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel

from pipeline.cli import main
from pipeline.colourspace import linear_to_srgb8, srgb8_to_linear
from pipeline.images import read_rgb8, write_rgb8
from pipeline.usd import prims
from pipeline.usd.camera import read_camera
from pipeline.usd.shot_info import read_gait, read_resolution
from pipeline.usd.walker import joint_world_positions
from schemas.body import JOINT_INDEX, JOINT_NAMES, Body
from schemas.motion import sole_points
from tests.support.stages import checker, make_stage
from tests.support.walk_bvh import prior_walk_bvh

FLAT = (30, 200, 60)
"""sRGB code values of the flat background used for the swap."""


# ---------------------------------------------------------------------------- helpers


def truth_shot(directory: Path, *, frames: int = 72, size: tuple[int, int] = (160, 120), camera: str = "static",
               period: float | None = 30.0, direction: str = "right", height: float = 1.70, seed: int = 1) -> Path:
    """A synthetic truth stage (no video) in `directory`; returns its root layer."""
    from pipeline.synth import SynthConfig, build_scene, write_truth_stage

    bg = directory.parent / f"{directory.name}_plate.png"
    write_rgb8(bg, checker(128, [(180, 160, 140), (70, 90, 110), (120, 60, 40)], cells=8))
    cfg = SynthConfig(frames=frames, width=size[0], height=size[1], camera=camera, period_frames=period,
                      direction=direction, walker_height_m=height, background=str(bg), texture_size=32, seed=seed)
    directory.mkdir(parents=True)
    return write_truth_stage(directory, cfg, build_scene(cfg))


def run_cli(capsys, *argv: str) -> tuple[int, str]:
    """Run `walkcap ARGV` in-process: (exit code, stderr followed by stdout)."""
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.err + captured.out


def remix_ok(capsys, stage: Path, out: Path, *options: str) -> Path:
    code, err = run_cli(capsys, "remix", stage, "-o", out, *options)
    assert code == 0, err
    code, err = run_cli(capsys, "check", out)
    assert code == 0, err
    return out


def snapshot(directory: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(directory)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(directory.rglob("*")) if p.is_file()}


def render(stage: Path, frames: range, size: tuple[int, int]) -> dict[int, np.ndarray]:
    from renders.render import render_frames

    return dict(render_frames(stage, frames=frames, size=size, spp=2))


def silhouettes(capsys, stage: Path, frames: range, size: tuple[int, int]) -> dict[int, np.ndarray]:
    """bool (H, W) walker masks: a remix of `stage` with a black background and white parts."""
    run_dir = stage.parent
    black, white = run_dir.parent / "black.png", run_dir.parent / "white.png"
    write_rgb8(black, np.zeros((4, 4, 3), np.uint8))
    write_rgb8(white, np.full((4, 4, 3), 255, np.uint8))
    out = run_dir / f"{stage.stem}_mask.usda"
    args = ["--background", black] + [a for n in JOINT_NAMES for a in ("--texture", f"{n}={white}")]
    remix_ok(capsys, stage, out, *args)
    return {k: img.min(axis=2) > 0.5 for k, img in render(out, frames, size).items()}


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)


def erode(mask: np.ndarray, r: int) -> np.ndarray:
    import cv2

    return cv2.erode(mask.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0


def dilate(mask: np.ndarray, r: int) -> np.ndarray:
    import cv2

    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0


def stage_frames(stage: Usd.Stage) -> range:
    return range(int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode()) + 1)


def foot_soles_world(stage: Usd.Stage, body: Body) -> dict[str, np.ndarray]:
    """Per foot, (T, N, 3) world positions of the sole points, through UsdSkel's own joints."""
    root = UsdSkel.Root(stage.GetPrimAtPath(prims.WALKER))
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimDefaultPredicate)
    query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath(prims.SKELETON)))
    xf = UsdGeom.XformCache()
    soles = dict(zip(("l_foot", "r_foot"), sole_points(body)))
    out = {name: [] for name in soles}
    for k in stage_frames(stage):
        xf.SetTime(Usd.TimeCode(k))
        mats = query.ComputeJointWorldTransforms(xf, False)
        for name, pts in soles.items():
            m = np.array(mats[JOINT_INDEX[name]]).T
            out[name].append(pts @ m[:3, :3].T + m[:3, 3])
    return {n: np.asarray(v) for n, v in out.items()}


def stance_ground_errors(path: Path) -> tuple[np.ndarray, int]:
    """Pixel distances, over the stance frames of each foot, between its lowest sole point and the
    ground point below it (y = 0), both projected through /Shot/Camera at the shot's raster;
    and the number of frames checked. Stance: the foot's ankle moves (plan view) slower than a
    fifth of the walker's mean speed."""
    stage = Usd.Stage.Open(str(path))
    frames = stage_frames(stage)
    gait = read_gait(stage, frames)
    body = Body(gait["height_m"])
    w, h = read_resolution(stage)
    cam = read_camera(stage, w, h, frames)
    fps = stage.GetTimeCodesPerSecond()
    joints = joint_world_positions(stage, frames)
    root = joints[:, JOINT_INDEX["torso"]]
    speed = np.linalg.norm(root[-1, [0, 2]] - root[0, [0, 2]]) / (len(frames) - 1) * fps
    errors = []
    for name, soles in foot_soles_world(stage, body).items():
        ankle = joints[:, JOINT_INDEX[name], :][:, [0, 2]]
        v = np.linalg.norm(np.gradient(ankle, axis=0), axis=1) * fps
        for k in np.nonzero(v < 0.2 * speed)[0]:
            low = soles[k][np.argmin(soles[k][:, 1])]
            ground = np.array([low[0], 0.0, low[2]])
            px, _ = cam.project(np.stack([low, ground]), int(k))
            errors.append(float(np.linalg.norm(px[0] - px[1])))
    return np.asarray(errors), len(errors)


def thigh_angle(path: Path) -> tuple[np.ndarray, float]:
    """The left thigh's angle in the walking plane (radians; 0 hangs down, + forward), per frame,
    from UsdSkel's joint positions; and the root's mean plan speed in metres per frame."""
    stage = Usd.Stage.Open(str(path))
    joints = joint_world_positions(stage, stage_frames(stage))
    root = joints[:, JOINT_INDEX["torso"]]
    travel = root[-1] - root[0]
    travel[1] = 0.0
    d = travel / np.linalg.norm(travel)
    seg = joints[:, JOINT_INDEX["l_shank"]] - joints[:, JOINT_INDEX["l_thigh"]]
    speed = float(np.linalg.norm(travel)) / (len(joints) - 1)
    return np.arctan2(seg @ d, -seg[:, 1]), speed


def period_of(curve: np.ndarray, lo: float, hi: float, harmonics: int = 3) -> float:
    """The period (frames) in [lo, hi] whose Fourier series (mean + `harmonics`) fits `curve`
    best in least squares (a fine grid, then a finer one around the best)."""
    k = np.arange(len(curve), dtype=np.float64)

    def residual(p: float) -> float:
        cols = [np.ones_like(k)]
        for n in range(1, harmonics + 1):
            cols += [np.cos(2 * np.pi * n * k / p), np.sin(2 * np.pi * n * k / p)]
        a = np.stack(cols, axis=1)
        coef, *_ = np.linalg.lstsq(a, curve, rcond=None)
        return float(np.sum((a @ coef - curve) ** 2))

    grid = np.arange(lo, hi, 0.05)
    best = grid[np.argmin([residual(p) for p in grid])]
    fine = np.arange(best - 0.05, best + 0.05, 0.002)
    return float(fine[np.argmin([residual(p) for p in fine])])


# ---------------------------------------------------------------------------- background


def test_background_swap_keeps_the_walker_pixels_and_replaces_the_rest(tmp_path, capsys) -> None:
    cap = truth_shot(tmp_path / "cap", frames=24)
    flat = tmp_path / "flat.png"
    write_rgb8(flat, np.broadcast_to(np.array(FLAT, np.uint8), (90, 160, 3)).copy())
    before = snapshot(cap.parent)
    out = remix_ok(capsys, cap, cap.parent / "bg.usda", "--background", flat)
    # The capture's own files are untouched; the remix added its layer and one texture.
    after = snapshot(cap.parent)
    assert {k: v for k, v in after.items() if k in before} == before
    new = sorted(set(after) - set(before))
    assert new[0] == "bg.usda" and len(new) == 2 and new[1].startswith("textures/remix/background-")
    assert Usd.Stage.Open(str(out)).GetRootLayer().subLayerPaths == ["./truth.usda"]

    frames, size = range(4, 7), (160, 120)
    orig, swap = render(cap, frames, size), render(out, frames, size)
    masks = silhouettes(capsys, cap, frames, size)
    flat_linear = srgb8_to_linear(np.array(FLAT, np.uint8))
    for k in frames:
        walker, outside = erode(masks[k], 1), ~dilate(masks[k], 2)
        assert walker.sum() > 150, "the walker should cover a few hundred pixels"
        # Walker pixels: the same in both renders (emitted textures, same geometry).
        assert psnr(orig[k][walker], swap[k][walker]) >= 60.0
        # Everything else: the flat colour (linear), and it was not that before.
        err = np.abs(swap[k][outside] - flat_linear).max(axis=1)
        assert np.mean(err < 2e-3) > 0.999
        assert np.mean(np.abs(orig[k][outside] - flat_linear).max(axis=1) < 2e-3) < 0.01


def test_background_from_another_stage_and_part_textures(tmp_path, capsys) -> None:
    cap = make_stage(tmp_path / "cap", frames=12)
    other = make_stage(tmp_path / "other", frames=6)
    plate = tmp_path / "plate.png"
    write_rgb8(plate, checker(64, [(250, 20, 20), (20, 20, 250)], cells=2))
    write_rgb8(other.parent / "textures" / "background.png", checker(96, [(5, 250, 5), (250, 250, 5)], cells=3))
    out = remix_ok(capsys, cap, cap.parent / "mix.usda", "--background", other.parent, "--texture", f"l_thigh={plate}",
                   "--texture", f"head={plate}")
    from pipeline.usd.materials import texture_of

    stage = Usd.Stage.Open(str(out))
    got = {}
    for prim_path in (prims.BACKGROUND, prims.part_mesh_path("l_thigh"), prims.part_mesh_path("head"),
                      prims.part_mesh_path("r_thigh")):
        asset, colour_space, layer = texture_of(stage.GetPrimAtPath(prim_path))
        assert colour_space == "sRGB"
        got[prim_path] = read_rgb8((Path(layer.realPath).parent / asset.path).resolve())
    np.testing.assert_array_equal(got[prims.BACKGROUND], read_rgb8(other.parent / "textures" / "background.png"))
    np.testing.assert_array_equal(got[prims.part_mesh_path("l_thigh")], read_rgb8(plate))
    np.testing.assert_array_equal(got[prims.part_mesh_path("head")], read_rgb8(plate))
    np.testing.assert_array_equal(got[prims.part_mesh_path("r_thigh")], read_rgb8(cap.parent / "textures" / "r_thigh.png"))
    # Rendered: the left thigh now shows the plate's colours, the right one its own.
    img = render(out, range(5, 6), (160, 120))[5]
    srgb = linear_to_srgb8(img).astype(np.int64)
    plate_px = np.all(np.abs(srgb - np.array([250, 20, 20])) <= 2, axis=2) | \
        np.all(np.abs(srgb - np.array([20, 20, 250])) <= 2, axis=2)
    assert plate_px.sum() >= 20


def test_the_same_remix_twice_is_byte_identical_and_reuses_its_texture(tmp_path, capsys) -> None:
    cap = make_stage(tmp_path / "cap", frames=6)
    flat = tmp_path / "flat.png"
    write_rgb8(flat, np.full((8, 8, 3), 77, np.uint8))
    out = remix_ok(capsys, cap, cap.parent / "r.usda", "--background", flat)
    first = out.read_bytes()
    textures = sorted((cap.parent / "textures" / "remix").iterdir())
    code, err = run_cli(capsys, "remix", cap, "-o", out, "--background", flat)
    assert code == 0 and "0 new texture file(s)" in err
    assert out.read_bytes() == first
    assert sorted((cap.parent / "textures" / "remix").iterdir()) == textures


# ---------------------------------------------------------------------------- motion


def _check_motion_remix(capsys, cap: Path, out: Path, bvh: str, max_px: float = 3.0) -> dict:
    remix_ok(capsys, cap, out, "--motion", bvh)
    errors, n = stance_ground_errors(out)
    assert n >= 10, f"only {n} stance frames found"
    assert errors.max() <= max_px, f"feet leave the ground line by up to {errors.max():.2f} px in stance"
    cap_stage, new = Usd.Stage.Open(str(cap)), Usd.Stage.Open(str(out))
    frames = stage_frames(cap_stage)
    cap_gait, new_gait = read_gait(cap_stage, frames), read_gait(new, frames)
    old_root = joint_world_positions(cap_stage, frames)[:, 0]
    new_root = joint_world_positions(new, frames)[:, 0]
    anchor = int(np.argmax(cap_gait["fully_visible"])) if cap_gait["fully_visible"].any() else 0
    np.testing.assert_allclose(new_root[anchor, [0, 2]], old_root[anchor, [0, 2]], atol=1e-3)
    d_old, d_new = old_root[-1] - old_root[0], new_root[-1] - new_root[0]
    assert d_old[[0, 2]] @ d_new[[0, 2]] > 0.95 * np.linalg.norm(d_old[[0, 2]]) * np.linalg.norm(d_new[[0, 2]])
    # The gait attributes describe the new motion; the fits of the replaced one are blocked.
    assert new_gait["period_frames"] != pytest.approx(cap_gait["period_frames"], rel=1e-3)
    walker = new.GetPrimAtPath(prims.WALKER)
    assert walker.GetAttribute("walkcap:fit:track").Get() in (None, 0.0)
    assert walker.GetAttribute("walkcap:fit:preprocess").Get() == cap_gait["fit"]["preprocess"]
    return {"errors": errors, "new_gait": new_gait, "speed": np.linalg.norm(d_new[[0, 2]]) / (len(frames) - 1)}


def test_motion_swap_with_a_bvh_walk_keeps_the_feet_on_the_ground(tmp_path, capsys) -> None:
    cap = truth_shot(tmp_path / "cap", frames=90, size=(320, 240), camera="panzoom", direction="left", period=34.0)
    bvh = prior_walk_bvh(tmp_path / "walk.bvh", fps=60.0, seconds=2.5, period_s=1.3)
    got = _check_motion_remix(capsys, cap, cap.parent / "walk.usda", bvh)
    # The BVH's own timing (1.3 s at 30 fps) and speed (the prior's stride per 1.3 s cycle).
    assert got["new_gait"]["period_frames"] == pytest.approx(39.0, rel=0.01)
    from schemas.gait import load_gait_prior

    stride = load_gait_prior().stride_per_leg * Body(1.70).leg_length_m
    assert got["speed"] * 39.0 == pytest.approx(stride, rel=0.03)
    # Pose p(k) rises by one per period and anchors sit where p = 0.
    pose, anchors = got["new_gait"]["pose"], got["new_gait"]["anchors"]
    assert anchors and all(min(pose[a], 1 - pose[a]) < 1.5 / 39.0 for a in anchors)


def test_motion_from_another_stage_takes_its_timing_and_speed(tmp_path, capsys) -> None:
    cap = truth_shot(tmp_path / "cap", frames=80, direction="left", period=34.0)
    src = truth_shot(tmp_path / "src", frames=70, direction="right", period=27.0, height=1.50, seed=2)
    out = remix_ok(capsys, cap, cap.parent / "from_src.usda", "--motion", src.parent)
    frames = range(80)
    new = Usd.Stage.Open(str(out))
    gait = read_gait(new, frames)
    assert gait["period_frames"] == pytest.approx(27.0, rel=0.01)
    src_stage = Usd.Stage.Open(str(src))
    src_root = joint_world_positions(src_stage, range(70))[:, 0]
    new_root = joint_world_positions(new, frames)[:, 0]
    src_speed = (src_root[-1, 0] - src_root[0, 0]) / 69
    new_speed = (new_root[-1, 0] - new_root[0, 0]) / 79
    assert new_speed == pytest.approx(-src_speed * 1.70 / 1.50, rel=0.02)  # leftwards, longer legs


@pytest.mark.realdata
def test_motion_swap_with_the_xia_walk(tmp_path, capsys, shared_data) -> None:
    cap = truth_shot(tmp_path / "cap", frames=120, size=(320, 240), camera="panzoom", direction="left", period=34.0)
    bvh = str(shared_data / "mocap" / "xia" / "neutral_01_000.bvh")
    got = _check_motion_remix(capsys, cap, cap.parent / "xia.usda", bvh)
    print(f"\nXia remix: stance foot vs ground line median {np.median(got['errors']):.2f} px, "
          f"max {got['errors'].max():.2f} px over {len(got['errors'])} foot-frames; "
          f"period {got['new_gait']['period_frames']:.2f} frames")
    # Pixels: the rendered walker's lowest row in single-support frames sits on the ground line.
    out = cap.parent / "xia.usda"
    frames = range(40, 46)
    masks = silhouettes(capsys, out, frames, (320, 240))
    stage = Usd.Stage.Open(str(out))
    cam = read_camera(stage, 320, 240, range(120))
    soles = foot_soles_world(stage, Body(1.70))
    for k in frames:
        rows = np.nonzero(masks[k].any(axis=1))[0]
        low = min((s[k][np.argmin(s[k][:, 1])] for s in soles.values()), key=lambda p: p[1])
        px, _ = cam.project(np.array([[low[0], 0.0, low[2]]]), k)
        assert abs((rows.max() + 0.5) - px[0, 1]) <= 3.0


# ---------------------------------------------------------------------------- period


def test_period_change_by_a_quarter_retimes_the_joint_curves(tmp_path, capsys) -> None:
    cap = truth_shot(tmp_path / "cap", frames=120, period=30.0)
    out = remix_ok(capsys, cap, cap.parent / "slow.usda", "--period", "37.5")
    curve0, speed0 = thigh_angle(cap)
    curve1, speed1 = thigh_angle(out)
    p0 = period_of(curve0, 20.0, 45.0)
    p1 = period_of(curve1, 20.0, 55.0)
    assert p0 == pytest.approx(30.0, rel=0.01)
    assert p1 / p0 == pytest.approx(1.25, rel=0.02)
    assert read_gait(Usd.Stage.Open(str(out)), range(120))["period_frames"] == pytest.approx(37.5, rel=0.01)
    assert speed1 * p1 == pytest.approx(speed0 * p0, rel=0.02)  # the same stride length
    # The thigh swings as far as before: retimed, not reshaped.
    assert np.ptp(curve1) == pytest.approx(np.ptp(curve0), rel=0.03)


# ---------------------------------------------------------------------------- bad inputs


@pytest.fixture
def small_capture(tmp_path) -> Path:
    return make_stage(tmp_path / "run", frames=8)


def _refused(capsys, run_dir: Path, argv: list, code: int, pattern: str) -> None:
    before = snapshot(run_dir)
    got, err = run_cli(capsys, *argv)
    assert got == code, err
    lines = err.strip().splitlines()  # stdout is empty on failure
    assert len(lines) == 1 and lines[0].startswith("walkcap: error:") and "Traceback" not in err, err
    assert pattern in lines[0], lines[0]
    assert snapshot(run_dir) == before


def test_bad_inputs_give_one_line_and_write_nothing(tmp_path, capsys, small_capture) -> None:
    run_dir = small_capture.parent
    img = tmp_path / "ok.png"
    write_rgb8(img, np.full((8, 8, 3), 90, np.uint8))
    truncated = tmp_path / "cut.png"
    write_rgb8(truncated, (np.random.default_rng(0).random((64, 64, 3)) * 255).astype(np.uint8))
    truncated.write_bytes(truncated.read_bytes()[:300])
    not_image = tmp_path / "notes.png"
    not_image.write_text("hello")
    out = run_dir / "new.usda"
    cases = [
        (["remix", tmp_path / "missing" / "walker.usda", "-o", out, "--background", img], 3, "no such file"),
        (["remix", small_capture, "-o", out, "--texture", f"tail={img}"], 2, "not a part"),
        (["remix", small_capture, "-o", out, "--texture", "l_thigh"], 2, "PART=IMAGE"),
        (["remix", small_capture, "-o", out, "--background", truncated], 3, "--background"),
        (["remix", small_capture, "-o", out, "--background", not_image], 3, "not a readable image"),
        (["remix", small_capture, "-o", out, "--texture", f"head={tmp_path / 'nope.png'}"], 3, "no such image"),
        (["remix", small_capture, "-o", tmp_path / "elsewhere.usda", "--background", img], 2, "run directory"),
        (["remix", small_capture, "-o", run_dir / "layers" / "x.usda", "--background", img], 2, "run directory"),
        (["remix", small_capture, "-o", small_capture, "--background", img], 2, "layer of the capture"),
        (["remix", small_capture, "-o", run_dir / "layers" / ".." / "walker.usda", "--period", "30"], 2, "capture"),
        (["remix", small_capture, "-o", out], 2, "nothing to remix"),
        (["remix", small_capture, "-o", out, "--period", "2"], 2, "--period"),
        (["remix", small_capture, "-o", out, "--motion", tmp_path / "walk.bvh"], 3, "no such BVH"),
        (["remix", small_capture, "-o", out, "--motion", img], 2, "--motion"),
        (["remix", small_capture, "-o", run_dir / "new.txt", "--background", img], 2, ".usda"),
    ]
    for argv, code, pattern in cases:
        _refused(capsys, run_dir, argv, code, pattern)
    # An existing file that is not a remix is not overwritten.
    (run_dir / "notes.usda").write_text("#usda 1.0\n")
    _refused(capsys, run_dir, ["remix", small_capture, "-o", run_dir / "notes.usda", "--background", img], 2,
             "not a walkcap remix")
    # A BVH that is not a walk.
    bad_bvh = tmp_path / "bad.bvh"
    bad_bvh.write_text("HIERARCHY\nROOT Hips\n{\n")
    _refused(capsys, run_dir, ["remix", small_capture, "-o", out, "--motion", bad_bvh], 3, "--motion")
    # The capture's own motion is too short (8 frames) to retime by whole cycles.
    _refused(capsys, run_dir, ["remix", small_capture, "-o", out, "--period", "20"], 3, "")


def test_a_remix_that_fails_validation_leaves_nothing(tmp_path, capsys, small_capture) -> None:
    run_dir = small_capture.parent
    (run_dir / "textures" / "head.png").unlink()  # the capture itself now breaks AssetPaths
    img = tmp_path / "ok.png"
    write_rgb8(img, np.full((8, 8, 3), 90, np.uint8))
    _refused(capsys, run_dir, ["remix", small_capture, "-o", run_dir / "new.usda", "--background", img], 4,
             "new.usda would not be valid")
    assert not (run_dir / "textures" / "remix").exists()


def test_texture_file_names_are_content_addressed(tmp_path, capsys, small_capture) -> None:
    img = tmp_path / "ok.png"
    pixels = np.full((8, 8, 3), 90, np.uint8)
    write_rgb8(img, pixels)
    remix_ok(capsys, small_capture, small_capture.parent / "a.usda", "--texture", f"torso={img}")
    files = list((small_capture.parent / "textures" / "remix").iterdir())
    assert len(files) == 1 and files[0].name.startswith("torso-")
    h = hashlib.sha256(f"{pixels.shape}".encode() + pixels.tobytes()).hexdigest()[:12]
    assert files[0].name == f"torso-{h}.png"
    shutil.rmtree(small_capture.parent / "textures" / "remix")
    code, err = run_cli(capsys, "check", small_capture.parent / "a.usda")
    assert code == 4 and "AssetPaths" in err
