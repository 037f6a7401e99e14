"""`walkcap check` and pipeline.validate: a valid stage passes; each broken rule is named.

Every failing fixture starts from tests.support.stages.make_stage (a small valid layered stage),
copied per test, and breaks one thing with the Sdf API; the check must exit 4 and name the
rule and the prim (or layer) at fault.
"""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest
from pxr import Gf, Sdf, Usd, UsdUtils, Vt

from pipeline import cli
from pipeline.errors import ValidationFailed
from pipeline.usd import prims
from pipeline.usd.stage import set_root_metadata
from pipeline.validate import RULES, Finding, raise_on_errors, validate_stage
from schemas.body import JOINT_PATHS
from tests.support.stages import make_stage

ROOT = "walker.usda"
SHOT = "layers/shot.usda"
MODEL = "layers/model.usda"
FRAMES = 12
BG_FILE = "/Shot/Looks/BackgroundMaterial/Texture.inputs:file"


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("base") / "run"
    make_stage(run, frames=FRAMES)
    return run


@pytest.fixture
def run(base: Path, tmp_path: Path) -> Path:
    """A private copy of the valid stage's run directory."""
    dst = tmp_path / "run"
    shutil.copytree(base, dst, symlinks=True)
    return dst


def check(argv: list[str], capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch) -> tuple[int, str, str]:
    """`walkcap check …` through pipeline.cli.main; (exit code, stdout, stderr).

    Only the `check` subcommand is registered: cli.build_parser imports every command's module,
    and this test is about this one.
    """
    monkeypatch.setattr(cli, "COMMANDS", {"check": cli.COMMANDS["check"]})
    capsys.readouterr()
    code = cli.main(["check", *argv])
    out, err = capsys.readouterr()
    return code, out, err


_HELD: list[Sdf.Layer] = []
"""Layers a test edits, kept alive until it ends: a released Sdf.Layer drops unsaved edits and
invalidates its specs, and the next FindOrOpen reads the file again."""


@pytest.fixture(autouse=True)
def _release_layers():
    yield
    _HELD.clear()


def layer(run: Path, rel: str) -> Sdf.Layer:
    lay = Sdf.Layer.FindOrOpen(str(run / rel))
    assert lay is not None
    _HELD.append(lay)
    return lay


def attr_spec(run: Path, rel: str, path: str) -> Sdf.AttributeSpec:
    spec = layer(run, rel).GetAttributeAtPath(path)
    assert spec is not None, path
    return spec


def edit_array(run: Path, rel: str, path: str, fn: Callable[[list], list]) -> None:
    spec = attr_spec(run, rel, path)
    spec.default = type(spec.default)(fn(list(spec.default)))
    layer(run, rel).Save()


def edit_samples(run: Path, rel: str, path: str, fn: Callable[[float, object], object]) -> None:
    """Replace each time sample v at t by fn(t, v) (None erases it)."""
    lay = layer(run, rel)
    p = Sdf.Path(path)
    for t in lay.ListTimeSamplesForPath(p):
        v = fn(t, lay.QueryTimeSample(p, t))
        if v is None:
            lay.EraseTimeSample(p, t)
        else:
            lay.SetTimeSample(p, t, v)
    lay.Save()


def set_joints(run: Path, joints: list[str]) -> None:
    """The same joint list on the Skeleton (paths and names) and the animation."""
    lay = layer(run, MODEL)
    lay.GetAttributeAtPath(f"{prims.SKELETON}.joints").default = Vt.TokenArray(joints)
    names = [j.rsplit("/", 1)[-1] for j in joints]
    lay.GetAttributeAtPath(f"{prims.SKELETON}.jointNames").default = Vt.TokenArray(names)
    lay.Save()
    shot = layer(run, SHOT)
    shot.GetAttributeAtPath(f"{prims.ANIMATION}.joints").default = Vt.TokenArray(joints)
    shot.Save()


def findings_of(run: Path, **kw) -> list[Finding]:
    return validate_stage(run / ROOT, **kw)


def assert_named(run: Path, rule: str, path: str, capsys, monkeypatch, contains: str = "",
                 severity: str = "error") -> Finding:
    """The check fails with exit 4 and a `rule` finding whose path starts with `path`."""
    fs = findings_of(run)
    hits = [f for f in fs if f.rule == rule and f.severity == severity and f.path.startswith(path)
            and contains in f.message]
    assert hits, "\n".join(map(str, fs)) or "no findings"
    code, out, _ = check([str(run / ROOT)], capsys, monkeypatch)
    assert code == (4 if severity == "error" else 0)
    lines = [ln for ln in out.splitlines() if ln.startswith(f"{severity.upper()} {rule}  {path}")]
    assert lines, out
    return hits[0]


# --------------------------------------------------------------------------------------------
# the valid stage


def test_valid_stage_passes_with_no_findings(run: Path, capsys, monkeypatch) -> None:
    assert findings_of(run) == []
    code, out, err = check([str(run / ROOT)], capsys, monkeypatch)
    assert code == 0 and out == ""
    assert "0 errors, 0 warnings; passes" in err
    code, _, _ = check([str(run / ROOT), "--strict"], capsys, monkeypatch)
    assert code == 0


def test_every_rule_is_registered_with_a_docstring() -> None:
    names = [n for n, _ in RULES]
    assert names == [f"walkcap:{n}" for n in (
        "LayerMetadata", "RootMetadata", "ShotPrims", "SkelStructure", "JointNames", "AnimationSamples",
        "RestBind", "RigidBinding", "GaitSchema", "AssetPaths", "MeshTopology", "PartMaterials", "Extents")]
    assert all(fn.__doc__ and ("DESIGN" in fn.__doc__ or "notes" in fn.__doc__) for _, fn in RULES)


def test_api_accepts_an_open_stage_and_a_run_directory_on_the_cli(run: Path, capsys, monkeypatch) -> None:
    assert validate_stage(Usd.Stage.Open(str(run / ROOT))) == []
    code, _, err = check([str(run)], capsys, monkeypatch)
    assert code == 0 and str(run / ROOT) in err


def test_panning_zooming_300_frame_stage_passes(tmp_path: Path) -> None:
    root = make_stage(tmp_path / "run", frames=300, pan=True)
    assert validate_stage(root) == []


def test_usdz_package_of_a_valid_stage_passes(run: Path, tmp_path: Path) -> None:
    out = tmp_path / "walker.usdz"
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(run / ROOT)), str(out))
    assert [f for f in validate_stage(out) if f.severity == "error"] == []


def test_usdz_asset_paths_must_stay_in_the_package(tmp_path: Path) -> None:
    text = (tmp_path / "x.usda")
    text.write_text('#usda 1.0\n(\n defaultPrim = "Shot"\n)\ndef Xform "Shot" {\n def Shader "T" {\n'
                    '  asset inputs:file = @../evil.png@\n  asset inputs:b = @./nothere.png@\n'
                    '  asset inputs:c = @./textures/a.png@\n }\n}\n')
    pkg = tmp_path / "x.usdz"
    with zipfile.ZipFile(pkg, "w", zipfile.ZIP_STORED) as z:
        z.write(text, "x.usda")
        z.writestr("textures/a.png", b"\x89PNG")
    bad = {f.path: f.message for f in validate_stage(pkg, partial=True) if f.rule == "walkcap:AssetPaths"}
    assert "leaves the package" in bad["/Shot/T.inputs:file"]
    assert "does not contain" in bad["/Shot/T.inputs:b"]
    assert "/Shot/T.inputs:c" not in bad


# --------------------------------------------------------------------------------------------
# the breakages the brief names


def test_missing_scales(run: Path, capsys, monkeypatch) -> None:
    prim = layer(run, SHOT).GetPrimAtPath(prims.ANIMATION)
    prim.RemoveProperty(prim.properties["scales"])
    layer(run, SHOT).Save()
    f = assert_named(run, "walkcap:AnimationSamples", prims.ANIMATION, capsys, monkeypatch, "scales is not authored")
    assert f.path == f"{prims.ANIMATION}.scales"


def test_untyped_geom_scope(run: Path, capsys, monkeypatch) -> None:
    layer(run, MODEL).GetPrimAtPath(prims.GEOM).ClearInfo("typeName")  # `def "Geom"`
    layer(run, MODEL).Save()
    assert_named(run, "walkcap:SkelStructure", prims.GEOM, capsys, monkeypatch, "is an untyped prim")
    # the UsdSkel cross-check sees it too: no skinned mesh at all
    assert_named(run, "walkcap:SkelStructure", prims.WALKER, capsys, monkeypatch, "finds 0 of 12")


def test_untyped_intermediate_prim_below_geom(run: Path, capsys, monkeypatch) -> None:
    """What UsdGeom.Mesh.Define does for a missing ancestor: a typeless `def`."""
    model = layer(run, MODEL)
    Sdf.PrimSpec(model.GetPrimAtPath(prims.GEOM), "Parts", Sdf.SpecifierDef)
    edit = Sdf.BatchNamespaceEdit()
    edit.Add(f"{prims.GEOM}/head", f"{prims.GEOM}/Parts/head")
    assert model.Apply(edit)
    model.Save()
    assert_named(run, "walkcap:SkelStructure", f"{prims.GEOM}/Parts", capsys, monkeypatch, "untyped prim between")
    assert_named(run, "walkcap:SkelStructure", f"{prims.GEOM}/head", capsys, monkeypatch, "part mesh")


def test_duplicate_joint_leaf_names(run: Path, capsys, monkeypatch) -> None:
    joints = list(JOINT_PATHS)
    joints[-1] = "torso/r_thigh/r_shank/l_foot"
    set_joints(run, joints)
    assert_named(run, "walkcap:JointNames", prims.SKELETON, capsys, monkeypatch, "not unique (l_foot)")


@pytest.mark.parametrize("edit, message", [
    (lambda lay: (setattr(lay, "timeCodesPerSecond", 24.0), setattr(lay, "framesPerSecond", 24.0)),
     "differs from the root's 30: USD silently rescales"),
    (lambda lay: lay.ClearTimeCodesPerSecond(), "no timeCodesPerSecond"),
], ids=["24-in-30", "unset"])
def test_sublayer_time_codes_per_second(run: Path, capsys, monkeypatch, edit, message) -> None:
    lay = layer(run, SHOT)
    edit(lay)
    lay.Save()
    assert_named(run, "walkcap:LayerMetadata", str(run / SHOT), capsys, monkeypatch, message)


def set_bg_texture(run: Path, asset: str) -> None:
    attr_spec(run, SHOT, BG_FILE).default = Sdf.AssetPath(asset)
    layer(run, SHOT).Save()


def test_unanchored_texture_path(run: Path, capsys, monkeypatch) -> None:
    set_bg_texture(run, "textures/background.png")
    assert_named(run, "walkcap:AssetPaths", BG_FILE, capsys, monkeypatch, "not anchored")


@pytest.mark.parametrize("form, why", [
    ("dotdot", "outside the run directory"), ("absolute", "is absolute"), ("file-uri", "has a scheme"),
    ("symlink-out", "outside the run directory"), ("backslash", "backslashes"), ("unc", "backslashes"),
    ("non-ascii", "non-ASCII"),
])
def test_asset_path_outside_the_run_directory(run: Path, tmp_path: Path, capsys, monkeypatch, form: str,
                                              why: str) -> None:
    outside = tmp_path / "x.png"  # exists, so only confinement can fail
    shutil.copy(run / "textures/background.png", outside)
    if form == "symlink-out":
        os.symlink(outside, run / "textures/evil.png")
    asset = {
        "dotdot": "../../x.png",  # from run/layers/: run/.. = tmp_path
        "absolute": str(outside),
        "file-uri": f"file://{outside}",
        "symlink-out": "../textures/evil.png",
        "backslash": "..\\..\\x.png",
        "unc": "\\\\host\\share\\x.png",
        "non-ascii": "../textures/background\u2024png",
    }[form]
    set_bg_texture(run, asset)
    assert_named(run, "walkcap:AssetPaths", BG_FILE, capsys, monkeypatch, why)


def test_missing_default_prim(run: Path, capsys, monkeypatch) -> None:
    layer(run, ROOT).ClearDefaultPrim()
    layer(run, ROOT).Save()
    assert_named(run, "walkcap:RootMetadata", str(run / ROOT), capsys, monkeypatch, "no defaultPrim")
    assert any(f.rule == "usdValidation:StageMetadataChecker" for f in findings_of(run))


def test_constant_joint_indices(run: Path, capsys, monkeypatch) -> None:
    mesh = f"{prims.GEOM}/l_forearm"
    for name, value in (("jointIndices", Vt.IntArray([3])), ("jointWeights", Vt.FloatArray([1.0]))):
        spec = attr_spec(run, MODEL, f"{mesh}.primvars:skel:{name}")
        spec.SetInfo("interpolation", "constant")
        spec.default = value
    layer(run, MODEL).Save()
    assert_named(run, "walkcap:RigidBinding", mesh, capsys, monkeypatch, "constant interpolation")


def test_joint_before_its_parent(run: Path, capsys, monkeypatch) -> None:
    joints = list(JOINT_PATHS)
    joints[0], joints[1] = joints[1], joints[0]
    set_joints(run, joints)
    assert_named(run, "walkcap:JointNames", prims.SKELETON, capsys, monkeypatch, "comes before its parent 'torso'")


def test_negative_determinant_bind(run: Path, capsys, monkeypatch) -> None:
    mirror = Gf.Matrix4d(Gf.Vec4d(-1, 1, 1, 1))
    edit_array(run, MODEL, f"{prims.SKELETON}.bindTransforms",
               lambda ms: [mirror * m if i == 2 else m for i, m in enumerate(ms)])
    assert_named(run, "walkcap:RestBind", prims.SKELETON, capsys, monkeypatch, "negative determinant")


def test_missing_gait_api(run: Path, capsys, monkeypatch) -> None:
    layer(run, SHOT).GetPrimAtPath(prims.WALKER).ClearInfo("apiSchemas")
    layer(run, SHOT).Save()
    assert_named(run, "walkcap:GaitSchema", prims.WALKER, capsys, monkeypatch, "WalkcapGaitAPI is not applied")


def test_camera_focal_length_not_sampled(run: Path, capsys, monkeypatch) -> None:
    path = f"{prims.CAMERA}.focalLength"
    edit_samples(run, SHOT, path, lambda t, v: None)
    attr_spec(run, SHOT, path).default = 0.432
    layer(run, SHOT).Save()
    assert_named(run, "walkcap:ShotPrims", prims.CAMERA, capsys, monkeypatch, "focalLength is not time-sampled")


def test_animation_with_fewer_samples_than_frames(run: Path, capsys, monkeypatch) -> None:
    edit_samples(run, SHOT, f"{prims.ANIMATION}.translations", lambda t, v: None if t >= 9 else v)
    assert_named(run, "walkcap:AnimationSamples", prims.ANIMATION, capsys, monkeypatch, "frames 9–11 (3 of 12)")


# --------------------------------------------------------------------------------------------
# one or more cases for every other part of each rule


def _root_meta(key: str, value) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        setattr(layer(run, ROOT), key, value)
        layer(run, ROOT).Save()
    return edit


def _pseudo_info(rel: str, key: str, value) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        layer(run, rel).pseudoRoot.SetInfo(key, value)
        layer(run, rel).Save()
    return edit


def _clear_prop(rel: str, prim: str, prop: str) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        spec = layer(run, rel).GetPrimAtPath(prim)
        spec.RemoveProperty(spec.properties[prop])
        layer(run, rel).Save()
    return edit


def _set_default(rel: str, path: str, value) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        attr_spec(run, rel, path).default = value
        layer(run, rel).Save()
    return edit


def _set_type(rel: str, prim: str, type_name: str) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        spec = layer(run, rel).GetPrimAtPath(prim)
        if type_name:
            spec.typeName = type_name
        else:
            spec.ClearInfo("typeName")  # an untyped `def`
        layer(run, rel).Save()
    return edit


def _samples(rel: str, path: str, fn) -> Callable[[Path], None]:
    return lambda run: edit_samples(run, rel, path, fn)


def _array(rel: str, path: str, fn) -> Callable[[Path], None]:
    return lambda run: edit_array(run, rel, path, fn)


def _sublayer_offset(run: Path) -> None:
    layer(run, ROOT).subLayerOffsets[0] = Sdf.LayerOffset(5.0, 1.0)
    layer(run, ROOT).Save()


def _shot_kind(run: Path) -> None:
    layer(run, MODEL).GetPrimAtPath(prims.SHOT).SetInfo("kind", "component")
    layer(run, MODEL).Save()


def _no_binding(prim: str) -> Callable[[Path], None]:
    return _clear_prop(SHOT, prim, "material:binding")


def _no_skel_binding_api(run: Path) -> None:
    for rel in (MODEL, SHOT):
        layer(run, rel).GetPrimAtPath(prims.SKELETON).ClearInfo("apiSchemas")
        layer(run, rel).Save()


def _no_mesh_binding_api(run: Path) -> None:
    layer(run, MODEL).GetPrimAtPath(f"{prims.GEOM}/head").ClearInfo("apiSchemas")
    layer(run, MODEL).Save()


def _no_shot_api(run: Path) -> None:
    layer(run, SHOT).GetPrimAtPath(prims.SHOT).ClearInfo("apiSchemas")
    layer(run, SHOT).Save()


def _missing_sublayer(run: Path) -> None:
    root = layer(run, ROOT)
    root.subLayerPaths.append("./layers/nope.usda")
    root.Save()


QUAT_HALF = Gf.Quatf(0.5, 0.0, 0.0, 0.0)  # norm 0.5
HEAD = f"{prims.GEOM}/head"

CASES = [
    # LayerMetadata
    ("upAxis-Z", _pseudo_info(MODEL, "upAxis", "Z"), "walkcap:LayerMetadata", MODEL, "upAxis is 'Z'"),
    ("mpu-cm", _pseudo_info(MODEL, "metersPerUnit", 0.01), "walkcap:LayerMetadata", MODEL, "metersPerUnit is 0.01"),
    ("fps-ne-tcps", _root_meta("framesPerSecond", 25.0), "walkcap:LayerMetadata", ROOT, "framesPerSecond 25 differs"),
    ("sublayer-offset", _sublayer_offset, "walkcap:LayerMetadata", ROOT, "has offset 5"),
    # RootMetadata
    ("end-ne-frames", _root_meta("endTimeCode", 20.0), "walkcap:RootMetadata", ROOT, "must be 11"),
    ("start-1", _root_meta("startTimeCode", 1.0), "walkcap:RootMetadata", ROOT, "startTimeCode is 1"),
    ("default-prim-other", _root_meta("defaultPrim", "Other"), "walkcap:RootMetadata", ROOT, "defaultPrim is 'Other'"),
    # ShotPrims
    ("shot-kind", _shot_kind, "walkcap:ShotPrims", prims.SHOT, "kind is 'component'"),
    ("camera-not-camera", _set_type(SHOT, prims.CAMERA, "Xform"), "walkcap:ShotPrims", prims.CAMERA, "is a Xform"),
    ("camera-static", _samples(SHOT, f"{prims.CAMERA}.xformOp:transform", lambda t, v: None if t else v),
     "walkcap:ShotPrims", prims.CAMERA, "no sample at frames 1–11"),
    ("aspect", _set_default(SHOT, f"{prims.CAMERA}.verticalAperture", 0.3), "walkcap:ShotPrims", prims.CAMERA,
     "aperture aspect"),
    ("no-h-aperture", _clear_prop(SHOT, prims.CAMERA, "horizontalAperture"), "walkcap:ShotPrims", prims.CAMERA,
     "horizontalAperture is not authored"),
    ("no-clipping", _clear_prop(SHOT, prims.CAMERA, "clippingRange"), "walkcap:ShotPrims", prims.CAMERA,
     "clippingRange is not authored"),
    ("bg-no-st", _clear_prop(SHOT, prims.BACKGROUND, "primvars:st"), "walkcap:ShotPrims", prims.BACKGROUND,
     "no `primvars:st`"),
    ("bg-no-material", _no_binding(prims.BACKGROUND), "walkcap:ShotPrims", prims.BACKGROUND, "no bound material"),
    ("bg-untextured", _clear_prop(SHOT, f"{prims.BACKGROUND_MATERIAL}/PreviewSurface", "inputs:diffuseColor"),
     "walkcap:ShotPrims", prims.BACKGROUND_MATERIAL, "no colour texture"),
    ("bg-missing", _set_type(SHOT, prims.BACKGROUND, "Xform"), "walkcap:ShotPrims", prims.BACKGROUND, "is a Xform"),
    ("bg-no-uv-reader", _clear_prop(SHOT, f"{prims.BACKGROUND_MATERIAL}/Texture", "inputs:st"), "walkcap:ShotPrims",
     f"{prims.BACKGROUND_MATERIAL}/Texture", "not connected to a UsdPrimvarReader_float2"),
    # SkelStructure
    ("walker-xform", _set_type(MODEL, prims.WALKER, "Xform"), "walkcap:SkelStructure", prims.WALKER, "SkelRoot"),
    ("no-anim-source", _clear_prop(SHOT, prims.SKELETON, "skel:animationSource"), "walkcap:SkelStructure",
     prims.SKELETON, "no skel:animationSource"),
    ("anim-untyped", _set_type(SHOT, prims.ANIMATION, ""), "walkcap:SkelStructure", prims.ANIMATION, "SkelAnimation"),
    ("skel-no-binding-api", _no_skel_binding_api, "walkcap:SkelStructure", prims.SKELETON, "lacks SkelBindingAPI"),
    ("geom-xform-ok-but-part-missing", _set_type(MODEL, HEAD, "Xform"), "walkcap:SkelStructure", HEAD,
     "part mesh is a Xform"),
    # JointNames
    ("joint-names-missing", _clear_prop(MODEL, prims.SKELETON, "jointNames"), "walkcap:JointNames", prims.SKELETON,
     "jointNames is not authored"),
    ("joint-names-differ", _array(MODEL, f"{prims.SKELETON}.jointNames", lambda v: v[:-1] + ["foot"]),
     "walkcap:JointNames", prims.SKELETON, "first difference at index 11"),
    ("joint-missing", lambda run: set_joints(run, list(JOINT_PATHS[:-1])), "walkcap:JointNames", prims.SKELETON,
     "missing ['torso/r_thigh/r_shank/r_foot']"),
    ("joint-order", lambda run: set_joints(run, [JOINT_PATHS[0], *JOINT_PATHS[6:], *JOINT_PATHS[1:6]]),
     "walkcap:JointNames", prims.SKELETON, "another order"),
    # AnimationSamples
    ("anim-joints-differ", _array(SHOT, f"{prims.ANIMATION}.joints", lambda v: v[:-1]), "walkcap:AnimationSamples",
     prims.ANIMATION, "differ from the Skeleton's"),
    ("short-array", _samples(SHOT, f"{prims.ANIMATION}.translations", lambda t, v: Vt.Vec3fArray(list(v)[:-1]) if t == 2
                             else v), "walkcap:AnimationSamples", prims.ANIMATION, "does not have 12 values"),
    ("nan", _samples(SHOT, f"{prims.ANIMATION}.translations",
                     lambda t, v: Vt.Vec3fArray([Gf.Vec3f(float("nan"), 0, 0)] + list(v)[1:]) if t == 3 else v),
     "walkcap:AnimationSamples", prims.ANIMATION, "NaN or infinite values at frame 3"),
    ("non-unit-quat", _samples(SHOT, f"{prims.ANIMATION}.rotations",
                               lambda t, v: Vt.QuatfArray([QUAT_HALF] + list(v)[1:]) if t == 4 else v),
     "walkcap:AnimationSamples", prims.ANIMATION, "not unit quaternions at frame 4"),
    ("negative-scale", _samples(SHOT, f"{prims.ANIMATION}.scales",
                                lambda t, v: Vt.Vec3hArray([Gf.Vec3h(-1, 1, 1)] + list(v)[1:])),
     "walkcap:AnimationSamples", prims.ANIMATION, "zero or negative"),
    # RestBind
    ("no-rest", _clear_prop(MODEL, prims.SKELETON, "restTransforms"), "walkcap:RestBind", prims.SKELETON,
     "restTransforms is not authored"),
    ("bind-ne-rest", _array(MODEL, f"{prims.SKELETON}.bindTransforms",
                            lambda ms: [Gf.Matrix4d(m).SetTranslateOnly(m.ExtractTranslation() + Gf.Vec3d(0, 0.01, 0))
                                        if i == 5 else m for i, m in enumerate(ms)]),
     "walkcap:RestBind", prims.SKELETON, "not restTransforms concatenated"),
    ("rest-scaled", _array(MODEL, f"{prims.SKELETON}.restTransforms",
                           lambda ms: [Gf.Matrix4d(Gf.Vec4d(2, 2, 2, 1)) * m if i == 1 else m
                                       for i, m in enumerate(ms)]),
     "walkcap:RestBind", prims.SKELETON, "not orthonormal"),
    # RigidBinding
    ("weights-half", _array(MODEL, f"{HEAD}.primvars:skel:jointWeights", lambda v: [0.5] * len(v)),
     "walkcap:RigidBinding", HEAD, "not all 1"),
    ("indices-short", _array(MODEL, f"{HEAD}.primvars:skel:jointIndices", lambda v: v[:-1]),
     "walkcap:RigidBinding", HEAD, "author one per point"),
    ("wrong-joint", _array(MODEL, f"{HEAD}.primvars:skel:jointIndices", lambda v: [0] * len(v)),
     "walkcap:RigidBinding", HEAD, "not its own joint torso/head"),
    ("geom-bind-transform", _set_default(MODEL, f"{HEAD}.primvars:skel:geomBindTransform",
                                         Gf.Matrix4d(1).SetTranslate(Gf.Vec3d(0, 1, 0))),
     "walkcap:RigidBinding", HEAD, "geomBindTransform is not identity"),
    ("mesh-no-binding-api", _no_mesh_binding_api, "walkcap:RigidBinding", HEAD, "lacks SkelBindingAPI"),
    ("mesh-no-skeleton-rel", _clear_prop(MODEL, HEAD, "skel:skeleton"), "walkcap:RigidBinding", HEAD,
     "skel:skeleton targets []"),
    ("element-size-2", lambda run: (attr_spec(run, MODEL, f"{HEAD}.primvars:skel:jointIndices").SetInfo(
        "elementSize", 2), layer(run, MODEL).Save()), "walkcap:RigidBinding", HEAD, "elementSize is 2"),
    # GaitSchema
    ("no-shot-api", _no_shot_api, "walkcap:GaitSchema", prims.SHOT, "WalkcapShotAPI is not applied"),
    ("shot-fps", _set_default(SHOT, f"{prims.SHOT}.walkcap:shot:fps", 25.0), "walkcap:GaitSchema", prims.SHOT,
     "timeCodesPerSecond (30)"),
    ("no-resolution", _clear_prop(SHOT, prims.SHOT, "walkcap:shot:resolution"), "walkcap:GaitSchema", prims.SHOT,
     "resolution is not authored"),
    ("pose-out-of-range", _samples(SHOT, f"{prims.WALKER}.walkcap:gait:pose", lambda t, v: 1.5 if t == 2 else v),
     "walkcap:GaitSchema", prims.WALKER, "outside [0, 1) at frame 2"),
    # MeshTopology
    ("no-faces", _clear_prop(MODEL, HEAD, "faceVertexIndices"), "walkcap:MeshTopology", HEAD, "mesh has no faces"),
    ("counts-mismatch", _array(MODEL, f"{HEAD}.faceVertexCounts", lambda v: v[:-1]), "walkcap:MeshTopology", HEAD,
     "faceVertexCounts sum to"),
    # PartMaterials: a textured part without UVs
    ("part-no-st", _clear_prop(MODEL, HEAD, "primvars:st"), "walkcap:PartMaterials", HEAD, "no `primvars:st`"),
    # AssetPaths
    ("texture-missing", lambda run: set_bg_texture(run, "../textures/nope.png"), "walkcap:AssetPaths", BG_FILE,
     "names no file"),
    ("sublayer-missing", _missing_sublayer, "walkcap:AssetPaths", ROOT, "'./layers/nope.usda' names no file"),
]


@pytest.mark.parametrize("edit, rule, where, message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_rule_catches(run: Path, capsys, monkeypatch, edit, rule: str, where: str, message: str) -> None:
    edit(run)
    path = str(run / where) if where.endswith(".usda") else where
    assert_named(run, rule, path, capsys, monkeypatch, message)


WARNING_CASES = [
    ("no-extent", _clear_prop(MODEL, HEAD, "extent"), "walkcap:Extents", HEAD, "no extent"),
    ("part-untextured", _no_binding(HEAD), "walkcap:PartMaterials", HEAD, "no bound material"),
    ("anchor-out-of-range", _set_default(SHOT, f"{prims.WALKER}.walkcap:gait:anchorFrames", Vt.IntArray([0, 40])),
     "walkcap:GaitSchema", prims.WALKER, "outside 0..11"),
    ("aperture-mm", lambda run: (_set_default(SHOT, f"{prims.CAMERA}.horizontalAperture", 36.0)(run),
                                 _set_default(SHOT, f"{prims.CAMERA}.verticalAperture", 27.0)(run),
                                 _samples(SHOT, f"{prims.CAMERA}.focalLength", lambda t, v: 43.2)(run)),
     "walkcap:ShotPrims", prims.CAMERA, "tenths of a scene unit"),
    ("subdivided", _clear_prop(MODEL, HEAD, "subdivisionScheme"), "walkcap:MeshTopology", HEAD, "catmullClark"),
    ("scaled-joint", _samples(SHOT, f"{prims.ANIMATION}.scales",
                              lambda t, v: Vt.Vec3hArray([Gf.Vec3h(1.5, 1, 1)] + list(v)[1:])),
     "walkcap:AnimationSamples", prims.ANIMATION, "stretched"),
]


@pytest.mark.parametrize("edit, rule, where, message", [c[1:] for c in WARNING_CASES],
                         ids=[c[0] for c in WARNING_CASES])
def test_warning_passes_but_fails_strict(run: Path, capsys, monkeypatch, edit, rule, where, message) -> None:
    edit(run)
    f = assert_named(run, rule, where, capsys, monkeypatch, message, severity="warning")
    assert [x for x in findings_of(run) if x.severity == "error"] == []
    code, out, err = check([str(run / ROOT), "--strict"], capsys, monkeypatch)
    assert code == 4 and str(f) in out and "--strict" in err


def test_uncommon_frame_rate_is_a_warning(tmp_path: Path, capsys, monkeypatch) -> None:
    run = tmp_path / "run"
    make_stage(run, frames=6, fps=17.0)
    fs = findings_of(run)
    assert [(f.rule, f.severity) for f in fs] == [("walkcap:LayerMetadata", "warning")]
    assert "not a common video frame rate" in fs[0].message
    assert check([str(run / ROOT)], capsys, monkeypatch)[0] == 0
    assert check([str(run / ROOT), "--strict"], capsys, monkeypatch)[0] == 4


def test_findings_are_collected_not_stopped_at_the_first(run: Path) -> None:
    layer(run, ROOT).ClearDefaultPrim()
    layer(run, ROOT).Save()
    set_bg_texture(run, "/etc/hosts")
    _clear_prop(SHOT, prims.ANIMATION, "scales")(run)
    rules = {f.rule for f in findings_of(run) if f.severity == "error"}
    assert {"walkcap:RootMetadata", "walkcap:AssetPaths", "walkcap:AnimationSamples"} <= rules


# --------------------------------------------------------------------------------------------
# partial stages, the API, the CLI's other paths


def test_walker_only_stage_passes_partial_but_not_full(run: Path) -> None:
    """A stage made of the model layer alone: no camera, background, animation or shot info."""
    root = Sdf.Layer.CreateNew(str(run / "model_only.usda"))
    set_root_metadata(root, 30.0, FRAMES)
    root.subLayerPaths = ["./layers/model.usda"]
    root.Save()
    partial = validate_stage(run / "model_only.usda", partial=True)
    assert [f for f in partial if f.severity == "error"] == []
    assert {f.rule for f in partial} <= {"walkcap:PartMaterials", "walkcap:Extents"}
    full = {(f.rule, f.path) for f in validate_stage(run / "model_only.usda") if f.severity == "error"}
    assert ("walkcap:ShotPrims", prims.CAMERA) in full
    assert ("walkcap:SkelStructure", prims.ANIMATION) in full
    assert ("walkcap:GaitSchema", prims.SHOT) in full


def test_partial_still_checks_what_is_present(run: Path) -> None:
    _clear_prop(SHOT, prims.ANIMATION, "scales")(run)
    assert any(f.rule == "walkcap:AnimationSamples" for f in validate_stage(run / ROOT, partial=True))


def test_raise_on_errors(run: Path) -> None:
    raise_on_errors(findings_of(run))  # nothing to raise
    warn = [Finding("walkcap:Extents", "warning", HEAD, "mesh has no extent")]
    raise_on_errors(warn)
    with pytest.raises(ValidationFailed, match="walkcap:Extents at /Shot/Walker/Geom/head"):
        raise_on_errors(warn, strict=True)
    _clear_prop(SHOT, prims.ANIMATION, "scales")(run)
    fs = findings_of(run)
    with pytest.raises(ValidationFailed) as info:
        raise_on_errors(fs)
    assert info.value.exit_code == 4
    assert str(info.value).startswith(f"walkcap:AnimationSamples at {prims.ANIMATION}.scales")
    assert info.value.findings == [f for f in fs if f.severity == "error"]


def test_json_report(run: Path, capsys, monkeypatch) -> None:
    code, out, _ = check([str(run / ROOT), "--json"], capsys, monkeypatch)
    report = json.loads(out)
    assert code == 0 and report["ok"] and report["findings"] == [] and report["exit_code"] == 0
    _clear_prop(SHOT, prims.ANIMATION, "scales")(run)
    code, out, _ = check([str(run / ROOT), "--json"], capsys, monkeypatch)
    report = json.loads(out)
    assert code == 4 and not report["ok"] and report["errors"] >= 1
    assert {"rule": "walkcap:AnimationSamples", "severity": "error", "path": f"{prims.ANIMATION}.scales"}.items() \
        <= report["findings"][0].items()


@pytest.mark.parametrize("content", [b"#usda 1.0\ndef Xform \"Shot\" {\n  float x = [\n", b"\x00\x01garbage",
                                     b"PXR-USDC\x00\x00\x00\x00"], ids=["truncated-usda", "garbage", "bad-usdc"])
def test_unparsable_file_exits_3_with_one_line(tmp_path: Path, capsys, monkeypatch, content: bytes) -> None:
    bad = tmp_path / ("bad.usdc" if content.startswith(b"PXR") else "bad.usda")
    bad.write_bytes(content)
    code, out, err = check([str(bad)], capsys, monkeypatch)
    assert code == 3 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and str(bad) in err
    code, out, err = check([str(bad), "--json"], capsys, monkeypatch)
    assert code == 3 and json.loads(out)["exit_code"] == 3 and len(err.strip().splitlines()) == 1


def test_missing_file_exits_3(tmp_path: Path, capsys, monkeypatch) -> None:
    code, _, err = check([str(tmp_path / "nope.usda")], capsys, monkeypatch)
    assert code == 3 and "no such USD file" in err


def test_usage_error_exits_2(capsys, monkeypatch) -> None:
    monkeypatch.setattr(cli, "COMMANDS", {"check": cli.COMMANDS["check"]})
    with pytest.raises(SystemExit) as info:
        cli.main(["check"])
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        cli.main(["check", "x.usda", "--bogus"])
    assert info.value.code == 2


def test_hostile_value_types_do_not_crash_the_check(run: Path) -> None:
    """Values of an unexpected type are reported, never a traceback."""
    model = layer(run, MODEL)
    spec = model.GetPrimAtPath(HEAD)
    model.GetAttributeAtPath(f"{HEAD}.primvars:skel:jointIndices").default = None
    Sdf.AttributeSpec(spec, "primvars:skel:jointIndices_x", Sdf.ValueTypeNames.String)
    model.GetAttributeAtPath(f"{prims.SKELETON}.bindTransforms").default = Vt.Matrix4dArray([Gf.Matrix4d(1)] * 3)
    model.Save()
    fs = findings_of(run)
    assert any(f.rule == "walkcap:RestBind" and "3 matrices for 12" in f.message for f in fs)
    assert not any("could not be checked" in f.message for f in fs), "\n".join(map(str, fs))


def test_rule_order_matches_output_and_lines_are_parseable(run: Path, capsys, monkeypatch) -> None:
    _clear_prop(SHOT, prims.ANIMATION, "scales")(run)
    _clear_prop(MODEL, HEAD, "extent")(run)
    code, out, _ = check([str(run / ROOT)], capsys, monkeypatch)
    assert code == 4
    parsed = [ln.split("  ", 2) for ln in out.splitlines()]
    assert all(len(p) == 3 and p[0].split(" ")[0] in ("ERROR", "WARNING") for p in parsed)
    rules = [p[0].split(" ")[1] for p in parsed]
    assert rules.index("walkcap:AnimationSamples") < rules.index("walkcap:Extents")  # RULES order
