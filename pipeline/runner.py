"""`walkcap capture`: run the capture stages in order into a run directory (DESIGN §3).

Each stage reads the composed stage of the layers below it (plus the video) and authors only
its own layer, `layers/<stage>.usda`, through a USD edit target; the runner then rewrites the
root `walker.usda` to sublayer every layer written so far, strongest first (texture, track,
recognize, preprocess, model). `run.json` records, per stage, its status, timings, warnings,
fit quality and the digests of what went into it; it is written last and atomically.

Resume: a stage is skipped on `--resume` when its input digest (video digest, frame range,
processing size, its config section and version, the shared capture settings, and the
digests of the layers below it) equals the one recorded in run.json and every file it
listed still has its recorded sha256.

Crash consistency: the stages run in a staging directory next to the run directory (a copy of
the earlier run's files, if any); when the last stage is done and run.json is written there, the
staging directory replaces the run directory in one atomic swap (Linux renameat2
RENAME_EXCHANGE). A capture that fails or is killed at any point leaves the run directory as it
was, absent or the earlier complete run; the next capture sweeps the stale staging directory.
Inside the staging directory every file is still written atomically (temporary + rename).
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import platform
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from pipeline import __version__
from pipeline.atomic import TMP_PREFIX, fsync_dir, write_text
from pipeline.config import digest as config_digest
from pipeline.config import to_dict
from pipeline.errors import BadInputError, UsageError, ValidationFailed
from pipeline.frames import FrameSource
from pipeline.progress import FrameProgress

RUN_FORMAT = "walkcap-run"
RUN_VERSION = 1
RUN_JSON = "run.json"
LIBRARIES = ("usd-core", "OpenImageIO", "colour-science", "opencv-contrib-python-headless", "torch",
             "kornia", "mitsuba", "drjit", "av", "numpy", "scipy")


@dataclass(frozen=True)
class StageOutcome:
    """What a stage reports back besides its layer."""

    files: tuple[str, ...] = ()
    """Other files it wrote, relative to the run directory (textures, masks)."""
    quality: dict[str, float] = field(default_factory=dict)
    """Summary fit figures (go to run.json; the headline one also to walkcap:fit:<stage>)."""
    per_frame: dict[str, list] = field(default_factory=dict)
    """Per-frame figures (residuals, flags) for run.json."""
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    """What the stage found, for the log and run.json (not problems: those are warnings)."""


@dataclass
class StageContext:
    """Everything a stage's `run` gets: inputs to read and the one layer to write."""

    name: str
    source: FrameSource
    run_dir: Path
    stage: Any
    """Usd.Stage: the stage's new layer (the edit target) over the layers below it."""
    layer: Any
    """Sdf.Layer: this stage's own layer (anonymous until the runner saves it)."""
    config: Any
    """This stage's config section."""
    capture: Any
    """The whole CaptureConfig (shared settings such as the walker's assumed height)."""
    progress: Callable[[str], FrameProgress]
    """progress(label) → a FrameProgress to pass `.update` to a core; close it when done."""
    video_digest: str = ""
    """sha256 of the input video file (authored as the shot's source digest)."""


@dataclass(frozen=True)
class StageSpec:
    """A capture stage: its name (= its layer's), version, config section and entry point."""

    name: str
    version: int
    run: Callable[[StageContext], StageOutcome]
    config_key: str | None = None
    warm_up: Callable[[], None] | None = None
    """Imports the stage's heavy libraries (torch, matplotlib…); idempotent, no other effect.
    When a capture runs its first stage, the runner calls the later stages' warm-ups in a
    background thread, so those imports overlap the earlier stages' work instead of adding to
    the later stage's time. A warm-up that fails is ignored: the stage's own import reports it."""


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def library_versions() -> dict[str, str]:
    out = {}
    for name in LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


def _load_previous(run_dir: Path) -> dict:
    path = run_dir / RUN_JSON
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if data.get("format") == RUN_FORMAT else {}


def _still_valid(run_dir: Path, record: dict, input_digest: str) -> bool:
    if record.get("status") not in ("done", "skipped") or record.get("input_digest") != input_digest:
        return False
    for rel, sha in record.get("outputs", {}).items():
        p = run_dir / rel
        if not p.is_file() or sha256_file(p) != sha:
            return False
    return True


def _write_root(run_dir: Path, layer_names: Sequence[str], fps: float, frame_count: int) -> None:
    from pxr import Sdf

    from pipeline.usd import prims
    from pipeline.usd.stage import save_layer, set_root_metadata

    root = Sdf.Layer.CreateAnonymous("walker.usda")
    set_root_metadata(root, fps, frame_count)
    root.subLayerPaths = [prims.layer_relpath(n) for n in layer_names]
    save_layer(root, run_dir / prims.ROOT_LAYER)


def _stage_over(run_dir: Path, lower: Sequence[str], name: str, fps: float, frame_count: int):
    """A composed stage: a new anonymous layer for `name` over the existing layers `lower`."""
    from pxr import Sdf, Usd

    from pipeline.usd.stage import set_layer_metadata, set_root_metadata

    layer = Sdf.Layer.CreateAnonymous(f"{name}.usda")
    set_layer_metadata(layer, fps)
    data = dict(layer.customLayerData)
    data["walkcap:layer"] = name
    layer.customLayerData = data
    root = Sdf.Layer.CreateAnonymous("compose.usda")
    set_root_metadata(root, fps, frame_count)
    root.subLayerPaths = [layer.identifier] + [str(run_dir / "layers" / f"{n}.usda") for n in lower]
    stage = Usd.Stage.Open(root)
    stage.SetEditTarget(layer)
    return stage, layer


def capture(
    video: str | Path,
    run_dir: str | Path,
    cfg: Any,
    stages: Sequence[StageSpec],
    model: StageSpec,
    frames: str | None = None,
    resume: bool = False,
    progress_enabled: bool | None = None,
    log: Callable[[str], None] = lambda line: None,
) -> dict:
    """Run `model` then `stages` (weakest first) on `video` into `run_dir`; returns run.json's dict.

    `cfg` is the resolved CaptureConfig: it must have `max_size` and one section per
    `StageSpec.config_key`; its other fields are shared settings every stage digest includes
    (and an optional `limits` section: pipeline.limits.Limits).

    The stages run in a staging directory next to `run_dir` (`.walkcap-tmp-<name>-*`, a copy
    of the earlier run's files when there is one), which replaces `run_dir` in one atomic step
    when the run is complete (`_commit`). A run that fails or is killed leaves `run_dir` as it
    was: absent, or the earlier complete run; the next capture sweeps the stale staging
    directory.
    """
    from pipeline.usd import prims

    video = Path(video)
    run_dir = Path(run_dir)
    if not video.is_file():
        raise BadInputError(f"{video}: no such video file")
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"-o {run_dir}: exists and is not a directory")
    if run_dir.is_dir() and any(run_dir.iterdir()) and not (run_dir / RUN_JSON).is_file() and not resume:
        if not (run_dir / prims.ROOT_LAYER).exists():
            raise UsageError(f"-o {run_dir}: directory exists and is not a walkcap run; choose a new one")
    target = run_dir.resolve() if run_dir.is_symlink() else run_dir.absolute()
    _sweep_staging(target)
    staging = _new_staging(target)
    limits = getattr(cfg, "limits", None)
    caps = {} if limits is None else {"max_frame_pixels": limits.max_frame_pixels, "max_frames": limits.max_frames}
    # A capture that runs every stage (no --resume) warms them up while the decoder child works:
    # this process only waits for it then, and the imports (torch: seconds) would otherwise
    # take the second core from the first stages.
    warming: list[threading.Thread] = []

    def warm_during_decode() -> None:
        if not resume:
            warming.append(_start_warm_ups(stages))

    try:
        (staging / "layers").mkdir(parents=True, exist_ok=True)
        with FrameProgress("decode", enabled=progress_enabled) as bar:
            source = FrameSource.open(video, staging / "cache", frames=frames, max_size=cfg.max_size,
                                      progress=bar.update, on_spawned=warm_during_decode, **caps)
        failed: ValidationFailed | None = None
        try:
            record = _run_stages(video, staging, cfg, stages, model, source, resume, progress_enabled, log,
                                 warming[0] if warming else None)
        except ValidationFailed as exc:  # complete but invalid: kept (run.json says why), exit 4
            failed = exc
        finally:
            source.close()
            try:
                (staging / "cache").rmdir()
            except OSError:
                pass
        _commit(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if failed is not None:
        raise failed
    return record


def _staging_prefix(run_dir: Path) -> str:
    return f"{TMP_PREFIX}{run_dir.name}-"


def _sweep_staging(run_dir: Path) -> None:
    """Remove staging directories a killed capture into `run_dir` left next to it."""
    parent = run_dir.parent
    if not parent.is_dir():
        return
    prefix = _staging_prefix(run_dir)
    for entry in parent.iterdir():
        if entry.name.startswith(prefix) and entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)


def _new_staging(run_dir: Path) -> Path:
    """A fresh staging directory next to `run_dir`, holding a copy of the earlier run's files.

    Copies, not hard links: a stage that rewrote a file in place would otherwise write through
    into the earlier run. Leftover temporaries (`.walkcap-tmp-*`) and the frame cache are not
    copied.
    """
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=_staging_prefix(run_dir), dir=run_dir.parent))
    if run_dir.is_dir():
        os.chmod(staging, run_dir.stat().st_mode & 0o7777)
        for top, dirs, files in os.walk(run_dir):
            rel = Path(top).relative_to(run_dir)
            dirs[:] = [d for d in dirs if not d.startswith(TMP_PREFIX) and not (rel == Path(".") and d == "cache")]
            for d in dirs:
                src = Path(top) / d
                if src.is_symlink():
                    os.symlink(os.readlink(src), staging / rel / d)
                else:
                    (staging / rel / d).mkdir()
            dirs[:] = [d for d in dirs if not (Path(top) / d).is_symlink()]
            for f in files:
                if f.startswith(TMP_PREFIX):
                    continue
                src = Path(top) / f
                if src.is_symlink():
                    os.symlink(os.readlink(src), staging / rel / f)
                else:
                    shutil.copy2(src, staging / rel / f)
    else:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(staging, 0o777 & ~umask)
    return staging


_RENAME_EXCHANGE = 2  # linux/fs.h


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories atomically (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EXDEV, errno.EPERM):
        return False
    raise OSError(err, f"could not swap {a} and {b}: {os.strerror(err)}")


def _commit(staging: Path, run_dir: Path) -> None:
    """Put the complete run in `staging` in place of `run_dir` in one step.

    `run_dir` absent or empty: a rename. An earlier run there: the two directories are swapped
    atomically and the earlier run, now under the staging name, is deleted. Where the swap is
    not available (another OS or file system) or the process's working directory is inside
    `run_dir` (renaming it away would strand the user's shell in a deleted directory), the
    files are moved in one by one instead, run.json last: a kill during that window leaves new
    layers under an old run.json, which `--resume` detects by their digests.
    """
    if not run_dir.exists() or (run_dir.is_dir() and not any(run_dir.iterdir())):
        os.replace(staging, run_dir)
        fsync_dir(run_dir.parent)
        return
    cwd = Path.cwd().resolve()
    inside = cwd == run_dir.resolve() or run_dir.resolve() in cwd.parents
    if not inside and _exchange(staging, run_dir):
        fsync_dir(run_dir.parent)
        shutil.rmtree(staging, ignore_errors=True)
        return
    entries = sorted((p for p in staging.rglob("*") if not p.is_dir() or p.is_symlink()),
                     key=lambda p: (p.name == RUN_JSON, p.name == "walker.usda", str(p)))
    for src in entries:
        dst = run_dir / src.relative_to(staging)
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)
    shutil.rmtree(staging, ignore_errors=True)


def _start_warm_ups(specs: Sequence[StageSpec]) -> threading.Thread:
    """Run the `warm_up` of each of `specs` that has one, in order, in a started thread.

    Started only once the decoder child runs: it is spawned with a preexec_fn, which must not
    fork while another thread may hold the import lock.
    """
    hooks = [spec.warm_up for spec in specs if spec.warm_up is not None]

    def warm() -> None:
        for hook in hooks:
            try:
                hook()
            except Exception:  # noqa: BLE001, S110 - the stage's own import reports it, in context
                pass

    thread = threading.Thread(target=warm, name="walkcap-stage-warm-up")
    thread.start()
    return thread


def _run_stages(video, run_dir, cfg, stages, model, source, resume, progress_enabled, log,
                warming: threading.Thread | None = None) -> dict:
    """Run (or, resuming, skip) each stage; `warming`: the stages' warm-ups, already started
    (else they start with the first stage that runs, for the stages after it)."""
    from pipeline.usd import prims
    from pipeline.usd.stage import save_layer
    from pipeline.validate import failing, validate_stage

    previous = _load_previous(run_dir) if resume else {}
    prev_stages = previous.get("stages", {})

    video_sha = sha256_file(video)
    # Limits decide what is accepted, never what is written: a changed limit reruns nothing.
    shared = {k: v for k, v in to_dict(cfg).items()
              if k not in {s.config_key for s in stages if s.config_key} | {"limits"}}
    record: dict = {
        "format": RUN_FORMAT,
        "version": RUN_VERSION,
        "walkcap": __version__,
        "python": platform.python_version(),
        "libraries": library_versions(),
        "input": {
            "file": video.name,
            "sha256": video_sha,
            "width": source.info.width,
            "height": source.info.height,
            "fps": source.fps,
            "declared_frames": source.info.frame_count,
            "frames": [source.start, source.stop],
            "processing_size": list(source.size),
        },
        "config": to_dict(cfg),
        "stages": {},
    }
    fps, n = source.fps, source.frame_count
    written: list[str] = []  # weakest first
    upstream_digest = hashlib.sha256(json.dumps(
        [video_sha, source.start, source.stop, list(source.size), config_digest(shared)]).encode()).hexdigest()

    def progress_factory(label: str) -> FrameProgress:
        return FrameProgress(label, enabled=progress_enabled)

    order = [model, *stages]
    for i, spec in enumerate(order):
        section = getattr(cfg, spec.config_key) if spec.config_key else None
        input_digest = hashlib.sha256(json.dumps(
            [spec.name, spec.version, upstream_digest, config_digest(section) if section is not None else None]
        ).encode()).hexdigest()
        layer_rel = f"layers/{spec.name}.usda"
        prev = prev_stages.get(spec.name, {})
        if resume and _still_valid(run_dir, prev, input_digest):
            entry = dict(prev)
            entry["status"] = "skipped"
            record["stages"][spec.name] = entry
            log(f"{spec.name}: unchanged, skipped (--resume)")
        else:
            if warming is None:
                warming = _start_warm_ups(order[i + 1:])
            stage, layer = _stage_over(run_dir, list(reversed(written)), spec.name, fps, n)
            ctx = StageContext(spec.name, source, run_dir, stage, layer, section, cfg, progress_factory, video_sha)
            t0 = time.monotonic()
            outcome = spec.run(ctx)
            seconds = time.monotonic() - t0
            save_layer(layer, run_dir / layer_rel)
            outputs = {layer_rel: sha256_file(run_dir / layer_rel)}
            for rel in outcome.files:
                outputs[rel] = sha256_file(run_dir / rel)
            entry = {
                "status": "done",
                "version": spec.version,
                "input_digest": input_digest,
                "seconds": round(seconds, 3),
                "fps": round(n / seconds, 2) if seconds > 0 else None,
                "outputs": outputs,
                "quality": outcome.quality,
                "warnings": list(outcome.warnings),
                "notes": list(outcome.notes),
                "per_frame": outcome.per_frame,
            }
            record["stages"][spec.name] = entry
            for note in outcome.notes:
                log(f"{spec.name}: {note}")
            for w in outcome.warnings:
                log(f"{spec.name}: warning: {w}")
            log(f"{spec.name}: {n} frames in {seconds:.1f} s ({n / max(seconds, 1e-9):.1f} fps)")
        written.append(spec.name)
        upstream_digest = hashlib.sha256((upstream_digest + entry["outputs"][layer_rel]).encode()).hexdigest()
    if warming is not None:
        warming.join()  # long done by now: the imports take seconds, the stages longer
    # The root is rewritten only when every stage has run: a capture that fails half-way leaves
    # the previous run's root (and so its composition) as it was.
    _write_root(run_dir, list(reversed(written)), fps, n)

    complete = len(stages) >= 4
    findings = validate_stage(run_dir / prims.ROOT_LAYER, partial=not complete)
    bad = failing(findings)
    record["validation"] = {"partial": not complete, "errors": [str(f) for f in bad],
                            "warnings": [str(f) for f in findings if f.severity == "warning"]}
    write_text(run_dir / RUN_JSON, json.dumps(record, indent=1, sort_keys=True) + "\n")
    if bad:
        raise ValidationFailed(f"{bad[0].rule} at {bad[0].path}: {bad[0].message}", bad)
    return record
