"""`walkcap package`: a flattened, self-contained, confined .usdz, or nothing at all."""

import zipfile

from pxr import Sdf, Usd

from pipeline.cli import main
from tests.support.stages import make_stage


def test_package_is_flat_self_contained_and_valid(tmp_path):
    root = make_stage(tmp_path / "run", frames=6)
    out = tmp_path / "walker.usdz"
    assert main(["package", str(root), "-o", str(out)]) == 0
    with zipfile.ZipFile(out) as zf:
        names = zf.namelist()
        assert names[0] == "walker.usdc" and all(i.compress_type == zipfile.ZIP_STORED for i in zf.infolist())
    assert sorted(n for n in names if n.startswith("textures/")) == sorted(
        f"textures/{p.name}" for p in (tmp_path / "run" / "textures").iterdir())
    stage = Usd.Stage.Open(str(out))
    assert len(stage.GetRootLayer().subLayerPaths) == 0  # flattened
    assert stage.GetPrimAtPath("/Shot/Walker/Skel/Anim")
    assert main(["check", str(out)]) == 0


def test_package_refuses_assets_outside_the_run_directory_and_leaves_nothing(tmp_path):
    root = make_stage(tmp_path / "run", frames=4)
    (tmp_path / "secret.png").write_bytes((tmp_path / "run" / "textures" / "torso.png").read_bytes())
    layer = Sdf.Layer.FindOrOpen(str(tmp_path / "run" / "layers" / "shot.usda"))
    attr = layer.GetAttributeAtPath("/Shot/Walker/Looks/torso_material/Texture.inputs:file")
    attr.default = Sdf.AssetPath("../../secret.png")
    layer.Save()
    out = tmp_path / "walker.usdz"
    assert main(["package", str(root), "-o", str(out)]) == 3
    assert not out.exists() and not list(tmp_path.glob(".walkcap-tmp-*"))
