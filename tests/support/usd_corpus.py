"""Malformed walkcap stages for the hardening corpus (tests/test_hardening_usd.py, test_hostile_paths.py).

Every case is a run directory made from one small valid stage (tests.support.stages.make_stage:
root walker.usda over layers/shot.usda and layers/model.usda, 13 textures) with one thing
broken. `make_bases` writes that stage twice, as .usda layers and as .usdc (crate) layers;
`new_case` copies a base (layers copied, textures hard-linked: a case that edits a texture
replaces its link by a new file) and `CASES` lists the semantic breakages as
(id, base, edit) with `edit(run_dir)` breaking one thing through the Sdf API or the file bytes.
"""

from __future__ import annotations

import os
import random
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Vt

from pipeline.usd import prims
from tests.support import corrupt
from tests.support.stages import make_stage

ROOT = "walker.usda"
SHOT = "layers/shot.usda"
MODEL = "layers/model.usda"
FRAMES = 12
HEAD = f"{prims.GEOM}/head"
TORSO = f"{prims.GEOM}/torso"
BG_TEXTURE = f"{prims.BACKGROUND_MATERIAL}/Texture"
HEAD_TEXTURE = f"{prims.part_material_path('head')}/Texture"


def make_bases(root: Path) -> dict[str, Path]:
    """{"usda": run dir, "usdc": run dir with crate layers (root still walker.usda), "rootc": the
    usdc run dir's root exported as walker.usdc too}."""
    usda = root / "base_usda"
    make_stage(usda, frames=FRAMES)
    usdc = root / "base_usdc"
    shutil.copytree(usda, usdc)
    for name in ("shot", "model"):
        Sdf.Layer.FindOrOpen(str(usdc / f"layers/{name}.usda")).Export(str(usdc / f"layers/{name}.usdc"))
        (usdc / f"layers/{name}.usda").unlink()
    r = Sdf.Layer.FindOrOpen(str(usdc / ROOT))
    r.subLayerPaths = ["./layers/shot.usdc", "./layers/model.usdc"]
    r.Export(str(usdc / ROOT))
    r.Export(str(usdc / "walker.usdc"))
    return {"usda": usda, "usdc": usdc}


def new_case(base: Path, dest: Path) -> Path:
    """A private copy of a base run directory: layers copied, textures hard-linked."""
    dest.mkdir(parents=True)
    for src in base.rglob("*"):
        rel = src.relative_to(base)
        dst = dest / rel
        if src.is_dir():
            dst.mkdir(parents=True, exist_ok=True)
        elif rel.parts[0] == "textures":
            os.link(src, dst)
        else:
            shutil.copyfile(src, dst)
    return dest


def write_file(run: Path, rel: str, data: bytes) -> None:
    """Replace run/rel by `data` (a new inode: a hard link to the base is never written through)."""
    p = run / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.unlink(missing_ok=True)
    p.write_bytes(data)


# -- Sdf edits ---------------------------------------------------------------------------------


def _layer(run: Path, rel: str) -> Sdf.Layer:
    layer = Sdf.Layer.FindOrOpen(str(run / rel))
    assert layer is not None, run / rel
    return layer


def edit_layer(rel: str, fn: Callable[[Sdf.Layer], None]) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        layer = _layer(run, rel)
        fn(layer)
        layer.Save()
    return edit


def set_default(rel: str, prop: str, value) -> Callable[[Path], None]:
    return edit_layer(rel, lambda la: setattr(la.GetAttributeAtPath(prop), "default", value))


def set_info(rel: str, path: str, key: str, value) -> Callable[[Path], None]:
    return edit_layer(rel, lambda la: la.GetObjectAtPath(path).SetInfo(key, value))


def set_layer_attr(rel: str, key: str, value) -> Callable[[Path], None]:
    return edit_layer(rel, lambda la: setattr(la, key, value))


def set_pseudo(rel: str, key: str, value) -> Callable[[Path], None]:
    return edit_layer(rel, lambda la: la.pseudoRoot.SetInfo(key, value))


def remove_prim(rel: str, path: str) -> Callable[[Path], None]:
    def fn(la: Sdf.Layer) -> None:
        spec = la.GetPrimAtPath(path)
        parent = spec.nameParent if spec.nameParent else la.pseudoRoot
        del parent.nameChildren[spec.name]
    return edit_layer(rel, fn)


def remove_prop(rel: str, prop: str) -> Callable[[Path], None]:
    def fn(la: Sdf.Layer) -> None:
        spec = la.GetPropertyAtPath(prop)
        spec.owner.RemoveProperty(spec)
    return edit_layer(rel, fn)


def set_type(rel: str, path: str, type_name: str) -> Callable[[Path], None]:
    def fn(la: Sdf.Layer) -> None:
        spec = la.GetPrimAtPath(path)
        if type_name:
            spec.typeName = type_name
        else:
            spec.ClearInfo("typeName")
    return edit_layer(rel, fn)


def retype(rel: str, prop: str, type_name: Sdf.ValueTypeName, value) -> Callable[[Path], None]:
    """Replace an attribute by one of another value type (a wrong type where the contract has one)."""
    def fn(la: Sdf.Layer) -> None:
        old = la.GetAttributeAtPath(prop)
        owner, name = old.owner, old.name
        owner.RemoveProperty(old)
        new = Sdf.AttributeSpec(owner, name, type_name)
        new.default = value
    return edit_layer(rel, fn)


def samples(rel: str, prop: str, fn: Callable[[float, object], object]) -> Callable[[Path], None]:
    """Rewrite every time sample of `prop` with fn(time, value) (None removes the sample)."""
    def edit(la: Sdf.Layer) -> None:
        path = Sdf.Path(prop)
        for t in la.ListTimeSamplesForPath(path):
            v = fn(t, la.QueryTimeSample(path, t))
            if v is None:
                la.EraseTimeSample(path, t)
            else:
                la.SetTimeSample(path, t, v)
    return edit_layer(rel, edit)


def array(rel: str, prop: str, fn: Callable[[list], object]) -> Callable[[Path], None]:
    def edit(la: Sdf.Layer) -> None:
        spec = la.GetAttributeAtPath(prop)
        spec.default = fn(list(spec.default))
    return edit_layer(rel, edit)


def sublayers(rel: str, paths: list[str]) -> Callable[[Path], None]:
    return edit_layer(rel, lambda la: setattr(la, "subLayerPaths", paths))


def add_sublayer(rel: str, path: str) -> Callable[[Path], None]:
    return edit_layer(rel, lambda la: la.subLayerPaths.append(path))


def reference(rel: str, prim: str, ref: Sdf.Reference) -> Callable[[Path], None]:
    return edit_layer(rel, lambda la: la.GetPrimAtPath(prim).referenceList.Prepend(ref))


def payload(rel: str, prim: str, pay: Sdf.Payload) -> Callable[[Path], None]:
    return edit_layer(rel, lambda la: la.GetPrimAtPath(prim).payloadList.Prepend(pay))


def texture_file(run: Path, name: str, data: bytes) -> None:
    write_file(run, f"textures/{name}", data)


def texture_bytes(name: str, data: Callable[[], bytes]) -> Callable[[Path], None]:
    return lambda run: texture_file(run, name, data())


def set_texture(prim: str, asset: str) -> Callable[[Path], None]:
    return set_default(SHOT, f"{prim}.inputs:file", Sdf.AssetPath(asset))


def both(*edits: Callable[[Path], None]) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        for e in edits:
            e(run)
    return edit


def untyped_parent_of_head(run: Path) -> None:
    """Move the head mesh under an untyped `def "Group"` inside Geom (DESIGN §4: UsdSkel then
    finds no skinned mesh there, silently)."""
    la = _layer(run, MODEL)
    geom = la.GetPrimAtPath(prims.GEOM)
    group = Sdf.PrimSpec(geom, "Group", Sdf.SpecifierDef)
    Sdf.CopySpec(la, HEAD, la, f"{prims.GEOM}/Group/head")
    del geom.nameChildren["head"]
    assert group
    la.Save()
    sh = _layer(run, SHOT)
    old = sh.GetPrimAtPath(HEAD)
    if old is not None:  # the shot layer's `over` (material binding) follows the mesh
        Sdf.PrimSpec(sh.GetPrimAtPath(prims.GEOM), "Group", Sdf.SpecifierOver)
        Sdf.CopySpec(sh, HEAD, sh, f"{prims.GEOM}/Group/head")
        del sh.GetPrimAtPath(prims.GEOM).nameChildren["head"]
        sh.Save()


def texture_is_directory(run: Path) -> None:
    p = run / "textures/head.png"
    p.unlink()
    p.mkdir()


def texture_is_fifo(run: Path) -> None:
    p = run / "textures/head.png"
    p.unlink()
    os.mkfifo(p)


def sublayer_bytes(name: str, data: bytes) -> Callable[[Path], None]:
    return both(lambda run: write_file(run, f"layers/{name}", data), add_sublayer(ROOT, f"./layers/{name}"))


def _vec3f(n: int, value: float) -> Vt.Vec3fArray:
    return Vt.Vec3fArray([Gf.Vec3f(value, value, value)] * n)


NAN = float("nan")
INF = float("inf")
ANIM = prims.ANIMATION
CAM = prims.CAMERA
JI = f"{HEAD}.primvars:skel:jointIndices"
JW = f"{HEAD}.primvars:skel:jointWeights"
T = Sdf.ValueTypeNames

CASES: list[tuple[str, Callable[[Path], None]]] = [
    # layer and root metadata (DESIGN §4: upAxis, metersPerUnit, timeCodesPerSecond on every layer)
    ("upaxis-z", set_pseudo(MODEL, "upAxis", "Z")),
    ("meters-per-unit-cm", set_pseudo(MODEL, "metersPerUnit", 0.01)),
    ("sublayer-tcps-25", set_layer_attr(SHOT, "timeCodesPerSecond", 25.0)),
    ("root-tcps-0", set_layer_attr(ROOT, "timeCodesPerSecond", 0.0)),
    ("root-tcps-negative", set_layer_attr(ROOT, "timeCodesPerSecond", -30.0)),
    ("root-fps-differs", set_layer_attr(ROOT, "framesPerSecond", 25.0)),
    ("no-default-prim", edit_layer(ROOT, lambda la: la.ClearDefaultPrim())),
    ("default-prim-nope", set_layer_attr(ROOT, "defaultPrim", "Nope")),
    ("start-time-5", set_layer_attr(ROOT, "startTimeCode", 5.0)),
    ("end-time-1e9", set_layer_attr(ROOT, "endTimeCode", 1e9)),
    ("end-time-1e15", set_layer_attr(ROOT, "endTimeCode", 1e15)),
    ("end-before-start", set_layer_attr(ROOT, "endTimeCode", -5.0)),
    ("sublayer-offset", edit_layer(ROOT, lambda la: la.subLayerOffsets.__setitem__(0, Sdf.LayerOffset(5.0, 1.0)))),
    ("sublayer-scale-0", edit_layer(ROOT, lambda la: la.subLayerOffsets.__setitem__(0, Sdf.LayerOffset(0.0, 1e-9)))),
    # missing prims
    ("no-camera", remove_prim(SHOT, CAM)),
    ("no-background", remove_prim(SHOT, prims.BACKGROUND)),
    ("no-walker-model", remove_prim(MODEL, prims.WALKER)),
    ("no-skeleton", remove_prim(MODEL, prims.SKELETON)),
    ("no-animation", remove_prim(SHOT, ANIM)),
    ("no-geom", remove_prim(MODEL, prims.GEOM)),
    ("no-head-mesh", remove_prim(MODEL, HEAD)),
    ("no-looks", remove_prim(SHOT, prims.LOOKS)),
    ("no-shot-in-model", remove_prim(MODEL, prims.SHOT)),
    # wrong prim types (DESIGN §4: typed prims between SkelRoot and mesh)
    ("camera-is-xform", set_type(SHOT, CAM, "Xform")),
    ("shot-untyped", set_type(MODEL, prims.SHOT, "")),
    ("walker-unknown-type", set_type(MODEL, prims.WALKER, "FooBar")),
    ("walker-xform", set_type(MODEL, prims.WALKER, "Xform")),
    ("geom-untyped", set_type(MODEL, prims.GEOM, "")),
    ("untyped-parent-of-head", untyped_parent_of_head),
    ("head-is-xform", set_type(MODEL, HEAD, "Xform")),
    ("anim-untyped", set_type(SHOT, ANIM, "")),
    ("background-is-cube", set_type(SHOT, prims.BACKGROUND, "Cube")),
    # skeleton and animation (DESIGN §4: scales at every frame, vertex interpolation, …)
    ("no-scales", remove_prop(SHOT, f"{ANIM}.scales")),
    ("no-translations", remove_prop(SHOT, f"{ANIM}.translations")),
    ("no-rotations", remove_prop(SHOT, f"{ANIM}.rotations")),
    ("joint-indices-constant", set_info(MODEL, JI, "interpolation", "constant")),
    ("joint-indices-99", array(MODEL, JI, lambda v: Vt.IntArray([99] * len(v)))),
    ("joint-indices-negative", array(MODEL, JI, lambda v: Vt.IntArray([-1] * len(v)))),
    ("joint-indices-short", array(MODEL, JI, lambda v: Vt.IntArray(v[:3]))),
    ("joint-weights-half", array(MODEL, JW, lambda v: Vt.FloatArray([0.5] * len(v)))),
    ("joint-weights-nan", array(MODEL, JW, lambda v: Vt.FloatArray([NAN] * len(v)))),
    ("joint-indices-element-size-2", set_info(MODEL, JI, "elementSize", 2)),
    ("no-joint-names", remove_prop(MODEL, f"{prims.SKELETON}.jointNames")),
    ("no-joints", set_default(MODEL, f"{prims.SKELETON}.joints", Vt.TokenArray([]))),
    ("duplicate-joints", array(MODEL, f"{prims.SKELETON}.joints", lambda v: Vt.TokenArray([v[0]] * len(v)))),
    ("anim-joints-one", set_default(SHOT, f"{ANIM}.joints", Vt.TokenArray(["torso"]))),
    ("rotations-not-unit", samples(SHOT, f"{ANIM}.rotations",
                                   lambda t, v: Vt.QuatfArray([Gf.Quatf(5, 0, 0, 0)] * len(v)))),
    ("rotations-zero", samples(SHOT, f"{ANIM}.rotations", lambda t, v: Vt.QuatfArray([Gf.Quatf(0, 0, 0, 0)] * len(v)))),
    ("translations-nan", samples(SHOT, f"{ANIM}.translations", lambda t, v: _vec3f(len(v), NAN) if t == 0 else v)),
    ("translations-inf", samples(SHOT, f"{ANIM}.translations", lambda t, v: _vec3f(len(v), INF))),
    ("translations-1e30", samples(SHOT, f"{ANIM}.translations", lambda t, v: _vec3f(len(v), 1e30))),
    ("scales-zero", samples(SHOT, f"{ANIM}.scales", lambda t, v: Vt.Vec3hArray([Gf.Vec3h(0, 0, 0)] * len(v)))),
    ("translations-short", samples(SHOT, f"{ANIM}.translations", lambda t, v: Vt.Vec3fArray(list(v)[:2]))),
    ("translations-frame-0-only", samples(SHOT, f"{ANIM}.translations", lambda t, v: v if t == 0 else None)),
    ("no-rest-transforms", remove_prop(MODEL, f"{prims.SKELETON}.restTransforms")),
    ("bind-transforms-zero", array(MODEL, f"{prims.SKELETON}.bindTransforms",
                                   lambda v: Vt.Matrix4dArray([Gf.Matrix4d(0)] * len(v)))),
    ("bind-transforms-nan", array(MODEL, f"{prims.SKELETON}.bindTransforms",
                                  lambda v: Vt.Matrix4dArray([Gf.Matrix4d(NAN)] * len(v)))),
    ("anim-source-missing", edit_layer(SHOT, lambda la: la.GetRelationshipAtPath(
        f"{prims.SKELETON}.skel:animationSource").targetPathList.ClearEditsAndMakeExplicit() or
        la.GetRelationshipAtPath(f"{prims.SKELETON}.skel:animationSource").targetPathList.explicitItems.append(
            "/Shot/Nope"))),
    ("anim-source-is-camera", edit_layer(SHOT, lambda la: la.GetRelationshipAtPath(
        f"{prims.SKELETON}.skel:animationSource").targetPathList.ClearEditsAndMakeExplicit() or
        la.GetRelationshipAtPath(f"{prims.SKELETON}.skel:animationSource").targetPathList.explicitItems.append(CAM))),
    ("skel-rel-missing-target", edit_layer(MODEL, lambda la: la.GetRelationshipAtPath(
        f"{HEAD}.skel:skeleton").targetPathList.ClearEditsAndMakeExplicit() or
        la.GetRelationshipAtPath(f"{HEAD}.skel:skeleton").targetPathList.explicitItems.append("/Nope"))),
    # wrong value types
    ("points-as-string", retype(MODEL, f"{HEAD}.points", T.String, "not points")),
    ("points-as-int-array", retype(MODEL, f"{HEAD}.points", T.IntArray, Vt.IntArray([1, 2, 3]))),
    ("translations-as-float-array", retype(SHOT, f"{ANIM}.translations", T.FloatArray, Vt.FloatArray([1.0] * 12))),
    ("rotations-as-quatd", retype(SHOT, f"{ANIM}.rotations", T.QuatdArray, Vt.QuatdArray([Gf.Quatd(1)] * 12))),
    ("joint-indices-as-float", retype(MODEL, JI, T.FloatArray, Vt.FloatArray([0.5] * 10))),
    ("face-indices-as-string", retype(MODEL, f"{HEAD}.faceVertexIndices", T.String, "0 1 2")),
    ("focal-length-as-string", retype(SHOT, f"{CAM}.focalLength", T.String, "fifty")),
    ("focal-length-as-array", retype(SHOT, f"{CAM}.focalLength", T.FloatArray, Vt.FloatArray([50.0, 35.0]))),
    ("aperture-as-token", retype(SHOT, f"{CAM}.horizontalAperture", T.Token, "wide")),
    ("camera-xform-as-float", retype(SHOT, f"{CAM}.xformOp:transform", T.Float, 1.0)),
    ("resolution-as-string", retype(SHOT, f"{prims.SHOT}.walkcap:shot:resolution", T.String, "160x120")),
    ("st-as-float3", retype(MODEL, f"{HEAD}.primvars:st", T.Float3Array, _vec3f(4, 0.5))),
    ("texture-file-as-string", retype(SHOT, f"{BG_TEXTURE}.inputs:file", T.String, "../textures/background.png")),
    # mesh topology
    ("face-index-1e6", array(MODEL, f"{HEAD}.faceVertexIndices", lambda v: Vt.IntArray([1_000_000] + v[1:]))),
    ("face-index-negative", array(MODEL, f"{HEAD}.faceVertexIndices", lambda v: Vt.IntArray([-7] + v[1:]))),
    ("face-count-negative", array(MODEL, f"{HEAD}.faceVertexCounts", lambda v: Vt.IntArray([-3] + v[1:]))),
    ("face-counts-sum-short", array(MODEL, f"{HEAD}.faceVertexCounts", lambda v: Vt.IntArray(v[:-1]))),
    ("face-counts-degenerate", array(MODEL, f"{HEAD}.faceVertexCounts", lambda v: Vt.IntArray([1, 2] + v[2:]))),
    ("face-count-2e9", array(MODEL, f"{HEAD}.faceVertexCounts", lambda v: Vt.IntArray([2_000_000_000] + v[1:]))),
    ("points-empty", set_default(MODEL, f"{HEAD}.points", Vt.Vec3fArray([]))),
    ("points-nan", array(MODEL, f"{HEAD}.points", lambda v: _vec3f(len(v), NAN))),
    ("st-short", array(MODEL, f"{HEAD}.primvars:st", lambda v: Vt.Vec2fArray(v[:3]))),
    ("background-points-nan", set_default(SHOT, f"{prims.BACKGROUND}.points", _vec3f(4, NAN))),
    # camera values
    ("focal-length-0", samples(SHOT, f"{CAM}.focalLength", lambda t, v: 0.0)),
    ("focal-length-negative", samples(SHOT, f"{CAM}.focalLength", lambda t, v: -50.0)),
    ("focal-length-nan", samples(SHOT, f"{CAM}.focalLength", lambda t, v: NAN)),
    ("h-aperture-0", set_default(SHOT, f"{CAM}.horizontalAperture", 0.0)),
    ("v-aperture-0", set_default(SHOT, f"{CAM}.verticalAperture", 0.0)),
    ("v-aperture-nan", set_default(SHOT, f"{CAM}.verticalAperture", NAN)),
    ("clipping-inverted", set_default(SHOT, f"{CAM}.clippingRange", Gf.Vec2f(100.0, 0.1))),
    ("camera-matrix-zero", samples(SHOT, f"{CAM}.xformOp:transform", lambda t, v: Gf.Matrix4d(0))),
    ("camera-matrix-nan", samples(SHOT, f"{CAM}.xformOp:transform", lambda t, v: Gf.Matrix4d(NAN))),
    # shot attributes
    ("resolution-0x0", set_default(SHOT, f"{prims.SHOT}.walkcap:shot:resolution", Gf.Vec2i(0, 0))),
    ("resolution-100000x75000", set_default(SHOT, f"{prims.SHOT}.walkcap:shot:resolution", Gf.Vec2i(100000, 75000))),
    ("resolution-negative", set_default(SHOT, f"{prims.SHOT}.walkcap:shot:resolution", Gf.Vec2i(-160, -120))),
    ("resolution-wrong-aspect", set_default(SHOT, f"{prims.SHOT}.walkcap:shot:resolution", Gf.Vec2i(160, 20))),
    ("shot-fps-0", set_default(SHOT, f"{prims.SHOT}.walkcap:shot:fps", 0.0)),
    ("frame-count-negative", set_default(SHOT, f"{prims.SHOT}.walkcap:shot:frameCount", -4)),
    ("gait-pose-nan", samples(SHOT, f"{prims.WALKER}.walkcap:gait:pose", lambda t, v: NAN)),
    ("gait-period-negative", set_default(SHOT, f"{prims.WALKER}.walkcap:gait:periodFrames", -30.0)),
    # materials and textures (DESIGN §4: anchored asset paths; images through the size caps)
    ("texture-unanchored", set_texture(BG_TEXTURE, "textures/background.png")),
    ("texture-missing", set_texture(HEAD_TEXTURE, "../textures/nope.png")),
    ("texture-empty-path", set_texture(HEAD_TEXTURE, "")),
    ("texture-truncated-png", texture_bytes("head.png", lambda: corrupt.png_bytes(64, 64)[:150])),
    ("texture-png-100000x100000", texture_bytes("head.png", lambda: corrupt.png_claiming(100_000, 100_000))),
    ("background-png-100000x100000", texture_bytes("background.png", lambda: corrupt.png_claiming(100_000, 100_000))),
    ("background-truncated-png", texture_bytes("background.png", lambda: corrupt.png_bytes(64, 64)[:200])),
    ("texture-png-9000x9000", texture_bytes("head.png", lambda: corrupt.png_claiming(9000, 9000))),
    ("texture-zero-bytes", texture_bytes("head.png", lambda: b"")),
    ("texture-text", texture_bytes("head.png", lambda: b"not an image\n" * 40)),
    ("texture-jpeg-truncated", both(texture_bytes("head.jpg", lambda: _jpeg_bytes()[:300]),
                                    set_texture(HEAD_TEXTURE, "../textures/head.jpg"))),
    ("texture-exr-garbage", both(texture_bytes("head.exr", lambda: b"v/1\x01" + bytes(200)),
                                 set_texture(HEAD_TEXTURE, "../textures/head.exr"))),
    ("texture-is-usda", set_texture(HEAD_TEXTURE, "../layers/model.usda")),
    ("texture-is-directory", texture_is_directory),
    ("texture-is-fifo", texture_is_fifo),
    ("binding-to-missing-material", edit_layer(SHOT, lambda la: la.GetRelationshipAtPath(
        f"{prims.BACKGROUND}.material:binding").targetPathList.explicitItems.__setitem__(0, "/Shot/Looks/Nope"))),
    ("binding-to-camera", edit_layer(SHOT, lambda la: la.GetRelationshipAtPath(
        f"{prims.BACKGROUND}.material:binding").targetPathList.explicitItems.__setitem__(0, CAM))),
    # composition
    ("sublayer-cycle-root", add_sublayer(SHOT, "../walker.usda")),
    ("sublayer-self", add_sublayer(MODEL, "./model.usda")),
    ("sublayer-cycle-two", both(add_sublayer(SHOT, "./model.usda"), add_sublayer(MODEL, "./shot.usda"))),
    ("sublayer-missing", add_sublayer(ROOT, "./layers/nope.usda")),
    ("sublayer-zero-bytes", sublayer_bytes("empty.usda", b"")),
    ("sublayer-text", sublayer_bytes("notes.usda", b"this is not usd\n" * 20)),
    ("sublayer-png", sublayer_bytes("image.usda", b"\x89PNG\r\n\x1a\n" + bytes(100))),
    ("sublayer-garbage-usdc", sublayer_bytes("garbage.usdc", b"PXR-USDC" + bytes(200))),
    ("sublayer-is-directory", both(lambda run: (run / "layers/dir.usda").mkdir(), add_sublayer(ROOT, "./layers/dir.usda"))),
    ("sublayer-duplicate", lambda run: write_file(run, ROOT, (run / ROOT).read_bytes().replace(
        b"subLayers = [", b"subLayers = [@./layers/shot.usda@, ", 1))),
    ("sublayer-unknown-format", sublayer_bytes("x.abc", b"hello")),
    ("reference-missing-prim", reference(MODEL, HEAD, Sdf.Reference("", "/Nope"))),
    ("reference-self-cycle", reference(MODEL, prims.WALKER, Sdf.Reference("", prims.SHOT))),
    ("reference-missing-file", reference(MODEL, HEAD, Sdf.Reference("./nope.usda", "/X"))),
    ("payload-missing-file", payload(MODEL, HEAD, Sdf.Payload("./nope.usda", "/X"))),
    ("root-zero-bytes", lambda run: write_file(run, ROOT, b"")),
    ("root-text", lambda run: write_file(run, ROOT, b"#usda 1.0\n(\n  subLayers = [\n")),
    ("root-binary-garbage", lambda run: write_file(run, ROOT, random.Random(5).randbytes(3000))),
    ("root-bad-header", lambda run: write_file(run, ROOT, b"#usda 9.9\n" + (run / ROOT).read_bytes()[10:])),
]


def _jpeg_bytes() -> bytes:
    import tempfile

    from pipeline.images import write_rgb8

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.jpg"
        write_rgb8(p, np.random.default_rng(3).integers(0, 256, (64, 64, 3), dtype=np.uint8))
        return p.read_bytes()


def crate_huge_array_cases(base_usdc: Path) -> list[tuple[str, bytes]]:
    """(id, model.usdc bytes) with the head mesh's points array claiming a huge element count."""
    import struct

    from pxr import Usd

    path = base_usdc / "layers/model.usdc"
    data = path.read_bytes()
    stage = Usd.Stage.Open(str(base_usdc / ROOT))
    points = np.asarray(stage.GetPrimAtPath(HEAD).GetAttribute("points").Get(), dtype=np.float32)
    del stage
    at = corrupt.crate_array_count_offset(data, points)
    out = []
    for name, count in (("2e3x", len(points) * 2000), ("2^40", 1 << 40), ("2^62", 1 << 62), ("2^64-1", (1 << 64) - 1)):
        b = bytearray(data)
        struct.pack_into("<Q", b, at, count)
        out.append((f"crate-points-count-{name}", bytes(b)))
    return out
