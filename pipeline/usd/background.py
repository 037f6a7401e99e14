"""`/Shot/Background`: a textured plane (a quad with `st` UVs) bound to a preview material."""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from pipeline.usd import prims
from pipeline.usd.materials import author_texture_material, bind_material

PLANE_UV = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
"""st of the plane's corners in point order: bottom-left, bottom-right, top-right, top-left of
the texture image (USD st: origin bottom-left, v up)."""


def author_background(
    stage: Usd.Stage, corners_world: np.ndarray, texture_asset: str, colour_space: str = "sRGB"
) -> UsdGeom.Mesh:
    """Define the background plane in the current edit target.

    Args:
        corners_world: (4, 3) metres: the world positions of the texture image's bottom-left,
            bottom-right, top-right and top-left corners (counter-clockwise seen from the front,
            so the plane's normal faces the camera).
        texture_asset: anchored path of the mosaic image, relative to the authoring layer.
    """
    corners = np.asarray(corners_world, dtype=np.float64)
    if corners.shape != (4, 3) or not np.isfinite(corners).all():
        raise ValueError(f"background corners must be finite (4, 3), got {corners.shape}")
    mesh = UsdGeom.Mesh.Define(stage, prims.BACKGROUND)
    mesh.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, c)) for c in corners]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateDoubleSidedAttr(False)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, corners.min(0))), Gf.Vec3f(*map(float, corners.max(0)))]))
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
    st.Set(Vt.Vec2fArray([Gf.Vec2f(*map(float, uv)) for uv in PLANE_UV]))
    UsdGeom.Scope.Define(stage, prims.LOOKS)
    mat = author_texture_material(stage, prims.BACKGROUND_MATERIAL, texture_asset, colour_space)
    bind_material(mesh.GetPrim(), mat)
    return mesh
