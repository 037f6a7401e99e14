"""`walkcap report`: the page is self-contained, report.json holds the documented figures, the
figures are right (joint angle signs, camera angles, cycle starts, the projected skeleton),
and a bad run directory exits 3 with one line.

The run directory here is built directly (a valid 12-frame stage from tests/support/stages.py,
its own render as the "input video", and a run.json in the runner's format) so the fast tier
needs no capture; tests/test_demo.py runs the real capture → compare → report chain.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main

FRAMES = 12
SIZE = (160, 120)
DOCUMENTED_KEYS = {"format", "version", "walkcap", "run_dir", "stage", "video", "sections", "summary", "gait",
                   "joint_angles", "camera", "overlay", "compare", "validation", "timings"}
SECTIONS = ["summary", "contact", "overlay", "angles", "camera", "recognize", "compare", "validation", "timings"]


def _run_record(video: Path) -> dict:
    from pipeline.runner import RUN_FORMAT, sha256_file

    hidden = [k in (3, 4) for k in range(FRAMES)]
    return {
        "format": RUN_FORMAT, "version": 1, "walkcap": "test", "python": "3",
        "input": {"file": video.name, "sha256": sha256_file(video), "width": SIZE[0], "height": SIZE[1],
                  "fps": 30.0, "declared_frames": FRAMES, "frames": [0, FRAMES], "processing_size": list(SIZE)},
        "config": {},
        "stages": {
            "model": {"status": "done", "seconds": 0.01, "fps": 1200.0, "warnings": [], "notes": []},
            "preprocess": {"status": "done", "seconds": 1.5, "fps": 8.0,
                           "warnings": ["walker <cut> by the frame edge in frames 3-4"], "notes": ["a note"],
                           "per_frame": {"walker_fully_visible": [not h for h in hidden]}},
        },
        "validation": {"partial": True, "errors": [], "warnings": []},
    }


def build_run(root: Path) -> Path:
    """Write `root/clip.mp4` (a small stage's own render) and `root/run/` (a capture run of it,
    run.json in the runner's format); returns `root/run`."""
    from pipeline.video import VideoWriter
    from renders.render import render_frames
    from tests.support.stages import make_stage

    stage = make_stage(root / "run", frames=FRAMES, width=SIZE[0], height=SIZE[1], pan=True)
    video = root / "clip.mp4"
    with VideoWriter(video, SIZE[0], SIZE[1], 30.0) as vw:
        for _, linear in render_frames(stage, size=SIZE, spp=2, threads=1):
            vw.write_linear(linear)
    (root / "run" / "run.json").write_text(json.dumps(_run_record(video)), encoding="utf-8")
    return root / "run"


@pytest.fixture(scope="module")
def run_template(tmp_path_factory) -> Path:
    """A directory holding `clip.mp4` and `run/` (`build_run`)."""
    root = tmp_path_factory.mktemp("report")
    build_run(root)
    return root


@pytest.fixture()
def run_dir(run_template, tmp_path) -> Path:
    """A fresh copy of the template (each test may write into it)."""
    shutil.copytree(run_template, tmp_path / "t")
    return tmp_path / "t" / "run"


def _report(run_dir: Path, *extra: str) -> tuple[str, dict]:
    assert main(["report", str(run_dir), *extra]) == 0
    page = (run_dir / "report" / "index.html").read_text(encoding="utf-8")
    return page, json.loads((run_dir / "report" / "report.json").read_text(encoding="utf-8"))


def test_page_is_self_contained_and_report_json_has_the_documented_keys(run_dir, capsys):
    page, data = _report(run_dir, "--no-compare")
    out = capsys.readouterr()
    assert out.out.strip().endswith("report/index.html")
    srcs = re.findall(r"""\bsrc\s*=\s*["']([^"']*)""", page)
    assert len(srcs) == 3  # the overlay video, the joint-angle and the camera plots (no compare, no recognize)
    assert all(s.startswith("data:") for s in srcs), [s[:40] for s in srcs if not s.startswith("data:")]
    posters = re.findall(r"""\bposter\s*=\s*["']([^"']*)""", page)
    assert posters and all(p.startswith("data:image/jpeg;base64,") for p in posters)
    assert all(h.startswith("#") for h in re.findall(r"""\bhref\s*=\s*["']([^"']*)""", page))
    assert not re.search(r"<(script|link|iframe|object|embed)\b", page, re.IGNORECASE)
    assert "url(" not in page and "@import" not in page
    assert "walker &lt;cut&gt; by the frame edge" in page  # run text is escaped
    assert set(data) == DOCUMENTED_KEYS
    assert data["format"] == "walkcap-report" and data["version"] == 1
    assert list(data["sections"]) == SECTIONS
    avail = {k: v["available"] for k, v in data["sections"].items()}
    assert avail == {**{k: True for k in SECTIONS}, "contact": False, "compare": False, "recognize": False}
    assert "--no-compare" in data["sections"]["compare"]["reason"]
    for key in ("contact", "compare", "recognize"):
        assert f"Unavailable: {data['sections'][key]['reason']}"[:40] in page.replace("&#x27;", "'")
    assert data["video"] == str((run_dir.parent / "clip.mp4").absolute())
    assert data["summary"]["warnings"] == ["preprocess: walker <cut> by the frame edge in frames 3-4"]
    assert [s["name"] for s in data["summary"]["stages"]] == ["model", "preprocess"]
    assert data["gait"]["period_frames"] == 30.0 and data["gait"]["anchors"] == [0]
    assert set(data["joint_angles"]["angles"]) == {f"{s}_{j}" for s in "lr" for j in ("hip", "knee", "shoulder", "elbow")}
    assert all(len(v) == FRAMES for v in data["joint_angles"]["angles"].values())
    assert data["joint_angles"]["facing"] == 1.0  # make_stage walks along +X, the camera looks down -Z
    # make_stage's camera pans along +X by 0.6 m (no rotation) and zooms in by 20 %.
    assert max(abs(v) for v in data["camera"]["pan_deg"]) < 1e-6
    f = data["camera"]["focal_px"]
    assert f[0] == pytest.approx(1.2 * SIZE[0], rel=1e-4) and f[-1] / f[0] == pytest.approx(1 + 0.2 * 11 / 12, rel=1e-3)
    assert data["overlay"]["frames"] == FRAMES and data["overlay"]["size"] == list(SIZE)
    assert data["validation"]["ok"] is True and data["validation"]["partial"] is True
    assert data["timings"]["stages"] == {"model": 0.01, "preprocess": 1.5}
    assert not list((run_dir / "report").glob(".walkcap-tmp-*"))


@pytest.mark.slow
def test_report_runs_compare_first_and_shows_its_figures(run_dir):
    page, data = _report(run_dir)
    compare = json.loads((run_dir / "compare" / "compare.json").read_text(encoding="utf-8"))
    assert data["sections"]["contact"]["available"] and data["sections"]["compare"]["available"]
    assert data["compare"]["summary"] == compare["summary"]
    # The video is the stage's own render (2 spp against compare's 4, then H.264 of sharp
    # checkerboards): close, and the page shows the figure.
    psnr = compare["summary"]["all"]["psnr"]["median"]
    assert psnr > 25.0
    assert f"{psnr:.2f}" in page
    assert data["timings"]["compare_s"] == compare["seconds"]["total"]


def test_overlay_skeleton_lands_on_the_rendered_walker(run_template):
    """The projected torso centre and hips fall on the walker's pixels of the render (which
    differ from the background there), i.e. the projection follows /Shot/Camera."""
    from pipeline.report import _read_scene, load_run
    from pipeline.usd.stage import open_stage
    from pipeline.video import iter_frames
    from renders.silhouette import render_silhouettes

    run = load_run(run_template / "run")
    scene = _read_scene(open_stage(run.run_dir / "walker.usda"), run)
    sil = [m for _, m in render_silhouettes(run.run_dir / "walker.usda", frames=range(FRAMES), size=SIZE, spp=2)]
    hits = 0
    for k, mask in enumerate(sil):
        for j in (0, 6, 9):  # torso centre, left and right hip
            x, y = scene.joints_px[k, j]
            hits += bool(mask[int(y), int(x)])
    assert hits == 3 * FRAMES
    assert sum(1 for _ in iter_frames(run_template / "clip.mp4")) == FRAMES


@pytest.mark.parametrize("case", ["missing", "file", "no_run_json", "corrupt", "foreign", "no_stage"])
def test_bad_run_directory_exits_3_with_one_line(run_template, tmp_path, capsys, case):
    target = tmp_path / "run"
    if case == "file":
        target.write_text("not a directory")
    elif case != "missing":
        shutil.copytree(run_template / "run", target)
        if case == "no_run_json":
            (target / "run.json").unlink()
        elif case == "corrupt":
            text = (target / "run.json").read_text()
            (target / "run.json").write_text(text[: len(text) // 2])
        elif case == "foreign":
            (target / "run.json").write_text(json.dumps({"format": "something-else", "input": {}}))
        elif case == "no_stage":
            (target / "walker.usda").unlink()
    assert main(["report", str(target)]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("walkcap: error: ") and "Traceback" not in err
    assert not (tmp_path / "run" / "report").exists() or case == "file"


def test_wrong_video_exits_3_and_a_missing_video_is_said_on_the_page(run_dir, capsys):
    other = run_dir.parent / "other.mp4"
    other.write_bytes((run_dir.parent / "clip.mp4").read_bytes() + b"\0")
    assert main(["report", str(run_dir), "--video", str(other)]) == 3
    assert "not the video this run was captured from" in capsys.readouterr().err
    (run_dir.parent / "clip.mp4").unlink()
    page, data = _report(run_dir)
    assert data["video"] is None
    for key in ("overlay", "contact", "compare"):
        assert not data["sections"][key]["available"]
        assert "--video" in data["sections"][key]["reason"]
    assert data["sections"]["angles"]["available"] and data["sections"]["camera"]["available"]
    assert "Unavailable" in page


def test_non_finite_numbers_in_run_json_become_null_in_report_json(run_dir):
    record = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))
    record["stages"]["preprocess"]["seconds"] = float("nan")
    record["stages"]["model"]["fps"] = float("inf")
    (run_dir / "run.json").write_text(json.dumps(record), encoding="utf-8")  # Python writes NaN, Infinity
    _, data = _report(run_dir, "--no-compare")
    strict = json.loads((run_dir / "report" / "report.json").read_text(encoding="utf-8"),
                        parse_constant=lambda c: pytest.fail(f"report.json holds {c}"))
    assert strict["timings"]["stages"]["preprocess"] is None
    assert data["summary"]["stages"][0]["fps"] is None


# -- the figures' cores ----------------------------------------------------------------------


def _axes(torso_down_deg: float, child: dict[str, float]) -> np.ndarray:
    """(1, 12, 2, 2) image part axes: torso axis tilted, listed parts at image angles (degrees
    from straight down, towards +x); everything else straight down."""
    from schemas.body import JOINT_INDEX

    def seg(deg: float) -> np.ndarray:
        a = np.radians(deg)
        return np.array([[100.0, 100.0], [100.0 + 30 * np.sin(a), 100.0 + 30 * np.cos(a)]])

    out = np.stack([seg(0.0)] * 12)
    out[JOINT_INDEX["torso"]] = seg(torso_down_deg + 180.0)  # the torso axis points up
    for name, deg in child.items():
        out[JOINT_INDEX[name]] = seg(deg)
    return out[None]


def test_joint_angle_signs_read_the_same_whichever_way_the_walker_goes():
    from pipeline.report_skeleton import joint_angles_image

    # Facing image-right: thigh 20° ahead (towards +x), shank 5° behind (+x is ahead) → knee 25°.
    right = joint_angles_image(_axes(0.0, {"l_thigh": 20.0, "l_shank": -5.0, "l_upper_arm": -15.0,
                                           "l_forearm": 10.0}), facing=1.0)
    assert right["l_hip"][0] == pytest.approx(20.0)
    assert right["l_knee"][0] == pytest.approx(25.0)
    assert right["l_shoulder"][0] == pytest.approx(-15.0)
    assert right["l_elbow"][0] == pytest.approx(25.0)
    assert right["r_hip"][0] == pytest.approx(0.0)
    # The mirror image, walking image-left, gives the same angles.
    left = joint_angles_image(_axes(0.0, {"l_thigh": -20.0, "l_shank": 5.0, "l_upper_arm": 15.0,
                                          "l_forearm": -10.0}), facing=-1.0)
    for name in right:
        assert left[name][0] == pytest.approx(right[name][0])
    # A torso leaning 10° forward: the hip angle is measured from the torso, not the vertical.
    lean = joint_angles_image(_axes(10.0, {"l_thigh": 20.0}), facing=1.0)
    assert lean["l_hip"][0] == pytest.approx(10.0)


def test_camera_angles_pan_tilt_roll():
    from pipeline.camera_model import look_at
    from pipeline.report_skeleton import camera_angles

    def towards(pan_deg: float, tilt_deg: float) -> np.ndarray:
        p, t = np.radians(pan_deg), np.radians(tilt_deg)
        d = np.array([-np.sin(p) * np.cos(t), np.sin(t), -np.cos(p) * np.cos(t)])
        return look_at(np.zeros(3), d)

    mats = np.stack([towards(0, 0), towards(10, 0), towards(-25, 5), towards(30, -12)])
    ang = camera_angles(mats)
    np.testing.assert_allclose(ang["pan_deg"], [0, 10, -25, 30], atol=1e-9)
    np.testing.assert_allclose(ang["tilt_deg"], [0, 0, 5, -12], atol=1e-9)
    np.testing.assert_allclose(ang["roll_deg"], 0.0, atol=1e-9)
    rolled = mats[0].copy()
    c, s = np.cos(np.radians(7)), np.sin(np.radians(7))
    rolled[:3, :3] = rolled[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])  # about the view axis
    assert abs(camera_angles(rolled[None])["roll_deg"][0]) == pytest.approx(7.0)


def test_cycle_starts():
    from pipeline.report_skeleton import cycle_starts, cycle_starts_from_line

    k = np.arange(100)
    pose = np.mod(k / 30.0 + 0.25, 1.0)
    assert cycle_starts(pose) == [23, 53, 83]
    assert cycle_starts(pose, start=10) == [33, 63, 93]
    assert cycle_starts_from_line(30.0, 0.25, range(100)) == [23, 53, 83]
    assert cycle_starts_from_line(0.0, 0.25, range(100)) == []


def test_part_axes_start_at_the_joints_usdskel_evaluates(run_template):
    from pipeline.report import joint_world_matrices
    from pipeline.report_skeleton import part_axes_world
    from pipeline.usd.stage import open_stage
    from pipeline.usd.walker import joint_world_positions
    from schemas.body import JOINT_INDEX, Body

    stage = open_stage(run_template / "run" / "walker.usda")
    mats = joint_world_matrices(stage, range(FRAMES))
    np.testing.assert_allclose(mats[:, :, :3, 3], joint_world_positions(stage, range(FRAMES)), atol=1e-9)
    axes = part_axes_world(mats, Body())
    # The thigh's axis ends at the knee and the shank's at the ankle (the child joints).
    np.testing.assert_allclose(axes[:, JOINT_INDEX["l_thigh"], 1], mats[:, JOINT_INDEX["l_shank"], :3, 3], atol=1e-6)
    np.testing.assert_allclose(axes[:, JOINT_INDEX["r_shank"], 1], mats[:, JOINT_INDEX["r_foot"], :3, 3], atol=1e-6)


def test_draw_skeleton_draws_bones_and_leaves_the_input_alone():
    from pipeline.report_skeleton import draw_skeleton

    frame = np.zeros((120, 160, 3), np.uint8)
    axes = _axes(0.0, {})[0] * 0.5  # every part from (50, 50) straight down 15 px
    joints = axes[:, 0]
    out = draw_skeleton(frame, axes, joints, visible=True, label="frame 3")
    assert frame.max() == 0  # the input is untouched
    assert out[58, 50].max() > 100  # on a bone
    assert out[100, 140].max() == 0  # far from everything
    # Far off-screen points (behind the camera) do not break the drawing.
    far = axes.copy()
    far[0] = [[-1e12, 5.0], [1e12, 5.0]]
    draw_skeleton(frame, far, joints)
