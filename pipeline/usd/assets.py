"""Asset paths: anchored, relative, and confined to the run directory (DESIGN §4).

Every asset path walkcap writes is anchored (`./` or `../`) relative to the layer that authors
it and resolves inside the run directory (the directory of the root layer). Every asset path it
reads goes through `resolve_asset`, which rejects, with UnsafePathError (exit 3): absolute
paths, URLs and other schemes (`file://`), Windows drive and UNC forms, backslashes, NUL and
control characters, non-ASCII text (look-alike dots and slashes), unanchored search paths
(`textures/x.png`, resolved through the process's working directory), over-long paths, and
anything that leaves the run directory once `..` and symlinks are resolved.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from pathlib import Path

from pipeline.errors import UnsafePathError

MAX_ASSET_PATH_CHARS = 1024
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def check_asset_syntax(asset: str) -> None:
    """Raise UnsafePathError unless `asset` is a plain anchored relative path."""
    shown = repr(asset[:80] + ("…" if len(asset) > 80 else ""))
    if not asset:
        raise UnsafePathError("empty asset path")
    if len(asset) > MAX_ASSET_PATH_CHARS:
        raise UnsafePathError(f"asset path {shown} is longer than {MAX_ASSET_PATH_CHARS} characters")
    if any(ord(c) < 32 or ord(c) == 127 for c in asset):
        raise UnsafePathError(f"asset path {shown} contains a NUL or control character")
    if not asset.isascii():
        raise UnsafePathError(f"asset path {shown} contains non-ASCII characters; use plain ASCII file names")
    if "\\" in asset:
        raise UnsafePathError(f"asset path {shown} uses backslashes (a Windows or UNC path); use '/'")
    if _SCHEME.match(asset):
        raise UnsafePathError(f"asset path {shown} has a scheme or drive letter; use a path relative to the layer")
    if asset.startswith("/"):
        raise UnsafePathError(f"asset path {shown} is absolute; use a path relative to the layer ('./' or '../')")
    if not (asset.startswith("./") or asset.startswith("../")):
        raise UnsafePathError(f"asset path {shown} is not anchored; start it with './' or '../'")


def resolve_asset(asset: str, layer_dir: str | os.PathLike, run_dir: str | os.PathLike) -> Path:
    """The real file an anchored asset path names, checked to lie inside `run_dir`.

    Args:
        asset: the path as authored (no `@` delimiters).
        layer_dir: directory of the layer that authored it (relative paths anchor there).
        run_dir: the directory everything must stay in (the root layer's directory).
    """
    check_asset_syntax(asset)
    root = Path(run_dir).resolve()
    resolved = (Path(layer_dir) / asset).resolve()
    if resolved != root and root not in resolved.parents:
        raise UnsafePathError(f"asset path {asset!r} resolves to {resolved}, outside the run directory {root}")
    return resolved


def is_inside(path: str | os.PathLike, run_dir: str | os.PathLike) -> bool:
    root = Path(run_dir).resolve()
    p = Path(path).resolve()
    return p == root or root in p.parents


def asset_values(layer) -> list[tuple[object, str]]:
    """(property path, authored path) of every asset-valued attribute opinion in `layer`,
    defaults and time samples, read from the layer's specs (so each path is anchored at the
    layer that authored it)."""
    from pxr import Sdf

    found: list[tuple[Sdf.Path, str]] = []
    asset_types = (Sdf.ValueTypeNames.Asset, Sdf.ValueTypeNames.AssetArray)

    def values(v: object) -> Iterable[str]:
        if isinstance(v, Sdf.AssetPath):
            yield v.path
        elif v is not None and not isinstance(v, (str, bytes)):
            try:
                items = list(v)  # Sdf.AssetPathArray
            except TypeError:
                return
            for x in items:
                if isinstance(x, Sdf.AssetPath):
                    yield x.path

    def visit(path: Sdf.Path) -> None:
        if not path.IsPropertyPath():
            return
        spec = layer.GetAttributeAtPath(path)
        if not spec or spec.typeName not in asset_types:
            return
        if spec.HasDefaultValue():
            found.extend((path, a) for a in values(spec.default))
        for t in layer.ListTimeSamplesForPath(path):
            found.extend((path, a) for a in values(layer.QueryTimeSample(path, t)))

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    return found
