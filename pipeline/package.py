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
from pipeline.usd.assets import is_inside
from pipeline.usd.stage import open_stage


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


def package_stage(root: str | os.PathLike, out: str | os.PathLike) -> list[str]:
    """Package the stage rooted at `root` as the .usdz `out`; returns the package's file list."""
    from pxr import Sdf, UsdUtils

    from pipeline.validate import failing, validate_stage

    root = Path(root)
    out = Path(out)
    if out.suffix.lower() != ".usdz":
        raise BadInputError(f"-o {out}: the package must be a .usdz file")
    run_dir = root.resolve().parent
    stage = open_stage(root)
    _dependencies(root, run_dir)  # refuse before writing anything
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
