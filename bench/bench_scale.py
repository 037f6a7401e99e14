"""Benchmark (not a test): issue 8's speed-and-scale harness, with MediaPipe Pose side by side.

What it measures, every capture a fresh `walkcap capture` child (through bench/capture_probe.py,
which adds per-stage CPU seconds) pinned to the same cores as the peer (`--cores`, default the
first two this process may use):

1. Throughput per stage (preprocess, recognize, track, texture; from run.json's seconds) and of
   the whole capture: "stages fps" = frames / the four stages' seconds (decoding, start-up and
   validation excluded: what issue 8's ≥ 30 fps target is about); "wall fps" = frames / the
   child's whole run (Python start-up, imports, the sandboxed decode, USD validation included).
   CPU seconds per frame of each stage and of the whole child (user + system of the process
   tree, all threads): the machine is shared, and CPU time is much less affected by other
   people's load than wall time is.
2. Scale: the real clip (../shared/data/video/sports2d_demo.mp4, 1768×994, 230 frames, 30 fps)
   re-encoded with PyAV (libx264, via pipeline.video.VideoWriter) into a temporary directory at
   320×240 (centre 4:3 crop, then resized), 640×360 and 1280×720 (resized: the clip is 16:9),
   cut to 150 frames or looped ping-pong (forwards, backwards, forwards, … so that motion stays
   continuous) to 600 and 1800 frames; the clip itself (its native 1768×994, processed at
   640×360); and a synthetic shot (`walkcap synth --camera panzoom`, 320×240).
   `walkcap capture --max-size` (default 640) sets the processing raster: 1280×720 inputs are
   processed at 640×360 unless the row says `--max-size 1280`; every row records which raster ran.
3. Memory: the peak resident set size of the capture's process tree, sampled from /proc every
   0.25 s (the capture, its sandboxed decoder and anything else it starts, summed), and the
   exact peak of the largest single process (its VmHWM, polled); the headline is the larger.
   Not ru_maxrss: Linux carries the launcher's own peak over fork and exec into a child's
   ru_maxrss (the first full run, bench/results/scale.json, headlined it and so showed up to
   ~950 MiB for every row after its 1280×720 inputs were made in-process; its
   `peak_tree_rss_mib` figures are the valid ones; bench/results/scale_memory.json re-measured
   the memory rows with VmHWM). The inputs are now made in a child (bench/make_inputs.py).
   Issue 8's targets: ≤ 1.5 GB for 1800 frames at 1280×720, < 10 % growth from 600 to 1800.
4. The peer, in the same run on the same cores: MediaPipe Pose 0.10.14 (`model_complexity=1` =
   `pose_landmark_full`, video mode) through bench/peer_mediapipe.py in its own venv, on exactly
   the frames the clip's capture stages read (walkcap's decoder cache at 640×360), once on whole
   frames and once cropped to the walker's padded box from that capture's masks/walker.mkv.
   Reported: our stages fps ÷ peer fps, and peer CPU s/frame ÷ our CPU s/frame (both > 1 when
   walkcap is the faster).
5. Resynthesis: `walkcap render RUN/walker.usda --size 640x360 --variant llvm_ad_rgb` of the
   clip's capture (4 spp, to an MP4), frames / wall; and the steady-state fps of the same render
   (renders.render.render_frames, setup and the first frame, which compiles kernels, excluded).

Medians over `--repeat` runs (default 3; the 1800-frame rows `--repeat-long`, default 1: each
is minutes, and they are there for memory and scaling). The machine (CPU model, cores, memory),
the load average before and after every run and sampled during it, bench/yardstick.py's time
just before every run (the host's speed: it swings up to 2× between hours), the library versions (ours
and the peer's) and the git commit with the working tree's modified files are recorded. JSON to
bench/results/scale.json (quick: scale_quick.json) and a short table on stdout.

The peer's environment (never install MediaPipe into walkcap's venv: it pulls
opencv-contrib-python, which conflicts with the headless OpenCV walkcap uses):

    python -m venv /work/mpenv && /work/mpenv/bin/pip install mediapipe==0.10.14
    # (pyproject's `bench` extra names the same pin)

Run:

    python bench/bench_scale.py --quick --peer-python /work/mpenv/bin/python   # a few minutes
    python bench/bench_scale.py --peer-python /work/mpenv/bin/python           # about an hour

Without --peer-python (or WALKCAP_PEER_PYTHON) the peer is skipped and the JSON says so.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import yardstick  # after the path: it lives next to this script

CLIP = REPO.parent / "shared" / "data" / "video" / "sports2d_demo.mp4"
PROBE = REPO / "bench" / "capture_probe.py"
PEER = REPO / "bench" / "peer_mediapipe.py"
MAKE_INPUTS = REPO / "bench" / "make_inputs.py"
STAGES = ("preprocess", "recognize", "track", "texture")
POLL_S = 0.25
PAGE_KIB = os.sysconf("SC_PAGE_SIZE") // 1024
MEMORY_TARGET_MB = 1500.0
"""Issue 8's 1.5 GB, read as 10^9 bytes (the stricter reading; 1430.5 MiB)."""

RENDER_CHILD = """
import json, sys, time
from renders.render import render_frames
t0 = time.perf_counter()
job = render_frames(sys.argv[1], frames=range(int(sys.argv[2])), size=(640, 360), spp=4, variant="llvm_ad_rgb")
setup = time.perf_counter() - t0
times, t = [], time.perf_counter()
for _ in job:
    now = time.perf_counter(); times.append(now - t); t = now
steady = times[1:] or times
print(json.dumps({"variant": job.variant, "setup_s": setup, "first_frame_s": times[0], "frames": len(times),
                  "steady_fps": len(steady) / sum(steady)}))
"""


# ---------------------------------------------------------------------------------------------
# processes: run one child to the end, sampling its tree's memory and the load average


def _descendants(root: int) -> list[int]:
    """`root` and every live process below it (one scan of /proc)."""  # no psutil: stdlib only
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as fh:
                stat = fh.read()
        except OSError:
            continue
        ppid = int(stat.rsplit(b")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo.extend(children.get(pid, ()))
    return out


def _rss_hwm_kib(pid: int) -> tuple[int, int]:
    """(VmRSS, VmHWM) of a live process, KiB; (0, 0) once it is gone."""
    rss = hwm = 0
    try:
        with open(f"/proc/{pid}/status", "rb") as fh:
            for line in fh:
                if line.startswith(b"VmRSS:"):
                    rss = int(line.split()[1])
                elif line.startswith(b"VmHWM:"):
                    hwm = int(line.split()[1])
    except (OSError, IndexError, ValueError):
        pass
    return rss, hwm


@dataclass
class ChildRun:
    rc: int
    wall_s: float
    cpu_s: float
    """User + system seconds of the child and every descendant it waited for."""
    ru_maxrss_mib: float
    """ru_maxrss from wait4. Not used for the figures: Linux carries the launcher's own peak
    over fork and exec into it (so it is at least this bench process's peak)."""
    maxrss_largest_mib: float
    """The largest VmHWM (kernel high-water mark of one process's resident set, reset by exec)
    seen for any process of the tree: exact peaks, unless a process grows after the last poll."""
    peak_tree_mib: float
    """Largest sampled sum of the tree's resident sets (VmRSS every POLL_S seconds)."""
    load_before: list[float]
    load_after: list[float]
    load_samples: list[float]
    stdout: str
    stderr: str

    @property
    def peak_mib(self) -> float:
        return max(self.maxrss_largest_mib, self.peak_tree_mib)


def run_child(cmd: list[str], workdir: Path, tag: str, env: dict | None = None) -> ChildRun:
    """Run `cmd` to completion (cwd the repo), measuring it from outside."""
    out_path, err_path = workdir / f"{tag}.stdout", workdir / f"{tag}.stderr"
    load_before = list(os.getloadavg())
    with open(out_path, "w") as out, open(err_path, "w") as err:
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=out, stderr=err, env=env)
        peak_tree, hwm, samples, next_load = 0, 0, [], t0
        while True:
            pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            tree = 0
            for p in _descendants(proc.pid):
                rss, high = _rss_hwm_kib(p)
                tree += rss
                hwm = max(hwm, high)
            peak_tree = max(peak_tree, tree)
            now = time.monotonic()
            if now >= next_load:
                samples.append(os.getloadavg()[0])
                next_load = now + 5.0
            time.sleep(POLL_S)
        wall = time.monotonic() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return ChildRun(proc.returncode, wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024, hwm / 1024, peak_tree / 1024,
                    load_before, list(os.getloadavg()), samples, out_path.read_text(), err_path.read_text())


def _last_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else ""


# ---------------------------------------------------------------------------------------------
# inputs


def make_real_inputs(workdir: Path, rows: list[Row]) -> dict[str, Path]:
    """Every real row's input video, made by bench/make_inputs.py in a child (this process stays
    small: see run_child)."""
    videos = {r.name: workdir / f"{r.name}.mp4" for r in rows if r.source == "real"}
    if not videos:
        return {}
    spec = [{"path": str(videos[r.name]), "size": list(r.size), "frames": r.frames} for r in rows if r.name in videos]
    (workdir / "inputs.json").write_text(json.dumps(spec))
    done = subprocess.run([sys.executable, str(MAKE_INPUTS), str(workdir / "inputs.json")], cwd=REPO,
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"bench/make_inputs.py failed: {_last_line(done.stderr)}")
    return videos


# ---------------------------------------------------------------------------------------------
# rows


@dataclass(frozen=True)
class Row:
    name: str
    source: str
    """'clip' (the real clip as it is), 'real' (re-encoded), 'synth'."""
    size: tuple[int, int]
    """Input raster."""
    frames: int
    max_size: int | None = None
    """walkcap capture --max-size (None: its default, 640)."""
    long: bool = False


def plan(quick: bool) -> list[Row]:
    if quick:
        return [
            Row("clip", "clip", (1768, 994), 230),
            Row("real_320x240_150", "real", (320, 240), 150),
            Row("real_1280x720_150", "real", (1280, 720), 150),
            Row("synth_320x240_90", "synth", (320, 240), 90),
        ]
    return [
        Row("clip", "clip", (1768, 994), 230),
        Row("real_320x240_150", "real", (320, 240), 150),
        Row("real_640x360_150", "real", (640, 360), 150),
        Row("real_1280x720_150", "real", (1280, 720), 150),
        Row("real_1280x720_150_max1280", "real", (1280, 720), 150, max_size=1280),
        Row("real_640x360_600", "real", (640, 360), 600),
        Row("real_640x360_1800", "real", (640, 360), 1800, long=True),
        Row("real_1280x720_600", "real", (1280, 720), 600),
        Row("real_1280x720_1800", "real", (1280, 720), 1800, long=True),
        Row("synth_320x240_150", "synth", (320, 240), 150),
    ]


def capture_once(video: Path, out: Path, max_size: int | None, workdir: Path, tag: str) -> dict:
    # The host's speed just before the run (bench/yardstick.py): the same code runs up to twice
    # as fast in one hour as in another on this shared host, and this says which hour it was.
    stick = yardstick.measure()
    record = workdir / f"{tag}.probe.json"
    cmd = [sys.executable, str(PROBE), str(record), "--", str(video), "-o", str(out)]
    if max_size:
        cmd += ["--max-size", str(max_size)]
    child = run_child(cmd, workdir, tag)
    result = {"rc": child.rc, "wall_s": child.wall_s, "cpu_s": child.cpu_s, "peak_rss_mib": child.peak_mib,
              "peak_tree_rss_mib": child.peak_tree_mib, "maxrss_largest_mib": child.maxrss_largest_mib,
              "ru_maxrss_mib": child.ru_maxrss_mib,
              "load_before": child.load_before, "load_after": child.load_after, "load_samples": child.load_samples,
              "yardstick_s": stick}
    if child.rc != 0 or not (out / "run.json").is_file():
        result["error"] = _last_line(child.stderr)[:300]
        return result
    run = json.loads((out / "run.json").read_text())
    probe = json.loads(record.read_text())
    n = run["input"]["frames"][1] - run["input"]["frames"][0]
    result["frames"] = n
    result["processing_size"] = run["input"]["processing_size"]
    result["input_size"] = [run["input"]["width"], run["input"]["height"]]
    result["torch_threads"] = probe.get("torch_threads")
    result["stages"] = {}
    for name in STAGES:
        st = run["stages"].get(name)
        if st is None:
            continue
        pr = probe["stages"].get(name, {})
        result["stages"][name] = {"seconds": st["seconds"], "fps": n / st["seconds"],
                                  "cpu_s": pr.get("cpu_s"), "cpu_s_per_frame": pr.get("cpu_s", float("nan")) / n,
                                  "maxrss_after_mib": pr.get("maxrss_after_mib")}
    stage_s = sum(v["seconds"] for v in result["stages"].values())
    stage_cpu = sum(v["cpu_s"] or 0.0 for v in result["stages"].values())
    result["stages_seconds"] = stage_s
    result["stages_fps"] = n / stage_s
    result["stages_cpu_s_per_frame"] = stage_cpu / n
    result["wall_fps"] = n / child.wall_s
    result["cpu_s_per_frame"] = child.cpu_s / n
    result["cores_busy"] = child.cpu_s / child.wall_s  # 2.0 = both cores all the time
    result["validation_errors"] = len(run.get("validation", {}).get("errors", []))

    def quality(stage: str, key: str) -> float | None:
        v = run["stages"].get(stage, {}).get("quality", {}).get(key)
        return float(v) if isinstance(v, (int, float)) else None

    # How much walker there was to work on: a loop whose walker is found in fewer frames costs
    # less per frame, and its fps is not comparable with a row that tracks it throughout.
    result["quality"] = {"walker_present_fraction": quality("preprocess", "walker_present_fraction"),
                         "tracked_fraction": quality("track", "tracked_fraction"),
                         "period_frames": quality("recognize", "period_frames"),
                         "warnings": sum(len(st.get("warnings", [])) for st in run["stages"].values())}
    return result


def _median(runs: list[dict], *keys: str) -> float | None:
    vals = []
    for r in runs:
        v = r
        for k in keys:
            v = v.get(k) if isinstance(v, dict) else None
        if isinstance(v, (int, float)):
            vals.append(float(v))
    return statistics.median(vals) if vals else None


def summarise_row(row: Row, runs: list[dict]) -> dict:
    ok = [r for r in runs if "error" not in r]
    med = {k: _median(ok, k) for k in ("stages_fps", "wall_fps", "stages_cpu_s_per_frame", "cpu_s_per_frame",
                                        "peak_rss_mib", "peak_tree_rss_mib", "maxrss_largest_mib", "wall_s",
                                        "cores_busy", "yardstick_s")}
    med["stages"] = {s: {k: _median(ok, "stages", s, k) for k in ("fps", "seconds", "cpu_s_per_frame",
                                                                  "maxrss_after_mib")}
                     for s in STAGES if ok and s in ok[0].get("stages", {})}
    med["quality"] = {k: _median(ok, "quality", k) for k in ("walker_present_fraction", "tracked_fraction",
                                                            "period_frames")}
    first = ok[0] if ok else {}
    return {"name": row.name, "source": row.source, "input_size": list(row.size), "frames": row.frames,
            "max_size": row.max_size or 640, "processing_size": first.get("processing_size"),
            "repeats": len(runs), "failed": len(runs) - len(ok), "median": med, "runs": runs}


# ---------------------------------------------------------------------------------------------
# peer and render


def walker_boxes(run_dir: Path, size: tuple[int, int], pad: float = 1.3) -> tuple[list[list[int]], float]:
    """Per frame, a square box `pad` × the walker mask's longer side (at least the median one)
    about the mask's centre, clipped to the frame; frames without the walker hold the nearest
    frame's box. Also the fraction of frames whose mask has the walker."""
    import numpy as np

    from pipeline.mask_video import iter_stage_masks

    w, h = size
    found: list[tuple[float, float, float] | None] = []  # centre x, centre y, longer side
    for mask in iter_stage_masks(run_dir / "masks" / "walker.mkv", size):
        ys, xs = np.nonzero(mask)
        if len(xs) < 20:
            found.append(None)
            continue
        found.append(((xs.min() + xs.max() + 1) / 2, (ys.min() + ys.max() + 1) / 2,
                      max(xs.max() - xs.min() + 1, ys.max() - ys.min() + 1)))
    present = [k for k, b in enumerate(found) if b is not None]
    if not present:
        return [[0, 0, w, h] for _ in found], 0.0
    # A mask cut by the frame edge or by scenery is smaller than the walker: no box smaller
    # than the median walker, so that the crop never cuts the person the peer must find.
    least = float(np.median([found[k][2] for k in present]))
    boxes = []
    for k in range(len(found)):
        cx, cy, side = found[min(present, key=lambda j: abs(j - k))]
        half = pad * max(side, least) / 2
        boxes.append([max(0, int(cx - half)), max(0, int(cy - half)), min(w, int(np.ceil(cx + half))),
                      min(h, int(np.ceil(cy + half)))])
    return boxes, len(present) / len(found)


def run_peer(peer_python: str, clip_run: Path, workdir: Path, repeat: int) -> dict:
    from pipeline.frames import FrameSource

    # The very frames the clip's capture stages read: walkcap's decoder, same --max-size.
    source = FrameSource.open(CLIP, workdir / "peer_cache", max_size=640)
    size = source.size
    boxes, present = walker_boxes(clip_run, size)
    boxes_path = workdir / "peer_boxes.json"
    boxes_path.write_text(json.dumps(boxes))
    runs = []
    try:
        for r in range(repeat):
            child = run_child([peer_python, str(PEER), str(source.cache), "--size", f"{size[0]}x{size[1]}",
                               "--boxes", str(boxes_path)], workdir, f"peer{r}")
            if child.rc != 0:
                runs.append({"error": _last_line(child.stderr)[:300], "rc": child.rc})
                continue
            out = json.loads(_last_line(child.stdout))
            out.update(wall_s=child.wall_s, cpu_s_process=child.cpu_s, peak_rss_mib=child.peak_mib,
                       load_before=child.load_before, load_after=child.load_after, load_samples=child.load_samples)
            runs.append(out)
            print(f"  peer run {r}: full {out['full']['fps']:.1f} fps ({out['full']['detected_fraction']:.0%} "
                  f"with a pose), crop {out['crop']['fps']:.1f} fps ({out['crop']['detected_fraction']:.0%})",
                  flush=True)
    finally:
        source.close()
    ok = [r for r in runs if "error" not in r]
    med = {p: {k: _median(ok, p, k) for k in ("fps", "cpu_s_per_frame", "detected_fraction", "model_load_s")}
           for p in ("full", "crop")}
    first = ok[0] if ok else {}
    return {"python": peer_python, "frames": first.get("frames"), "size": list(size),
            "walker_mask_fraction": present, "box_pad": 1.3,
            "versions": {k: first.get(k) for k in ("mediapipe", "numpy", "opencv")},
            "settings": first.get("settings"), "median": med, "runs": runs, "failed": len(runs) - len(ok)}


def run_render(clip_run: Path, workdir: Path, repeat: int, frames: int) -> dict:
    stage = clip_run / "walker.usda"
    runs = []
    for r in range(repeat):
        out = workdir / f"render{r}.mp4"
        cli = run_child([sys.executable, "-m", "pipeline.cli", "render", str(stage), "-o", str(out), "--size",
                         "640x360", "--variant", "llvm_ad_rgb", "--frames", f"0:{frames}"], workdir, f"render{r}")
        steady = run_child([sys.executable, "-c", RENDER_CHILD, str(stage), str(frames)], workdir, f"render_steady{r}")
        entry = {"cli_rc": cli.rc, "cli_wall_s": cli.wall_s, "cli_fps": frames / cli.wall_s,
                 "cli_cpu_s_per_frame": cli.cpu_s / frames, "cli_peak_rss_mib": cli.peak_mib,
                 "load_before": cli.load_before, "load_after": steady.load_after}
        if cli.rc != 0:
            entry["error"] = _last_line(cli.stderr)[:300]
        if steady.rc == 0:
            entry.update(json.loads(_last_line(steady.stdout)))
        else:
            entry["steady_error"] = _last_line(steady.stderr)[:300]
        out.unlink(missing_ok=True)
        runs.append(entry)
        print(f"  render run {r}: walkcap render {entry['cli_fps']:.1f} fps end to end, steady "
              f"{entry.get('steady_fps', float('nan')):.1f} fps", flush=True)
    ok = [r for r in runs if "error" not in r]
    return {"stage": "the clip row's capture", "size": [640, 360], "spp": 4, "variant": "llvm_ad_rgb",
            "frames": frames, "median": {k: _median(ok, k) for k in ("cli_fps", "steady_fps", "cli_cpu_s_per_frame",
                                                                     "setup_s", "first_frame_s")},
            "runs": runs}


# ---------------------------------------------------------------------------------------------
# machine


def code_digest() -> str:
    """sha256 over walkcap's Python sources as they are on disk now: the checkout is shared and
    edited while the bench runs, so the JSON says whether the code changed under it."""
    import hashlib

    h = hashlib.sha256()
    for top in ("pipeline", "stages", "renders", "schemas"):
        for path in sorted((REPO / top).rglob("*.py")):
            h.update(str(path.relative_to(REPO)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def machine_info(cores: list[int]) -> dict:
    from pipeline.runner import library_versions

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = round(int(line.split()[1]) / 1024 / 1024, 1)
    except OSError:
        pass

    def git(*a: str) -> str:
        try:
            return subprocess.run(["git", "-C", str(REPO), *a], check=False, capture_output=True, text=True, timeout=20).stdout
        except (OSError, subprocess.SubprocessError):
            return ""

    modified = [ln[3:] for ln in git("status", "--porcelain", "--untracked-files=no").splitlines() if ln.strip()]
    try:
        import torch

        gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except ImportError:
        gpu = None
    return {"date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "platform": platform.platform(), "cpu": cpu,
            "cpu_count": os.cpu_count(), "cores_used": cores, "memory_gib": mem, "gpu": gpu,
            "python": platform.python_version(), "versions": library_versions(),
            "git_commit": git("rev-parse", "--short", "HEAD").strip(), "code_digest_at_start": code_digest(),
            "working_tree_modified": modified}


# ---------------------------------------------------------------------------------------------


def _fmt(v: float | None, spec: str = ".1f") -> str:
    return "n/a" if v is None else format(v, spec)


def print_table(result: dict) -> None:
    m = result["machine"]
    load = result["load"]
    print(f"\nwalkcap capture scale bench ({result['mode']}): {m['cpu']}, cores {m['cores_used']}, "
          f"load 1-min during: min {_fmt(load['min'], '.2f')} median {_fmt(load['median'], '.2f')} "
          f"max {_fmt(load['max'], '.2f')}")
    head = (f"{'row':<26}{'input':>10}{'proc':>9}{'n':>6}" + "".join(f"{s[:6]:>8}" for s in STAGES)
            + f"{'stages':>8}{'wall':>7}{'cpu s/f':>9}{'busy':>6}{'RSS MiB':>9}{'walker':>8}{'ystick':>8}")
    print(head)
    for row in result["rows"]:
        md = row["median"]
        proc = "x".join(map(str, row["processing_size"])) if row["processing_size"] else "-"
        line = (f"{row['name']:<26}{'x'.join(map(str, row['input_size'])):>10}{proc:>9}{row['frames']:>6}"
                + "".join(f"{_fmt(md['stages'].get(s, {}).get('fps')):>8}" for s in STAGES)
                + f"{_fmt(md['stages_fps']):>8}{_fmt(md['wall_fps']):>7}{_fmt(md['cpu_s_per_frame'], '.3f'):>9}"
                + f"{_fmt(md['cores_busy'], '.2f'):>6}"
                + f"{_fmt(md['peak_rss_mib'], '.0f'):>9}")
        present = md.get("quality", {}).get("walker_present_fraction")
        line += f"{_fmt(None if present is None else 100 * present, '.0f'):>7}%"
        line += f"{_fmt(md.get('yardstick_s'), '.3f'):>8}"
        if row["failed"]:
            line += f"  ({row['failed']}/{row['repeats']} failed)"
        print(line)
    print("(fps per stage and for the four stages together; wall = the whole `walkcap capture` process; "
          "cpu s/f = CPU seconds per frame of its process tree; busy = its CPU s / wall s, 2 = both cores; "
          "walker = frames where preprocess found the walker; ystick = bench/yardstick.py's seconds before the runs, "
          "the host's speed then: smaller is faster)")
    peer = result.get("peer")
    if peer and "median" in peer:
        for p in ("full", "crop"):
            pm = peer["median"][p]
            print(f"MediaPipe Pose {p:<4} {_fmt(pm['fps'])} fps, {_fmt(pm['cpu_s_per_frame'], '.3f')} CPU s/frame, "
                  f"pose found in {_fmt(100 * pm['detected_fraction'] if pm['detected_fraction'] is not None else None, '.0f')}"
                  f" % of frames")
    elif peer:
        print(f"peer: {peer.get('skipped')}")
    cmp_ = result.get("comparison")
    if cmp_:
        print(f"ours / peer (clip, 640x360): throughput {_fmt(cmp_['fps_ratio_full'], '.2f')}x (full frames), "
              f"{_fmt(cmp_['fps_ratio_crop'], '.2f')}x (cropped); CPU {_fmt(cmp_['cpu_ratio_full'], '.2f')}x / "
              f"{_fmt(cmp_['cpu_ratio_crop'], '.2f')}x (peer CPU s/frame / ours)")
    rnd = result.get("render")
    if rnd:
        print(f"render 640x360 llvm_ad_rgb: walkcap render {_fmt(rnd['median']['cli_fps'])} fps end to end, "
              f"steady {_fmt(rnd['median']['steady_fps'])} fps")
    if m.get("code_changed_during_bench"):
        print("NOTE: walkcap's sources changed on disk while the bench ran (shared checkout): rows may differ in code")
    for name, t in result["targets"].items():
        print(f"target {name}: {t['value']} (want {t['want']}) -> {t['verdict']}")


def targets(result: dict) -> dict:
    rows = {r["name"]: r for r in result["rows"]}
    out: dict = {}

    def verdict(ok: bool | None) -> str:
        return "n/a" if ok is None else ("met" if ok else "NOT met")

    clip = rows.get("clip", {}).get("median", {})
    fps = clip.get("stages_fps")
    out["capture_fps_640x360"] = {"value": _fmt(fps), "want": ">= 30", "verdict": verdict(None if fps is None else fps >= 30)}
    cmp_ = result.get("comparison") or {}
    ratio = min((v for v in (cmp_.get("fps_ratio_full"), cmp_.get("fps_ratio_crop")) if v is not None), default=None)
    out["vs_mediapipe"] = {"value": _fmt(ratio, ".2f"), "want": ">= 1.0 (against the faster peer pass)",
                           "verdict": verdict(None if ratio is None else ratio >= 1.0)}
    long_, short = rows.get("real_1280x720_1800"), rows.get("real_1280x720_600")
    if long_ and long_["median"]["peak_rss_mib"] is not None:
        mb = long_["median"]["peak_rss_mib"] * 1.048576
        out["peak_rss_1800_1280x720"] = {"value": f"{mb:.0f} MB", "want": f"<= {MEMORY_TARGET_MB:.0f} MB",
                                         "verdict": verdict(mb <= MEMORY_TARGET_MB)}
        if short and short["median"]["peak_rss_mib"]:
            growth = long_["median"]["peak_rss_mib"] / short["median"]["peak_rss_mib"] - 1
            out["rss_growth_600_to_1800"] = {"value": f"{100 * growth:.1f} %", "want": "< 10 %",
                                             "verdict": verdict(growth < 0.10)}
    rnd = result.get("render")
    if rnd:
        v = rnd["median"]["cli_fps"]
        out["render_640x360_llvm"] = {"value": _fmt(v), "want": ">= 5 (walkcap render, end to end)",
                                      "verdict": verdict(None if v is None else v >= 5)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 rows, 1 run each, 60-frame render: a few minutes")
    ap.add_argument("--repeat", type=int, default=None, help="runs per row (default 3; quick 1)")
    ap.add_argument("--repeat-long", type=int, default=None, help="runs of the 1800-frame rows (default 1)")
    ap.add_argument("--peer-python", default=os.environ.get("WALKCAP_PEER_PYTHON"),
                    help="python of the MediaPipe venv (see the docstring); default $WALKCAP_PEER_PYTHON")
    ap.add_argument("--cores", default=None, help="CPU ids for every child, e.g. 0,1 (default: the first two allowed)")
    ap.add_argument("--only", default="", help="comma-separated row names (debugging)")
    ap.add_argument("--out", default=None, help="JSON path (default bench/results/scale[_quick].json)")
    args = ap.parse_args(argv)
    if not CLIP.is_file():
        print(f"bench_scale: {CLIP} not found (needs ../shared/data)", file=sys.stderr)
        return 1
    repeat = args.repeat or (1 if args.quick else 3)
    repeat_long = args.repeat_long or 1
    allowed = sorted(os.sched_getaffinity(0))
    cores = [int(c) for c in args.cores.split(",")] if args.cores else allowed[:2]
    os.sched_setaffinity(0, cores)  # inherited by every child: ours and the peer on the same cores
    out_path = Path(args.out or REPO / "bench" / "results" / ("scale_quick.json" if args.quick else "scale.json"))
    rows = plan(args.quick)
    if args.only:
        rows = [r for r in rows if r.name in args.only.split(",")]  # no clip row: no peer, no render

    t_start = time.monotonic()
    result: dict = {"benchmark": "walkcap capture speed and scale (issue 8)", "mode": "quick" if args.quick else "full",
                    "command": " ".join(shlex.quote(a) for a in [Path(sys.argv[0]).name, *(argv or sys.argv[1:])]),
                    "machine": machine_info(cores),
                    "settings": {"repeat": repeat, "repeat_long": repeat_long, "clip": CLIP.name,
                                 "loop": "ping-pong (forwards, backwards, ...)", "encode": "libx264 crf 18 veryfast",
                                 "320x240": "centre 4:3 crop of the 16:9 clip, then INTER_AREA resize",
                                 "memory_poll_s": POLL_S},
                    "load_at_start": list(os.getloadavg())}
    print(f"bench_scale: {len(rows)} rows x {repeat} runs on cores {cores}; load {result['load_at_start']}", flush=True)
    with tempfile.TemporaryDirectory(prefix="walkcap-scale-") as tmp:
        work = Path(tmp)
        t0 = time.monotonic()
        videos = make_real_inputs(work, rows)
        print(f"  inputs made in {time.monotonic() - t0:.0f} s", flush=True)
        result["rows"] = []
        clip_run = None
        for row in rows:
            t0 = time.monotonic()
            if row.source == "clip":
                video = CLIP
            elif row.source == "real":
                video = videos[row.name]
            else:
                video_dir = work / row.name
                synth = run_child([sys.executable, "-m", "pipeline.cli", "synth", "-o", str(video_dir), "--frames",
                                   str(row.frames), "--size", f"{row.size[0]}x{row.size[1]}", "--camera", "panzoom"],
                                  work, f"{row.name}.synth")
                if synth.rc != 0:
                    print(f"  {row.name}: walkcap synth failed: {_last_line(synth.stderr)}", flush=True)
                    continue
                video = video_dir / "video.mp4"
            n_runs = repeat_long if row.long else repeat
            runs = []
            for r in range(n_runs):
                out = work / f"{row.name}_run{r}"
                res = capture_once(video, out, row.max_size, work, f"{row.name}_run{r}")
                runs.append(res)
                if "error" in res:
                    print(f"  {row.name} run {r}: FAILED rc {res['rc']}: {res['error']}", flush=True)
                else:
                    print(f"  {row.name} run {r}: " + ", ".join(f"{s} {v['fps']:.1f}" for s, v in res["stages"].items())
                          + f" fps; stages {res['stages_fps']:.1f} fps, wall {res['wall_s']:.0f} s, "
                          f"{res['cpu_s_per_frame']:.3f} CPU s/frame, peak {res['peak_rss_mib']:.0f} MiB, "
                          f"load {res['load_before'][0]:.2f}->{res['load_after'][0]:.2f}, "
                          f"yardstick {res['yardstick_s']:.3f} s", flush=True)
                if row.source == "clip" and r == 0 and "error" not in res:
                    clip_run = out  # kept for the peer's boxes and the render
                elif out.exists():
                    subprocess.run(["rm", "-rf", str(out)], check=False)
            result["rows"].append(summarise_row(row, runs))
            if row.source == "real":
                video.unlink(missing_ok=True)
            print(f"  {row.name}: {time.monotonic() - t0:.0f} s", flush=True)

        if clip_run is None:
            result["peer"] = {"skipped": "no clip row (--only) or its capture failed: nothing to compare"}
        elif not args.peer_python:
            result["peer"] = {"skipped": "no --peer-python (the MediaPipe venv; see the docstring)"}
        else:
            result["peer"] = run_peer(args.peer_python, clip_run, work, repeat)
        if clip_run is not None:
            result["render"] = run_render(clip_run, work, repeat, 60 if args.quick else 230)

    clip = next((r for r in result["rows"] if r["name"] == "clip"), None)
    peer = result.get("peer", {})
    if clip and "median" in peer:
        ours_fps, ours_cpu = clip["median"]["stages_fps"], clip["median"]["stages_cpu_s_per_frame"]
        cmp_: dict = {"ours": "clip row: the four capture stages (fps and CPU s/frame)"}
        for p in ("full", "crop"):
            pf, pc = peer["median"][p]["fps"], peer["median"][p]["cpu_s_per_frame"]
            cmp_[f"fps_ratio_{p}"] = ours_fps / pf if ours_fps and pf else None
            cmp_[f"cpu_ratio_{p}"] = pc / ours_cpu if ours_cpu and pc else None
        result["comparison"] = cmp_
    samples = [s for r in result["rows"] for run in r["runs"] for s in run.get("load_samples", [])]
    samples += [s for run in peer.get("runs", []) for s in run.get("load_samples", [])]
    result["load"] = {"samples_1min": samples, "min": min(samples, default=None), "max": max(samples, default=None),
                      "median": statistics.median(samples) if samples else None,
                      "at_end": list(os.getloadavg())}
    result["machine"]["code_digest_at_end"] = code_digest()
    result["machine"]["code_changed_during_bench"] = (result["machine"]["code_digest_at_end"]
                                                      != result["machine"]["code_digest_at_start"])
    result["targets"] = targets(result)
    result["bench_seconds"] = time.monotonic() - t_start
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=1) + "\n")
    print_table(result)
    print(f"wrote {out_path} ({result['bench_seconds'] / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
