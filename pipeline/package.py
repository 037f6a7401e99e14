"""USDZ packaging of a stage for hand-off (DESIGN §4): flattened, textures inside, nothing else.

`package_stage(root, out)`:
1. opens the composed stage and checks that every asset it depends on resolves to a file
   inside the run directory (the root layer's directory): usd-core's packager would otherwise
   copy any readable file a hostile layer names (`../../secret.png`) into the package;
2. flattens the layer stack into one layer (DCC importers that do not follow sublayers still get
   everything) and rewrites each asset path, which flattening made absolute, to the file's path
   relative to the run directory;
3. writes that layer and copies of its textures into a scratch directory and lets
   `UsdUtils.CreateNewUsdzPackage` zip them (stored, 64-byte aligned, as the usdz spec asks);
4. validates the package and moves it into place atomically: a failure leaves nothing behind
   (usd-core itself leaves a partial package when a dependency is missing).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from pathlib import Path

from pipeline.atomic import atomic_path
from pipeline.errors import BadInputError, UnsafePathError, ValidationFailed
from pipeline.usd.assets import asset_values, is_inside, resolve_asset
from pipeline.usd.stage import open_stage, usd_read_errors


def _dependencies(root: Path, run_dir: Path) -> list[Path]:
    from pxr import Sdf, UsdUtils

    layers, assets, unresolved = UsdUtils.ComputeAllDependencies(Sdf.AssetPath(str(root)))
    if unresolved:
        raise BadInputError(f"{root}: unresolved dependencies {sorted(unresolved)[:3]}; fix the paths or the files")
    files = []
    for dep in [layer.realPath for layer in layers] + list(assets):
        path = Path(dep)
        if not is_inside(path, run_dir):
            raise UnsafePathError(f"{root}: depends on {path}, outside the run directory {run_dir}; refusing to package it")
        files.append(path.resolve())
    return files


def _check_assets(stage, run_dir: Path) -> None:
    """Every asset path every layer of the stage authors: anchored, inside the run directory
    (pipeline.usd.assets.resolve_asset) and, when it names a file, a regular one (a FIFO would
    block the copy into the package forever)."""
    for layer in stage.GetUsedLayers():
        if layer.anonymous or not layer.realPath:
            continue
        for prop, asset in asset_values(layer):
            if not asset:
                continue
            try:
                target = resolve_asset(asset, Path(layer.realPath).parent, run_dir)
            except UnsafePathError as exc:
                raise UnsafePathError(f"{prop} (in {layer.identifier}): {exc}; refusing to package it") from None
            if target.exists() and not target.is_file():
                raise BadInputError(f"{prop} (in {layer.identifier}): {asset!r} names {target}, which is not a "
                                    "regular file; refusing to package it")


def package_stage(root: str | os.PathLike, out: str | os.PathLike) -> list[str]:
    """Package the stage rooted at `root` as the .usdz `out`; returns the package's file list."""
    from pipeline.usd.stage import usd_diagnostics_captured

    with usd_diagnostics_captured():  # usd-core's own warnings stay off stderr: errors are one line
        return _package(Path(root), Path(out))


def _package(root: Path, out: Path) -> list[str]:
    from pxr import Sdf, UsdUtils

    from pipeline.validate import failing, validate_stage

    if out.suffix.lower() != ".usdz":
        raise BadInputError(f"-o {out}: the package must be a .usdz file")
    run_dir = root.resolve().parent
    stage = open_stage(root, confine=True)  # hostile sublayers/references refused before USD reads them
    _check_assets(stage, run_dir)
    _dependencies(root, run_dir)  # refuse before writing anything
    with usd_read_errors(root):  # a damaged .usdc value surfaces only when flattening reads it
        flat = stage.Flatten()
    copies: dict[Path, str] = {}

    def relative(asset: str) -> str:
        if not asset:
            return asset
        path = Path(asset)
        if not path.is_absolute():
            return asset
        if not is_inside(path, run_dir):
            raise UnsafePathError(f"{root}: asset {asset} is outside the run directory {run_dir}")
        rel = path.resolve().relative_to(run_dir).as_posix()
        copies[path.resolve()] = rel
        return f"./{rel}"

    UsdUtils.ModifyAssetPaths(flat, relative)
    with tempfile.TemporaryDirectory(prefix=".walkcap-tmp-package-") as scratch:
        scratch = Path(scratch)
        layer_path = scratch / f"{root.stem}.usdc"
        if not flat.Export(str(layer_path)):
            raise OSError(f"could not write the flattened layer for {root}")
        for src, rel in copies.items():
            dst = scratch / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
        with atomic_path(out) as tmp:
            if not UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(layer_path)), str(tmp)):
                raise BadInputError(f"{root}: usd-core could not package the stage")
            bad = failing(validate_stage(tmp))
            if bad:
                raise ValidationFailed(f"{bad[0].rule} at {bad[0].path}: {bad[0].message}", bad)
            with zipfile.ZipFile(tmp) as zf:
                names = zf.namelist()
    return names
