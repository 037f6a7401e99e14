"""Synthetic walking shots with ground truth (`walkcap synth`).

A synthetic shot is the truth stage a perfect capture would produce, plus the video rendered
from it. `DIR/truth.usda` follows the same contract as a capture's `walker.usda` (DESIGN §4),
composed of `layers/truth.usda` (camera, background, animation, part materials, gait and shot
attributes) over `layers/model.usda` (the same model layer a capture writes), so a capture can
be compared with its truth prim by prim. `DIR/video.mp4` is that stage rendered by the Mitsuba
bridge; `DIR/synth.json` records the resolved config and the derived scene parameters.

Scene: the walker (height `walker_height_m`) walks along ±X in the plane z = 0 on the ground
y = 0, at the motion's own forward speed; frame k shows the motion at time k / fps from its
first frame. The camera looks at the plane from z = +distance at about torso height; a
vertical background plane textured with a photograph stands `background_depth_m` behind the
walker. With a static camera the distance is chosen so the whole walk stays in view (while the
walker keeps at least ~28 % of the frame height); moving cameras follow the walker from closer.

The whole output directory is staged and moved into place at the end, so an interrupted synth
leaves the previous output (or nothing), never a mix. Same config, same bytes.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from pipeline.atomic import atomic_dir, write_text
from pipeline.errors import BadInputError, UsageError
from pipeline.images import read_rgb8, write_rgb8
from pipeline.progress import ProgressFn, no_progress
from pipeline.synth_camera import CAMERA_MODES, background_plane_corners, camera_path
from pipeline.synth_textures import walker_textures
from schemas.body import JOINT_NAMES, Body
from schemas.gait import GaitPrior, load_gait_prior
from schemas.motion import Motion, prior_motion

DEFAULT_BACKGROUND = "background_sports2d.jpg"
"""The shipped background photograph: a temporal-median plate of the Sports2D demo clip
(BSD-3-Clause, see pipeline/assets/LICENSE-Sports2D.txt), 1280×720."""

MANIFEST = "synth.json"


@dataclass(frozen=True)
class SynthConfig:
    """Everything that determines a synthetic shot (the same config gives the same bytes)."""

    frames: int = 120
    """Number of frames."""
    fps: float = 30.0
    """Frame rate (the stage's timeCodesPerSecond)."""
    width: int = 320
    """Raster width in pixels."""
    height: int = 240
    """Raster height in pixels."""
    camera: str = "static"
    """Camera path: static, pan, zoom, panzoom or handheld (see pipeline.synth_camera)."""
    motion: str = "prior"
    """'prior' (the gait prior at `period_frames`) or the path of a walking BVH file."""
    period_frames: float | None = None
    """Gait period in frames. Prior: default is the prior's mean period. BVH: retimes the
    motion so its cycle lasts this long (default: the BVH's own timing)."""
    direction: str = "right"
    """Walking direction in the image: right (towards +x) or left."""
    background: str | None = None
    """Background photograph (PNG/JPEG); default: the shipped Sports2D plate."""
    seed: int = 0
    """Seeds the texture palette, the gait phase and the handheld shake."""
    phase: float | None = None
    """Pose p at frame 0 (prior motion only); default: drawn from the seed."""
    walker_height_m: float = 1.70
    """Standing height of the walker in metres."""
    background_depth_m: float = 4.0
    """Distance of the background plane behind the walking plane, metres."""
    follow_fraction: float = 0.5
    """Walker height as a fraction of the frame height for moving cameras."""
    horizontal_fov_deg: float = 50.0
    """Horizontal field of view of the base focal length, degrees."""
    texture_size: int = 256
    """Side of each part's square texture, pixels."""
    spp: int = 16
    """Samples per pixel of the video render."""
    variant: str = "auto"
    """Mitsuba variant for the video render (auto picks cuda → llvm → scalar)."""
    crf: int = 6
    """H.264 constant-rate factor of video.mp4 (lower is closer to lossless)."""
    pix_fmt: str = "yuv444p"
    """Chroma layout of video.mp4: yuv444p keeps the full colour detail of the synthetic
    textures (a test input should carry what the truth stage renders); yuv420p plays in more
    players."""

    def validated(self) -> SynthConfig:
        """Return self, or raise UsageError naming the first bad field."""
        if not 2 <= self.frames <= 100000:
            raise UsageError(f"--frames {self.frames}: need 2 to 100000 frames")
        if not 1.0 <= self.fps <= 240.0:
            raise UsageError(f"--fps {self.fps}: need 1 to 240")
        if not (16 <= self.width <= 8192 and 16 <= self.height <= 8192):
            raise UsageError(f"--size {self.width}x{self.height}: each side must be 16..8192 pixels")
        if self.width % 2 or self.height % 2:
            raise UsageError(f"--size {self.width}x{self.height}: H.264 needs even width and height")
        if self.camera not in CAMERA_MODES:
            raise UsageError(f"--camera {self.camera!r}; valid: {', '.join(CAMERA_MODES)}")
        if self.direction not in ("left", "right"):
            raise UsageError(f"--direction {self.direction!r}; valid: left, right")
        if self.period_frames is not None and not 4.0 <= self.period_frames <= 1000.0:
            raise UsageError(f"--period {self.period_frames}: need 4 to 1000 frames")
        if self.motion != "prior" and not self.motion.lower().endswith(".bvh"):
            raise UsageError(f"--motion {self.motion!r}: give 'prior' or a .bvh file")
        if self.spp < 1:
            raise UsageError(f"--spp {self.spp}: need at least 1")
        return self


@dataclass(frozen=True)
class SynthScene:
    """The derived scene of a synthetic shot (numbers only; no I/O)."""

    body: Body
    motion: Motion
    pose: np.ndarray
    """(T,) pose p(k) in [0, 1)."""
    period_frames: float
    phase: float
    anchors: list[int]
    complement_anchors: list[int]
    camera: object
    """pipeline.camera_model.CameraTrack"""
    background_corners: np.ndarray
    textures: dict[str, np.ndarray] = field(repr=False)
    background_image: np.ndarray = field(repr=False)
    info: dict = field(default_factory=dict)


def anchor_frames(phase: float, period: float, frames: int, target: float) -> list[int]:
    """Frames nearest to each instant where p(k) = phase + k / period crosses `target` (mod 1)."""
    m0 = int(np.floor(phase - target)) - 1
    out = []
    m = m0
    while True:
        k = (m + target - phase) * period
        if k > frames - 1 + 0.5:
            break
        if k >= -0.5:
            out.append(int(np.clip(np.rint(k), 0, frames - 1)))
        m += 1
    return sorted(set(out))


def _background_image(path: str | None) -> np.ndarray:
    if path is None:
        with resources.as_file(resources.files("pipeline").joinpath("assets", DEFAULT_BACKGROUND)) as p:
            return read_rgb8(p)
    return read_rgb8(path)


def build_scene(cfg: SynthConfig, prior: GaitPrior | None = None) -> SynthScene:
    """Derive the motion, camera, background placement and textures of a synthetic shot."""
    cfg = cfg.validated()
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0x5E7]))
    body = Body(cfg.walker_height_m)
    direction = 1 if cfg.direction == "right" else -1
    if cfg.motion == "prior":
        prior = prior or load_gait_prior()
        period = float(cfg.period_frames or round(prior.period_s_mean * cfg.fps, 2))
        phase = float(cfg.phase if cfg.phase is not None else rng.uniform(0.0, 1.0))
        speed = prior.stride_per_leg * body.leg_length_m / period  # metres per frame
        travel = speed * (cfg.frames - 1)
        motion, pose = prior_motion(prior, body, cfg.frames, cfg.fps, period, phase, direction,
                                    start_x=-direction * travel / 2.0)
    else:
        motion, pose, period, phase = _bvh_motion(cfg, body, direction)
        travel = abs(motion.translations[-1, 0, 0] - motion.translations[0, 0, 0])
    root_x = motion.translations[:, 0, 0]

    focal = cfg.width / 2.0 / np.tan(np.radians(cfg.horizontal_fov_deg) / 2.0)
    frac = cfg.follow_fraction
    distance_follow = focal * body.height_m / (frac * cfg.height)
    if cfg.camera in ("static", "zoom"):
        # Fit the whole walk (plus a stride and a half of margin) in view, but keep the walker at
        # least ~28 % of the frame height (closer than that, it leaves the frame).
        distance_fit = (travel + 1.6) * focal / cfg.width
        distance = float(np.clip(distance_fit, distance_follow, distance_follow * frac / 0.28))
    else:
        distance = float(distance_follow)
    eye = np.array([0.5 * (root_x.min() + root_x.max()), 0.62 * body.height_m, distance])
    track = camera_path(cfg.camera, cfg.frames, cfg.width, cfg.height, focal, eye, root_x, rng)
    bg = _background_image(cfg.background)
    corners = background_plane_corners(track, -cfg.background_depth_m, bg.shape[1] / bg.shape[0])
    info = {
        "camera_distance_m": round(distance, 6),
        "base_focal_px": round(float(focal), 6),
        "walk_travel_m": round(float(travel), 6),
        "speed_m_per_s": round(float(travel / max(motion.duration_s, 1e-9)), 6),
    }
    return SynthScene(
        body=body, motion=motion, pose=pose, period_frames=period, phase=phase,
        anchors=anchor_frames(phase, period, cfg.frames, 0.0),
        complement_anchors=anchor_frames(phase, period, cfg.frames, 0.5),
        camera=track, background_corners=corners,
        textures=walker_textures(cfg.seed, cfg.texture_size), background_image=bg, info=info,
    )


def _bvh_motion(cfg: SynthConfig, body: Body, direction: int) -> tuple[Motion, np.ndarray, float, float]:
    """A BVH walk retargeted, aligned to ±X, grounded, (re)timed, and its pose track."""
    from schemas.mocap.retarget import align_walk, gait_pose_track, load_bvh_motion, loop_walk

    path = Path(cfg.motion)
    if not path.is_file():
        raise BadInputError(f"--motion {path}: no such BVH file")
    try:
        source = load_bvh_motion(path, body)
    except ValueError as exc:
        raise BadInputError(f"--motion {path}: {exc}") from None
    source = align_walk(source, direction=direction, body=body)
    try:
        _, first_period_s = gait_pose_track(source)
        first_rate = first_period_s * cfg.fps / cfg.period_frames if cfg.period_frames else 1.0
        # Short clips (a few cycles of mocap) are extended by whole cycles to fill the shot; the
        # period is then measured on the extended walk, so a requested period holds exactly.
        needed_s = (cfg.frames - 1) / cfg.fps * first_rate * 1.1 + first_period_s
        source = loop_walk(source, needed_s)
        pose_src, period_src_s = gait_pose_track(source)
    except ValueError as exc:
        raise BadInputError(f"--motion {path}: {exc}") from None
    rate = period_src_s * cfg.fps / cfg.period_frames if cfg.period_frames else 1.0  # > 1: faster
    times = np.arange(cfg.frames) / cfg.fps * rate
    motion = source.sample(times).with_fps(cfg.fps)
    src_frames = times * source.fps
    pose = np.interp(src_frames, np.arange(len(pose_src)), np.unwrap(pose_src * 2 * np.pi) / (2 * np.pi)) % 1.0
    period = period_src_s * cfg.fps / rate
    return motion, pose, float(period), float(pose[0])


def walker_fully_visible(scene: SynthScene) -> np.ndarray:
    """(T,) bool: every point of the walker's mesh projects inside the frame."""
    from pipeline.usd.walker import walker_points_world

    pts = walker_points_world(scene.body, scene.motion)
    cam = scene.camera
    out = np.zeros(len(pts), dtype=bool)
    for k in range(len(pts)):
        px, depth = cam.project(pts[k], k)
        out[k] = bool((depth > 0).all() and (px[:, 0] >= 0).all() and (px[:, 0] <= cam.width).all()
                      and (px[:, 1] >= 0).all() and (px[:, 1] <= cam.height).all())
    return out


def write_truth_stage(directory: Path, cfg: SynthConfig, scene: SynthScene) -> Path:
    """Author truth.usda and its layers and textures into `directory`; returns the root path."""
    from pipeline.usd import stage as usd_stage
    from pipeline.usd.background import author_background
    from pipeline.usd.camera import author_camera
    from pipeline.usd.shot_info import author_gait, author_shot_info
    from pipeline.usd.walker import author_part_materials, author_walker_animation, author_walker_model

    tex_dir = directory / "textures"
    tex_dir.mkdir(parents=True, exist_ok=True)
    write_rgb8(tex_dir / "background.png", scene.background_image)
    for name in JOINT_NAMES:
        write_rgb8(tex_dir / f"{name}.png", scene.textures[name])

    stage, layers = usd_stage.create_layered_stage(directory, "truth.usda", ["truth", "model"], cfg.fps, cfg.frames)
    stage.SetEditTarget(layers["model"])
    usd_stage.define_shot_root(stage)
    author_walker_model(stage, scene.body)
    stage.SetEditTarget(layers["truth"])
    author_camera(stage, scene.camera)
    author_background(stage, scene.background_corners, "../textures/background.png")
    author_walker_animation(stage, scene.motion, scene.body)
    author_part_materials(stage, {n: f"../textures/{n}.png" for n in JOINT_NAMES})
    author_shot_info(stage, cfg.width, cfg.height, cfg.fps, cfg.frames, "synth")
    author_gait(
        stage, fully_visible=walker_fully_visible(scene), period_frames=scene.period_frames, phase=scene.phase, pose=scene.pose,
        direction=cfg.direction, height_m=scene.body.height_m, anchors=scene.anchors,
        complement_anchors=scene.complement_anchors, fit={"preprocess": 1.0, "recognize": 1.0, "track": 1.0, "texture": 1.0},
    )
    for layer in layers.values():
        layer.Save()
    return directory / "truth.usda"


def synth(out_dir: str | os.PathLike, cfg: SynthConfig, progress: ProgressFn = no_progress) -> dict:
    """Make a synthetic shot in `out_dir` (replaced atomically). Returns the manifest dict."""
    from pipeline.validate import raise_on_errors, validate_stage
    from pipeline.video import VideoWriter
    from renders.render import render_frames

    cfg = cfg.validated()
    out_dir = Path(out_dir)
    if out_dir.exists() and any(out_dir.iterdir()) and not (out_dir / MANIFEST).is_file():
        raise UsageError(f"-o {out_dir}: directory exists and is not a walkcap synth output; choose a new one")
    scene = build_scene(cfg)
    with atomic_dir(out_dir) as staging:
        root = write_truth_stage(staging, cfg, scene)
        raise_on_errors(validate_stage(root))
        used = {}
        with VideoWriter(staging / "video.mp4", cfg.width, cfg.height, cfg.fps, crf=cfg.crf,
                         pix_fmt=cfg.pix_fmt) as writer:
            for k, frame in render_frames(root, spp=cfg.spp, variant=cfg.variant, progress=progress, report=used):
                writer.write_linear(frame)
        manifest = {
            "format": "walkcap-synth",
            "version": 1,
            "config": asdict(cfg),
            "scene": {
                **scene.info,
                "period_frames": scene.period_frames,
                "phase": round(scene.phase, 9),
                "anchors": scene.anchors,
                "complement_anchors": scene.complement_anchors,
            },
            "outputs": ["truth.usda", "layers/truth.usda", "layers/model.usda", "textures/", "video.mp4"],
        }
        write_text(staging / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    manifest["render"] = used
    return manifest
