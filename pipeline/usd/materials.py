"""UsdPreviewSurface materials with one colour texture (the background and every body part).

Network: Material → UsdPreviewSurface.diffuseColor ← UsdUVTexture.rgb;
UsdUVTexture.st ← UsdPrimvarReader_float2(varname = "st"). `varname` is a string (usd-core 26
flags a token), the texture's `sourceColorSpace` is authored ("sRGB" for 8-bit PNG/JPEG colour,
"raw" for linear EXR), and the asset path is anchored relative to the authoring layer.
Roughness 1 and no specular: the captured texture already holds the shot's lighting.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdShade

SOURCE_COLOUR_SPACES = ("sRGB", "raw")


def author_texture_material(
    stage: Usd.Stage, path: str, texture_asset: str, colour_space: str = "sRGB"
) -> UsdShade.Material:
    """Define a textured preview material at `path` in the current edit target."""
    if colour_space not in SOURCE_COLOUR_SPACES:
        raise ValueError(f"colour space {colour_space!r}; valid: {', '.join(SOURCE_COLOUR_SPACES)}")
    if not (texture_asset.startswith("./") or texture_asset.startswith("../")):
        raise ValueError(f"texture path {texture_asset!r} must be anchored ('./' or '../')")
    try:
        return _author_texture_material(stage, path, texture_asset, colour_space)
    except Tf.ErrorException:
        # Over a stage whose layers already type these inputs otherwise (`string inputs:file`
        # in a damaged or hand-edited capture), USD refuses the value: that is bad input.
        from pipeline.errors import BadInputError

        raise BadInputError(
            f"{path}: the stage below already authors this material's inputs with other value types "
            "(inputs:file must be an asset); fix the stage"
        ) from None


def _author_texture_material(stage: Usd.Stage, path: str, texture_asset: str, colour_space: str) -> UsdShade.Material:
    mat = UsdShade.Material.Define(stage, path)
    surf = UsdShade.Shader.Define(stage, f"{path}/PreviewSurface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    surf.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    surf.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
    surf.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.0, 0.0, 0.0))
    tex = UsdShade.Shader.Define(stage, f"{path}/Texture")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(texture_asset))
    tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(colour_space)
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("clamp")
    tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("clamp")
    reader = UsdShade.Shader.Define(stage, f"{path}/STReader")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    rgb = tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(rgb)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    return mat


def bind_material(prim: Usd.Prim, material: UsdShade.Material) -> None:
    """Bind `material` to `prim` (applies MaterialBindingAPI)."""
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)


def texture_shader_of(prim: Usd.Prim) -> UsdShade.Shader | None:
    """The UsdUVTexture feeding the `diffuseColor` of the material bound to `prim`, or None."""
    mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if not mat:
        return None
    surf = mat.ComputeSurfaceSource()[0]
    if not surf:
        return None
    inp = surf.GetInput("diffuseColor")
    if not inp or not inp.HasConnectedSource():
        return None
    return UsdShade.Shader(inp.GetConnectedSources()[0][0].source.GetPrim())


def texture_scale_bias_of(prim: Usd.Prim, frames: range) -> tuple[np.ndarray, np.ndarray] | None:
    """((T, 3) scale, (T, 3) bias) of the colour texture bound to `prim` at `frames` (its
    UsdUVTexture's `inputs:scale` and `inputs:bias`, RGB), or None where neither is authored
    or both are the identity at every frame."""
    shader = texture_shader_of(prim)
    if shader is None:
        return None
    out = []
    for name, identity in (("scale", 1.0), ("bias", 0.0)):
        inp = shader.GetInput(name)
        value = np.full((len(frames), 3), identity)
        if inp and inp.GetAttr().HasAuthoredValue():
            attr = inp.GetAttr()
            for i, k in enumerate(frames):
                v = attr.Get(Usd.TimeCode(k))
                if v is not None:
                    value[i] = np.asarray(v, dtype=np.float64)[:3]
        out.append(value)
    scale, bias = out
    if np.all(scale == 1.0) and np.all(bias == 0.0):
        return None
    return scale, bias


def texture_of(prim: Usd.Prim) -> tuple[Sdf.AssetPath, str, Sdf.Layer | None] | None:
    """(file asset path, source colour space, layer that authored `file`) of the colour texture
    bound to `prim`, or None if there is none."""
    shader = texture_shader_of(prim)
    if shader is None:
        return None
    file_in = shader.GetInput("file")
    if not file_in:
        return None
    asset = file_in.Get()
    cs_in = shader.GetInput("sourceColorSpace")
    cs = cs_in.Get() if cs_in else "auto"
    attr = file_in.GetAttr()
    stack = attr.GetPropertyStack(Usd.TimeCode.Default())
    layer = stack[0].layer if stack else None
    return asset, str(cs or "auto"), layer
