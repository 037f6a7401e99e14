"""Prim paths, layer names and tokens of the USD contract (DESIGN §3–§4)."""

from __future__ import annotations

SHOT = "/Shot"
CAMERA = "/Shot/Camera"
BACKGROUND = "/Shot/Background"
LOOKS = "/Shot/Looks"
BACKGROUND_MATERIAL = "/Shot/Looks/BackgroundMaterial"
WALKER = "/Shot/Walker"
SKELETON = "/Shot/Walker/Skel"
ANIMATION = "/Shot/Walker/Skel/Anim"
GEOM = "/Shot/Walker/Geom"
WALKER_LOOKS = "/Shot/Walker/Looks"

ROOT_LAYER = "walker.usda"
"""A capture's root layer inside the run directory."""

CAPTURE_LAYERS: tuple[str, ...] = ("texture", "track", "recognize", "preprocess", "model")
"""Sublayers of a capture's root, strongest first; each lives at `layers/<name>.usda`."""

SYNTH_ROOT_LAYER = "truth.usda"
SYNTH_LAYERS: tuple[str, ...] = ("truth", "model")
"""Sublayers of a synthetic shot's root, strongest first: the truth (camera, background,
animation, gait) over the same model layer a capture writes."""

TEXTURES_DIR = "textures"
WALKER_MASKS = "masks/walker.mkv"
"""Preprocess's walker mask per frame, relative to the run directory (read by the later stages)."""
MOVER_MASKS = "masks/movers.mkv"
"""Preprocess's mask of every mover per frame, relative to the run directory."""


def part_mesh_path(part: str) -> str:
    return f"{GEOM}/{part}"


def part_material_path(part: str) -> str:
    return f"{WALKER_LOOKS}/{part}_material"


def layer_relpath(name: str) -> str:
    """Anchored sublayer path of layer `name` as written in the root layer."""
    return f"./layers/{name}.usda"
