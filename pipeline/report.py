"""`walkcap report`'s content: one self-contained HTML page and report.json for a capture run.

    result = write_report("run")   # writes run/report/index.html and run/report/report.json

Sections, in page order (each says on the page why when it is unavailable, instead of failing):
- summary: the input video (file, frames, fps, size, processing size), the gait (period,
  phase, direction, anchors), every stage with its status, seconds and fps (run.json), and
  every stage warning;
- contact sheet: input | render | difference rows (`<run>/compare/contact_sheet.png`);
- overlay: the input video at the processing size (long side at most `OVERLAY_MAX_SIDE`) with
  the walker's skeleton drawn over it: joint world transforms evaluated by UsdSkel from the
  composed stage, each part's axis projected through /Shot/Camera
  (`pipeline.report_skeleton`), H.264 CRF `OVERLAY_CRF`, inline;
- joint angles: in-image hip, knee, shoulder and elbow angles over frames, with gait cycle
  starts (from the per-frame pose p(k) on /Shot/Walker, or its period and phase), anchor and
  complement-anchor frames, and the frames where the walker is not fully visible;
- camera: pan, tilt, roll and focal length over frames (/Shot/Camera);
- recognize: the similarity plot the capture wrote (`<run>/report/recognize_similarity.png`);
- compare: the medians (all frames, fully visible frames) of every compare metric and
  `compare_metrics.png`. When `<run>/compare/compare.json` is missing (or older than
  run.json) and `run_compare` is set, compare runs first (`renders.compare_run.compare_stage`);
- validation: `pipeline.validate.validate_stage` on walker.usda (every finding);
- timings: seconds per capture stage, compare and the report itself.

The input video is needed for the overlay and for running compare: `video` when given
(it must be the captured file: same sha256 as run.json's `input.sha256`), else the first of
compare.json's `video`, `<run>/../<input.file>`, `<run>/<input.file>`, `./<input.file>` whose
sha256 matches.

report.json (format "walkcap-report", version 1; the figures the page shows):
    format, version, walkcap     the format tag, its version, the walkcap version
    run_dir, stage, video        absolute paths (video: null when not found)
    sections                     {key: {"title", "available", "reason"}} for every section
    summary                      {"input": {"file", "sha256", "width", "height", "fps", "frames"
                                 [start, stop), "frame_count", "processing_size"}, "stages":
                                 [{"name", "status", "seconds", "fps", "warnings"}],
                                 "warnings": ["<stage>: <text>"]}
    gait                         {"period_frames", "phase", "direction", "height_m", "anchors",
                                 "complement_anchors", "cycle_starts"} | null
    joint_angles                 {"frames", "facing" (+1 image-right, -1 left), "unit": "deg",
                                 "convention", "angles": {"l_hip", "r_hip", "l_knee", …: [deg|null]}}
                                 | null
    camera                       {"frames", "pan_deg", "tilt_deg", "roll_deg", "focal_px" (at the
                                 video's width), "focal_mm" (36 mm filmback)} | null
    overlay                      {"frames", "stride", "fps", "size", "crf", "bytes"} | null
    compare                      {"path", "size", "frames", "summary", "render", "seconds"} | null
    validation                   {"ok", "partial", "errors", "warnings", "findings": [{"rule",
                                 "severity", "path", "message"}]} | null
    timings                      {"stages": {name: seconds}, "capture_s", "compare_s", "report_s"}
Per-frame lists are indexed like `frames` (stage time codes; video frame = `input.frames[0]` + k).

Both files are written atomically; report.json last, so its presence means the page is whole.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__
from pipeline import report_html as H
from pipeline.errors import BadInputError, WalkcapError

FORMAT = "walkcap-report"
VERSION = 1
REPORT_DIR = "report"
RUN_JSON = "run.json"
ROOT_LAYER = "walker.usda"
COMPARE_JSON = "compare/compare.json"
RECOGNIZE_PLOT = "report/recognize_similarity.png"
OVERLAY_CRF = 28
"""x264 CRF of the overlay video: small (the page carries it inline), still readable."""
OVERLAY_MAX_SIDE = 640
"""Long side of the overlay video at most this many pixels (the processing size, or less)."""
PAGE_IMAGE_MAX_BYTES = 1 << 20
"""An image file larger than this is embedded as a JPEG (see `_embedded_image`)."""
PAGE_IMAGE_MAX_SIDE = 1600
OVERLAY_MAX_FRAMES = 900
"""A longer shot is shown every n-th frame (n as small as keeps it within this)."""

_METRIC_ROWS = (
    ("psnr", "PSNR whole frame (dB)", ".2f"),
    ("psnr_background", "PSNR background (dB)", ".2f"),
    ("psnr_walker_box", "PSNR walker box (dB)", ".2f"),
    ("ssim", "SSIM whole frame", ".4f"),
    ("ssim_background", "SSIM background", ".4f"),
    ("ssim_walker_box", "SSIM walker box", ".4f"),
    ("iou", "silhouette IoU", ".3f"),
    ("delta_e", "walker ΔE2000", ".2f"),
)


# -- the run record --------------------------------------------------------------------------


@dataclass(frozen=True)
class RunInfo:
    """What the report needs from run.json, checked.

    Attributes:
        run_dir: the run directory (absolute).
        record: run.json as parsed.
        file, sha256: the input video's file name and digest.
        width, height: the video's raster (pixels); fps: frames per second.
        start, stop: the captured video frames [start, stop); stage time code k is frame start + k.
        processing_size: (width, height) the capture processed at.
    """

    run_dir: Path
    record: dict
    file: str
    sha256: str
    width: int
    height: int
    fps: float
    start: int
    stop: int
    processing_size: tuple[int, int]

    @property
    def frame_count(self) -> int:
        return self.stop - self.start


def _bad_run(where: Path, what: str) -> BadInputError:
    return BadInputError(f"{where}: {what}; give the directory `walkcap capture VIDEO -o OUT` wrote")


def load_run(run_dir: str | os.PathLike) -> RunInfo:
    """Read and check `run_dir/run.json`.

    Raises:
        BadInputError: `run_dir` is not a directory, has no run.json or walker.usda, or its
            run.json is unreadable, corrupt or not a walkcap run record.
    """
    from pipeline.runner import RUN_FORMAT

    run_dir = Path(run_dir).absolute()
    if not run_dir.is_dir():
        raise _bad_run(run_dir, "not a directory" if run_dir.exists() else "no such directory")
    path = run_dir / RUN_JSON
    if not path.is_file():
        raise _bad_run(run_dir, "no run.json, so not a capture run directory")
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BadInputError(f"{path}: unreadable or corrupt ({reason}); rerun walkcap capture") from None
    if not isinstance(record, dict) or record.get("format") != RUN_FORMAT:
        raise BadInputError(f"{path}: not a walkcap run record (no \"format\": \"{RUN_FORMAT}\"); rerun walkcap capture")
    try:
        inp = record["input"]
        start, stop = (int(v) for v in inp["frames"])
        pw, ph = (int(v) for v in inp["processing_size"])
        info = RunInfo(run_dir, record, str(inp["file"]), str(inp["sha256"]), int(inp["width"]),
                       int(inp["height"]), float(inp["fps"]), start, stop, (pw, ph))
        if not isinstance(record["stages"], dict):
            raise TypeError("stages is not an object")
    except (KeyError, TypeError, ValueError) as exc:
        raise BadInputError(f"{path}: corrupt run record ({type(exc).__name__}: {exc}); rerun walkcap capture") from None
    if (stop <= start or min(info.width, info.height, pw, ph) < 1 or not math.isfinite(info.fps)
            or info.fps <= 0):
        raise BadInputError(f"{path}: corrupt run record (frames {start}:{stop}, size {info.width}x{info.height}, "
                            f"processing {pw}x{ph}, fps {info.fps}); rerun walkcap capture")
    if not (run_dir / ROOT_LAYER).is_file():
        raise _bad_run(run_dir, f"run.json but no {ROOT_LAYER} (the capture did not finish)")
    return info


def find_video(run: RunInfo, video: str | os.PathLike | None = None) -> tuple[Path | None, str]:
    """The captured video: (path, where it was found) or (None, why not).

    Raises:
        BadInputError: `video` was given but is missing or is not the captured file.
    """
    from pipeline.runner import sha256_file

    if video is not None:
        path = Path(video)
        if not path.is_file():
            raise BadInputError(f"--video {path}: no such file")
        if sha256_file(path) != run.sha256:
            raise BadInputError(f"--video {path}: not the video this run was captured from "
                                f"(sha256 differs from run.json's {run.sha256[:12]}…); pass {run.file}")
        return path.absolute(), "--video"
    candidates: list[tuple[Path, str]] = []
    compare_json = run.run_dir / COMPARE_JSON
    if compare_json.is_file():
        try:
            recorded = json.loads(compare_json.read_text(encoding="utf-8")).get("video")
        except (OSError, ValueError, AttributeError):
            recorded = None
        if isinstance(recorded, str) and recorded:
            candidates.append((Path(recorded), "compare.json"))
    name = Path(run.file).name
    candidates += [(run.run_dir.parent / name, "next to the run directory"), (run.run_dir / name, "in the run directory"),
                   (Path.cwd() / name, "in the current directory")]
    seen: set[Path] = set()
    for path, where in candidates:
        path = path.absolute()
        if path in seen or not path.is_file():
            continue
        seen.add(path)
        if sha256_file(path) == run.sha256:
            return path, where
    return None, (f"the input video {name} was not found (looked in compare.json, next to and in the run "
                  "directory, and in the current directory); pass --video VIDEO")


# -- small helpers ---------------------------------------------------------------------------


def _json_list(values: np.ndarray, digits: int = 3) -> list:
    """A float array as a JSON list, NaN/inf as null."""
    return [round(float(v), digits) if math.isfinite(v) else None for v in np.asarray(values, dtype=np.float64)]


def _json_safe(value: Any) -> Any:
    """`value` with every NaN or infinity (which strict JSON cannot hold; a run.json may carry
    them, Python's json reads them) replaced by None, numpy scalars made plain."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return format(value, spec)


def _frames_text(frames: list[int]) -> str:
    """[3, 4, 5, 9] → '3-5, 9'."""
    if not frames:
        return "none"
    out, a, b = [], frames[0], frames[0]
    for f in frames[1:]:
        if f == b + 1:
            b = f
            continue
        out.append(f"{a}" if a == b else f"{a}-{b}")
        a = b = f
    out.append(f"{a}" if a == b else f"{a}-{b}")
    return ", ".join(out)


def _rgb_to_jpeg(rgb8: np.ndarray, quality: int = 85) -> bytes:
    # In memory for a data: URI; cv2 encodes straight to bytes (OpenImageIO writes files).
    import cv2

    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb8[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


# -- the stage's walker and camera -----------------------------------------------------------


def joint_world_matrices(stage, frames: range) -> np.ndarray:
    """(T, 12, 4, 4) float64 joint-to-world matrices (column vectors) at `frames`, by UsdSkel.

    Same evaluation as `pipeline.usd.walker.joint_world_positions` (whose translations these
    are), keeping each joint's orientation, which the part axes need.
    """
    from pxr import Usd, UsdGeom, UsdSkel

    from pipeline.usd import prims

    root = UsdSkel.Root(stage.GetPrimAtPath(prims.WALKER))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(prims.SKELETON))
    if not root or not skel:
        raise BadInputError(f"{stage.GetRootLayer().identifier}: no walker skeleton at {prims.SKELETON}")
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimDefaultPredicate)
    query = cache.GetSkelQuery(skel)
    if not query:
        raise BadInputError(f"{prims.SKELETON}: UsdSkel cannot evaluate the skeleton (run walkcap check)")
    xf = UsdGeom.XformCache()
    out = []
    for k in frames:
        xf.SetTime(Usd.TimeCode(k))
        out.append([np.array(m, dtype=np.float64).T for m in query.ComputeJointWorldTransforms(xf, False)])
    return np.asarray(out, dtype=np.float64)


@dataclass
class _Scene:
    frames: range
    camera: Any  # CameraTrack at the processing size
    axes_px: np.ndarray  # (T, 12, 2, 2)
    joints_px: np.ndarray  # (T, 12, 2)
    facing: float
    gait: dict
    cycle_starts: list[int]
    hidden: np.ndarray | None  # (T,) bool: walker not fully visible
    angles: dict[str, np.ndarray]  # in-image joint angles, degrees


def _read_scene(stage, run: RunInfo) -> _Scene:
    from pipeline.report_skeleton import (
        cycle_starts,
        cycle_starts_from_line,
        facing_sign,
        joint_angles_image,
        part_axes_world,
        project_points,
    )
    from pipeline.usd.camera import read_camera
    from pipeline.usd.shot_info import read_gait
    from schemas.body import DEFAULT_HEIGHT_M, Body

    frames = range(run.frame_count)
    pw, ph = run.processing_size
    camera = read_camera(stage, pw, ph, frames)
    mats = joint_world_matrices(stage, frames)
    gait = read_gait(stage, frames)
    height = gait.get("height_m") or DEFAULT_HEIGHT_M
    body = Body(height if 0.3 <= height <= 3.0 else DEFAULT_HEIGHT_M)
    axes_px, _ = project_points(camera, part_axes_world(mats, body))
    joints_px, _ = project_points(camera, mats[:, :, :3, 3])
    facing = facing_sign(mats, camera)
    pose = np.asarray(gait.get("pose", []), dtype=np.float64)
    if pose.size == len(frames) and np.any(pose != 0.0):
        starts = cycle_starts(pose)
    else:
        starts = cycle_starts_from_line(gait.get("period_frames", 0.0), gait.get("phase", 0.0), frames)
    vis = run.record.get("stages", {}).get("preprocess", {}).get("per_frame", {}).get("walker_fully_visible")
    if isinstance(vis, list) and len(vis) == len(frames):
        hidden = ~np.asarray(vis, dtype=bool)
    elif "fully_visible" in gait and len(gait["fully_visible"]) == len(frames) and gait["fully_visible"].any():
        hidden = ~np.asarray(gait["fully_visible"], dtype=bool)
    else:
        hidden = None
    return _Scene(frames, camera, axes_px, joints_px, facing, gait, starts, hidden,
                  joint_angles_image(axes_px, facing))


# -- sections --------------------------------------------------------------------------------


def _summary_section(run: RunInfo, gait: dict | None, video: Path | None, video_where: str) -> tuple[H.Section, dict]:
    rec = run.record
    inp = rec["input"]
    stages = []
    warnings: list[str] = []
    for name, entry in rec["stages"].items():
        entry = entry if isinstance(entry, dict) else {}
        w = [str(x) for x in entry.get("warnings", []) or []]
        stages.append({"name": name, "status": entry.get("status"), "seconds": entry.get("seconds"),
                       "fps": entry.get("fps"), "warnings": w})
        warnings += [f"{name}: {x}" for x in w]
    pw, ph = run.processing_size
    data = {
        "input": {"file": run.file, "sha256": run.sha256, "width": run.width, "height": run.height, "fps": run.fps,
                  "frames": [run.start, run.stop], "frame_count": run.frame_count,
                  "declared_frames": inp.get("declared_frames"), "processing_size": [pw, ph]},
        "stages": stages,
        "warnings": warnings,
    }
    video_text = str(video) if video is not None else f"not found: {video_where}"
    rows = [
        ("input video", run.file),
        ("found at", video_text),
        ("frames captured", (f"{run.start}-{run.stop - 1} ({run.frame_count} frames, "
                             f"{run.frame_count / run.fps:.2f} s) of {inp.get('declared_frames', '?')}")),
        ("frame rate", f"{run.fps:g} fps"),
        ("size", f"{run.width}x{run.height} (processed at {pw}x{ph})"),
        ("walkcap", f"{rec.get('walkcap', '?')} (Python {rec.get('python', '?')})"),
    ]
    if gait:
        rows += [
            ("gait period", f"{gait['period_frames']:.2f} frames ({gait['period_frames'] / run.fps:.3f} s)"
                            if gait["period_frames"] else "n/a"),
            ("gait phase", f"{gait['phase']:.3f}"),
            ("walking", f"{gait['direction']}, walker assumed {gait['height_m']:.2f} m tall"
                        if gait["height_m"] else gait["direction"]),
            ("anchor frames", _frames_text(gait["anchors"])),
            ("complement anchors", _frames_text(gait["complement_anchors"])),
        ]
    body = H.table(None, rows, css_class="kv")
    st_rows = []
    for s in stages:
        cls = "ok" if s["status"] in ("done", "skipped") else "bad"
        st_rows.append((s["name"], H.Raw(f'<span class="{cls}">{H.esc(s["status"])}</span>'),
                        _fmt(s["seconds"], ".2f"), _fmt(s["fps"], ".1f"), len(s["warnings"])))
    body += "<h3>Stages</h3>" + H.table(("stage", "status", "seconds", "frames/s", "warnings"), st_rows,
                                        (False, False, True, True, True))
    body += "<h3>Warnings</h3>"
    if warnings:
        body += "<ul>" + "".join(f'<li class="warn">{H.esc(w)}</li>' for w in warnings) + "</ul>"
    else:
        body += '<p class="ok">none</p>'
    notes = [f"{n}: {x}" for n, e in rec["stages"].items() if isinstance(e, dict) for x in e.get("notes", []) or []]
    if notes:
        body += "<h3>Notes</h3><ul class=note>" + "".join(f"<li>{H.esc(x)}</li>" for x in notes) + "</ul>"
    return H.Section("summary", "Summary", body), data


def _embedded_image(path: Path, title: str) -> str:
    """An <img> of the image file at `path`; a large one (a full-size contact sheet PNG runs to
    several MB) as a JPEG, long side at most `PAGE_IMAGE_MAX_SIDE`, to keep the page light."""
    data = path.read_bytes()
    if len(data) <= PAGE_IMAGE_MAX_BYTES:
        return H.img(data, title)
    import cv2

    from pipeline.images import read_rgb8

    rgb = read_rgb8(path)
    scale = min(1.0, PAGE_IMAGE_MAX_SIDE / max(rgb.shape[:2]))
    if scale < 1.0:
        rgb = cv2.resize(rgb, (round(rgb.shape[1] * scale), round(rgb.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    return H.img(_rgb_to_jpeg(rgb, 90), title, "image/jpeg")


def _image_section(key: str, title: str, path: Path, caption: str, missing: str) -> H.Section:
    if not path.is_file():
        return H.unavailable(key, title, missing)
    try:
        image = _embedded_image(path, title)
    except WalkcapError as exc:
        return H.unavailable(key, title, str(exc))
    return H.Section(key, title, f'<p class="note">{H.esc(caption)}</p>' + image)


def _overlay(video: Path, run: RunInfo, scene: _Scene, progress_enabled: bool | None) -> tuple[bytes, bytes, dict]:
    """(mp4 bytes, poster JPEG bytes, report.json entry) of the skeleton overlay video."""
    import cv2

    from pipeline.progress import FrameProgress
    from pipeline.report_skeleton import draw_skeleton
    from pipeline.video import VideoWriter, iter_frames

    pw, ph = run.processing_size
    scale = min(1.0, OVERLAY_MAX_SIDE / max(pw, ph))
    ow, oh = max(2, round(pw * scale) // 2 * 2), max(2, round(ph * scale) // 2 * 2)
    sx, sy = ow / pw, oh / ph
    n = run.frame_count
    stride = max(1, math.ceil(n / OVERLAY_MAX_FRAMES))
    fps = run.fps / stride
    poster_at = (n // 2) // stride * stride
    poster = b""
    written = 0
    with tempfile.TemporaryDirectory(prefix="walkcap-report-") as tmp:
        out = Path(tmp) / "overlay.mp4"
        with FrameProgress("overlay", enabled=progress_enabled) as bar, VideoWriter(out, ow, oh, fps, crf=OVERLAY_CRF) as vw:
            for i, rgb in enumerate(iter_frames(video, size=(pw, ph))):
                if i >= run.stop:
                    break
                k = i - run.start
                if k < 0 or k % stride:
                    continue
                if (ow, oh) != (pw, ph):
                    rgb = cv2.resize(rgb, (ow, oh), interpolation=cv2.INTER_AREA)
                axes = scene.axes_px[k] * (sx, sy)
                joints = scene.joints_px[k] * (sx, sy)
                visible = scene.hidden is None or not scene.hidden[k]
                drawn = draw_skeleton(rgb, axes, joints, visible, label=f"frame {k}")
                vw.write(drawn)
                written += 1
                if k == poster_at:
                    poster = _rgb_to_jpeg(drawn)
                bar.update(k + 1, n)
        data = out.read_bytes()
    if written == 0:
        raise BadInputError(f"{video}: no frame of {run.start}:{run.stop} could be read")
    return data, poster, {"frames": written, "stride": stride, "fps": fps, "size": [ow, oh], "crf": OVERLAY_CRF,
                          "bytes": len(data)}


def _angles_section(run: RunInfo, scene: _Scene) -> tuple[H.Section, dict]:
    from pipeline.report_plots import joint_angles_png
    from pipeline.report_skeleton import JOINT_ANGLES

    frames = list(scene.frames)
    png = joint_angles_png(frames, scene.angles, run.fps, scene.cycle_starts, scene.gait.get("anchors", []),
                           scene.gait.get("complement_anchors", []), scene.hidden)
    conv = ("in-image angle at each joint between the projected parent and child part axes, degrees, flexion "
            "positive: hip/shoulder = thigh/upper arm ahead of the torso's downward axis, knee = shank behind "
            "the thigh, elbow = forearm ahead of the upper arm; 'ahead' = the walker's facing direction in the image")
    data = {"frames": frames, "facing": scene.facing, "unit": "deg", "convention": conv,
            "angles": {name: _json_list(scene.angles[name], 2) for name in JOINT_ANGLES}}
    rows = []
    for name in JOINT_ANGLES:
        a = scene.angles[name]
        ok = np.isfinite(a)
        rows.append((name, _fmt(float(np.min(a[ok])) if ok.any() else None, ".1f"),
                     _fmt(float(np.max(a[ok])) if ok.any() else None, ".1f"),
                     _fmt(float(np.ptp(a[ok])) if ok.any() else None, ".1f")))
    cyc = f"{len(scene.cycle_starts)} cycle start(s) at frames {_frames_text(scene.cycle_starts)}"
    body = (f'<p class="note">{H.esc(conv)}. Grey lines: gait cycle starts ({H.esc(cyc)}); green dashed: anchor '
            "frames; purple dotted: complement anchors; shaded: walker not fully visible (pose interpolated).</p>"
            + H.img(png, "joint angles") + H.table(("angle", "min (°)", "max (°)", "range (°)"), rows,
                                                     (False, True, True, True)))
    return H.Section("angles", "Joint angles", body), data


def _camera_section(run: RunInfo, scene: _Scene) -> tuple[H.Section, dict]:
    from pipeline.report_plots import camera_png
    from pipeline.report_skeleton import camera_angles

    cam = scene.camera
    ang = camera_angles(cam.cam_to_world)
    focal_px = np.asarray(cam.focal_px) * (run.width / cam.width)  # at the video's width
    focal_mm = focal_px / run.width * 36.0
    frames = list(scene.frames)
    png = camera_png(frames, ang["pan_deg"], ang["tilt_deg"], ang["roll_deg"], focal_px, focal_mm, run.width)
    data = {"frames": frames, "pan_deg": _json_list(ang["pan_deg"]), "tilt_deg": _json_list(ang["tilt_deg"]),
            "roll_deg": _json_list(ang["roll_deg"]), "focal_px": _json_list(focal_px, 2),
            "focal_mm": _json_list(focal_mm, 2)}
    rows = [(label, _fmt(float(np.min(v)), ".2f"), _fmt(float(np.max(v)), ".2f"), _fmt(float(np.ptp(v)), ".2f"))
            for label, v in (("pan (°)", ang["pan_deg"]), ("tilt (°)", ang["tilt_deg"]), ("roll (°)", ang["roll_deg"]),
                             (f"focal (px at {run.width})", focal_px), ("focal (mm, 36 mm filmback)", focal_mm))]
    body = ('<p class="note">Pan: turn about the world up axis (positive left); tilt: positive up; both from '
            "/Shot/Camera's time-sampled transform. Focal length: its time-sampled focalLength (zoom).</p>"
            + H.img(png, "camera") + H.table(("", "min", "max", "range"), rows, (False, True, True, True)))
    return H.Section("camera", "Camera", body), data


def _compare_sections(result: dict, run_dir: Path) -> tuple[H.Section, H.Section, dict]:
    out_dir = run_dir / "compare"
    summary = result.get("summary", {}) or {}
    s_all = summary.get("all") or {}
    s_vis = summary.get("fully_visible")
    per = result.get("per_frame", {}) or {}
    n = len(per.get("frame", []) or [])
    vis = per.get("fully_visible")
    n_vis = sum(bool(v) for v in vis) if isinstance(vis, list) else None

    def cell(s: dict | None, key: str, stat: str, spec: str) -> str:
        try:
            return _fmt(s[key][stat], spec) if s else "n/a"
        except (KeyError, TypeError):
            return "n/a"

    rows = []
    known = [k for k, _, _ in _METRIC_ROWS]
    for key, label, spec in list(_METRIC_ROWS) + [(k, k, ".4g") for k in s_all if k not in known]:
        if key not in s_all:
            continue
        rows.append((label, cell(s_all, key, "median", spec), cell(s_all, key, "p10", spec),
                     cell(s_all, key, "p90", spec), cell(s_vis, key, "median", spec)))
    size = result.get("size")
    size_text = f"{size[0]}x{size[1]}" if isinstance(size, list) and len(size) == 2 else "?"
    render = result.get("render", {}) or {}
    head = (f'<p class="note">{n} frames compared at {H.esc(size_text)}'
            f"{'' if n_vis is None else f', {n_vis} with the walker fully visible'}; rendered with "
            f"{H.esc(render.get('variant', '?'))}, {H.esc(render.get('spp', '?'))} spp. "
            f"From {H.esc(out_dir / 'compare.json')}.</p>")
    table = H.table(("metric", f"median (all {n})", "p10", "p90",
                     "median (fully visible)" if n_vis is None else f"median (fully visible {n_vis})"),
                    rows, (False, True, True, True, True))
    plot = out_dir / "compare_metrics.png"
    body = head + table + (_embedded_image(plot, "compare metrics") if plot.is_file()
                           else '<p class="unavailable">compare_metrics.png is missing</p>')
    metrics = H.Section("compare", "Compare metrics", body)
    sheet = _image_section("contact", "Contact sheet", out_dir / "contact_sheet.png",
                           "Each row: the input frame | the render of the stage | their difference (amplified), "
                           f"for frames {', '.join(str(k) for k in (result.get('outputs', {}) or {}).get('contact_frames', []))}.",
                           "compare wrote no contact_sheet.png")
    data = {"path": str(out_dir / "compare.json"), "size": size, "frames": result.get("frames"),
            "summary": summary, "render": render, "seconds": result.get("seconds")}
    return sheet, metrics, data


def _validation_section(stage_path: Path, run: RunInfo) -> tuple[H.Section, dict]:
    from pipeline.validate import failing, validate_stage

    partial = bool((run.record.get("validation") or {}).get("partial", False))
    findings = validate_stage(stage_path, partial=partial)
    errors = failing(findings)
    n_warn = sum(f.severity == "warning" for f in findings)
    data = {"ok": not errors, "partial": partial, "errors": len(errors), "warnings": n_warn,
            "findings": [f.to_dict() for f in findings]}
    verdict = (f'<p><span class="{"bad" if errors else "ok"}">{"fails" if errors else "passes"}</span>: '
               f"{len(errors)} error(s), {n_warn} warning(s) from USD's validators and walkcap's contract rules "
               f"on {H.esc(stage_path.name)}{' (checked as a partial capture: a stage is still missing)' if partial else ''}"
               " — the same as <code>walkcap check</code>.</p>")
    items = "".join(f'<li class="{"bad" if f.severity == "error" else "warn"}">{H.esc(str(f))}</li>' for f in findings)
    body = verdict + (f'<ul class="findings">{items}</ul>' if items else "")
    return H.Section("validation", "Validation", body), data


def _timings_section(run: RunInfo, compare: dict | None, report_s: float) -> tuple[H.Section, dict]:
    def seconds(v: Any) -> float | None:  # a recorded time, or None when absent or not a finite number
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None

    stages = {name: seconds(e.get("seconds")) for name, e in run.record["stages"].items() if isinstance(e, dict)}
    capture_s = sum(v for v in stages.values() if v is not None)
    compare_s = None
    if compare and isinstance(compare.get("seconds"), dict):
        compare_s = seconds(compare["seconds"].get("total"))
    rows_src = [(f"capture: {n}", v) for n, v in stages.items()] + [("capture (all stages)", capture_s)]
    rows_src += [("compare", compare_s), ("report", report_s)]
    longest = max([v for _, v in rows_src if v is not None] + [1e-9])
    rows = []
    for label, v in rows_src:
        bar = H.Raw(f'<span class="bar" style="width:{int(240 * v / longest)}px"></span>' if v is not None else "")
        per_frame = f"{run.frame_count / v:.1f}" if v is not None and v > 0 else "n/a"
        rows.append((label, _fmt(v, ".2f"), per_frame, bar))
    body = ('<p class="note">Wall-clock seconds as recorded (run.json; compare.json), on the machine that ran '
            "them.</p>" + H.table(("step", "seconds", "frames/s", ""), rows, (False, True, True, False)))
    data = {"stages": stages, "capture_s": round(capture_s, 3), "compare_s": compare_s, "report_s": round(report_s, 3)}
    return H.Section("timings", "Timings", body), data


# -- the report ------------------------------------------------------------------------------


def _load_compare(run_dir: Path) -> tuple[dict | None, str]:
    path = run_dir / COMPARE_JSON
    if not path.is_file():
        return None, f"no {COMPARE_JSON}"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        return None, f"{COMPARE_JSON} is unreadable ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
    if not isinstance(data, dict) or data.get("format") != "walkcap-compare":
        return None, f"{COMPARE_JSON} is not a walkcap compare result"
    if path.stat().st_mtime < (run_dir / RUN_JSON).stat().st_mtime:
        return data, f"{COMPARE_JSON} is older than run.json (the capture ran again since)"
    return data, ""


def build_report(
    run_dir: str | os.PathLike,
    video: str | os.PathLike | None = None,
    run_compare: bool = True,
    compare_options: dict | None = None,
    progress_enabled: bool | None = None,
    log: Callable[[str], None] = lambda line: None,
) -> tuple[str, dict]:
    """The report page (HTML text) and report.json's dict for a capture run directory.

    Args:
        run_dir: what `walkcap capture VIDEO -o OUT` wrote.
        video: the captured video (default: looked up, see the module docstring).
        run_compare: run compare first when compare.json is missing or stale and the video is found.
        compare_options: extra keyword arguments for `renders.compare_run.compare_stage` (spp, variant…).
        progress_enabled: progress bars on stderr (None: when it is a terminal).
        log: called with one line per step worth telling (compare running, sections unavailable).

    Raises:
        BadInputError: a bad run directory (`load_run`), a `video` that is not the captured file,
            or a stage that cannot be opened.
    """
    from pipeline.progress import FrameProgress
    from pipeline.usd.stage import open_stage

    t0 = time.monotonic()
    run = load_run(run_dir)
    stage_path = run.run_dir / ROOT_LAYER
    stage = open_stage(stage_path)
    video_path, video_where = find_video(run, video)
    sections: list[H.Section] = []
    data: dict = {"format": FORMAT, "version": VERSION, "walkcap": __version__, "run_dir": str(run.run_dir),
                  "stage": str(stage_path), "video": str(video_path) if video_path else None}

    # The walker and camera as the stage has them; a stage the report cannot read loses those
    # sections, not the report.
    scene, scene_reason = None, ""
    try:
        scene = _read_scene(stage, run)
    except (WalkcapError, ValueError) as exc:
        scene_reason = f"the walker or camera could not be read from {ROOT_LAYER} ({exc})"
    gait = None
    if scene is not None and scene.gait:
        g = scene.gait
        gait = {"period_frames": g["period_frames"], "phase": g["phase"], "direction": g["direction"],
                "height_m": g["height_m"], "anchors": g["anchors"], "complement_anchors": g["complement_anchors"],
                "cycle_starts": scene.cycle_starts}
    summary, data["summary"] = _summary_section(run, gait, video_path, video_where)
    data["gait"] = gait

    # compare: read it, or run it first.
    compare, why_not = _load_compare(run.run_dir)
    compare_wall = 0.0
    if (compare is None or why_not) and run_compare and video_path is not None:
        from renders.compare_run import compare_stage

        log(f"compare: running first ({why_not})")
        t_compare = time.monotonic()
        try:
            with FrameProgress("compare", enabled=progress_enabled) as bar:
                compare = compare_stage(stage_path, video_path, out_dir=run.run_dir / "compare",
                                        progress=bar.update, **(compare_options or {}))
            why_not = ""
        except WalkcapError as exc:
            compare, why_not = None, f"compare failed: {exc}"
            log(why_not)
        compare_wall = time.monotonic() - t_compare
    elif compare is None and not run_compare:
        why_not += " (--no-compare: run walkcap compare, or drop --no-compare)"
    elif compare is None:
        why_not += f"; compare needs the input video: {video_where}"
    if compare is not None:
        sheet, metrics, data["compare"] = _compare_sections(compare, run.run_dir)
        if why_not:  # stale, shown anyway
            note = f'<p class="unavailable">Note: {H.esc(why_not)}; rerun walkcap compare.</p>'
            metrics = H.Section(metrics.key, metrics.title, note + metrics.body)
    else:
        sheet = H.unavailable("contact", "Contact sheet", why_not)
        metrics = H.unavailable("compare", "Compare metrics", why_not)
        data["compare"] = None

    # overlay
    data["overlay"] = None
    if scene is None:
        overlay = H.unavailable("overlay", "Skeleton overlay", scene_reason)
    elif video_path is None:
        overlay = H.unavailable("overlay", "Skeleton overlay", video_where)
    else:
        try:
            mp4, poster, data["overlay"] = _overlay(video_path, run, scene, progress_enabled)
            ov = data["overlay"]
            stride = f", every {ov['stride']}th frame" if ov["stride"] > 1 else ""
            overlay = H.Section("overlay", "Skeleton overlay", (
                f'<p class="note">The input video ({ov["size"][0]}x{ov["size"][1]}, {ov["frames"]} frames{stride}) '
                "with the captured skeleton projected through /Shot/Camera: each part's axis (left orange, right "
                "cyan, torso and head white), pivots red; thinner where the walker is not fully visible.</p>"
                + H.video(mp4, poster, "skeleton overlay")))
        except WalkcapError as exc:
            overlay = H.unavailable("overlay", "Skeleton overlay", f"the video could not be read ({exc})")

    if scene is not None:
        angles, data["joint_angles"] = _angles_section(run, scene)
        camera, data["camera"] = _camera_section(run, scene)
    else:
        angles = H.unavailable("angles", "Joint angles", scene_reason)
        camera = H.unavailable("camera", "Camera", scene_reason)
        data["joint_angles"] = data["camera"] = None
    recognize = _image_section(
        "recognize", "Recognize: similarity", run.run_dir / RECOGNIZE_PLOT,
        "Contour-matching similarity s(k, p) over frame k and pose p (eq. 8), with the fitted gait line "
        "p(k) = f·k + φ (eq. 9); below, s over p for a few frames.",
        f"no {RECOGNIZE_PLOT} (the capture's recognize stage writes it)")
    try:
        validation, data["validation"] = _validation_section(stage_path, run)
    except WalkcapError as exc:
        validation, data["validation"] = H.unavailable("validation", "Validation", str(exc)), None

    # The report's own time: a compare it ran is counted as compare's.
    timings, data["timings"] = _timings_section(run, compare, time.monotonic() - t0 - compare_wall)
    sections = [summary, sheet, overlay, angles, camera, recognize, metrics, validation, timings]
    data["sections"] = {s.key: {"title": s.title, "available": s.available, "reason": s.reason} for s in sections}
    for s in sections:
        if not s.available:
            log(f"{s.title}: unavailable: {s.reason}")
    title = f"walkcap report: {run.file}"
    subtitle = (f"{run.run_dir}  ·  frames {run.start}-{run.stop - 1} at {run.fps:g} fps  ·  "
                f"{run.width}x{run.height}  ·  walkcap {__version__}")
    return H.page(title, subtitle, sections), data


def write_report(
    run_dir: str | os.PathLike,
    video: str | os.PathLike | None = None,
    run_compare: bool = True,
    compare_options: dict | None = None,
    progress_enabled: bool | None = None,
    log: Callable[[str], None] = lambda line: None,
) -> dict:
    """Build the report (`build_report`) and write `<run>/report/index.html` and `report.json`
    atomically (report.json last); returns report.json's dict."""
    from pipeline.atomic import write_text

    page, data = build_report(run_dir, video, run_compare, compare_options, progress_enabled, log)
    out = Path(run_dir) / REPORT_DIR
    write_text(out / "index.html", page)
    write_text(out / "report.json", json.dumps(_json_safe(data), indent=1, allow_nan=False) + "\n")
    return data


__all__ = ["FORMAT", "VERSION", "RunInfo", "build_report", "find_video", "joint_world_matrices", "load_run",
           "write_report"]
