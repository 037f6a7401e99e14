"""The Mitsuba scene: the plain dict (no rendering), UV orientation, the unlit round trip, and
winding (front faces, leftHanded meshes, double-sided meshes, the walker seen from behind)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

from pipeline.camera_model import CameraTrack, look_at
from pipeline.colourspace import linear_to_srgb8, srgb8_to_linear
from pipeline.errors import UsageError
from pipeline.images import write_linear_exr
from pipeline.usd.materials import author_texture_material, bind_material
from pipeline.usd.stage import open_stage
from renders import variants
from renders.render import render_frames
from renders.scene import (
    camera_params,
    emitter_dict,
    load_scene,
    mesh_layout,
    scene_dict,
)
from renders.shot_reader import ShotData, Surface, flat_texture, read_shot
from tests.support.stages import make_stage
from tests.test_render_helpers import (
    facing_square,
    fast_variants,
    new_stage,
    quad,
    save,
    texture_material,
)

QUAD_ST = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _front_camera(width=96, height=72, focal=110.0, eye=(0.0, 0.0, 4.0), target=(0.0, 0.0, 0.0)) -> CameraTrack:
    return CameraTrack(width, height, look_at(np.array(eye), np.array(target))[None], np.array([focal]),
                       width / 2.0, height / 2.0)


# -- the dict ---------------------------------------------------------------------------------


def test_sensor_follows_the_design_formulas():
    track = CameraTrack(160, 120, look_at(np.array([1.0, 2.0, 5.0]), np.zeros(3))[None], np.array([192.0]), 70.0, 66.0)
    p = camera_params(track, 0)
    h_ap, v_ap = track.h_aperture, track.v_aperture
    focal = track.focal_length_usd()[0]
    h_off, v_off = track.aperture_offsets_usd()
    assert p["fov"] == pytest.approx(math.degrees(2 * math.atan(h_ap / (2 * focal))))
    assert p["principal_point_offset_x"] == pytest.approx(h_off / h_ap)
    assert p["principal_point_offset_y"] == pytest.approx(-v_off / v_ap)
    np.testing.assert_allclose(p["to_world"], track.cam_to_world[0] @ np.diag([-1.0, 1, -1, 1]))
    # In pixels: the offsets are where (cx, cy) sits relative to the centre, Mitsuba's x flipped.
    assert p["principal_point_offset_x"] == pytest.approx((80 - 70) / 160)
    assert p["principal_point_offset_y"] == pytest.approx(-(66 - 60) / 120)


def test_scene_dict_is_plain_data_with_flipped_v_and_deindexed_meshes():
    track = _front_camera()
    pts = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    tris = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    surface = Surface("/Shot/Q", pts, tris, QUAD_ST[tris].astype(np.float32), flat_texture((10, 20, 30)),
                      np.eye(4)[None])
    d = scene_dict(ShotData("x.usda", range(1), track, (surface,)), 0)
    assert d["integrator"] == {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1}
    assert d["sensor"]["film"]["rfilter"] == {"type": "box"}
    assert d["sensor"]["fov_axis"] == "x"
    mesh = d["mesh000"]
    assert mesh["type"] == "walkcap_mesh" and mesh["name"] == "/Shot/Q"
    assert mesh["positions"].shape == (6, 3) and mesh["faces"].tolist() == [[0, 1, 2], [3, 4, 5]]
    np.testing.assert_allclose(mesh["texcoords"][:3], [[0, 1], [1, 1], [1, 0]])  # v_mitsuba = 1 - v_usd
    radiance = mesh["emitter"]["radiance"]
    assert mesh["emitter"]["type"] == "area" and radiance["raw"] is False and radiance["wrap_mode"] == "clamp"
    assert emitter_dict(flat_texture())["radiance"]["data"].dtype == np.uint8


def test_sampler_is_chosen_by_name(tmp_path):
    track = _front_camera()
    pts = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    tris = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    surface = Surface("/Shot/Q", pts, tris, QUAD_ST[tris].astype(np.float32), flat_texture((10, 20, 30)),
                      np.eye(4)[None])
    shot = ShotData("x.usda", range(1), track, (surface,))
    assert scene_dict(shot, 0)["sensor"]["sampler"]["type"] == "independent"
    assert scene_dict(shot, 0, "multijitter")["sensor"]["sampler"]["type"] == "multijitter"
    stage, layer = new_stage(tmp_path, track)
    quad(stage, "/Shot/Card", pts, QUAD_ST)
    path = save(stage, layer)
    with pytest.raises(UsageError, match="unknown sampler 'halton'; valid: independent, multijitter"):
        render_frames(path, frames=range(1), spp=1, variant="scalar_rgb", sampler="halton")
    job = render_frames(path, frames=range(1), spp=4, variant="scalar_rgb", sampler="multijitter")
    assert job.settings()["sampler"] == "multijitter"
    (_, image), = list(job)
    assert image.shape == (72, 96, 3) and np.isfinite(image).all()


def test_double_sided_mesh_gets_a_reversed_copy_set_back_along_its_normal():
    pts = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    tris = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    s = Surface("/Q", pts, tris, QUAD_ST[tris].astype(np.float32), flat_texture(), np.eye(4)[None], double_sided=True)
    layout = mesh_layout(s)
    assert layout.positions.shape == (12, 3)
    back = layout.positions[6:].reshape(2, 3, 3)
    n = np.cross(back[:, 1] - back[:, 0], back[:, 2] - back[:, 0])
    assert (n[:, 2] < 0).all() and (back[:, :, 2] < 0).all() and (back[:, :, 2] > -1e-3).all()


# -- rendering --------------------------------------------------------------------------------


def _render_one(path, variant="scalar_rgb", spp=8, size=None):
    (_, image), = list(render_frames(path, frames=range(1), spp=spp, variant=variant, size=size))
    return image


@pytest.mark.parametrize("variant", fast_variants())
def test_uv_orientation_top_left_texel_shows_at_the_quads_top_left(tmp_path, variant):
    track = _front_camera()
    stage, layer = new_stage(tmp_path, track)
    corners = np.array([[-1.0, -0.75, 0], [1.0, -0.75, 0], [1.0, 0.75, 0], [-1.0, 0.75, 0]])  # BL BR TR TL
    mesh = quad(stage, "/Shot/Card", corners, QUAD_ST)
    texels = np.array([[[255, 0, 0], [0, 255, 0]],      # image row 0: top-left red, top-right green
                       [[0, 0, 255], [255, 255, 255]]], np.uint8)  # bottom-left blue, bottom-right white
    texture_material(stage, tmp_path, "card", texels, mesh.GetPrim())
    image = linear_to_srgb8(_render_one(save(stage, layer), variant))
    px, _ = track.project(corners, 0)
    bl, br, tr, tl = px
    centre = px.mean(0)

    def near(corner):  # 15 % of the way from a corner to the centre: inside the corner texel
        x, y = corner + 0.15 * (centre - corner)
        return image[int(y), int(x)].astype(int)

    assert tl[0] < tr[0] and tl[1] < bl[1]  # the card is upright in the image
    np.testing.assert_allclose(near(tl), [255, 0, 0], atol=2)
    np.testing.assert_allclose(near(tr), [0, 255, 0], atol=2)
    np.testing.assert_allclose(near(bl), [0, 0, 255], atol=2)
    np.testing.assert_allclose(near(br), [255, 255, 255], atol=2)


@pytest.mark.parametrize("variant", fast_variants())
def test_unlit_round_trip_code_values_come_back_within_one(tmp_path, variant):
    """Flat textures of known code values fill the screen in four cards; each renders back
    to its code value (after sRGB encoding) within 1, and to its linear value."""
    track = _front_camera()
    stage, layer = new_stage(tmp_path, track)
    colours = [(0, 1, 2), (17, 64, 128), (200, 254, 255), (119, 120, 121)]
    cells = [(-1, 0), (0, 0), (-1, -1), (0, -1)]
    for i, ((cx, cy), colour) in enumerate(zip(cells, colours)):
        corners = np.array([[cx, cy, 0], [cx + 1, cy, 0], [cx + 1, cy + 1, 0], [cx, cy + 1, 0]], float) * 2.0
        mesh = quad(stage, f"/Shot/Card{i}", corners, QUAD_ST)
        texture_material(stage, tmp_path, f"flat{i}", np.full((2, 2, 3), colour, np.uint8), mesh.GetPrim())
    linear = _render_one(save(stage, layer), variant)
    codes = linear_to_srgb8(linear)
    h, w = codes.shape[:2]
    probes = [(w // 4, h // 4), (3 * w // 4, h // 4), (w // 4, 3 * h // 4), (3 * w // 4, 3 * h // 4)]
    for (x, y), colour in zip(probes, colours):
        patch = codes[y - 5:y + 5, x - 5:x + 5].reshape(-1, 3).astype(int)
        assert np.abs(patch - colour).max() <= 1, (colour, patch[0])
        np.testing.assert_allclose(linear[y, x], srgb8_to_linear(np.array(colour, np.uint8)), atol=2e-3)


@pytest.mark.parametrize("variant", fast_variants())
def test_no_light_is_reflected_between_emitting_surfaces(tmp_path, variant):
    """A white card hangs in front of a dark wall, facing it: the wall's pixels stay exactly its
    texel value (the integrator adds no light the wall would reflect from the card)."""
    track = _front_camera()
    stage, layer = new_stage(tmp_path, track)
    wall = np.array([[-3.0, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]])
    card = np.array([[-0.3, 0.3, 0.4], [0.3, 0.3, 0.4], [0.3, -0.3, 0.4], [-0.3, -0.3, 0.4]])  # faces -z
    dark = (40, 40, 40)
    texture_material(stage, tmp_path, "dark", np.full((2, 2, 3), dark, np.uint8),
                     quad(stage, "/Shot/Wall", wall, QUAD_ST).GetPrim())
    texture_material(stage, tmp_path, "white", np.full((2, 2, 3), 255, np.uint8),
                     quad(stage, "/Shot/Card", card, QUAD_ST).GetPrim())
    linear = _render_one(save(stage, layer), variant)
    h, w = linear.shape[:2]
    assert linear[h // 2, w // 2].max() < 1e-6  # the card's back: black, and it hides the wall
    ring = np.concatenate([linear[:h // 6].reshape(-1, 3), linear[-h // 6:].reshape(-1, 3)])
    # Reflected light from the card would add ~1e-2 here; float rounding of the samples' mean ~1e-9.
    np.testing.assert_allclose(ring, np.broadcast_to(srgb8_to_linear(np.array(dark, np.uint8)), ring.shape),
                               rtol=0, atol=1e-6)


def test_linear_exr_texture_renders_its_linear_values(tmp_path):
    track = _front_camera()
    stage, layer = new_stage(tmp_path, track)
    mesh = quad(stage, "/Shot/Card", np.array([[-3.0, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]]), QUAD_ST)
    (tmp_path / "textures").mkdir()
    value = np.array([0.02, 0.5, 1.75], np.float32)  # linear, one above 1
    write_linear_exr(tmp_path / "textures" / "lin.exr", np.broadcast_to(value, (4, 4, 3)))
    UsdGeom.Scope.Define(stage, "/Shot/Looks")
    bind_material(mesh.GetPrim(), author_texture_material(stage, "/Shot/Looks/lin", "../textures/lin.exr", "raw"))
    image = _render_one(save(stage, layer))
    np.testing.assert_allclose(image[36, 48], value, rtol=2e-3)


@pytest.mark.parametrize("variant", fast_variants())
def test_winding_front_faces_lefthanded_meshes_and_double_sided_meshes(tmp_path, variant):
    """Left card: rightHanded, counter-clockwise from the camera (its front). Middle card: the
    same corners authored clockwise with orientation leftHanded (also its front). Right card:
    clockwise, rightHanded, doubleSided: the camera sees its back, which must still show."""
    track = _front_camera(width=120, height=48, focal=120.0)
    stage, layer = new_stage(tmp_path, track)

    def card(x):
        return np.array([[x - 0.45, -0.45, 0], [x + 0.45, -0.45, 0], [x + 0.45, 0.45, 0], [x - 0.45, 0.45, 0]])

    quad(stage, "/Shot/Front", card(-1.1), QUAD_ST)
    quad(stage, "/Shot/LeftHanded", card(0.0)[::-1], QUAD_ST[::-1], orientation="leftHanded")
    quad(stage, "/Shot/Back", card(1.1)[::-1], QUAD_ST[::-1], double_sided=True)
    image = _render_one(save(stage, layer), variant)
    for x_world in (-1.1, 0.0, 1.1):
        (x, y), = track.project(np.array([[x_world, 0.0, 0.0]]), 0)[0]
        assert image[int(y), int(x)].min() == pytest.approx(srgb8_to_linear(np.uint8(128)), rel=1e-3), x_world
    # A one-sided card seen from behind shows nothing (no light, no shading: black).
    stage2, layer2 = new_stage(tmp_path / "b", track)
    quad(stage2, "/Shot/Away", card(0.0)[::-1], QUAD_ST[::-1])
    assert _render_one(save(stage2, layer2), variant).max() == 0.0


@pytest.mark.parametrize("variant", fast_variants())
def test_walker_parts_show_their_texture_from_either_side(tmp_path, variant):
    """The walker's parts are closed with outward normals: seen from its other side (the side a
    side-view camera never sees), every part still shows its texture. With a wrong winding the
    one-sided emitters would face inwards and the part would render black."""
    shot = read_shot(open_stage(make_stage(tmp_path, frames=1)), range(1), 160, 120)
    mi = variants.activate(variant)
    parts = [s for s in shot.surfaces if s.joint is not None]
    assert len(parts) == 12
    # The stage's camera is at +Z; the second one is at -Z, between the walker and the background.
    for eye in ((0.0, 1.0, 6.0), (-1.0, 1.0, -2.5)):
        track = CameraTrack(160, 120, look_at(np.array(eye), np.array([-1.0, 0.85, 0.0]))[None],
                            np.array([110.0]), 80.0, 60.0)
        for part in parts:
            scene = load_scene(scene_dict(ShotData(shot.stage_path, range(1), track, (part,)), 0))
            image = np.asarray(mi.render(scene, spp=4, seed=0))
            px, depth = track.project(part.world_points(0), 0)
            assert (depth > 0).all() and (px > 0).all() and (px < [160, 120]).all(), part.path
            box = np.ptp(px, axis=0)
            lit = image.max(axis=2) > 0.01
            assert lit.sum() >= 0.3 * box[0] * box[1], (part.path, eye, int(lit.sum()), box)


def test_flat_grey_for_a_mesh_without_texture(tmp_path):
    track = _front_camera()
    stage, layer = new_stage(tmp_path, track)
    quad(stage, "/Shot/Plain", np.array([[-3.0, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]]))
    shot = read_shot(open_stage(save(stage, layer)), range(1), 96, 72)
    assert shot.surface("/Shot/Plain").texture.source.startswith("flat grey")
    image = _render_one(save(stage, layer))
    assert linear_to_srgb8(image[36, 48]).tolist() == [128, 128, 128]


def test_invisible_frames_hide_a_mesh(tmp_path):
    track = CameraTrack(64, 48, np.repeat(look_at(np.array([0.0, 0, 4]), np.zeros(3))[None], 3, 0),
                        np.array([70.0, 70.0, 70.0]), 32.0, 24.0)
    stage, layer = new_stage(tmp_path, track)
    mesh = quad(stage, "/Shot/Blink", np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]), QUAD_ST)
    vis = mesh.CreateVisibilityAttr()
    for k, v in enumerate(["inherited", "invisible", "inherited"]):
        vis.Set(v, Usd.TimeCode(k))
    path = save(stage, layer)
    for variant in fast_variants():
        images = dict(render_frames(path, spp=2, variant=variant))
        assert images[0][24, 32].max() > 0 and images[2][24, 32].max() > 0
        assert images[1].max() == 0.0


def test_moving_camera_over_a_static_scene_updates_per_frame(tmp_path):
    """A pan across a card: the card's centre moves by the projected amount each frame."""
    eyes = [np.array([x, 0.0, 4.0]) for x in (-0.3, 0.0, 0.3)]
    track = CameraTrack(64, 48, np.stack([look_at(e, e - [0, 0, 1.0]) for e in eyes]), np.array([60.0, 70.0, 80.0]),
                        32.0, 24.0)
    stage, layer = new_stage(tmp_path, track)
    quad(stage, "/Shot/Card", facing_square(np.zeros(3), track.cam_to_world[0], 0.3))
    for frame, image in render_frames(save(stage, layer), spp=16, variant="scalar_rgb"):
        lum = image[:, :, 0]
        ys, xs = np.mgrid[0:48, 0:64]
        got = np.array([((xs + 0.5) * lum).sum(), ((ys + 0.5) * lum).sum()]) / lum.sum()
        want = track.project(np.zeros((1, 3)), frame)[0][0]
        assert np.linalg.norm(got - want) < 0.3, frame


def test_gf_camera_fov_matches_the_sensor_fov(tmp_path):
    """The fov we give Mitsuba is the one USD's own Gf.Camera computes."""
    track = CameraTrack(160, 90, look_at(np.array([0.0, 1, 5]), np.zeros(3))[None], np.array([123.0]), 70.0, 50.0)
    stage, _layer = new_stage(tmp_path, track)
    gc = UsdGeom.Camera(stage.GetPrimAtPath("/Shot/Camera")).GetCamera(Usd.TimeCode(0))
    assert camera_params(track, 0)["fov"] == pytest.approx(gc.GetFieldOfView(Gf.Camera.FOVHorizontal), rel=1e-6)


def test_texture_scale_bias_and_the_walkers_light_apply_per_frame(tmp_path):
    """UsdUVTexture's inputs:scale and bias apply to the texture's linear values at each frame
    (value · scale + bias), and walkcap:walker:lightGain on an ancestor multiplies the result:
    the capture authors the light on the walker there. Neither authored: the texture as is."""
    track = CameraTrack(64, 48, np.repeat(look_at(np.array([0.0, 0, 4]), np.zeros(3))[None], 3, 0),
                        np.array([70.0, 70.0, 70.0]), 32.0, 24.0)
    stage, layer = new_stage(tmp_path, track)
    UsdGeom.Xform.Define(stage, "/Shot/Walker")
    mesh = quad(stage, "/Shot/Walker/Card", np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]), QUAD_ST)
    texture_material(stage, tmp_path, "card", np.full((2, 2, 3), 150, np.uint8), mesh.GetPrim())
    tex = UsdShade.Shader(stage.GetPrimAtPath("/Shot/Looks/card/Texture"))
    scale = tex.CreateInput("scale", Sdf.ValueTypeNames.Float4)
    scale.Set(Gf.Vec4f(0.5, 1.0, 1.0, 1.0))
    bias = tex.CreateInput("bias", Sdf.ValueTypeNames.Float4)
    bias.Set(Gf.Vec4f(0.0, 0.0, 0.0, 0.0), Usd.TimeCode(0))
    bias.Set(Gf.Vec4f(0.0, 0.1, 0.0, 0.0), Usd.TimeCode(2))
    light = stage.GetPrimAtPath("/Shot/Walker").CreateAttribute("walkcap:walker:lightGain", Sdf.ValueTypeNames.Color3f)
    gains = np.array([[1.0, 1.0, 1.0], [0.5, 0.25, 2.0], [1.0, 1.0, 1.0]])
    for k, g in enumerate(gains):
        light.Set(Gf.Vec3f(*g), Usd.TimeCode(k))
    path = save(stage, layer)
    card = read_shot(open_stage(path), range(3), 64, 48).surface("/Shot/Walker/Card")
    np.testing.assert_allclose(card.colour_scale_bias[0], gains * [0.5, 1.0, 1.0])
    np.testing.assert_allclose(card.colour_scale_bias[1][:, 1], [0.0, 0.0125, 0.1])  # interpolated, times the gain
    base = float(srgb8_to_linear(np.array([150], np.uint8))[0])
    for variant in fast_variants():
        images = dict(render_frames(path, spp=2, variant=variant))
        np.testing.assert_allclose(images[0][24, 32], [base * 0.5, base, base], rtol=2e-3)
        np.testing.assert_allclose(images[1][24, 32], (base * np.array([0.5, 1, 1]) + [0, 0.05, 0]) * gains[1],
                                   rtol=2e-3)
        np.testing.assert_allclose(images[2][24, 32], [base * 0.5, base + 0.1, base], rtol=2e-3)
    # The identity authored (scale 1, bias 0, no light): read as no scale at all.
    scale.Set(Gf.Vec4f(1.0, 1.0, 1.0, 1.0))
    bias.GetAttr().Clear()
    light.Clear()
    card = read_shot(open_stage(save(stage, layer)), range(3), 64, 48).surface("/Shot/Walker/Card")
    assert card.colour_scale_bias is None
