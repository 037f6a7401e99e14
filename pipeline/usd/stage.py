"""Layers and stages: the metadata every layer carries, composition order, atomic saves.

Every layer (root and sublayers) authors the same `upAxis = "Y"`, `metersPerUnit = 1`,
`timeCodesPerSecond = framesPerSecond = fps`: a sublayer without its own timeCodesPerSecond is
silently rescaled by USD when composed. The root also authors `defaultPrim = "Shot"` and the
frame range 0 … N-1 (time code k is decoded frame k).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from pathlib import Path

from pxr import Kind, Sdf, Tf, Usd, UsdGeom

import pipeline.usd  # noqa: F401  (schema registration)
from pipeline import __version__
from pipeline.atomic import atomic_path
from pipeline.errors import BadInputError
from pipeline.usd import prims


def set_layer_metadata(layer: Sdf.Layer, fps: float) -> None:
    """Author the metadata every walkcap layer carries (DESIGN §4)."""
    layer.framesPerSecond = float(fps)
    layer.timeCodesPerSecond = float(fps)
    fields = {"upAxis": UsdGeom.Tokens.y, "metersPerUnit": 1.0}
    for key, value in fields.items():
        layer.pseudoRoot.SetInfo(key, value)
    data = dict(layer.customLayerData)
    data["walkcap:version"] = __version__
    layer.customLayerData = data


def set_root_metadata(layer: Sdf.Layer, fps: float, frame_count: int) -> None:
    """Metadata of a root layer: the per-layer fields plus defaultPrim and the frame range."""
    set_layer_metadata(layer, fps)
    layer.defaultPrim = prims.SHOT.lstrip("/")
    layer.startTimeCode = 0.0
    layer.endTimeCode = float(max(frame_count - 1, 0))


def create_layered_stage(
    directory: str | os.PathLike,
    root_name: str,
    sublayers: Iterable[str],
    fps: float,
    frame_count: int,
) -> tuple[Usd.Stage, dict[str, Sdf.Layer]]:
    """Create a root layer plus empty sublayers `layers/<name>.usda` (strongest first) on disk.

    Meant for a staging directory: the files exist once this returns, with metadata, and are
    written again by `save_layers`. Returns the composed stage and the layers by name.
    """
    directory = Path(directory)
    (directory / "layers").mkdir(parents=True, exist_ok=True)
    layers: dict[str, Sdf.Layer] = {}
    names = list(sublayers)
    for name in names:
        path = directory / "layers" / f"{name}.usda"
        layer = Sdf.Layer.CreateNew(str(path))
        set_layer_metadata(layer, fps)
        data = dict(layer.customLayerData)
        data["walkcap:layer"] = name
        layer.customLayerData = data
        layer.Save()
        layers[name] = layer
    root = Sdf.Layer.CreateNew(str(directory / root_name))
    set_root_metadata(root, fps, frame_count)
    root.subLayerPaths = [prims.layer_relpath(n) for n in names]
    root.Save()
    stage = Usd.Stage.Open(root)
    return stage, layers


def define_shot_root(stage: Usd.Stage) -> Usd.Prim:
    """`/Shot`: an Xform of kind assembly (the default prim)."""
    shot = UsdGeom.Xform.Define(stage, prims.SHOT).GetPrim()
    Usd.ModelAPI(shot).SetKind(Kind.Tokens.assembly)
    return shot


def save_layer(layer: Sdf.Layer, path: str | os.PathLike | None = None) -> None:
    """Write `layer` to `path` (default: its own file) atomically: temp file + rename.

    usd-core re-saves an existing file in place (not atomic), so we always export to a fresh
    temporary next to the destination and rename it over.
    """
    target = Path(path) if path is not None else Path(layer.realPath)
    with atomic_path(target) as tmp:
        if not layer.Export(str(tmp)):
            raise OSError(f"USD could not write {target}")


def usd_error_summary(exc: Exception) -> str:
    """The first quoted commentary of a Tf.ErrorException (the parser's own 'file:line:col:
    message'), without the C++ function names and source locations around it."""
    text = str(exc)
    quoted = re.findall(r" : '(.*?)'\s*(?:\n|$)", text, flags=re.S)
    message = quoted[0] if quoted else text
    message = re.sub(r"pxrInternal_v[0-9_]+__pxrReserved__::", "", message)
    return " ".join(message.split())[:300] or "unknown USD error"


def open_stage(path: str | os.PathLike) -> Usd.Stage:
    """Open a stage for reading; a missing or unparsable file is a BadInputError (exit 3)."""
    path = Path(path)
    if not path.is_file():
        raise BadInputError(f"{path}: no such USD file; give the path of a .usda/.usdc/.usdz stage")
    try:
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except Tf.ErrorException as exc:
        raise BadInputError(
            f"{path}: not a readable USD stage ({usd_error_summary(exc)}); fix or regenerate the file"
        ) from None
    if stage is None:
        raise BadInputError(f"{path}: not a readable USD stage; fix or regenerate the file")
    return stage


def fps_of(stage: Usd.Stage) -> float:
    return float(stage.GetTimeCodesPerSecond())


def frame_range(stage: Usd.Stage) -> tuple[int, int]:
    """(first, last) frame of the stage, inclusive."""
    return int(round(stage.GetStartTimeCode())), int(round(stage.GetEndTimeCode()))
