"""`walkcap remix`: a new video's stage made from a capture by one override layer (paper §VIII).

The remix is a new root layer, `RUN/NEW.usda`, whose only sublayer is the capture's root
(`./walker.usda`, or whatever root STAGE names) and which overrides only what changes:

- `background`: the material bound to /Shot/Background gets the new texture (same plane, same
  `st` UVs, so an image of another aspect ratio is stretched onto the plane);
- `textures`: each named part's material (`/Shot/Walker/Looks/<part>_material`) gets its image;
  the capture's per-frame light on the walker (`walkcap:walker:lightGain`) is kept, so the new
  image is lit as she was in each frame (under new motion too);
- `motion` and/or `period_frames`: a new SkelAnimation over the capture's frame range, made by
  pipeline.remix_motion (a BVH walk retargeted onto the capture's body, another stage's
  animation, or the capture's own retimed), grounded, on the capture's walking line at the new
  motion's own speed; /Shot/Walker's gait attributes (period, phase, per-frame pose, anchors)
  are authored for the new motion and `fullyVisible` is recomputed by projecting the new walker
  through the camera. What described the replaced animation's fit to the video is blocked
  (`walkcap:fit:recognize`, `walkcap:fit:track` and every `walkcap:recognize:*` /
  `walkcap:track:*` diagnostic on /Shot/Walker): they then read as "not run", which is true of
  the new motion. The capture's files are never edited.

Where things go (the rule; DESIGN §4 says asset paths stay inside the run directory):
- NEW.usda must be in the capture's run directory itself, i.e. next to STAGE: `walkcap check`,
  `walkcap render` and `walkcap package` take a root layer's directory as the run directory,
  and a remix in a subdirectory would reach its capture through `../`, outside it. NEW.usda may
  not be one of the capture's layers, nor an existing file that is not an earlier remix.
- A new image (PNG, JPEG or EXR; another stage's background texture too) is decoded with
  OpenImageIO (size cap and truncation checks of pipeline.images), converted to 8-bit sRGB
  and written to `RUN/textures/remix/<role>-<digest>.png` (`role` is `background` or the part;
  `digest` the first 12 hex digits of the pixels' sha256), so remixes that use the same image
  share one file and a file once written never changes.

Atomicity: every input is read and checked before anything is written. Textures are written
first (atomically each), then the layer to a temporary file in the run directory; the composed
stage is validated (pipeline.validate, against the run directory) and only then renamed into
place. On any failure the temporary and the textures this run created are removed, so a failed
remix leaves the run directory as it was (ValidationFailed: exit 4).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from pipeline import images
from pipeline.atomic import atomic_path
from pipeline.errors import BadInputError, UnsafePathError, UsageError, ValidationFailed
from pipeline.remix_motion import (
    CaptureLine,
    GaitTrack,
    canonical_walk,
    capture_line,
    gait_track,
    motion_in_skeleton,
    motion_in_world,
    place_on_line,
    retimed_walk,
)
from pipeline.usd import prims
from pipeline.usd.assets import check_asset_syntax, resolve_asset
from pipeline.usd.materials import author_texture_material, bind_material, texture_of
from pipeline.usd.shot_info import author_gait, read_resolution
from pipeline.usd.stage import frame_range, open_stage, set_root_metadata
from pipeline.usd.walker import (
    author_part_materials,
    author_walker_animation,
    read_motion,
    root_track_world,
    skeleton_to_world,
)
from schemas.body import DEFAULT_HEIGHT_M, JOINT_NAMES, Body
from schemas.motion import Motion

REMIX_LAYER = "remix"
"""`walkcap:layer` of a remix's root layer (customLayerData)."""

TEXTURE_SUBDIR = "textures/remix"
"""Where a remix's images go, relative to the run directory."""

STAGE_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
OUTPUT_SUFFIXES = (".usda", ".usdc", ".usd")
IMAGE_SUFFIXES = images.COLOUR_FORMATS + images.LINEAR_FORMATS
PERIOD_RANGE = (4.0, 1000.0)
"""--period limits, frames (as `walkcap synth`)."""

FIT_BLOCKED = ("walkcap:fit:recognize", "walkcap:fit:track")
DIAGNOSTIC_PREFIXES = ("walkcap:recognize:", "walkcap:track:")


@dataclass(frozen=True)
class RemixRequest:
    """What to change. Paths as the user gave them.

    Attributes:
        stage: the capture's root layer (or its run directory).
        output: NEW.usda, in the capture's run directory.
        background: an image file, or a walkcap stage / run directory whose background texture
            to use.
        motion: a .bvh walk, or a walkcap stage / run directory whose animation to use.
        period_frames: the new gait period in frames (retimes the motion).
        textures: (part, image file) pairs.
    """

    stage: str
    output: str
    background: str | None = None
    motion: str | None = None
    period_frames: float | None = None
    textures: tuple[tuple[str, str], ...] = ()


@dataclass
class RemixResult:
    """What a remix wrote and did."""

    output: Path
    textures: dict[str, str] = field(default_factory=dict)
    """role → anchored asset path authored in the layer."""
    created: list[Path] = field(default_factory=list)
    """texture files this run created (the others existed already, byte for byte)."""
    notes: list[str] = field(default_factory=list)
    """Plain-language remarks for the CLI's summary (stretched images, the new motion's gait)."""
    gait: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------- inputs


def stage_root(arg: str | os.PathLike, what: str = "STAGE") -> Path:
    """A root layer path from a file or a run directory (walker.usda, else truth.usda)."""
    path = Path(arg)
    if path.is_dir():
        for name in (prims.ROOT_LAYER, prims.SYNTH_ROOT_LAYER):
            if (path / name).is_file():
                return path / name
        raise BadInputError(f"{what} {path}: a directory without {prims.ROOT_LAYER} or {prims.SYNTH_ROOT_LAYER}")
    if not path.is_file():
        raise BadInputError(f"{what} {path}: no such file; give a walkcap stage (RUN/walker.usda) or its run directory")
    return path


def _is_stage_arg(arg: str) -> bool:
    p = Path(arg)
    return p.is_dir() or p.suffix.lower() in STAGE_SUFFIXES


def load_image(path: str | os.PathLike, what: str) -> np.ndarray:
    """An image file as uint8 (H, W, 3) sRGB code values; EXR (linear) is encoded to sRGB.

    Raises BadInputError (exit 3), prefixed with `what`, for a missing, unreadable, truncated or
    oversize file or one that is not PNG, JPEG or EXR.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    try:
        if suffix in images.COLOUR_FORMATS:
            return images.read_rgb8(path)
        if suffix in images.LINEAR_FORMATS:
            return _linear_to_rgb8(images.read_linear(path), path)
    except BadInputError as exc:
        raise BadInputError(f"{what}: {exc}") from None
    if not path.is_file():
        raise BadInputError(f"{what}: {path}: no such image file")
    raise BadInputError(f"{what}: {path}: not a PNG, JPEG or EXR image; convert it to one of those")


def _linear_to_rgb8(data: np.ndarray, path: Path) -> np.ndarray:
    from pipeline.colourspace import linear_to_srgb8

    if not np.isfinite(data).all():
        raise BadInputError(f"{path}: image contains NaN or infinity")
    rgb = np.repeat(data[:, :, :1], 3, axis=2) if data.shape[2] < 3 else data[:, :, :3]
    return linear_to_srgb8(rgb)


def stage_background_image(arg: str) -> tuple[np.ndarray, str]:
    """The background texture of another walkcap stage as uint8 sRGB, and where it came from."""
    root = stage_root(arg, "--background")
    stage = open_stage(root)
    prim = stage.GetPrimAtPath(prims.BACKGROUND)
    found = texture_of(prim) if prim else None
    if not found or not found[0].path:
        raise BadInputError(f"--background {arg}: the stage has no textured {prims.BACKGROUND}")
    asset, colour_space, layer = found
    anchor = Path(layer.realPath).parent if layer is not None and layer.realPath else root.parent
    try:
        path = resolve_asset(asset.path, anchor, root.parent)
    except UnsafePathError as exc:
        raise BadInputError(f"--background {arg}: {exc}") from None
    image = load_image(path, f"--background {arg}")
    if colour_space == "raw" and path.suffix.lower() in images.COLOUR_FORMATS:
        raise BadInputError(f"--background {arg}: its texture {path.name} is 8-bit but tagged raw (linear); "
                            "an 8-bit background is sRGB")
    return image, f"{root.name}:{path.name}"


def parse_texture_arg(text: str) -> tuple[str, str]:
    """'PART=IMAGE' → (part, image); UsageError naming the valid parts otherwise."""
    part, sep, image = text.partition("=")
    part = part.strip()
    if not sep or not image:
        raise UsageError(f"--texture {text!r}: give PART=IMAGE, e.g. l_thigh=cloth.png")
    if part not in JOINT_NAMES:
        raise UsageError(f"--texture {text!r}: {part!r} is not a part; valid: {', '.join(JOINT_NAMES)}")
    return part, image


def check_output(output: Path, stage_path: Path, stage: Usd.Stage) -> None:
    """Refuse an output outside the run directory, a capture layer, or a file that is not an
    earlier remix (see the module docstring for the rule)."""
    run_dir = stage_path.resolve().parent
    if output.suffix.lower() not in OUTPUT_SUFFIXES:
        raise UsageError(f"-o {output}: a remix is a USD layer; name it NEW.usda (or .usdc)")
    if output.parent.resolve() != run_dir:
        raise UsageError(
            f"-o {output}: a remix lives in the capture's run directory {run_dir} (its assets must stay "
            f"inside it); give -o {run_dir / output.name}"
        )
    try:
        check_asset_syntax(f"./{output.name}")
        check_asset_syntax(f"./{stage_path.name}")
    except UnsafePathError as exc:
        raise UsageError(f"-o {output}: {exc}") from None
    if output.is_symlink():
        raise UnsafePathError(f"-o {output}: is a symbolic link; give a new file name")
    target = (run_dir / output.name)
    used = {Path(layer.realPath).resolve() for layer in stage.GetUsedLayers() if layer.realPath}
    if target in used or target == stage_path.resolve():
        raise UsageError(f"-o {output}: that is a layer of the capture itself; choose a new name")
    if target.exists():
        if not target.is_file():
            raise UsageError(f"-o {output}: exists and is not a file; choose a new name")
        try:
            layer = Sdf.Layer.OpenAsAnonymous(str(target)) if target.stat().st_size < 64 << 20 else None
        except Exception:  # noqa: BLE001  (Tf.ErrorException: not a USD file at all)
            layer = None
        if layer is None or dict(layer.customLayerData).get("walkcap:layer") != REMIX_LAYER:
            raise UsageError(f"-o {output}: exists and is not a walkcap remix; choose a new name")


# ---------------------------------------------------------------------------- the capture


@dataclass(frozen=True)
class Capture:
    """What a remix reads from the capture's composed stage."""

    stage: Usd.Stage
    path: Path
    frames: range
    fps: float
    body: Body
    resolution: tuple[int, int] | None

    @property
    def run_dir(self) -> Path:
        return self.path.resolve().parent


def read_capture(path: Path) -> Capture:
    stage = open_stage(path)
    first, last = frame_range(stage)
    if last < first:
        raise BadInputError(f"{path}: the stage has no frames (endTimeCode < startTimeCode)")
    fps = float(stage.GetTimeCodesPerSecond())
    walker = stage.GetPrimAtPath(prims.WALKER)
    h_attr = walker.GetAttribute("walkcap:walker:heightM") if walker else None
    h = float(h_attr.Get()) if h_attr and h_attr.HasAuthoredValue() and h_attr.Get() else DEFAULT_HEIGHT_M
    try:
        body = Body(h)
    except ValueError as exc:
        raise BadInputError(f"{path}: walkcap:walker:heightM: {exc}") from None
    return Capture(stage, path, range(first, last + 1), fps, body, read_resolution(stage))


def _visible(stage: Usd.Stage, frames: range) -> np.ndarray | None:
    walker = stage.GetPrimAtPath(prims.WALKER)
    attr = walker.GetAttribute("walkcap:walker:fullyVisible") if walker else None
    if not attr or attr.GetNumTimeSamples() == 0:
        return None
    return np.array([bool(attr.Get(Usd.TimeCode(k))) for k in frames])


def stage_walk(stage: Usd.Stage, frames: range, body: Body, where: str) -> Motion:
    """A stage's walker animation as a canonical walk on `body` (remix_motion.canonical_walk),
    over the span from its first to its last fully visible frame (all frames if unflagged)."""
    vis = _visible(stage, frames)
    if vis is not None and vis.any():
        idx = np.nonzero(vis)[0]
        frames = range(frames.start + int(idx[0]), frames.start + int(idx[-1]) + 1)
    try:
        motion = read_motion(stage, frames)
    except ValueError as exc:
        raise BadInputError(f"{where}: {exc}") from None
    to_world, _, _ = root_track_world(stage, frames, motion)
    walker = stage.GetPrimAtPath(prims.WALKER)
    h_attr = walker.GetAttribute("walkcap:walker:heightM") if walker else None
    src_h = float(h_attr.Get()) if h_attr and h_attr.HasAuthoredValue() and h_attr.Get() else DEFAULT_HEIGHT_M
    try:
        return canonical_walk(motion_in_world(motion, to_world), Body(src_h), body)
    except ValueError as exc:
        raise BadInputError(f"{where}: {exc}") from None


def bvh_walk(path: str, body: Body) -> Motion:
    """A BVH walk retargeted onto `body` (the code `walkcap synth --motion` uses), canonical."""
    from schemas.mocap.retarget import load_bvh_motion

    p = Path(path)
    if not p.is_file():
        raise BadInputError(f"--motion {p}: no such BVH file")
    try:
        return canonical_walk(load_bvh_motion(p, body), body, body)
    except (ValueError, OSError, UnicodeDecodeError) as exc:
        raise BadInputError(f"--motion {p}: {exc}") from None


def capture_walking_line(cap: Capture) -> CaptureLine:
    """The captured walker's line (remix_motion.capture_line) from the composed stage."""
    try:
        motion = read_motion(cap.stage, cap.frames)
    except ValueError as exc:
        raise BadInputError(f"{cap.path}: {exc}; a motion remix needs the captured walker's root track") from None
    _, root, forward = root_track_world(cap.stage, cap.frames, motion)
    vis = _visible(cap.stage, cap.frames)
    try:
        return capture_line(root, forward, vis)
    except ValueError as exc:
        raise BadInputError(f"{cap.path}: {exc}") from None


def fully_visible(cap: Capture, body: Body, world_motion: Motion, chunk: int = 64) -> np.ndarray | None:
    """(T,) bool: every point of the new walker's meshes projects inside the frame, in front of
    the camera; None when the stage has no resolution to project onto."""
    from pipeline.usd.camera import read_camera
    from pipeline.usd.walker import walker_points_world

    if cap.resolution is None:
        return None
    w, h = cap.resolution
    cam = read_camera(cap.stage, w, h, cap.frames)
    out = np.zeros(world_motion.frame_count, dtype=bool)
    for a in range(0, world_motion.frame_count, chunk):
        b = min(a + chunk, world_motion.frame_count)
        pts = walker_points_world(body, world_motion.slice(a, b))
        for k in range(a, b):
            px, depth = cam.project(pts[k - a], k)
            out[k] = bool((depth > 0).all() and (px >= 0).all() and (px[:, 0] <= w).all() and (px[:, 1] <= h).all())
    return out


# ---------------------------------------------------------------------------- writing


def _digest(image: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(f"{image.shape}".encode())
    h.update(np.ascontiguousarray(image).tobytes())
    return h.hexdigest()[:12]


def write_texture(run_dir: Path, role: str, image: np.ndarray, created: list[Path]) -> str:
    """Write `image` as `textures/remix/<role>-<digest>.png` (if not there already); returns the
    anchored asset path relative to the run directory. New files are appended to `created`."""
    name = f"{role}-{_digest(image)}.png"
    path = run_dir / TEXTURE_SUBDIR / name
    if not path.is_file():
        images.write_rgb8(path, image)
        created.append(path)
    return f"./{TEXTURE_SUBDIR}/{name}"


def _block_fit_attributes(walker: Usd.Prim) -> list[str]:
    """Block what described the replaced animation's fit to the video; returns their names."""
    blocked = []
    for attr in walker.GetAttributes():
        name = attr.GetName()
        replaced = name in FIT_BLOCKED or name.startswith(DIAGNOSTIC_PREFIXES)
        if replaced and (attr.HasAuthoredValue() or attr.GetNumTimeSamples()):
            attr.Block()
            blocked.append(name)
    return blocked


def remix(req: RemixRequest) -> RemixResult:
    """Write the remix layer described by `req` (see the module docstring). Raises UsageError
    (2), BadInputError (3) or ValidationFailed (4); on any error nothing new is left behind."""
    from pipeline.validate import raise_on_errors, validate_stage

    if not (req.background or req.motion or req.period_frames is not None or req.textures):
        raise UsageError("nothing to remix: give --background, --motion, --period or --texture")
    if req.period_frames is not None and not PERIOD_RANGE[0] <= req.period_frames <= PERIOD_RANGE[1]:
        raise UsageError(f"--period {req.period_frames:g}: need {PERIOD_RANGE[0]:g} to {PERIOD_RANGE[1]:g} frames")
    parts = [p for p, _ in req.textures]
    dupes = sorted({p for p in parts if parts.count(p) > 1})
    if dupes:
        raise UsageError(f"--texture given twice for {', '.join(dupes)}")
    for p in parts:
        if p not in JOINT_NAMES:
            raise UsageError(f"--texture {p}: not a part; valid: {', '.join(JOINT_NAMES)}")
    if req.motion and not (req.motion.lower().endswith(".bvh") or _is_stage_arg(req.motion)):
        raise UsageError(f"--motion {req.motion}: give a .bvh walk or a walkcap stage (.usda/.usdc/.usdz or a run directory)")

    stage_path = stage_root(req.stage)
    cap = read_capture(stage_path)
    output = Path(req.output)
    check_output(output, stage_path, cap.stage)
    output = cap.run_dir / output.name
    result = RemixResult(output=output)
    summary: dict[str, str] = {}

    # Every input is read and checked before anything is written.
    new_images: dict[str, np.ndarray] = {}
    if req.background:
        if _is_stage_arg(req.background):
            new_images["background"], source = stage_background_image(req.background)
        else:
            new_images["background"] = load_image(req.background, f"--background {req.background}")
            source = Path(req.background).name
        summary["background"] = source
        bg_aspect = _background_aspect(cap.stage)
        img_aspect = new_images["background"].shape[1] / new_images["background"].shape[0]
        if bg_aspect and abs(img_aspect / bg_aspect - 1.0) > 0.01:
            result.notes.append(f"the background image's aspect {img_aspect:.3f} differs from the plane's "
                                f"{bg_aspect:.3f}: it is stretched onto the same plane")
    for part, image in req.textures:
        new_images[part] = load_image(image, f"--texture {part}={image}")
        summary[f"texture:{part}"] = Path(image).name

    motion_out = None
    if req.motion or req.period_frames is not None:
        motion_out = _new_motion(cap, req, summary)

    created = result.created
    try:
        for role, image in new_images.items():
            result.textures[role] = write_texture(cap.run_dir, role, image, created)
        with atomic_path(output) as tmp:
            layer = Sdf.Layer.CreateNew(str(tmp))
            if layer is None:
                raise OSError(f"USD could not create {output}")
            set_root_metadata(layer, cap.fps, cap.frames.stop)
            layer.startTimeCode = float(cap.frames.start)
            data = dict(layer.customLayerData)
            data["walkcap:layer"] = REMIX_LAYER
            data["walkcap:remix"] = {k: str(v) for k, v in summary.items()}
            layer.customLayerData = data
            layer.subLayerPaths = [f"./{stage_path.name}"]
            stage = Usd.Stage.Open(layer)
            stage.SetEditTarget(layer)
            _author(stage, cap, result, motion_out)
            layer.Save()
            try:
                raise_on_errors(validate_stage(stage, run_dir=cap.run_dir))
            except ValidationFailed as exc:
                # Name the remix as the user will know it, not its temporary file.
                raise ValidationFailed(f"{output.name} would not be valid: " + str(exc).replace(str(tmp), str(output)),
                                       exc.findings) from None
            del stage
    except BaseException:
        for path in created:
            path.unlink(missing_ok=True)
        _remove_empty(cap.run_dir / TEXTURE_SUBDIR)
        raise
    return result


def _remove_empty(directory: Path) -> None:
    try:
        directory.rmdir()
    except OSError:
        pass  # not empty (an earlier remix's textures), or not there


def _background_aspect(stage: Usd.Stage) -> float | None:
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(prims.BACKGROUND))
    pts = mesh.GetPointsAttr().Get() if mesh else None
    if pts is None or len(pts) != 4:
        return None
    p = np.asarray(pts, dtype=np.float64)
    w, h = np.linalg.norm(p[1] - p[0]), np.linalg.norm(p[3] - p[0])
    return float(w / h) if h > 0 else None


@dataclass(frozen=True)
class _NewMotion:
    skeleton: Motion
    world: Motion
    gait: GaitTrack
    visible: np.ndarray | None


def _new_motion(cap: Capture, req: RemixRequest, summary: dict[str, str]) -> _NewMotion:
    line = capture_walking_line(cap)
    if req.motion and req.motion.lower().endswith(".bvh"):
        walk = bvh_walk(req.motion, cap.body)
        summary["motion"] = Path(req.motion).name
    elif req.motion:
        src_path = stage_root(req.motion, "--motion")
        src = open_stage(src_path)
        first, last = frame_range(src)
        walk = stage_walk(src, range(first, last + 1), cap.body, f"--motion {req.motion}")
        summary["motion"] = f"{src_path.resolve().parent.name}/{src_path.name}"
    else:
        walk = stage_walk(cap.stage, cap.frames, cap.body, f"{cap.path} (its own motion, to retime)")
        summary["motion"] = "the capture's own, retimed"
    if req.period_frames is not None:
        summary["period_frames"] = f"{req.period_frames:g}"
    try:
        canonical, pose = retimed_walk(walk, cap.body, len(cap.frames), cap.fps, line.anchor, req.period_frames)
    except ValueError as exc:
        where = req.motion or str(cap.path)
        raise BadInputError(f"{where}: {exc}") from None
    world = place_on_line(canonical, line)
    skeleton = motion_in_skeleton(world, skeleton_to_world(cap.stage, cap.frames))
    gait = gait_track(pose)
    return _NewMotion(skeleton, world, gait, fully_visible(cap, cap.body, world))


def _author(stage: Usd.Stage, cap: Capture, result: RemixResult, motion: _NewMotion | None) -> None:
    """Author every override into `stage`'s edit target (the new root layer)."""
    if "background" in result.textures:
        mat = author_texture_material(stage, prims.BACKGROUND_MATERIAL, result.textures["background"])
        bind_material(stage.OverridePrim(prims.BACKGROUND), mat)
    parts = {p: a for p, a in result.textures.items() if p in JOINT_NAMES}
    if parts:
        author_part_materials(stage, parts)
    if motion is None:
        return
    start = cap.frames.start
    author_walker_animation(stage, motion.skeleton, cap.body, start_frame=start)
    g = motion.gait
    author_gait(stage, period_frames=g.period_frames, phase=g.phase, pose=g.pose, start_frame=start,
                anchors=[start + a for a in g.anchors], complement_anchors=[start + a for a in g.complement_anchors],
                fully_visible=motion.visible)
    blocked = _block_fit_attributes(stage.GetPrimAtPath(prims.WALKER))
    result.gait = {"period_frames": g.period_frames, "phase": g.phase, "blocked": blocked}
    speed = np.linalg.norm(np.diff(motion.world.translations[:, 0, [0, 2]], axis=0), axis=1).mean() * cap.fps
    result.notes.append(f"new gait: period {g.period_frames:.2f} frames, {speed:.2f} m/s")


__all__ = ["RemixRequest", "RemixResult", "load_image", "parse_texture_arg", "remix", "stage_root"]
