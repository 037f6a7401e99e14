"""Texture stage cores: the texture-space atlas and the recovery on frames with known colours.

The frames here are painted by an independent rasteriser (each part's projected triangles filled
far to near with cv2.fillPoly, the painter's algorithm), not by the core's own projection, so a
wrong convention (v flipped, a pixel-centre offset, occlusion ignored) shows as a wrong colour.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from schemas.body import JOINT_INDEX, JOINT_NAMES, Body
from schemas.geometry import part_mesh, transform_points
from schemas.kinematics import local_to_world_matrices, rest_pose
from stages.texture.atlas import part_atlas
from stages.texture.config import TextureConfig
from stages.texture.core import TextureInputs, recover_textures

BODY = Body(1.7)
SIZE = (200, 260)  # processing raster (w, h)
FOCAL = 330.0
EXACT = TextureConfig(size=32, mask_erosion_px=1, view_weight_power=2.0, anchor_weight=2.0)
"""Samples one pixel inside the mask (a texel at a part's outline then never reads the
background through the bilinear lookup), frontal views and the anchor frame (frame 0, limbs
apart) weighted up (grazing views and overlapping limbs mix neighbouring parts' pixels at
occlusion edges), so colours come back exact away from those edges."""


def _mirror() -> tuple[int, ...]:
    out = []
    for n in JOINT_NAMES:
        twin = {"l_": "r_", "r_": "l_"}.get(n[:2])
        out.append(JOINT_INDEX[twin + n[2:]] if twin else JOINT_INDEX[n])
    return tuple(out)


def _scene(frames: int = 4, swing: float = 0.35):
    """A walker in rest pose (facing +X), arms and thighs swung, seen from +Z (its right side)."""
    r, t = rest_pose(BODY)
    mats = []
    for k in range(frames):
        rot = r.copy()
        a = swing * np.sin(2 * np.pi * k / frames + 0.3)
        for name, sign in (("r_upper_arm", 1), ("l_upper_arm", -1), ("r_thigh", -1), ("l_thigh", 1)):
            j = JOINT_INDEX[name]
            q = np.array([np.cos(sign * a / 2), 0.0, 0.0, np.sin(sign * a / 2)])  # about local Z
            w0, x0, y0, z0 = rot[j]
            w1, x1, y1, z1 = q
            rot[j] = [w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1, w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
                      w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1, w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1]
        root = np.eye(4)
        root[0, 3] = 0.05 * k
        mats.append(np.einsum("ab,jbc->jac", root, local_to_world_matrices(rot, t)))
    part_to_world = np.stack(mats)
    cam_to_world = np.eye(4)
    cam_to_world[:3, 3] = [0.1, 0.95, 4.2]
    w2c = np.repeat(np.linalg.inv(cam_to_world)[None], frames, axis=0)
    return part_to_world, w2c


def _project(p_world: np.ndarray, w2c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pc = p_world @ w2c[:3, :3].T + w2c[:3, 3]
    d = -pc[:, 2]
    return np.stack([SIZE[0] / 2 + FOCAL * pc[:, 0] / d, SIZE[1] / 2 - FOCAL * pc[:, 1] / d], 1), d


def _paint(part_to_world, w2c, colours, background=(10, 200, 30)):
    """uint8 frames and bool walker masks by painter's-algorithm triangle filling."""
    frames, masks = [], []
    meshes = [part_mesh(BODY.part(j)) for j in range(12)]
    for k in range(part_to_world.shape[0]):
        img = np.empty((SIZE[1], SIZE[0], 3), np.uint8)
        img[:] = background
        mask = np.zeros(img.shape[:2], np.uint8)
        tris = []
        for j, mesh in enumerate(meshes):
            xy, d = _project(transform_points(part_to_world[k, j], mesh.points), w2c[k])
            for tri in mesh.triangles:
                tris.append((float(d[tri].mean()), j, xy[tri]))
        for _, j, xy in sorted(tris, key=lambda x: -x[0]):
            pts = np.round((xy - 0.5) * 16).astype(np.int32)  # 4 fractional bits; pixel centres at +½
            cv2.fillPoly(img, [pts], tuple(int(c) for c in colours[j]), lineType=cv2.LINE_8, shift=4)
            cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=4)
        frames.append(img)
        masks.append(mask.astype(bool))
    return frames, masks


def _inputs(part_to_world, w2c, size=32) -> TextureInputs:
    n = part_to_world.shape[0]
    return TextureInputs(
        part_names=JOINT_NAMES,
        atlases=tuple(part_atlas(part_mesh(BODY.part(j)), size) for j in range(12)),
        part_to_world=part_to_world,
        world_to_camera=w2c,
        focal_px=np.full((n, 2), FOCAL),
        principal_px=(SIZE[0] / 2, SIZE[1] / 2),
        image_size=SIZE,
        anchor_frames=frozenset({0}),
        mirror=_mirror(),
    )


def test_atlas_covers_texture_space_and_lies_on_the_part():
    spec = BODY.part(JOINT_INDEX["l_thigh"])
    mesh = part_mesh(spec)
    atlas = part_atlas(mesh, 48)
    # st covers the unit square but at the poles, where each quad of the first and last ring
    # keeps one triangle (the other is degenerate): those texels are filled, never sampled.
    missing = np.setdiff1d(np.arange(48 * 48), atlas.texel)
    assert len(atlas.texel) >= 0.95 * 48 * 48
    band = 48 // (6 + 2 * 4) + 1  # rows of the profile's first / last segment, at most
    assert np.all((missing // 48 < band) | (missing // 48 >= 48 - band))
    assert len(np.unique(atlas.texel)) == len(atlas.texel)
    # Each texel point is on the part: within its bounding box, and its normal points away
    # from the part's axis (outward).
    lo, hi = mesh.points.min(0) - 1e-9, mesh.points.max(0) + 1e-9
    assert np.all((atlas.points >= lo) & (atlas.points <= hi))
    start = np.array([*spec.start, 0.0])
    d = np.array([*spec.end, 0.0]) - start
    d /= np.linalg.norm(d)
    rel = atlas.points - start
    radial = rel - np.outer(rel @ d, d)
    away = np.einsum("na,na->n", radial, atlas.normals)
    body = (rel @ d > 0.01) & (rel @ d < np.linalg.norm(np.subtract(spec.end, spec.start)) - 0.01)
    assert np.all(away[body] > 0)
    np.testing.assert_allclose(np.linalg.norm(atlas.normals, axis=1), 1.0, atol=1e-9)


def test_atlas_texel_rows_run_down_v():
    """Row 0 of the image is v = 1 (the distal pole), the last row v = 0 (the proximal pole)."""
    spec = BODY.part(JOINT_INDEX["r_shank"])
    atlas = part_atlas(part_mesh(spec), 16)
    rows = atlas.texel // 16
    start = np.array([*spec.start, 0.0])
    d = np.array([*spec.end, 0.0]) - start
    along = (atlas.points - start) @ (d / np.linalg.norm(d))
    assert along[rows == 0].mean() > along[rows == 15].mean()


def test_recovers_flat_part_colours_with_occlusion():
    rng = np.random.default_rng(3)
    colours = rng.integers(40, 230, size=(12, 3))
    p2w, w2c = _scene()
    frames, masks = _paint(p2w, w2c, colours)
    result = recover_textures(frames, masks, _inputs(p2w, w2c), EXACT)
    for j, name in enumerate(JOINT_NAMES):
        tex = result.textures[name].reshape(-1, 3).astype(int)
        if result.source[name] != "video":
            continue
        err = np.abs(tex - colours[j]).max(axis=1)
        # Exact but near occlusion edges, where the bilinear lookup mixes two parts, and near the
        # joints, where parts interpenetrate and this test's painter (whole triangles sorted by
        # mean depth) shows whichever triangle sorts last rather than the nearer surface.
        assert np.median(err) <= 1, name
        assert np.mean(err <= 3) >= 0.8, (name, np.mean(err <= 3))
    # The near (right) side is seen; the far upper arm hides behind the torso but for a sliver
    # along its edge, too little to trust: it takes the near arm's texture.
    assert result.observed_fraction["r_thigh"] > 0.2
    assert result.source["l_upper_arm"] == "mirrored from r_upper_arm"
    assert result.samples_per_frame.min() > 0


def test_unseen_part_is_mirrored_and_masks_gate_samples():
    colours = np.full((12, 3), 120)
    colours[JOINT_INDEX["r_forearm"]] = (200, 50, 50)
    p2w, w2c = _scene(frames=2)
    frames, masks = _paint(p2w, w2c, colours)
    # Hide the left forearm from every mask: it must come back as its mirror, the right one.
    inputs = _inputs(p2w, w2c)
    l_fore = JOINT_INDEX["l_forearm"]
    empty = [np.zeros_like(m) for m in masks]
    for k in range(2):
        only_r = _paint(p2w[k:k + 1], w2c[k:k + 1], np.where(np.arange(12)[:, None] == l_fore, 255, 0))[0][0]
        empty[k] = masks[k] & ~(only_r[..., 0] == 255)
    result = recover_textures(frames, empty, inputs, TextureConfig(size=32))
    assert result.observed_fraction["l_forearm"] == 0.0
    assert result.source["l_forearm"] == "mirrored from r_forearm"
    np.testing.assert_array_equal(result.textures["l_forearm"], result.textures["r_forearm"])
    # An empty mask everywhere gives no samples: every part falls back to the mean colour.
    none = recover_textures(frames, [np.zeros_like(m) for m in masks], inputs, TextureConfig(size=32))
    assert set(none.source.values()) == {"walker mean colour"}
    assert none.samples_per_frame.sum() == 0


def test_bad_input_is_refused():
    p2w, w2c = _scene(frames=2)
    frames, masks = _paint(p2w, w2c, np.full((12, 3), 100))
    inputs = _inputs(p2w, w2c)
    with pytest.raises(ValueError, match="got 1 frames"):
        recover_textures(frames[:1], masks[:1], inputs)
    with pytest.raises(ValueError, match="masks end"):
        recover_textures(frames, masks[:1], inputs)
    with pytest.raises(ValueError, match="expected uint8"):
        recover_textures([f.astype(np.float32) for f in frames], masks, inputs)
    with pytest.raises(ValueError, match="texture.size"):
        TextureConfig(size=4)
