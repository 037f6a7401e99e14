"""Shared pieces of the renders/ tests: tiny stages built from the authoring functions, flat
textures, centroid and mask measurements. (Collected by pytest; the few tests here check the
helpers themselves.)"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from pipeline.camera_model import CameraTrack
from pipeline.images import write_rgb8
from pipeline.usd import stage as usd_stage
from pipeline.usd.camera import author_camera
from pipeline.usd.materials import author_texture_material, bind_material
from pipeline.usd.shot_info import author_shot_info


@lru_cache(maxsize=1)
def fast_variants() -> tuple[str, ...]:
    """The variants these tests render with: scalar_rgb always, llvm_ad_rgb when it works here."""
    from renders.variants import probe_variant

    return ("scalar_rgb",) + (("llvm_ad_rgb",) if probe_variant("llvm_ad_rgb").works else ())


def new_stage(directory: Path, track: CameraTrack, fps: float = 30.0) -> tuple[Usd.Stage, Sdf.Layer]:
    """A root `walker.usda` over one sublayer `layers/shot.usda` (the edit target), with /Shot,
    the camera of `track` and the shot resolution authored."""
    stage, layers = usd_stage.create_layered_stage(directory, "walker.usda", ["shot"], fps, track.frame_count)
    stage.SetEditTarget(layers["shot"])
    usd_stage.define_shot_root(stage)
    author_camera(stage, track)
    author_shot_info(stage, track.width, track.height, fps, track.frame_count, "test")
    return stage, layers["shot"]


def save(stage: Usd.Stage, layer: Sdf.Layer) -> Path:
    layer.Save()
    stage.GetRootLayer().Save()
    return Path(stage.GetRootLayer().realPath)


def quad(stage: Usd.Stage, path: str, corners: np.ndarray, st: np.ndarray | None = None,
         orientation: str = "rightHanded", double_sided: bool = False) -> UsdGeom.Mesh:
    """A one-polygon mesh through `corners` (4, 3) in order (counter-clockwise from the front)."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, c)) for c in corners]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(orientation)
    mesh.CreateDoubleSidedAttr(bool(double_sided))
    if st is not None:
        pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
        pv.Set(Vt.Vec2fArray([Gf.Vec2f(*map(float, uv)) for uv in st]))
    return mesh


def facing_square(centre: np.ndarray, cam_to_world: np.ndarray, half: float) -> np.ndarray:
    """(4, 3) corners of a square parallel to the image plane, counter-clockwise seen from the camera."""
    r, u = cam_to_world[:3, 0], cam_to_world[:3, 1]
    c = np.asarray(centre, dtype=np.float64)
    return np.stack([c + half * (sx * r + sy * u) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def texture_material(stage: Usd.Stage, directory: Path, name: str, pixels: np.ndarray, prim: Usd.Prim,
                     colour_space: str = "sRGB") -> None:
    """Write `pixels` to `directory/textures/<name>.png` and bind it to `prim` (from layers/)."""
    tex_dir = directory / "textures"
    tex_dir.mkdir(parents=True, exist_ok=True)
    write_rgb8(tex_dir / f"{name}.png", np.asarray(pixels, dtype=np.uint8))
    UsdGeom.Scope.Define(stage, "/Shot/Looks")
    mat = author_texture_material(stage, f"/Shot/Looks/{name}", f"../textures/{name}.png", colour_space)
    bind_material(prim, mat)


def polygon_centroid(pts: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon (N, 2), any winding."""
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    return np.array([((x + xn) * cross).sum() / (6 * area), ((y + yn) * cross).sum() / (6 * area)])


def weighted_centroid(weights: np.ndarray) -> np.ndarray:
    """(x, y) centroid of a (H, W) weight image in pixel coordinates (pixel centres at +0.5)."""
    h, w = weights.shape
    total = weights.sum()
    ys, xs = np.mgrid[0:h, 0:w]
    return np.array([((xs + 0.5) * weights).sum() / total, ((ys + 0.5) * weights).sum() / total])


def mask_bbox(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(x0, y0, x1, y1) pixel edges of the True region (x1, y1 exclusive), or None if empty."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


def test_polygon_centroid_of_a_unit_square():
    sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    assert np.allclose(polygon_centroid(sq), [1.0, 1.0])
    assert np.allclose(polygon_centroid(sq[::-1]), [1.0, 1.0])


def test_weighted_centroid_uses_pixel_centres():
    w = np.zeros((4, 6))
    w[1, 2] = 1.0
    assert np.allclose(weighted_centroid(w), [2.5, 1.5])
    assert mask_bbox(w > 0) == (2, 1, 3, 2)
