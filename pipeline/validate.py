"""Validation of a written stage against the walkcap USD contract (DESIGN §4).

`validate_stage` reads a stage (it never edits one) and returns every `Finding`, collected
rather than stopping at the first: first those of usd-core's own `UsdValidation` framework
(every registered validator; usd-core ≥ 26 has no ComplianceChecker), each named after its
validator (`usdValidation:StageMetadataChecker`, …), then walkcap's own rules, named
`walkcap:<Rule>`, for what the stock validators miss (notes/usd-and-ecosystem.md §1.8 lists
the misses measured on usd-core 26.11: missing `scales`, duplicate joint leaf names, untyped
intermediate prims, constant jointIndices, per-layer timeCodesPerSecond, assets outside the
root, animation arrays of the wrong length).

| rule                      | enforces (DESIGN §4)                                                   |
|---------------------------|------------------------------------------------------------------------|
| walkcap:LayerMetadata     | on every layer of the root's stack: upAxis "Y", metersPerUnit 1, the    |
|                           | root's timeCodesPerSecond = framesPerSecond; no sublayer time offsets   |
| walkcap:RootMetadata      | defaultPrim "Shot"; startTimeCode 0; endTimeCode N-1                    |
| walkcap:ShotPrims         | /Shot Xform of kind assembly; /Shot/Camera; /Shot/Background + material  |
| walkcap:SkelStructure     | SkelRoot / Skeleton / SkelAnimation / typed Geom Scope / typed ancestors |
| walkcap:JointNames        | the contract's 12 joints, parents first, unique leaves, `jointNames`     |
| walkcap:AnimationSamples  | translations, rotations and scales at every frame, right length, sane  |
| walkcap:RestBind          | rest and bind authored, the same pose, rotations only (det +1)          |
| walkcap:RigidBinding      | `vertex` jointIndices/jointWeights, one index per point, weight 1       |
| walkcap:GaitSchema        | WalkcapShotAPI on /Shot, WalkcapGaitAPI on /Shot/Walker, sane values    |
| walkcap:AssetPaths        | asset paths anchored, existing, inside the run directory (or package)  |
| walkcap:MeshTopology      | every Mesh has points and consistent faces; subdivision "none" (warning)|
| walkcap:PartMaterials     | each part mesh bound to a textured UsdPreviewSurface (warning if none)  |
| walkcap:Extents           | (warnings) every Mesh and the SkelRoot author `extent`                  |

Severity: an *error* is a broken contract (a DCC, UsdSkel or the Mitsuba bridge misreads the
stage, or a walkcap reader refuses it); a *warning* is something that works but is probably a
mistake or degrades the asset (no extent, an untextured part, an uncommon frame rate, lens
values that look like millimetres, gait values out of range). `raise_on_errors(strict=True)`
and `walkcap check --strict` fail on warnings too.

Which prims are required. A full shot, which is what `walkcap synth` and `walkcap capture`
deliver, has all of them: /Shot, /Shot/Camera, /Shot/Background (+ /Shot/Looks), /Shot/Walker
with Skel, Skel/Anim and the 12 meshes under Geom, WalkcapShotAPI and WalkcapGaitAPI. With
`partial=True` (a walker-only asset, or a capture checked after an early stage) a prim or API
schema that is absent is not reported, but everything that is present is checked in full, and
an authored relationship (`skel:animationSource`, a material binding) must lead to the right
kind of prim. /Shot is required either way.

USD's own diagnostics: warnings that usd-core emits while *opening* the stage (an unloadable
sublayer, say) become `usd:Diagnostic` warnings; those emitted while the rules probe the stage
restate what a rule already reports and are dropped. Nothing is printed.

A rule that raises (a hostile stage with values of unexpected types) yields an error finding
under its own name instead of hiding the other rules' findings.
"""

from __future__ import annotations

import math
import os
import posixpath
import zipfile
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pxr import (
    Ar,
    Kind,
    Sdf,
    Tf,
    Usd,
    UsdGeom,
    UsdShade,
    UsdSkel,
    UsdUtils,
    UsdValidation,
)

import pipeline.usd  # noqa: F401  (registers WalkcapShotAPI / WalkcapGaitAPI before any stage opens)
from pipeline.errors import UnsafePathError, ValidationFailed
from pipeline.usd import prims
from pipeline.usd.assets import asset_values, check_asset_syntax, resolve_asset
from pipeline.usd.materials import texture_of
from pipeline.usd.stage import diagnostic_text, open_stage, usd_error_summary
from schemas.body import JOINT_NAMES, JOINT_PATHS
from schemas.usd import GAIT_API, SHOT_API

Severity = Literal["error", "warning"]

MAX_FRAMES = 1_000_000
"""Frame ranges longer than this are refused as absurd (30 min at 30 fps is 54,000) rather than
walked frame by frame."""

MATRIX_TOL = 1e-5
"""Tolerance of the rest/bind checks (orthonormality, bind = concatenated rest), metres or unitless."""

QUAT_TOL = 1e-3
"""|‖q‖ - 1| allowed for a rotation sample (quatf is float32; authoring normalises in float64)."""

ASPECT_TOL = 0.005
"""Relative tolerance of hAperture / vAperture against the video's width / height (0.5 %)."""

COMMON_FPS = (8.0, 10.0, 12.0, 12.5, 15.0, 20.0, 24000 / 1001, 24.0, 25.0, 30000 / 1001, 30.0, 48.0, 50.0,
              60000 / 1001, 60.0, 72.0, 90.0, 100.0, 120.0, 144.0, 240.0)
"""Frame rates that real cameras and encoders produce; anything else earns a warning."""

TEXTURE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".exr")
"""What a usdz may carry and every DCC reads (usdUtilsValidators:FileExtensionValidator)."""


@dataclass(frozen=True)
class Finding:
    """One broken rule at one place.

    Attributes:
        rule: `walkcap:<Rule>` for walkcap's rules, the validator's name for a stock
            UsdValidation validator (`usdValidation:StageMetadataChecker`), `usd:Diagnostic`
            for a warning usd-core raised while opening the stage.
        severity: "error" (the contract is broken) or "warning" (suspicious; fails --strict).
        path: the prim or property path (`/Shot/Camera`, `/Shot/Looks/M/Texture.inputs:file`)
            or the layer identifier the finding is about.
        message: what is wrong, and where it matters.
    """

    rule: str
    severity: Severity
    path: str
    message: str

    def to_dict(self) -> dict[str, str]:
        return asdict(self)

    def __str__(self) -> str:
        return f"{self.severity.upper()} {self.rule}  {self.path}  {self.message}"


# --------------------------------------------------------------------------------------------
# context shared by the rules


class _Report:
    """Collects one rule's findings."""

    def __init__(self, rule: str, out: list[Finding]):
        self.rule = rule
        self._out = out

    def error(self, path: str | Sdf.Path, message: str) -> None:
        self._out.append(Finding(self.rule, "error", str(path), message))

    def warning(self, path: str | Sdf.Path, message: str) -> None:
        self._out.append(Finding(self.rule, "warning", str(path), message))


@dataclass
class _Context:
    """What every rule needs, computed once per validation."""

    stage: Usd.Stage
    run_dir: Path | None
    partial: bool
    package: Path | None = None
    frames: int | None = None
    joints: list[str] | None = None
    walker_meshes: list[Usd.Prim] = field(default_factory=list)

    @property
    def root(self) -> Sdf.Layer:
        return self.stage.GetRootLayer()

    @property
    def layer_stack(self) -> list[Sdf.Layer]:
        """The root layer and all its sublayers, recursively, strongest first (no session layer)."""
        return list(self.stage.GetLayerStack(includeSessionLayers=False))

    def prim(self, path: str) -> Usd.Prim | None:
        p = self.stage.GetPrimAtPath(path)
        return p if p and p.IsDefined() else None

    def require(self, r: _Report, path: str, schema: type, what: str, always: bool = False) -> Usd.Prim | None:
        """The defined prim at `path` if it is a `schema`; a finding otherwise (absent is fine
        when partial, unless `always`). Returns None when the rule can go no further with it."""
        p = self.stage.GetPrimAtPath(path)
        if not p or not p.IsDefined():
            if always or not self.partial:
                r.error(path, f"only `over` opinions exist here, no layer defines it; define it as a {what}" if p
                        else f"missing: the contract requires a {what} here")
            return None
        if not p.IsA(schema):
            r.error(path, f"is {_kind_text(p)}; the contract requires a {what}")
            return None
        return p

    def missing_frames(self, times: Sequence[float]) -> list[int]:
        """Frames 0..N-1 with no sample among `times` ([] when N is unknown)."""
        n = self.frames
        if not n:
            return []
        have = {int(t) for t in times if float(t).is_integer() and 0 <= t < n}
        if len(have) == n:
            return []
        return [k for k in range(n) if k not in have]

    def frames_text(self, frames: Sequence[int]) -> str:
        return _frames_text(frames, self.frames)


def _kind_text(p: Usd.Prim) -> str:
    return f"a {p.GetTypeName()}" if p.GetTypeName() else "an untyped prim"


def _frames_text(frames: Sequence[int], total: int | None) -> str:
    """'frames 3, 7–11 (6 of 12)': compact ranges, at most four shown."""
    runs: list[tuple[int, int]] = []
    for k in sorted(frames):
        if runs and k == runs[-1][1] + 1:
            runs[-1] = (runs[-1][0], k)
        else:
            runs.append((k, k))
    parts = [f"{a}" if a == b else f"{a}–{b}" for a, b in runs[:4]]
    more = ", …" if len(runs) > 4 else ""
    of = f" of {total}" if total else ""
    return f"frame{'s' if len(frames) != 1 else ''} {', '.join(parts)}{more} ({len(frames)}{of})"


def _layer_label(layer: Sdf.Layer) -> str:
    return layer.identifier


def _authored(attr: Usd.Attribute | None) -> bool:
    return bool(attr) and attr.HasAuthoredValue()


def _frame_count_of(stage: Usd.Stage) -> int | None:
    """N: WalkcapShotAPI's frameCount when authored, else endTimeCode - startTimeCode + 1."""
    shot = stage.GetPrimAtPath(prims.SHOT)
    if shot:
        attr = shot.GetAttribute("walkcap:shot:frameCount")
        if _authored(attr):
            n = attr.Get()
            if isinstance(n, int) and 0 < n <= MAX_FRAMES:
                return n
            return None
    root = stage.GetRootLayer()
    if root.HasEndTimeCode():
        start = root.startTimeCode if root.HasStartTimeCode() else 0.0
        n = root.endTimeCode - start + 1
        if math.isfinite(n) and 0 < n <= MAX_FRAMES:
            return int(round(n))
    return None


# --------------------------------------------------------------------------------------------
# rules


Rule = Callable[[_Context, _Report], None]
RULES: list[tuple[str, Rule]] = []
"""(name, function) of walkcap's rules, in the order they run and report."""


def _rule(name: str) -> Callable[[Rule], Rule]:
    def register(fn: Rule) -> Rule:
        RULES.append((f"walkcap:{name}", fn))
        return fn

    return register


def _same_rate(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1.0)


@_rule("LayerMetadata")
def check_layer_metadata(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "Stage metadata on every layer: upAxis = "Y", metersPerUnit = 1,
    timeCodesPerSecond = framesPerSecond = video fps".

    USD rescales a sublayer's time samples by the ratio of its timeCodesPerSecond to the root's
    and falls back to 24 (or the layer's framesPerSecond) when a layer authors none: a 30-fps
    sample at t = 30 then lands at t = 37.5 (notes §0.1, §1.1). A sublayer offset or scale
    shifts samples the same way, so time code k would no longer be decoded frame k.
    metersPerUnit is not converted across sublayers either. Uncommon frame rates are a warning.
    """
    layers = ctx.layer_stack
    root = layers[0]
    ref = float(root.timeCodesPerSecond) if root.HasTimeCodesPerSecond() else None
    for layer in layers:
        where = _layer_label(layer)
        info = layer.pseudoRoot
        up = info.GetInfo("upAxis") if info.HasInfo("upAxis") else None
        if up != "Y":
            r.error(where, f"upAxis is {up!r}; every layer authors upAxis = \"Y\"" if up else
                    "no upAxis; every layer authors upAxis = \"Y\"")
        mpu = info.GetInfo("metersPerUnit") if info.HasInfo("metersPerUnit") else None
        if mpu is None:
            r.error(where, "no metersPerUnit (USD assumes 0.01, centimetres); every layer authors metersPerUnit = 1")
        elif not _same_rate(float(mpu), 1.0):
            r.error(where, f"metersPerUnit is {mpu}; every layer authors 1 (USD does not convert units across layers)")
        if not layer.HasTimeCodesPerSecond():
            if layer is root:
                r.error(where, f"no timeCodesPerSecond (USD assumes {layer.timeCodesPerSecond:g}); "
                               "author the video fps")
            else:
                rescale = f"; composed into the root's {ref:g}, its samples are rescaled" if ref and not _same_rate(
                    ref, layer.timeCodesPerSecond) else ""
                r.error(where, f"no timeCodesPerSecond: USD composes it as {layer.timeCodesPerSecond:g}{rescale}; "
                               "author the root's value on every layer")
        elif layer is not root and ref is not None and not _same_rate(layer.timeCodesPerSecond, ref):
            r.error(where, f"timeCodesPerSecond {layer.timeCodesPerSecond:g} differs from the root's {ref:g}: USD "
                           f"silently rescales this layer's samples by {ref / layer.timeCodesPerSecond:g}")
        tcps = float(layer.timeCodesPerSecond)
        if not layer.HasFramesPerSecond():
            r.error(where, f"no framesPerSecond; author it equal to timeCodesPerSecond ({tcps:g})")
        elif not _same_rate(layer.framesPerSecond, tcps):
            r.error(where, f"framesPerSecond {layer.framesPerSecond:g} differs from timeCodesPerSecond {tcps:g}; "
                           "both are the video fps")
        for path, offset in zip(layer.subLayerPaths, layer.subLayerOffsets):
            if not offset.IsIdentity():
                r.error(where, f"sublayer {path} has offset {offset.offset:g} / scale {offset.scale:g}: time code k "
                               "would no longer be decoded frame k; compose sublayers without offsets")
    if ref is not None:
        if not (math.isfinite(ref) and ref > 0):
            r.error(_layer_label(root), f"timeCodesPerSecond {ref:g} is not a positive frame rate")
        elif not any(abs(ref - c) <= 1e-4 * c for c in COMMON_FPS):
            r.warning(_layer_label(root), f"timeCodesPerSecond {ref:g} is not a common video frame rate "
                                          "(24000/1001, 24, 25, 30000/1001, 30, 50, 60, …)")


@_rule("RootMetadata")
def check_root_metadata(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "root: defaultPrim = "Shot", startTimeCode = 0, endTimeCode = N-1. Time code k
    is decoded frame k (0-based)", with N the frameCount of WalkcapShotAPI when authored.

    A reference without a prim path targets the defaultPrim, and Blender's importer sets its
    frame range from start/end (notes §1.1).
    """
    root = ctx.root
    where = _layer_label(root)
    want = prims.SHOT.lstrip("/")
    if not root.HasDefaultPrim():
        r.error(where, f"no defaultPrim; the root layer authors defaultPrim = \"{want}\"")
    elif root.defaultPrim != want:
        r.error(where, f"defaultPrim is {root.defaultPrim!r}; the contract's is \"{want}\"")
    elif not ctx.prim(prims.SHOT):
        r.error(where, f"defaultPrim \"{want}\" names no defined prim")
    if not root.HasStartTimeCode():
        r.error(where, "no startTimeCode; author 0 (time code k is decoded frame k)")
    elif root.startTimeCode != 0:
        r.error(where, f"startTimeCode is {root.startTimeCode:g}; it must be 0 (time code k is decoded frame k)")
    if not root.HasEndTimeCode():
        r.error(where, "no endTimeCode; author N-1 for an N-frame video")
        return
    end = float(root.endTimeCode)
    if not (math.isfinite(end) and end >= 0 and end.is_integer()):
        r.error(where, f"endTimeCode {end:g} is not a frame index N-1 ≥ 0")
        return
    if end + 1 > MAX_FRAMES:
        r.error(where, f"endTimeCode {end:g} claims more than {MAX_FRAMES} frames; refused as absurd")
        return
    shot = ctx.stage.GetPrimAtPath(prims.SHOT)
    fc_attr = shot.GetAttribute("walkcap:shot:frameCount") if shot else None
    if _authored(fc_attr):
        n = fc_attr.Get()
        if isinstance(n, int) and n >= 1 and end != n - 1:
            r.error(where, f"endTimeCode is {end:g} but walkcap:shot:frameCount is {n}; endTimeCode must be {n - 1}")


@_rule("ShotPrims")
def check_shot_prims(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "Prims": `/Shot` (Xform, kind assembly); `/Shot/Camera` (Camera, time-sampled
    transform and `focalLength`; apertures in tenths of a scene unit, aspect = video aspect,
    clipping range authored); `/Shot/Background` (Mesh, a plane, `st` UVs, bound to a
    UsdPreviewSurface material under `/Shot/Looks`).

    Camera and Background are required for a full shot (not with `partial`). Whether the
    texture file exists is AssetPaths' job; here the material must carry one.
    """
    shot = ctx.require(r, prims.SHOT, UsdGeom.Xform, "Xform (kind assembly)", always=True)
    if shot is not None:
        kind = Usd.ModelAPI(shot).GetKind()
        if kind != Kind.Tokens.assembly:
            r.error(prims.SHOT, f"kind is {kind!r}; /Shot is of kind \"assembly\"" if kind else
                    "no kind; /Shot is of kind \"assembly\"")
    cam = ctx.require(r, prims.CAMERA, UsdGeom.Camera, "Camera")
    if cam is not None:
        _check_camera(ctx, r, UsdGeom.Camera(cam))
    bg = ctx.require(r, prims.BACKGROUND, UsdGeom.Mesh, "Mesh (the background plane)")
    if bg is not None:
        _check_background(ctx, r, UsdGeom.Mesh(bg))


def _check_sampled_values(ctx: _Context, r: _Report, attr: Usd.Attribute, what: str) -> list[np.ndarray] | None:
    """Every-frame coverage of a time-sampled attribute; returns its sample values (or None)."""
    where = attr.GetPath()
    times = attr.GetTimeSamples()
    if not times:
        r.error(where, f"{what} is not time-sampled; author a sample at every frame 0..N-1")
        return None
    missing = ctx.missing_frames(times)
    if missing:
        r.error(where, f"{what} has no sample at {ctx.frames_text(missing)}; author one at every frame")
    values = []
    for t in times:
        v = attr.Get(t)
        values.append(np.asarray(v, dtype=np.float64) if v is not None else np.array(np.nan))
    return values


def _check_camera(ctx: _Context, r: _Report, cam: UsdGeom.Camera) -> None:
    path = cam.GetPath()
    ops = UsdGeom.Xformable(cam).GetOrderedXformOps()
    sampled = [op for op in ops if op.GetNumTimeSamples() > 0]
    if not ops:
        r.error(path, "no transform (xformOps): author the camera's pose as a time-sampled transform")
    elif not sampled:
        r.error(path, "the transform is not time-sampled; author the camera's pose at every frame")
    for op in sampled:
        values = _check_sampled_values(ctx, r, op.GetAttr(), op.GetOpName())
        if values and not all(np.isfinite(v).all() for v in values):
            r.error(op.GetAttr().GetPath(), "the transform has non-finite (NaN/inf) samples")

    focal = cam.GetFocalLengthAttr()
    values = _check_sampled_values(ctx, r, focal, "focalLength") if _authored(focal) else None
    if not _authored(focal):
        r.error(focal.GetPath(), "focalLength is not authored; author it (zoom) at every frame")
    elif values is not None and not all(np.isfinite(v).all() and (v > 0).all() for v in values):
        r.error(focal.GetPath(), "focalLength has samples that are not positive and finite")

    apertures = {}
    for name, attr in (("horizontalAperture", cam.GetHorizontalApertureAttr()),
                       ("verticalAperture", cam.GetVerticalApertureAttr())):
        if not _authored(attr):
            r.error(attr.GetPath(), f"{name} is not authored (the fallback is a 35 mm film gate in the wrong unit)")
            continue
        if attr.GetNumTimeSamples() > 0:
            r.warning(attr.GetPath(), f"{name} is time-sampled; apertures are constant (zoom is focalLength)")
        v = attr.Get(Usd.TimeCode.EarliestTime())
        if v is None or not (math.isfinite(v) and v > 0):
            r.error(attr.GetPath(), f"{name} is {v}; it must be positive")
            continue
        apertures[name] = float(v)
    h = apertures.get("horizontalAperture")
    if h is not None and not 0.001 <= h <= 1.0:
        r.warning(path, f"horizontalAperture {h:g} is outside 0.001..1: apertures are in tenths of a scene unit, so "
                        "with metersPerUnit = 1 a 36 mm filmback is 0.36 (notes §1.2)")
    res = _resolution(ctx)
    if len(apertures) == 2 and res is not None:
        aspect = apertures["horizontalAperture"] / apertures["verticalAperture"]
        video = res[0] / res[1]
        if abs(aspect / video - 1.0) > ASPECT_TOL:
            r.error(path, f"aperture aspect {aspect:.5g} (h/v) differs from the video's {res[0]}x{res[1]} "
                          f"= {video:.5g} by more than {ASPECT_TOL:.1%}")
    clip = cam.GetClippingRangeAttr()
    if not _authored(clip):
        r.error(clip.GetPath(), "clippingRange is not authored (importers clamp their own defaults)")
    else:
        c = clip.Get(Usd.TimeCode.EarliestTime())
        if c is None or not (0 < c[0] < c[1] and math.isfinite(c[1])):
            r.error(clip.GetPath(), f"clippingRange {tuple(c) if c is not None else None} is not 0 < near < far")
    proj = cam.GetProjectionAttr().Get()
    if proj not in (None, UsdGeom.Tokens.perspective):
        r.warning(path, f"projection is {proj!r}; walkcap cameras are perspective (the Mitsuba bridge assumes it)")


def _resolution(ctx: _Context) -> tuple[int, int] | None:
    shot = ctx.stage.GetPrimAtPath(prims.SHOT)
    attr = shot.GetAttribute("walkcap:shot:resolution") if shot else None
    if not _authored(attr):
        return None
    v = attr.Get()
    return (int(v[0]), int(v[1])) if v is not None and v[0] > 0 and v[1] > 0 else None


def _check_st(r: _Report, mesh: UsdGeom.Mesh) -> None:
    pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    if not pv or not pv.HasAuthoredValue():
        r.error(mesh.GetPath(), "no `primvars:st` UVs; the texture cannot be mapped")
        return
    interp = pv.GetInterpolation()
    uv = pv.ComputeFlattened()
    n_uv = len(uv) if uv is not None else 0
    points = mesh.GetPointsAttr().Get() or []
    fvi = mesh.GetFaceVertexIndicesAttr().Get() or []
    want = {UsdGeom.Tokens.vertex: len(points), UsdGeom.Tokens.varying: len(points),
            UsdGeom.Tokens.faceVarying: len(fvi)}.get(interp)
    if want is None:
        r.error(pv.GetAttr().GetPath(), f"st interpolation is {interp!r}; use vertex or faceVarying")
    elif n_uv != want:
        r.error(pv.GetAttr().GetPath(), f"st has {n_uv} values for {want} {interp} elements")


def _check_material(r: _Report, prim: Usd.Prim, under: str, missing: Severity, mesh_st: bool = False) -> None:
    """The prim's bound material: a UsdPreviewSurface under `under` whose diffuseColor comes from
    a UsdUVTexture that reads primvar `st`. A missing binding or texture is reported with
    severity `missing`; with `mesh_st`, a textured mesh must carry valid `st` UVs."""
    report = r.error if missing == "error" else r.warning
    mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    if not mat:
        report(prim.GetPath(), f"no bound material; bind a textured UsdPreviewSurface material under {under}")
        return
    if not mat.GetPath().HasPrefix(Sdf.Path(under)):
        r.error(prim.GetPath(), f"bound material {mat.GetPath()} is not under {under}")
    surf = mat.ComputeSurfaceSource()[0]
    if not surf:
        r.error(mat.GetPath(), "material has no surface shader")
        return
    if surf.GetShaderId() != "UsdPreviewSurface":
        r.error(surf.GetPath(), f"surface shader is {surf.GetShaderId()!r}; the contract uses UsdPreviewSurface")
    tex = texture_of(prim)
    if tex is None or not tex[0].path:
        report(mat.GetPath(), "no colour texture: diffuseColor is not connected to a UsdUVTexture with a `file`")
        return
    if tex[1] not in ("sRGB", "raw"):
        r.warning(mat.GetPath(), f"texture sourceColorSpace is {tex[1]!r}; author \"sRGB\" (8-bit colour) or "
                                 "\"raw\" (linear EXR) so readers do not guess")
    shader = _connected_shader(surf.GetInput("diffuseColor"))
    if shader is None:
        return
    if shader.GetShaderId() != "UsdUVTexture":
        r.error(shader.GetPath(), f"diffuseColor comes from shader id {shader.GetShaderId()!r}; use a UsdUVTexture")
    reader = _connected_shader(shader.GetInput("st"))
    varname = reader.GetInput("varname") if reader is not None else None
    if reader is None or reader.GetShaderId() != "UsdPrimvarReader_float2" or not varname or varname.Get() != "st":
        r.error(shader.GetPath(), "the texture's `st` input is not connected to a UsdPrimvarReader_float2 reading "
                                  "varname \"st\": readers map the texture with no (or the wrong) UVs")
    if mesh_st:
        _check_st(r, UsdGeom.Mesh(prim))


def _connected_shader(inp: UsdShade.Input | None) -> UsdShade.Shader | None:
    """The shader an input is connected to, or None."""
    if not inp or not inp.HasConnectedSource():
        return None
    sources = inp.GetConnectedSources()[0]
    if not sources:
        return None
    shader = UsdShade.Shader(sources[0].source.GetPrim())
    return shader if shader else None


def _check_background(ctx: _Context, r: _Report, mesh: UsdGeom.Mesh) -> None:
    points = mesh.GetPointsAttr().Get()
    if not points or len(points) < 3:
        r.error(mesh.GetPath(), "the background plane has no points")
    _check_st(r, mesh)
    _check_material(r, mesh.GetPrim(), prims.LOOKS, "error")


@_rule("SkelStructure")
def check_skel_structure(ctx: _Context, r: _Report) -> None:
    """DESIGN §4: `/Shot/Walker` (SkelRoot) with `/Shot/Walker/Skel` (Skeleton) and
    `/Shot/Walker/Skel/Anim` (SkelAnimation, bound by `skel:animationSource`), part meshes under
    a typed `Scope` `/Shot/Walker/Geom`; "every prim between the SkelRoot and a mesh is typed
    (`Scope`/`Xform`); an untyped parent makes UsdSkel find no skinned meshes, silently".

    SkelBindingAPI on the Skeleton: Maya-USD after 23.08 imports no animation without it (notes
    §1.3.8). The structure is cross-checked with UsdSkel.Cache.ComputeSkelBindings, which must
    find every part mesh (notes §0.5: no stock validator flags the untyped case). More than one
    SkelAnimation under the walker is a warning: Blender imports only the bound one.
    """
    walker = ctx.require(r, prims.WALKER, UsdSkel.Root, "SkelRoot")
    skel = ctx.require(r, prims.SKELETON, UsdSkel.Skeleton, "Skeleton")
    if walker is not None:
        kind = Usd.ModelAPI(walker).GetKind()
        if kind != Kind.Tokens.component:
            r.warning(prims.WALKER, f"kind is {kind!r}; the walker is a \"component\" under the assembly /Shot")
    if skel is not None:
        if not skel.HasAPI(UsdSkel.BindingAPI):
            r.error(prims.SKELETON, "the Skeleton lacks SkelBindingAPI (Maya-USD then imports no animation)")
        rel = skel.GetRelationship("skel:animationSource")
        targets = list(rel.GetTargets()) if rel else []
        anim_prim = ctx.stage.GetPrimAtPath(prims.ANIMATION)
        if not targets:
            if not ctx.partial or (anim_prim and anim_prim.IsDefined()):
                r.error(prims.SKELETON, f"no skel:animationSource; bind {prims.ANIMATION} (the skeleton never moves)")
        elif targets != [Sdf.Path(prims.ANIMATION)]:
            r.error(prims.SKELETON, f"skel:animationSource targets {[str(t) for t in targets]}; it must target "
                                    f"exactly {prims.ANIMATION}")
        if targets or not ctx.partial:
            ctx.require(r, prims.ANIMATION, UsdSkel.Animation, "SkelAnimation")
    geom = ctx.require(r, prims.GEOM, UsdGeom.Scope, "Scope")
    if walker is None:
        return

    # every Mesh under the SkelRoot, defined or not (an `over`-only ancestor hides it from
    # UsdSkel as surely as an untyped one); report each offending ancestor once
    bad_ancestors: set[Sdf.Path] = set()
    if geom is None and ctx.stage.GetPrimAtPath(prims.GEOM):
        bad_ancestors.add(Sdf.Path(prims.GEOM))  # already reported as not a Scope
    anims = []
    for p in Usd.PrimRange(walker, Usd.PrimAllPrimsPredicate):
        if p == walker:
            continue
        if p.IsA(UsdSkel.Root):
            r.error(p.GetPath(), "a SkelRoot nested inside /Shot/Walker; use one SkelRoot per walker")
        if p.IsA(UsdSkel.Animation) and p.IsDefined():
            anims.append(p)
        if not p.IsA(UsdGeom.Mesh):
            continue
        if p.IsDefined() and p.IsActive():
            ctx.walker_meshes.append(p)
        q = p.GetParent()
        while q and q != walker:
            if q.GetPath() not in bad_ancestors:
                if not q.GetTypeName():
                    bad_ancestors.add(q.GetPath())
                    r.error(q.GetPath(), "an untyped prim between the SkelRoot and a mesh: UsdSkel finds no skinned "
                                         "meshes below it (silently static in usdview/Hydra); make it a Scope or Xform")
                elif not q.IsDefined():
                    bad_ancestors.add(q.GetPath())
                    r.error(q.GetPath(), "only `over` opinions, never defined: the meshes below it do not exist")
            q = q.GetParent()
    if len(anims) > 1:
        others = [str(a.GetPath()) for a in anims if a.GetPath() != Sdf.Path(prims.ANIMATION)]
        r.warning(prims.WALKER, f"more than one SkelAnimation under the walker ({', '.join(others)}): Blender imports "
                                "only the bound one")

    expected = [prims.part_mesh_path(n) for n in JOINT_NAMES]
    present = []
    for path in expected:
        p = ctx.stage.GetPrimAtPath(path)
        if not p or not p.IsDefined() or not p.IsA(UsdGeom.Mesh):
            if geom is not None or not ctx.partial:
                if not p:
                    what = "missing"
                elif not p.IsDefined():
                    what = "is only an `over`, never defined"
                else:
                    what = f"is {_kind_text(p)}, not a Mesh"
                r.error(path, f"part mesh {what}: the walker has one rigid Mesh per part under {prims.GEOM}")
        else:
            present.append(path)
    if skel is None or not present:
        return
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(walker)
    cache.Populate(root, Usd.PrimDefaultPredicate)
    found: set[str] = set()
    for binding in cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate):
        if binding.GetSkeleton().GetPrim().GetPath() == Sdf.Path(prims.SKELETON):
            found.update(str(t.GetPrim().GetPath()) for t in binding.GetSkinningTargets())
    lost = [p for p in present if p not in found]
    if lost:
        names = ", ".join(Sdf.Path(p).name for p in lost[:6]) + (", …" if len(lost) > 6 else "")
        r.error(prims.WALKER, f"UsdSkel.Cache finds {len(present) - len(lost)} of {len(present)} part meshes skinned "
                              f"by {prims.SKELETON}; not: {names} (check typed ancestors and the mesh bindings)")


def _parent_path(joint: str) -> str | None:
    return joint.rsplit("/", 1)[0] if "/" in joint else None


@_rule("JointNames")
def check_joint_names(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "Joints (parents before children), names unique, `jointNames` authored" and the
    contract's twelve joint paths (schemas.body.JOINT_PATHS) in its order.

    usd-core only warns about a mis-ordered parent at run time; Blender names bones and vertex
    groups by the leaf name, so with duplicate leaves one part silently follows another's bone
    (notes §0.4). walkcap readers (`read_motion`) index joints by the contract's order, so a
    different order is an error too, even one with parents first.
    """
    skel = ctx.prim(prims.SKELETON)
    if skel is None or not skel.IsA(UsdSkel.Skeleton):
        return
    s = UsdSkel.Skeleton(skel)
    attr = s.GetJointsAttr()
    if not _authored(attr):
        r.error(attr.GetPath(), "joints are not authored")
        return
    joints = [str(j) for j in attr.Get() or []]
    ctx.joints = joints
    where = attr.GetPath()
    bad_syntax = [j for j in joints if not j or j.startswith("/") or not Sdf.Path.IsValidPathString(j)]
    if bad_syntax:
        r.error(where, f"joint paths that are not relative prim paths: {bad_syntax[:4]}")
    dup_paths = sorted(j for j, c in Counter(joints).items() if c > 1)
    if dup_paths:
        r.error(where, f"joint paths listed more than once: {dup_paths}")
    missing = [j for j in JOINT_PATHS if j not in joints]
    extra = [j for j in joints if j not in JOINT_PATHS]
    if missing or extra:
        r.error(where, "joints are not the contract's 12" + (f"; missing {missing}" if missing else "")
                + (f"; unexpected {extra}" if extra else ""))
    index = {}
    misordered = False
    for i, j in enumerate(joints):
        index.setdefault(j, i)
        parent = _parent_path(j)
        if parent is None:
            continue
        if parent not in joints:
            r.error(where, f"joint {i} {j!r}: its parent {parent!r} is not a joint")
        elif joints.index(parent) > i:
            misordered = True
            r.error(where, f"joint {i} {j!r} comes before its parent {parent!r} (joint {joints.index(parent)}): "
                           "parents must come before children")
    if not (missing or extra or dup_paths or misordered) and tuple(joints) != JOINT_PATHS:
        r.error(where, "joints are in another order than the contract's (walkcap readers index joints by it): "
                       f"{', '.join(JOINT_NAMES)}")
    leaves = [j.rsplit("/", 1)[-1] for j in joints]
    dup_leaves = sorted(n for n, c in Counter(leaves).items() if c > 1)
    if dup_leaves:
        r.error(where, f"joint leaf names are not unique ({', '.join(dup_leaves)}): Blender names bones by leaf, so "
                       "one part would follow another's bone")
    names_attr = s.GetJointNamesAttr()
    if not _authored(names_attr):
        r.error(names_attr.GetPath(), "jointNames is not authored; author the joints' leaf names")
    else:
        names = [str(n) for n in names_attr.Get() or []]
        if names != leaves:
            diff = next((i for i, (a, b) in enumerate(zip(names, leaves)) if a != b), min(len(names), len(leaves)))
            r.error(names_attr.GetPath(), f"jointNames ({len(names)}) do not equal the joints' leaf names "
                                          f"({len(leaves)}); first difference at index {diff}")


def _anim(ctx: _Context) -> UsdSkel.Animation | None:
    """The SkelAnimation the Skeleton is bound to (or the contract's path)."""
    skel = ctx.prim(prims.SKELETON)
    if skel is not None:
        rel = skel.GetRelationship("skel:animationSource")
        targets = list(rel.GetTargets()) if rel else []
        if targets:
            p = ctx.stage.GetPrimAtPath(targets[0])
            return UsdSkel.Animation(p) if p and p.IsDefined() and p.IsA(UsdSkel.Animation) else None
    p = ctx.prim(prims.ANIMATION)
    return UsdSkel.Animation(p) if p is not None and p.IsA(UsdSkel.Animation) else None


@_rule("AnimationSamples")
def check_animation_samples(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "SkelAnimation: `translations`, `rotations` and `scales` authored at every frame
    (a missing `scales` silently freezes the skeleton in usdview and Blender)".

    Also: each sample has one value per joint (usdchecker does not check, OpenUSD #2829), the
    animation's `joints` equal the skeleton's (RealityKit ignores a mismatch), every value is
    finite, rotations are unit quaternions, scales positive (a warning when not 1: the parts
    are rigid). Samples are read once per time code, in bulk.
    """
    anim = _anim(ctx)
    if anim is None:
        return
    ja = anim.GetJointsAttr()
    anim_joints = [str(j) for j in ja.Get() or []] if _authored(ja) else None
    if anim_joints is None:
        r.error(ja.GetPath(), "the SkelAnimation's joints are not authored")
    elif ctx.joints is not None and anim_joints != ctx.joints:
        r.error(ja.GetPath(), "the SkelAnimation's joints differ from the Skeleton's (some readers then ignore the "
                              "animation); author the same array")
    n_joints = len(anim_joints if anim_joints is not None else ctx.joints or JOINT_PATHS)
    for name, attr in (("translations", anim.GetTranslationsAttr()), ("rotations", anim.GetRotationsAttr()),
                       ("scales", anim.GetScalesAttr())):
        where = attr.GetPath()
        if not _authored(attr):
            extra = ": UsdSkel then computes no animation at all and usdview/Blender show the rest pose" \
                if name == "scales" else ""
            r.error(where, f"{name} is not authored{extra}; author it at every frame")
            continue
        times = attr.GetTimeSamples()
        if not times:
            r.error(where, f"{name} has no time samples (a default only); author a sample at every frame")
            continue
        missing = ctx.missing_frames(times)
        if missing:
            r.error(where, f"{name} has no sample at {ctx.frames_text(missing)}; author T, R and S at every frame")
        wrong_len, not_finite, not_unit, not_pos, scaled = [], [], [], [], []
        for t in times:
            raw = attr.Get(t)
            v = np.asarray(raw, dtype=np.float64) if raw is not None else np.zeros((0,))
            frame = int(t) if float(t).is_integer() else t
            if v.ndim != 2 or v.shape[0] != n_joints:
                wrong_len.append(frame)
                continue
            if not np.isfinite(v).all():
                not_finite.append(frame)
                continue
            if name == "rotations" and (np.abs(np.linalg.norm(v, axis=1) - 1.0) > QUAT_TOL).any():
                not_unit.append(frame)
            if name == "scales":
                if (v <= 0).any():
                    not_pos.append(frame)
                elif (np.abs(v - 1.0) > 1e-3).any():
                    scaled.append(frame)
        if wrong_len:
            r.error(where, f"{name} does not have {n_joints} values (one per joint) at {_frames_text(wrong_len, None)}")
        if not_finite:
            r.error(where, f"{name} has NaN or infinite values at {_frames_text(not_finite, None)}")
        if not_unit:
            r.error(where, f"rotations are not unit quaternions at {_frames_text(not_unit, None)}")
        if not_pos:
            r.error(where, f"scales are zero or negative at {_frames_text(not_pos, None)} (a mirrored joint: DCCs "
                           "drop or flip it)")
        if scaled:
            r.warning(where, f"scales differ from 1 at {_frames_text(scaled, None)}: the rigid parts are stretched")


def _concat(local: np.ndarray, joints: Sequence[str]) -> np.ndarray:
    """Skeleton-space matrices from joint-local ones, in Gf's row-vector layout (child · parent)."""
    index = {j: i for i, j in enumerate(joints)}
    world: list[np.ndarray | None] = [None] * len(joints)

    def get(i: int, depth: int = 0) -> np.ndarray:
        if world[i] is None:
            parent = index.get(_parent_path(joints[i]) or "", -1)
            if parent < 0 or depth > len(joints):
                world[i] = local[i]
            else:
                world[i] = local[i] @ get(parent, depth + 1)
        return world[i]

    return np.stack([get(i) for i in range(len(joints))])


@_rule("RestBind")
def check_rest_bind(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "Rest and bind transforms authored, same pose": bind = rest concatenated down
    the hierarchy (within 1e-5), and every joint matrix a rotation plus translation.

    Maya imports the bind pose from the rest pose, and missing or inconsistent rest data is
    behind several known importer breakages (notes §1.3.4). "Not all applications support
    non-orthonormal transformations on joints", and Blender drops the whole animation when a
    bind matrix has a negative determinant (notes §1.3.5).
    """
    skel = ctx.prim(prims.SKELETON)
    if skel is None or not skel.IsA(UsdSkel.Skeleton):
        return
    s = UsdSkel.Skeleton(skel)
    joints = ctx.joints if ctx.joints is not None else list(JOINT_PATHS)
    mats: dict[str, np.ndarray] = {}
    for name, attr in (("restTransforms", s.GetRestTransformsAttr()), ("bindTransforms", s.GetBindTransformsAttr())):
        where = attr.GetPath()
        if not _authored(attr):
            r.error(where, f"{name} is not authored; author rest and bind transforms (the same pose)")
            continue
        raw = attr.Get()
        m = np.asarray(raw, dtype=np.float64) if raw is not None else np.zeros((0, 4, 4))
        if m.ndim != 3 or m.shape[1:] != (4, 4) or m.shape[0] != len(joints):
            r.error(where, f"{name} has {m.shape[0] if m.ndim == 3 else 0} matrices for {len(joints)} joints")
            continue
        if not np.isfinite(m).all():
            r.error(where, f"{name} has NaN or infinite values")
            continue
        names = [j.rsplit("/", 1)[-1] for j in joints]
        affine = np.abs(m[:, :3, 3]).max(axis=1) + np.abs(m[:, 3, 3] - 1.0) > MATRIX_TOL
        rot = m[:, :3, :3]
        ortho = np.abs(rot @ np.transpose(rot, (0, 2, 1)) - np.eye(3)).max(axis=(1, 2)) > MATRIX_TOL
        neg = np.linalg.det(rot) < 0
        if affine.any():
            r.error(where, f"{name} are not affine (projective terms) for {[names[i] for i in np.flatnonzero(affine)]}")
        if neg.any():
            which = [names[i] for i in np.flatnonzero(neg)]
            r.error(where, f"{name} have a negative determinant (mirrored) for {which}: Blender drops the whole "
                           "animation; build left limbs with rotations only")
        if ortho.any():
            which = [names[i] for i in np.flatnonzero(ortho)]
            r.error(where, f"{name} are not orthonormal (scale or shear) for {which}")
        mats[name] = m
    if len(mats) == 2:
        world = _concat(mats["restTransforms"], joints)
        err = np.abs(world - mats["bindTransforms"]).max(axis=(1, 2))
        off = np.flatnonzero(err > MATRIX_TOL)
        if off.size:
            names = [joints[i].rsplit("/", 1)[-1] for i in off]
            r.error(s.GetBindTransformsAttr().GetPath(),
                    f"bindTransforms are not restTransforms concatenated down the hierarchy for {names} (max "
                    f"difference {err.max():.3g}): rest and bind must be the same pose")


@_rule("RigidBinding")
def check_rigid_binding(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "Rigid binding with `vertex` interpolation (one joint index per point, weight 1):
    `constant` interpolation is rejected by some importers".

    Every mesh under the SkelRoot has SkelBindingAPI, `skel:skeleton` → /Shot/Walker/Skel,
    jointIndices and jointWeights primvars of `vertex` interpolation and elementSize 1 with one
    index per point, all the index of the part's own joint, weights 1, and a geomBindTransform
    that is identity or absent (points are authored in skeleton space). tinyusdz (assimp's USD
    reader) rejects `constant` outright (notes §0.6, §1.4).
    """
    skel_path = Sdf.Path(prims.SKELETON)
    joints = ctx.joints if ctx.joints is not None else list(JOINT_PATHS)
    for prim in ctx.walker_meshes:
        path = prim.GetPath()
        if not prim.HasAPI(UsdSkel.BindingAPI):
            r.error(path, "mesh lacks SkelBindingAPI: it is not skinned and stays at the bind pose")
            continue
        b = UsdSkel.BindingAPI(prim)
        rel = b.GetSkeletonRel()
        targets = list(rel.GetTargets()) if rel else []
        if targets != [skel_path]:
            r.error(path, f"skel:skeleton targets {[str(t) for t in targets]}; it must target {prims.SKELETON}")
        points = UsdGeom.Mesh(prim).GetPointsAttr().Get()
        n = len(points) if points is not None else 0
        mapping_attr = b.GetJointsAttr()
        mapping = [str(j) for j in mapping_attr.Get() or []] if _authored(mapping_attr) else joints
        own = prim.GetName()
        own_index = None
        if own in JOINT_NAMES:
            matches = [i for i, j in enumerate(mapping) if j.rsplit("/", 1)[-1] == own]
            own_index = matches[0] if matches else None
        ji = b.GetJointIndicesPrimvar()
        jw = b.GetJointWeightsPrimvar()
        for label, pv in (("jointIndices", ji), ("jointWeights", jw)):
            if not pv or not pv.HasAuthoredValue():
                r.error(path, f"primvars:skel:{label} is not authored")
                continue
            interp = pv.GetInterpolation()
            size = pv.GetElementSize()
            raw = pv.Get()
            vals = np.asarray(raw, dtype=np.float64).reshape(-1) if raw is not None else np.zeros(0)
            if interp == UsdGeom.Tokens.constant:
                r.error(path, f"{label} has constant interpolation: tinyusdz (assimp) rejects it; use vertex "
                              "interpolation with one joint index per point")
            elif interp != UsdGeom.Tokens.vertex:
                r.error(path, f"{label} has {interp!r} interpolation; use vertex")
            elif len(vals) != n * size:
                r.error(path, f"{label} has {len(vals)} values for {n} points (elementSize {size}); "
                              "author one per point")
            if size != 1:
                r.error(path, f"{label} elementSize is {size}; a rigid part has exactly one influence (elementSize 1)")
            if vals.size == 0:
                continue
            if label == "jointIndices":
                if not np.isfinite(vals).all() or (vals < 0).any() or (vals >= len(mapping)).any():
                    r.error(path, f"jointIndices outside 0..{len(mapping) - 1}")
                    continue
                uniq = sorted({int(v) for v in vals})
                if len(uniq) > 1:
                    r.error(path, f"jointIndices name several joints {uniq[:6]}: a rigid part follows one joint")
                elif own_index is not None and uniq[0] != own_index:
                    r.error(path, f"bound to joint {uniq[0]} ({mapping[uniq[0]]}), not its own joint "
                                  f"{mapping[own_index]} (index {own_index}): the part follows the wrong bone")
            elif (np.abs(vals - 1.0) > 1e-6).any():
                r.error(path, "jointWeights are not all 1 (rigid binding: one joint, weight 1)")
        if ji and jw and ji.HasAuthoredValue() and jw.HasAuthoredValue() and \
                ji.GetInterpolation() != jw.GetInterpolation():
            r.error(path, "jointIndices and jointWeights have different interpolations")
        gbt = b.GetGeomBindTransformAttr()
        if _authored(gbt):
            m = gbt.Get()
            if m is None or not np.allclose(np.asarray(m, dtype=np.float64), np.eye(4), atol=1e-9):
                r.error(gbt.GetPath(), "geomBindTransform is not identity: part points are authored in skeleton "
                                       "space at the bind pose; omit it or author identity")


@_rule("GaitSchema")
def check_gait_schema(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "Gait data lives on `/Shot/Walker` through walkcap's applied API schema (in
    `schemas/`): period in frames, phase, per-frame pose p(k) (time-sampled), anchor and
    complement-anchor frames, and per-stage fit quality", plus WalkcapShotAPI on /Shot with the
    video's resolution, fps (= timeCodesPerSecond) and frame count.

    Errors: a missing schema (full shots), a resolution, fps or frame count that is missing or
    wrong, a pose outside [0, 1). Warnings: values that are legal but unusual or unknown (no
    pose samples yet, period 0, anchors outside the frame range, fit outside [0, 1]).
    """
    shot = ctx.prim(prims.SHOT)
    if shot is not None:
        if not shot.HasAPI(SHOT_API):
            if not ctx.partial:
                r.error(prims.SHOT, f"{SHOT_API} is not applied; it carries the video's resolution, fps and "
                                    "frame count")
        else:
            _check_shot_api(ctx, r, shot)
    walker = ctx.prim(prims.WALKER)
    if walker is None:
        return
    if not walker.HasAPI(GAIT_API):
        if not ctx.partial:
            r.error(prims.WALKER, f"{GAIT_API} is not applied; the gait (period, phase, pose, anchors) lives on it")
        return
    get = lambda name: walker.GetAttribute(name)  # noqa: E731
    period = get("walkcap:gait:periodFrames").Get()
    if period is None or not math.isfinite(period) or period < 0:
        r.error(prims.WALKER, f"walkcap:gait:periodFrames is {period}; it is ≥ 0 frames (0 = unknown)")
    elif period == 0:
        r.warning(prims.WALKER, "walkcap:gait:periodFrames is 0 (unknown)")
    phase = get("walkcap:gait:phase").Get()
    if phase is None or not math.isfinite(phase) or not 0 <= phase < 1:
        r.warning(prims.WALKER, f"walkcap:gait:phase is {phase}; a cycle position is in [0, 1)")
    pose = get("walkcap:gait:pose")
    times = pose.GetTimeSamples()
    if not times:
        r.warning(pose.GetPath(), "walkcap:gait:pose has no time samples (no per-frame pose p(k))")
    else:
        missing = ctx.missing_frames(times)
        if missing:
            r.warning(pose.GetPath(), f"walkcap:gait:pose has no sample at {ctx.frames_text(missing)}")
        bad = [int(t) if float(t).is_integer() else t for t in times
               if not (lambda v: v is not None and math.isfinite(v) and 0 <= v < 1)(pose.Get(t))]
        if bad:
            r.error(pose.GetPath(), f"walkcap:gait:pose is outside [0, 1) at {_frames_text(bad, None)}")
    for name in ("walkcap:gait:anchorFrames", "walkcap:gait:complementAnchorFrames"):
        attr = get(name)
        vals = [int(v) for v in attr.Get() or []] if _authored(attr) else []
        if ctx.frames and any(not 0 <= v < ctx.frames for v in vals):
            r.warning(attr.GetPath(), f"{name.rsplit(':', 1)[-1]} {vals[:8]} has frames outside 0..{ctx.frames - 1}")
        if vals != sorted(set(vals)):
            r.warning(attr.GetPath(), f"{name.rsplit(':', 1)[-1]} is not strictly increasing")
    direction = get("walkcap:gait:direction").Get()
    if direction not in ("left", "right", "unknown"):
        r.error(prims.WALKER, f"walkcap:gait:direction is {direction!r}; valid: left, right, unknown")
    height = get("walkcap:walker:heightM").Get()
    if _authored(get("walkcap:walker:heightM")) and (height is None or not 0.5 <= height <= 2.6):
        r.warning(prims.WALKER, f"walkcap:walker:heightM is {height} m; a walker is 0.5–2.6 m tall")
    for stage_name in ("preprocess", "recognize", "track", "texture"):
        v = get(f"walkcap:fit:{stage_name}").Get()
        if v is not None and not (math.isfinite(v) and 0 <= v <= 1):
            r.warning(prims.WALKER, f"walkcap:fit:{stage_name} is {v}; fit quality is in [0, 1]")


def _check_shot_api(ctx: _Context, r: _Report, shot: Usd.Prim) -> None:
    res = shot.GetAttribute("walkcap:shot:resolution")
    v = res.Get() if _authored(res) else None
    if v is None or v[0] <= 0 or v[1] <= 0:
        r.error(res.GetPath(), f"walkcap:shot:resolution is {tuple(v) if v is not None else 'not authored'}; "
                               "author the video's width and height in pixels")
    fps = shot.GetAttribute("walkcap:shot:fps")
    f = fps.Get() if _authored(fps) else None
    tcps = ctx.stage.GetTimeCodesPerSecond()
    if f is None or not math.isfinite(f) or not _same_rate(f, tcps):
        r.error(fps.GetPath(), f"walkcap:shot:fps is {f if f is not None else 'not authored'}; it equals the stage's "
                               f"timeCodesPerSecond ({tcps:g})")
    fc = shot.GetAttribute("walkcap:shot:frameCount")
    n = fc.Get() if _authored(fc) else None
    if n is None or n < 1:
        r.error(fc.GetPath(), f"walkcap:shot:frameCount is {n if n is not None else 'not authored'}; author the number "
                              "of decoded frames")
    elif n > MAX_FRAMES:
        r.error(fc.GetPath(), f"walkcap:shot:frameCount {n} is more than {MAX_FRAMES}; refused as absurd")


def _package_of(layer: Sdf.Layer) -> tuple[Path, str] | None:
    """(package file, path inside it) of a layer read from a .usdz, else None."""
    ident = layer.identifier
    if Ar.IsPackageRelativePath(ident):
        outer, inner = Ar.SplitPackageRelativePathOuter(ident)
        return Path(outer), inner
    if ident.lower().endswith(".usdz"):
        return Path(ident), ""
    return None


@_rule("AssetPaths")
def check_asset_paths(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "Asset paths are anchored (`./` or `../`) and stay inside the run directory; a
    `.usdz` package must contain only files under it".

    Every sublayer, reference and payload path and every asset-valued attribute (defaults and
    time samples) of every layer the stage uses goes through pipeline.usd.assets.resolve_asset
    (which rejects unanchored search paths, absolute paths, URIs such as file://, backslashes
    and UNC forms, NUL, non-ASCII, `..` escapes and symlinks out of the run directory) and must
    name an existing file; a texture that is not PNG/JPEG/EXR is a warning. A bare
    `textures/x.png` resolved through the process's working directory in one probe and not
    after a chdir (notes §0.8); usdz packaging copied a `../../outside` file in (notes §1.7).
    In a .usdz the paths must name members of the package.
    """
    members: set[str] | None = None
    if ctx.package is not None:
        try:
            with zipfile.ZipFile(ctx.package) as zf:
                members = set(zf.namelist())
        except (OSError, zipfile.BadZipFile) as exc:
            r.error(str(ctx.package), f"cannot read the package's file list: {exc}")
            return
    opened = {Path(x.realPath).resolve() for x in ctx.stage.GetUsedLayers() if not x.anonymous and x.realPath}
    warned_anonymous = False
    seen: set[tuple[str, str, str]] = set()
    layers = [layer for layer in ctx.stage.GetUsedLayers(includeClipLayers=True)
              if layer != ctx.stage.GetSessionLayer()]
    for layer in layers:
        arcs = [(layer.identifier, a, True) for a in layer.GetCompositionAssetDependencies()]
        attrs = [(str(p), a, False) for p, a in asset_values(layer)]
        for where, asset, is_layer in arcs + attrs:
            if not asset or (layer.identifier, where, asset) in seen:
                continue
            seen.add((layer.identifier, where, asset))
            authored_in = f" (authored in {layer.identifier})" if not is_layer else ""
            try:
                if layer.anonymous:
                    check_asset_syntax(asset)
                    if ctx.run_dir is None:
                        if not warned_anonymous:
                            warned_anonymous = True
                            r.warning(where, "an in-memory layer: asset paths can only be checked for their form; "
                                             "give run_dir to check that they stay inside the run directory")
                        continue
                    target = resolve_asset(asset, ctx.run_dir, ctx.run_dir)
                elif members is not None:
                    _check_in_package(layer, asset, members)
                    target = None
                else:
                    assert ctx.run_dir is not None
                    target = resolve_asset(asset, Path(layer.realPath).parent, ctx.run_dir)
            except UnsafePathError as exc:
                r.error(where, f"{exc}{authored_in}")
                continue
            if target is not None and not target.is_file():
                r.error(where, f"{asset!r} names no file ({target}){authored_in}")
                continue
            if is_layer and target is not None and target not in opened:
                r.error(where, f"{asset!r} could not be opened as a USD layer{authored_in}")
            if not is_layer and where.endswith(".inputs:file") and \
                    posixpath.splitext(asset)[1].lower() not in TEXTURE_EXTENSIONS:
                r.warning(where, f"texture {asset!r} is not {', '.join(TEXTURE_EXTENSIONS)} (usdz and DCCs)")


def _check_in_package(layer: Sdf.Layer, asset: str, members: set[str]) -> None:
    """Raise UnsafePathError unless `asset`, anchored at `layer` inside the package, names a
    member of the package."""
    check_asset_syntax(asset)
    pkg = _package_of(layer)
    inner_dir = posixpath.dirname(pkg[1]) if pkg else ""
    joined = posixpath.normpath(posixpath.join(inner_dir, asset))
    if joined == ".." or joined.startswith("../") or joined.startswith("/"):
        raise UnsafePathError(f"asset path {asset!r} leaves the package")
    if joined not in members:
        raise UnsafePathError(f"asset path {asset!r} names {joined!r}, which the package does not contain")


@_rule("MeshTopology")
def check_mesh_topology(ctx: _Context, r: _Report) -> None:
    """DESIGN §4 "`/Shot/Background` (Mesh, a plane …)" and "rigid body-part meshes" (§1): every
    Mesh in the stage has points and faces whose counts and indices agree (no stock validator
    checks this; the Mitsuba bridge and every DCC need it). A subdivision scheme other than
    "none" is a warning: the fallback, catmullClark, makes DCCs smooth the truncated cones."""
    for p in ctx.stage.Traverse():
        if not p.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(p)
        points = mesh.GetPointsAttr().Get()
        counts = mesh.GetFaceVertexCountsAttr().Get()
        indices = mesh.GetFaceVertexIndicesAttr().Get()
        n = len(points) if points is not None else 0
        if n == 0:
            r.error(p.GetPath(), "mesh has no points")
            continue
        if not counts or not indices:
            r.error(p.GetPath(), "mesh has no faces (faceVertexCounts / faceVertexIndices not authored)")
            continue
        c = np.asarray(counts, dtype=np.int64)
        i = np.asarray(indices, dtype=np.int64)
        if (c < 3).any() or int(c.sum()) != len(i):
            r.error(p.GetPath(), f"faceVertexCounts sum to {int(c.sum())} for {len(i)} faceVertexIndices (and every "
                                 "face needs ≥ 3 vertices)")
        elif (i < 0).any() or (i >= n).any():
            r.error(p.GetPath(), f"faceVertexIndices outside 0..{n - 1}")
        if not np.isfinite(np.asarray(points, dtype=np.float64)).all():
            r.error(p.GetPath(), "mesh points have NaN or infinite values")
        scheme = mesh.GetSubdivisionSchemeAttr().Get()
        if scheme != UsdGeom.Tokens.none:
            r.warning(p.GetPath(), f"subdivisionScheme is {scheme!r}: DCCs and usdview smooth the mesh; "
                                   "author \"none\"")


@_rule("PartMaterials")
def check_part_materials(ctx: _Context, r: _Report) -> None:
    """DESIGN §1 (texture stage) and §4: each part mesh is bound to a UsdPreviewSurface material
    under /Shot/Walker/Looks with its own texture, read through `st`. Warning-level when missing
    (a capture before its texture stage has none; the walker then renders untextured); a
    material that is there but wrong (another shader, no UV reader, a textured part without
    `st`) is an error."""
    for name in JOINT_NAMES:
        p = ctx.prim(prims.part_mesh_path(name))
        if p is not None and p.IsA(UsdGeom.Mesh):
            _check_material(r, p, prims.WALKER_LOOKS, "warning", mesh_st=True)


@_rule("Extents")
def check_extents(ctx: _Context, r: _Report) -> None:
    """notes §1.3.9 "author `extent` on meshes. SkelRoot is boundable (its extent should cover
    the animated walker)". Warnings: readers then compute bounds themselves, slowly or not at
    all (culling, framing in usdview)."""
    for p in ctx.stage.Traverse():
        if p.IsA(UsdGeom.Mesh) and not _authored(UsdGeom.Mesh(p).GetExtentAttr()):
            r.warning(p.GetPath(), "mesh has no extent; author its bounding box")
    walker = ctx.prim(prims.WALKER)
    if walker is not None and walker.IsA(UsdSkel.Root) and not _authored(UsdGeom.Boundable(walker).GetExtentAttr()):
        r.warning(prims.WALKER, "the SkelRoot has no extent; author a per-frame box of the animated walker")


# --------------------------------------------------------------------------------------------
# stock validators and the public API


_SITE_NONE = "/"


def _site_path(err: UsdValidation.ValidationError) -> str:
    for site in err.GetSites():
        if site.IsProperty():
            return str(site.GetProperty().GetPath())
        if site.IsPrim():
            return str(site.GetPrim().GetPath())
        layer = site.GetLayer()
        if layer:
            return layer.identifier
    return _SITE_NONE


def _stock_findings(stage: Usd.Stage) -> list[Finding]:
    """Every registered UsdValidation validator; each error becomes a finding named after its
    validator. Info-level reports are dropped (our severities are error and warning)."""
    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    out = []
    try:
        errors = context.Validate(stage)
    except Tf.ErrorException as exc:  # a value of a damaged layer that USD cannot unpack
        return [Finding("usdValidation", "error", _SITE_NONE,
                        f"the stock validators could not read the stage: {usd_error_summary(exc)}")]
    for err in errors:
        if err.HasNoError():
            continue
        kind = err.GetType()
        if kind == UsdValidation.ValidationErrorType.Error:
            severity: Severity = "error"
        elif kind == UsdValidation.ValidationErrorType.Warn:
            severity = "warning"
        else:
            continue
        validator = err.GetValidator()
        rule = validator.GetMetadata().name if validator else err.GetIdentifier().rsplit(".", 1)[0]
        out.append(Finding(str(rule), severity, _site_path(err), f"{err.GetName()}: {err.GetMessage()}"))
    return out


def _diagnostic_findings(diagnostics: Iterable[object], where: str) -> list[Finding]:
    out = []
    for d in diagnostics:
        text = diagnostic_text(d).strip().splitlines()
        if text:
            out.append(Finding("usd:Diagnostic", "warning", where, text[0]))
    return out


def validate_stage(
    path_or_stage: str | os.PathLike | Usd.Stage,
    *,
    run_dir: str | os.PathLike | None = None,
    partial: bool = False,
) -> list[Finding]:
    """Every finding of the stock UsdValidation validators and walkcap's rules on a stage.

    Args:
        path_or_stage: a stage file (opened with pipeline.usd.stage.open_stage: a missing or
            unparsable file raises BadInputError, exit 3) or an open Usd.Stage.
        run_dir: the directory asset paths must stay inside; default the root layer's
            directory (for a .usdz: the package's contents).
        partial: check a stage that is not a full shot (a walker-only asset, a capture after an
            early stage): absent prims and API schemas are not findings; present ones are
            checked in full.

    Returns:
        Findings in rule order (stock validators, then walkcap's RULES), errors and warnings;
        [] for a stage that meets the contract.
    """
    delegate = UsdUtils.CoalescingDiagnosticDelegate()
    try:
        if isinstance(path_or_stage, Usd.Stage):
            stage = path_or_stage
        else:
            # Confined: a hostile sublayer/reference is refused (exit 3) before USD reads it; a
            # sublayer that names no file is left to the AssetPaths rule.
            stage = open_stage(path_or_stage, confine=True, missing_sublayers_ok=True)
        root = stage.GetRootLayer()
        open_diags = _diagnostic_findings(delegate.TakeUncoalescedDiagnostics(), root.identifier)
        package = None
        pkg = _package_of(root)
        if pkg is not None:
            package = pkg[0]
        if run_dir is not None:
            rd: Path | None = Path(run_dir).resolve()
        elif package is not None:
            rd = package.resolve().parent
        elif not root.anonymous and root.realPath:
            rd = Path(root.realPath).resolve().parent
        else:
            rd = None
        ctx = _Context(stage=stage, run_dir=rd, partial=partial, package=package, frames=_frame_count_of(stage))
        findings = open_diags + _stock_findings(stage)
        for name, fn in RULES:
            r = _Report(name, findings)
            try:
                fn(ctx, r)
            except Exception as exc:  # a hostile stage must not hide the other rules
                detail = str(exc).strip().splitlines()
                r.error(_SITE_NONE, f"could not be checked: {type(exc).__name__}: {detail[-1] if detail else ''}")
        delegate.TakeUncoalescedDiagnostics()  # the rules' own probing restates their findings
        return findings
    finally:
        del delegate


def failing(findings: Iterable[Finding], strict: bool = False) -> list[Finding]:
    """The findings that fail a check: errors, and warnings too when `strict`."""
    return [f for f in findings if f.severity == "error" or (strict and f.severity == "warning")]


def raise_on_errors(findings: Sequence[Finding], strict: bool = False) -> None:
    """Raise ValidationFailed (exit 4) naming the first failing rule and its path; the
    exception's `findings` holds every failing finding. Does nothing when none fails."""
    bad = failing(findings, strict)
    if not bad:
        return
    first = bad[0]
    more = f" (and {len(bad) - 1} more; run `walkcap check` on the stage for all)" if len(bad) > 1 else ""
    raise ValidationFailed(f"{first.rule} at {first.path}: {first.message}{more}", findings=bad)


__all__ = ["Finding", "RULES", "failing", "raise_on_errors", "validate_stage"]
