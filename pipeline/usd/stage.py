"""Layers and stages: the metadata every layer carries, composition order, atomic saves.

Every layer (root and sublayers) authors the same `upAxis = "Y"`, `metersPerUnit = 1`,
`timeCodesPerSecond = framesPerSecond = fps`: a sublayer without its own timeCodesPerSecond is
silently rescaled by USD when composed. The root also authors `defaultPrim = "Shot"` and the
frame range 0 … N-1 (time code k is decoded frame k).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
from collections.abc import Iterable, Iterator
from pathlib import Path

from pxr import Ar, Kind, Sdf, Tf, Usd, UsdGeom, UsdUtils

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


_PXR_NAMESPACE = re.compile(r"pxrInternal_v[0-9_]+__pxrReserved__(?:_)?::")
_PEGTL_NOISE = re.compile(r"parse error matching .*? at '")


def _clean(text: str) -> str:
    """One line of a USD message: C++ namespaces and parser grammar names dropped, 300 chars."""
    text = _PXR_NAMESPACE.sub("", text)
    text = _PEGTL_NOISE.sub("parse error at '", text)
    return " ".join(text.split())[:300] or "unknown USD error"


def usd_error_summary(exc: Exception) -> str:
    """The first quoted commentary of a Tf.ErrorException (the parser's own 'file:line:col:
    message'), without the C++ function names and source locations around it."""
    try:
        text = str(exc)
    except UnicodeDecodeError:  # a corrupt file's bytes quoted in the message
        return "unknown USD error (its message is not valid UTF-8)"
    quoted = re.findall(r" : '(.*?)'\s*(?:\n|$)", text, flags=re.S)
    return _clean(quoted[0] if quoted else text)


def diagnostic_text(diagnostic: object) -> str:
    """A Tf diagnostic's or Pcp error's message, safe to print (a corrupt layer's bytes quoted in
    it are not always valid UTF-8, and reading such a message raises UnicodeDecodeError)."""
    try:
        return str(getattr(diagnostic, "commentary", diagnostic))
    except UnicodeDecodeError:
        return f"{type(diagnostic).__name__} (its message is not valid UTF-8)"


_SUBLAYER_ERROR = re.compile(r"Could not load sublayer @(.*?)@")


def _scan_layer_graph(root: Path, confine: bool) -> tuple[list[Sdf.Layer], bool]:
    """Before USD composes anything: open the root and every layer it sublayers, references or
    pays for, one at a time with Sdf, and (with `confine`) refuse any arc that is not a plain
    anchored path inside the root layer's directory (UnsafePathError) or that names something
    other than a regular file (BadInputError: a FIFO blocks its reader forever, a device never
    ends). Arcs that name no file are left to the composition check. A crate or package file is
    not opened here (see pipeline.usd.sandbox): the scan notes it and goes on with the others.

    Returns the layers opened (keep them alive while the stage opens, so USD reuses them instead
    of reading every file twice) and whether a crate or package file was met.
    """
    from pipeline.errors import UnsafePathError
    from pipeline.usd.assets import resolve_asset
    from pipeline.usd.sandbox import is_crate_or_package

    run_dir = root.resolve().parent
    keep: list[Sdf.Layer] = []
    seen: set[Path] = set()
    todo = [root.resolve()]
    has_crate = False
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        if is_crate_or_package(path):
            has_crate = True  # its own arcs are checked once it has been read safely
            continue
        try:
            layer = Sdf.Layer.FindOrOpen(str(path))
        except Tf.ErrorException as exc:
            raise BadInputError(f"{path}: not a readable USD layer ({usd_error_summary(exc)}); "
                                "fix or regenerate the file") from None
        if layer is None:
            raise BadInputError(f"{path}: not a readable USD layer; fix or regenerate the file")
        keep.append(layer)
        for asset in layer.GetCompositionAssetDependencies():
            if not asset:
                continue  # an internal reference (same layer)
            where = f"{layer.identifier}: composition arc @{asset[:80]}@"
            if confine:
                try:
                    target = resolve_asset(asset, path.parent, run_dir)
                except UnsafePathError as exc:
                    raise UnsafePathError(f"{where}: {exc}; nothing was opened") from None
            else:
                target = Path(layer.ComputeAbsolutePath(asset))
            if not target.exists():
                continue
            if not target.is_file():
                raise BadInputError(f"{where} names {target}, which is not a regular file; refusing to read it")
            todo.append(target.resolve())
    return keep, has_crate


def _check_package_arcs(stage: Usd.Stage) -> None:
    """In a .usdz every composition arc must stay inside the package."""
    from pipeline.errors import UnsafePathError
    from pipeline.usd.assets import check_asset_syntax

    for layer in stage.GetUsedLayers():
        for asset in layer.GetCompositionAssetDependencies():
            if not asset:
                continue
            try:
                check_asset_syntax(asset)
            except UnsafePathError as exc:
                raise UnsafePathError(f"{layer.identifier}: composition arc @{asset[:80]}@: {exc}") from None
            if not Ar.IsPackageRelativePath(layer.ComputeAbsolutePath(asset)):
                raise UnsafePathError(f"{layer.identifier}: composition arc @{asset[:80]}@ leaves the package")


def _check_rates(stage: Usd.Stage, path: Path) -> None:
    """A timeCodesPerSecond or framesPerSecond that is not finite and positive on any layer of the
    stack: USD's time mapping divides by it (a 0 made usd-core loop forever on the first query)."""
    for layer in stage.GetLayerStack(includeSessionLayers=False):
        for name, has in (("timeCodesPerSecond", layer.HasTimeCodesPerSecond()),
                          ("framesPerSecond", layer.HasFramesPerSecond())):
            value = float(getattr(layer, name))
            if has and not (math.isfinite(value) and value > 0):
                raise BadInputError(f"{path}: layer {layer.identifier} has {name} = {value:g}; it must be a "
                                    "positive frame rate (fix the layer's metadata)")


def open_stage(
    path: str | os.PathLike,
    *,
    confine: bool = False,
    missing_sublayers_ok: bool = False,
    sandbox: bool = True,
) -> Usd.Stage:
    """Open a stage for reading; BadInputError (exit 3) unless every layer of it loads.

    USD itself only warns (on stderr) about a sublayer it cannot parse or find, or a sublayer
    cycle, and composes the rest: a render of such a stage would silently lack the walker. Here
    USD's diagnostics are captured while the stage opens (nothing is printed) and any
    composition error is a BadInputError naming the layer and the reason; so is a layer whose
    frame rate is not positive.

    Args:
        path: the root layer (.usda, .usdc, .usdz).
        confine: check the layer graph before USD opens any of it (`_scan_layer_graph`): every
            sublayer, reference and payload path anchored and inside the root layer's
            directory (or package), naming a regular file; otherwise UnsafePathError /
            BadInputError and nothing is read. For untrusted input (the `walkcap` commands).
        missing_sublayers_ok: leave sublayers that name no file to the caller (walkcap check
            reports them as findings) instead of raising.
        sandbox: when the layer graph holds a crate (.usdc) or package (.usdz) file, first open
            the stage and read every value of it in a limited child process
            (pipeline.usd.sandbox), so that a damaged crate file fails there, cleanly.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInputError(f"{path}: no such USD file; give the path of a .usda/.usdc/.usdz stage")
    delegate = UsdUtils.CoalescingDiagnosticDelegate()  # while it exists USD prints nothing
    try:
        keep, has_crate = _scan_layer_graph(path, confine)
        if has_crate and sandbox:
            from pipeline.usd.sandbox import check_in_child

            check_in_child(path, confine, missing_sublayers_ok)
        try:
            stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
        except Tf.ErrorException as exc:
            raise BadInputError(
                f"{path}: not a readable USD stage ({usd_error_summary(exc)}); fix or regenerate the file"
            ) from None
        if stage is None:
            raise BadInputError(f"{path}: not a readable USD stage; fix or regenerate the file")
        if confine and has_crate:
            if Ar.IsPackageRelativePath(stage.GetRootLayer().identifier) or path.suffix.lower() == ".usdz":
                _check_package_arcs(stage)
            else:  # the scan could not look into the crate files: check their arcs now
                _scan_layer_graph_opened(stage, path)
        for err in stage.GetCompositionErrors():
            text = diagnostic_text(err)
            m = _SUBLAYER_ERROR.search(text)
            if m and missing_sublayers_ok and not Path(m.group(1)).exists():
                continue
            if m and not Path(m.group(1)).exists():
                reason = f"sublayer @{m.group(1)}@ names no file"
            else:
                reason = _clean(text.split(" -- ", 1)[-1] if m else text)
            raise BadInputError(f"{path}: the stage does not compose ({reason}); fix or regenerate the file")
        _check_rates(stage, path)
        del keep
        return stage
    finally:
        del delegate


def _scan_layer_graph_opened(stage: Usd.Stage, root: Path) -> None:
    """Confinement of every composition arc of an opened stage's layers (after the sandbox read
    a crate layer that the pre-open scan could not look into)."""
    from pipeline.errors import UnsafePathError
    from pipeline.usd.assets import resolve_asset

    run_dir = root.resolve().parent
    for layer in stage.GetUsedLayers():
        if layer.anonymous or not layer.realPath:
            continue
        for asset in layer.GetCompositionAssetDependencies():
            if asset:
                try:
                    resolve_asset(asset, Path(layer.realPath).parent, run_dir)
                except UnsafePathError as exc:
                    raise UnsafePathError(f"{layer.identifier}: composition arc @{asset[:80]}@: {exc}") from None


@contextlib.contextmanager
def usd_diagnostics_captured() -> Iterator[object]:
    """While inside, usd-core prints nothing: its warnings (UsdSkel's about a malformed skeleton,
    say) go to a UsdUtils.CoalescingDiagnosticDelegate, yielded for the caller to inspect. A
    command that reports problems as exit codes and one line keeps USD's own lines off stderr."""
    delegate = UsdUtils.CoalescingDiagnosticDelegate()
    try:
        yield delegate
    finally:
        del delegate


@contextlib.contextmanager
def usd_read_errors(what: str | os.PathLike) -> Iterator[None]:
    """Turn a Tf.ErrorException raised while reading `what` into a BadInputError (exit 3).

    usd-core reads a .usdc's values lazily: a damaged array (a size that overruns the file, an
    undecodable compressed block) raises only when that value is first read, long after the
    stage opened cleanly.
    """
    try:
        yield
    except Tf.ErrorException as exc:
        raise BadInputError(
            f"{what}: USD could not read a value of the stage ({usd_error_summary(exc)}); the file is "
            "damaged, regenerate it"
        ) from None


def fps_of(stage: Usd.Stage) -> float:
    return float(stage.GetTimeCodesPerSecond())


def frame_range(stage: Usd.Stage) -> tuple[int, int]:
    """(first, last) frame of the stage, inclusive; BadInputError for a non-finite or absurd range."""
    start, end = float(stage.GetStartTimeCode()), float(stage.GetEndTimeCode())
    if not all(math.isfinite(t) and abs(t) < 1e12 for t in (start, end)):
        where = stage.GetRootLayer().realPath or stage.GetRootLayer().identifier
        raise BadInputError(f"{where}: frame range startTimeCode {start:g} .. endTimeCode {end:g} is not usable; "
                            "fix the stage's time codes")
    return int(round(start)), int(round(end))
