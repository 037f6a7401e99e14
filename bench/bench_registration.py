"""Benchmark (not a test): camera motion, camera fit and background mosaic throughput and accuracy.

For each raster size (default 320x240 and 640x360) and each shot, frames are decoded or made
in memory first (decoding is not timed), then each core runs `--runs` times and the median is
reported:
- register: stages.preprocess.registration.register_frames, frames/s (keyframe adjustment
  included);
- camera fit: stages.preprocess.camera_fit.fit_camera, seconds for the whole shot;
- mosaic: stages.preprocess.mosaic.build_mosaic without masks, frames/s (reservoir pass +
  robust statistic);
- mosaic_in_frame: ms per call (what mover detection pays per frame).
Timings are wall clock on whatever else the machine runs: the load average at the start is
recorded, and the best run is reported next to the median.
Shots:
- `synthetic`: an exact plane shot (tests.test_preprocess_registration.plane_shot, box-filtered
  supersampling of the shipped photograph) panning 36° with tilt and a 30 % zoom, with a
  striped mover; exact homographies, so accuracy is reported too;
- `static_real`: the Sports2D clip (static camera) resized with INTER_AREA to the requested
  width at its own 16:9 aspect (320x180 for 320x240), when ../shared/data exists;
- `virtual_pan_zoom_real`: a smoothly panning, zooming crop window over the Sports2D clip
  (exact truth), when ../shared/data exists.
Accuracy: corner errors of the frame k → frame 0 homographies, raw and through the fitted
camera, in frame-0 pixels (pixels.corner_error, the issue's measure) and in frame-k pixels
(where the background is rendered; not magnified at wide pan angles).
It prints a table and writes JSON (default bench/results/registration.json).

    python bench/bench_registration.py [--sizes 320x240,640x360] [--frames 150] [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def machine_info() -> dict:
    import cv2
    import scipy

    try:
        commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "platform": platform.platform(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "opencv_threads": cv2.getNumThreads(),
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "versions": {"opencv": cv2.__version__, "numpy": np.__version__, "scipy": scipy.__version__},
        "git_commit": commit,
    }


def parse_size(text: str) -> tuple[int, int]:
    w, h = text.lower().split("x")
    return int(w), int(h)


def synthetic_shot(size: tuple[int, int], frames: int):
    from tests.test_preprocess_registration import plane_shot

    t = np.linspace(0, 1, frames)
    f, truth, _ = plane_shot(frames, size[0], size[1], yaw_deg=-18 + 36 * t, pitch_deg=2 * np.sin(2 * np.pi * t),
                             zoom=1 + 0.3 * np.sin(np.pi * t) ** 2)
    return f, truth


def real_size(size: tuple[int, int]) -> tuple[int, int]:
    """The Sports2D clip's 16:9 raster at the requested width (320x240 → 320x180)."""
    return size[0], int(round(size[0] * 9 / 16 / 2)) * 2


def real_static(size: tuple[int, int], data: Path):
    import cv2

    from pipeline.video import iter_frames

    return [cv2.resize(f, size, interpolation=cv2.INTER_AREA) for f in iter_frames(data / "video" / "sports2d_demo.mp4")], None


def real_virtual(size: tuple[int, int], data: Path):
    """The test's crop window, scaled to `size` (tests.test_preprocess_registration)."""
    import cv2

    from tests.test_preprocess_registration import virtual_pan_zoom

    gen, truth = virtual_pan_zoom(data)
    frames = list(gen())
    if size != (640, 360):
        s = size[0] / 640.0
        frames = [cv2.resize(f, size, interpolation=cv2.INTER_AREA) for f in frames]
        d = np.diag([s, s, 1.0])
        truth = np.array([d @ h @ np.linalg.inv(d) for h in truth])
    return frames, truth


def synth_shot(directory: Path):
    """A `walkcap synth` output: its decoded video and the truth homographies (from the USD)."""
    from pipeline.video import iter_frames
    from tests.support.truth import background_homographies

    return list(iter_frames(directory / "video.mp4")), background_homographies(directory / "truth.usda")


def synth_mosaic_psnr(directory: Path, mosaic, motion, step: int = 5, interpolation: str = "cubic") -> dict:
    """PSNR of the mosaic over the area seen, in frame space: mosaic_in_frame(k) against the
    walker-free truth background of frame k (textures/background.png through the truth
    camera onto the truth plane, box-filtered by 4×4 supersampling, in linear light), every
    `step`-th frame, pixels the mosaic covers (eroded by 2 px). The mosaic is warped back
    bicubically: the measure is of the mosaic, not of the fast bilinear lookup."""
    import cv2
    from pxr import Usd

    from pipeline.colourspace import linear_to_srgb8, srgb8_to_linear
    from pipeline.images import read_rgb8
    from pipeline.usd.camera import read_camera
    from pipeline.usd.shot_info import read_resolution
    from stages.preprocess.mosaic import mosaic_in_frame
    from stages.preprocess.pixels import homography_ours_to_cv
    from tests.support.truth import background_corners

    stage = Usd.Stage.Open(str(directory / "truth.usda"))
    w, h = read_resolution(stage)
    n = motion.frame_count
    cam = read_camera(stage, w, h, range(n))
    corners = background_corners(stage)
    tex = srgb8_to_linear(read_rgb8(directory / "textures" / "background.png"))
    th, tw = tex.shape[:2]
    tc = np.array([[0, th], [tw, th], [tw, 0], [0, 0]], float)  # BL, BR, TR, TL texture pixels
    ss = 4
    sq, count, per = 0.0, 0, []
    for k in range(0, n, step):
        pk, _ = cam.project(corners, k)
        hk, _ = cv2.findHomography(tc, pk, 0)
        big = cv2.warpPerspective(tex, homography_ours_to_cv(np.diag([ss, ss, 1.0]) @ hk), (w * ss, h * ss),
                                  flags=cv2.INTER_LINEAR)
        truth = linear_to_srgb8(cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA))
        img, valid = mosaic_in_frame(mosaic, motion, k, (h, w), interpolation=interpolation)
        valid = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        d = (img.astype(np.float64) - truth)[valid]
        sq += float((d ** 2).sum())
        count += d.size
        per.append(10 * np.log10(255.0 ** 2 / max(float(np.mean(d ** 2)), 1e-12)))
    return {"mosaic_psnr_db": round(10 * np.log10(255.0 ** 2 / (sq / count)), 2), "mosaic_psnr_min_frame_db": round(min(per), 2)}


def errors(est: np.ndarray, truth: np.ndarray, width: int, height: int) -> dict:
    from tests.test_preprocess_registration import frame_errors

    e0, ek = frame_errors(est, truth, width, height)

    def r(x):
        return round(float(x), 4)

    return {"frame0_median_px": r(np.median(e0)), "frame0_max_px": r(e0.max()),
            "framek_median_px": r(np.median(ek)), "framek_max_px": r(ek.max())}


def bench_shot(name: str, frames: list, truth, size: tuple[int, int], runs: int) -> dict:
    from stages.preprocess.camera_fit import fit_camera
    from stages.preprocess.mosaic import build_mosaic, mosaic_in_frame
    from stages.preprocess.registration import poor_frames, register_frames

    n = len(frames)
    reg_t, fit_t, mos_t, mif_t = [], [], [], []
    motion = fit = mosaic = None
    for _ in range(runs):
        t0 = time.perf_counter()
        motion = register_frames(frames)
        reg_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        fit = fit_camera(motion, size[0], size[1], 10.0)
        fit_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        mosaic = build_mosaic(frames, motion)
        mos_t.append(time.perf_counter() - t0)
        ks = range(0, n, max(1, n // 20))
        t0 = time.perf_counter()
        for k in ks:
            mosaic_in_frame(mosaic, motion, k, (size[1], size[0]))
        mif_t.append((time.perf_counter() - t0) / len(ks))
    out = {
        "shot": name,
        "size": f"{size[0]}x{size[1]}",
        "frames": n,
        "register_fps": round(n / statistics.median(reg_t), 1),
        "register_ms_per_frame": round(1e3 * statistics.median(reg_t) / n, 2),
        "register_fps_best": round(n / min(reg_t), 1),
        "camera_fit_s": round(statistics.median(fit_t), 3),
        "mosaic_fps": round(n / statistics.median(mos_t), 1),
        "mosaic_fps_best": round(n / min(mos_t), 1),
        "mosaic_in_frame_ms": round(1e3 * statistics.median(mif_t), 2),
        "mosaic_size": f"{mosaic.image.shape[1]}x{mosaic.image.shape[0]}",
        "camera_model": fit.model,
        "reference_focal_px": round(fit.reference_focal_px, 2),
        "poor_frames": int(poor_frames(motion).sum()),
        "residual_px_median": round(float(np.nanmedian(motion.residual_px)), 4),
        "inlier_fraction_median": round(float(np.median(motion.inlier_fraction)), 3),
        "runs": {"register_s": reg_t, "camera_fit_s": fit_t, "mosaic_s": mos_t},
    }
    corners = np.array([[0.0, 0], [size[0], 0], [size[0], size[1]], [0, size[1]]])
    from stages.preprocess.pixels import apply_homography

    moved = max(float(np.max(np.linalg.norm(apply_homography(h, corners) - corners, axis=1))) for h in fit.homographies())
    out["camera_corner_motion_max_px"] = round(moved, 4)
    if truth is not None:
        out["accuracy_raw"] = errors(motion.to_reference, truth, *size)
        out["accuracy_camera"] = errors(fit.homographies(), truth, *size)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="320x240,640x360")
    parser.add_argument("--frames", type=int, default=150, help="frames of the synthetic shot")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--data", default=os.environ.get("WALKCAP_SHARED_DATA", str(REPO.parent / "shared" / "data")))
    parser.add_argument("--shots", default="synthetic,static_real,virtual_pan_zoom_real")
    parser.add_argument("--synth", default="", help="comma-separated `walkcap synth` output folders to "
                        "measure as well (accuracy against truth.usda, mosaic PSNR)")
    parser.add_argument("--out", default=str(REPO / "bench" / "results" / "registration.json"))
    args = parser.parse_args(argv)
    data = Path(args.data)
    shots = [s for s in args.shots.split(",") if s]
    info = machine_info()
    results = []
    for size in [parse_size(s) for s in args.sizes.split(",") if s]:
        for shot in shots:
            if shot == "synthetic":
                frames, truth = synthetic_shot(size, args.frames)
            elif not data.is_dir():
                print(f"skip {shot}: {data} is absent", file=sys.stderr)
                continue
            elif shot == "static_real":
                frames, truth = real_static(real_size(size), data)
            elif shot == "virtual_pan_zoom_real":
                frames, truth = real_virtual(real_size(size), data)
            else:
                raise SystemExit(f"unknown shot {shot!r}")
            shape = (frames[0].shape[1], frames[0].shape[0])
            r = bench_shot(shot, frames, truth, shape, args.runs)
            results.append(r)
            acc = r.get("accuracy_camera")
            acc_text = (f"  camera: frame0 med {acc['frame0_median_px']:.3f} max {acc['frame0_max_px']:.3f}, "
                        f"frame-k med {acc['framek_median_px']:.3f} max {acc['framek_max_px']:.3f} px") if acc else ""
            print(f"{r['size']:>8} {shot:<22} register {r['register_fps']:7.1f} fps ({r['register_ms_per_frame']:.2f} ms)"
                  f"  fit {r['camera_fit_s']:.2f} s  mosaic {r['mosaic_fps']:7.1f} fps  in-frame {r['mosaic_in_frame_ms']:.2f} ms"
                  f"  model {r['camera_model']}{acc_text}")
            del frames
    for d in [Path(x) for x in args.synth.split(",") if x]:
        frames, truth = synth_shot(d)
        shape = (frames[0].shape[1], frames[0].shape[0])
        r = bench_shot(f"synth:{d.name}", frames, truth, shape, 1)
        from stages.preprocess.mosaic import build_mosaic
        from stages.preprocess.registration import register_frames

        motion = register_frames(frames)
        mosaic = build_mosaic(frames, motion)
        r.update(synth_mosaic_psnr(d, mosaic, motion))
        r["mosaic_psnr_bilinear_lookup_db"] = synth_mosaic_psnr(d, mosaic, motion, interpolation="linear")["mosaic_psnr_db"]
        results.append(r)
        a, c = r["accuracy_raw"], r["accuracy_camera"]
        print(f"{r['size']:>8} synth {d.name:<16} model {r['camera_model']:<11} raw frame0 med {a['frame0_median_px']:.3f} "
              f"max {a['frame0_max_px']:.3f} | camera frame0 med {c['frame0_median_px']:.3f} max {c['frame0_max_px']:.3f}, "
              f"frame-k med {c['framek_median_px']:.3f} max {c['framek_max_px']:.3f} px | mosaic {r['mosaic_psnr_db']:.2f} dB "
              f"(worst frame {r['mosaic_psnr_min_frame_db']:.2f})")
        del frames
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "walkcap preprocess registration + camera fit + mosaic",
                               "command": "bench_registration.py " + " ".join(argv if argv is not None else sys.argv[1:]),
                               "machine": info, "settings": vars(args), "results": results}, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
