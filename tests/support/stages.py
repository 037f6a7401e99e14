"""Small, valid walkcap stages built directly with the authoring functions (no synth needed).

`make_stage(directory)` writes a root `walker.usda` over `layers/shot.usda` and
`layers/model.usda`, with textures under `textures/`: a camera (optionally panning and
zooming), a textured background plane and the 12-part walker swinging its limbs while it
walks along +X. Tests that need to break one rule start from this and edit one thing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.camera_model import CameraTrack, look_at
from pipeline.images import write_rgb8
from pipeline.usd import stage as usd_stage
from pipeline.usd.background import author_background
from pipeline.usd.camera import author_camera
from pipeline.usd.shot_info import author_gait, author_shot_info
from pipeline.usd.walker import author_part_materials, author_walker_animation, author_walker_model
from schemas.body import JOINT_NAMES, Body
from schemas.kinematics import sagittal_to_local_rotations
from schemas.motion import Motion, place_on_ground


def swing_motion(frames: int, fps: float, body: Body, period: float = 30.0) -> Motion:
    """A crude walk: limbs swing sinusoidally, the torso moves along +X at 1 m/s."""
    k = np.arange(frames)
    w = 2 * np.pi * k / period
    theta = np.zeros((frames, 12))
    theta[:, 6] = 0.4 * np.sin(w)        # l_thigh
    theta[:, 9] = -0.4 * np.sin(w)       # r_thigh
    theta[:, 7] = -0.3 * (1 + np.sin(w + 1.0))  # l_shank folds back
    theta[:, 10] = -0.3 * (1 - np.sin(w + 1.0))
    theta[:, 2] = -0.3 * np.sin(w)       # arms swing against the legs
    theta[:, 4] = 0.3 * np.sin(w)
    theta[:, 3] = 0.2
    theta[:, 5] = 0.2
    rot = sagittal_to_local_rotations(theta, 0.0)
    tr = np.broadcast_to(body.rest_offsets, (frames, 12, 3)).copy()
    tr[:, 0, 0] = -1.0 + k / fps
    return place_on_ground(Motion(fps, rot, tr), body)


def checker(size: int, colours: list[tuple[int, int, int]], cells: int = 4) -> np.ndarray:
    """A uint8 (size, size, 3) checkerboard cycling through `colours`."""
    img = np.zeros((size, size, 3), np.uint8)
    step = size // cells
    for i in range(cells):
        for j in range(cells):
            img[i * step:(i + 1) * step, j * step:(j + 1) * step] = colours[(i + j) % len(colours)]
    return img


def make_stage(
    directory: str | Path,
    frames: int = 12,
    fps: float = 30.0,
    width: int = 160,
    height: int = 120,
    pan: bool = False,
) -> Path:
    """Write a small valid stage into `directory`; returns the root layer's path."""
    directory = Path(directory)
    body = Body()
    stage, layers = usd_stage.create_layered_stage(directory, "walker.usda", ["shot", "model"], fps, frames)
    tex_dir = directory / "textures"
    tex_dir.mkdir(parents=True, exist_ok=True)
    write_rgb8(tex_dir / "background.png", checker(256, [(200, 180, 150), (60, 90, 120)], cells=8))
    for j, name in enumerate(JOINT_NAMES):
        c = (40 + 17 * j, 200 - 13 * j, 90 + 11 * j)
        write_rgb8(tex_dir / f"{name}.png", checker(64, [c, (255 - c[0], 255 - c[1], 255 - c[2])]))

    stage.SetEditTarget(layers["model"])
    usd_stage.define_shot_root(stage)
    author_walker_model(stage, body)

    stage.SetEditTarget(layers["shot"])
    k = np.arange(frames)
    eyes = np.stack([0.6 * k / frames if pan else np.zeros(frames), np.full(frames, 1.0), np.full(frames, 6.0)], 1)
    mats = np.stack([look_at(e, e + np.array([0.0, 0.0, -1.0])) for e in eyes])
    focal = np.full(frames, 1.2 * width) * (1.0 + (0.2 * k / frames if pan else 0.0))
    author_camera(stage, CameraTrack(width, height, mats, focal, width / 2.0, height / 2.0))
    author_background(stage, np.array([[-6, -1, -4], [6, -1, -4], [6, 5, -4], [-6, 5, -4.0]]), "../textures/background.png")
    author_walker_animation(stage, swing_motion(frames, fps, body), body)
    author_part_materials(stage, {n: f"../textures/{n}.png" for n in JOINT_NAMES})
    author_shot_info(stage, width, height, fps, frames, "test")
    author_gait(stage, period_frames=30.0, phase=0.0, pose=(k / 30.0) % 1.0, direction="right",
                height_m=body.height_m, anchors=[0], complement_anchors=[15] if frames > 15 else [])
    for layer in layers.values():
        layer.Save()
    return directory / "walker.usda"
