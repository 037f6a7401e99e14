"""ShotData → a Mitsuba scene: first a plain dict (diffable, testable without rendering), then
Mitsuba objects (`load_scene`).

Camera (DESIGN §5, checked numerically against `CameraTrack.project` in the tests): a
`perspective` sensor with
    to_world = C · diag(-1, 1, -1, 1)     (C: the USD camera-to-world, column vectors; Mitsuba's
                                           camera looks along +Z with +X to the left)
    fov = 2·atan(hAperture / (2·focalLength)), fov_axis = "x"
    principal_point_offset_x =  hApertureOffset / hAperture
    principal_point_offset_y = -vApertureOffset / vAperture
and near/far from the clipping range; an `hdrfilm` (linear RGB float32) with a box
reconstruction filter, so a sample only ever lands in the pixel it was drawn in.

Appearance is UNLIT: the asset must reproduce the video, so a texel's linear value must come
back as that pixel's linear value. Every surface is an `area` emitter whose radiance is its
bitmap texture (8-bit sRGB textures with raw=False, so Mitsuba linearises them; linear EXR
data as is; bilinear filtering, clamped at the edges like the USD material's wrapS/T; a
texture with a per-frame UsdUVTexture scale or bias, as the capture's walker parts have, is
given as linear values relit frame by frame), and
the integrator (`INTEGRATOR`) returns only directly visible emission: no lights, no shading, no
shadows, black where nothing is hit.

Area emitters emit from the front side only, so the winding matters: `shot_reader` gives
triangles counter-clockwise from the front (USD rightHanded, outward normals; leftHanded
meshes are flipped), and the walker's parts are closed, so whatever side of a part faces the
camera, the nearest surface it sees is an outward, front-facing one. Meshes authored
`doubleSided = true` also get a back copy (reversed winding, set back along each face normal
by 1e-4 of the mesh's size), so they read the same texture from behind. A one-sided surface
seen from behind renders black and still hides what lies beyond it (Mitsuba has no back-face
culling); for walkcap's shots that only happens with a camera behind the background plane.
A mesh on a frame where it is invisible is shrunk and moved behind the camera
(`MeshLayout.hidden_positions`), since JIT variants refuse a zero-area emitter.

Meshes are de-indexed (three vertices per triangle): `st` may be faceVarying in USD, while
Mitsuba holds one texture coordinate per vertex; v flips (v_mitsuba = 1 - v_usd) because
Mitsuba's bitmap row 0 is at v = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.camera_model import CameraTrack
from pipeline.colourspace import srgb8_to_linear
from renders.shot_reader import ShotData, Surface, Texture

MITSUBA_FROM_USD_CAMERA = np.diag([-1.0, 1.0, -1.0, 1.0])
"""Right factor turning a USD camera frame (looks -Z, +X right) into Mitsuba's (+Z, +X left)."""

DOUBLE_SIDED_OFFSET = 1e-4
"""Back copy of a double-sided mesh: set back by this fraction of the mesh's bounding-box diagonal."""

SAMPLERS: tuple[str, ...] = ("independent", "multijitter")
"""Mitsuba samplers a render may use: `independent` (the default) draws each pixel's samples
independently; `multijitter` (correlated multi-jittered) stratifies them, so fewer samples give
the same antialiasing noise (`renders.compare_run.DEFAULT_SPP` says how much)."""

INTEGRATOR = {"type": "direct", "emitter_samples": 0, "bsdf_samples": 1}
"""Directly visible emission only: the unlit look. `direct` returns the emission of the surface
each camera ray hits plus BSDF-sampled light from other emitters; Mitsuba gives a shape that
has an area emitter and no BSDF a black one (reflectance 0), so that second term is exactly 0
and the pixels are those of `path` with max_depth 1 (bit for bit on the real clip's capture,
and held by tests/test_render_scene.py), at about three quarters of its cost per frame."""


def camera_params(camera: CameraTrack, index: int) -> dict:
    """The per-frame sensor values of frame number `index` of `camera`.

    Returns a dict with `to_world` ((4, 4) float64, column vectors), `fov` (degrees, along x),
    `principal_point_offset_x` and `principal_point_offset_y` (fractions of the film).
    """
    focal = float(camera.focal_length_usd()[index])
    h_off, v_off = camera.aperture_offsets_usd()
    return {
        "to_world": np.asarray(camera.cam_to_world[index], dtype=np.float64) @ MITSUBA_FROM_USD_CAMERA,
        "fov": math.degrees(2.0 * math.atan(camera.h_aperture / (2.0 * focal))),
        "principal_point_offset_x": h_off / camera.h_aperture,
        "principal_point_offset_y": -v_off / camera.v_aperture,
    }


def sensor_dict(camera: CameraTrack, index: int = 0, sampler: str = "independent") -> dict:
    """The `perspective` sensor (with its film and a `sampler` of `SAMPLERS`) for frame number
    `index` of `camera`."""
    p = camera_params(camera, index)
    near, far = camera.clipping
    return {
        "type": "perspective",
        "fov_axis": "x",
        "fov": p["fov"],
        "principal_point_offset_x": p["principal_point_offset_x"],
        "principal_point_offset_y": p["principal_point_offset_y"],
        "near_clip": float(near),
        "far_clip": float(far),
        "to_world": p["to_world"],
        "film": {
            "type": "hdrfilm",
            "width": int(camera.width),
            "height": int(camera.height),
            "rfilter": {"type": "box"},
            "pixel_format": "rgb",
            "component_format": "float32",
        },
        "sampler": {"type": sampler, "sample_count": 1},
    }


def linear_pixels(texture: Texture) -> np.ndarray:
    """(H, W, 3) float32 linear values of `texture`, as Mitsuba's bitmap reads them (sRGB code
    values decoded, 8-bit raw ones / 255, float ones as they are)."""
    if texture.srgb:
        return srgb8_to_linear(texture.pixels).astype(np.float32)
    if texture.pixels.dtype == np.uint8:
        return texture.pixels.astype(np.float32) / np.float32(255.0)
    return np.asarray(texture.pixels, dtype=np.float32)


def relit_pixels(linear: np.ndarray, surface: Surface, index: int) -> np.ndarray:
    """`linear` (a surface's `linear_pixels`) at frame number `index` of the read range, with
    its texture's scale and bias (UsdUVTexture: value · scale + bias)."""
    scale, bias = surface.colour_scale_bias
    return np.ascontiguousarray(linear * scale[index] + bias[index], dtype=np.float32)


def emitter_dict(texture: Texture, surface: Surface | None = None, index: int = 0) -> dict:
    """The `area` emitter that shows `texture` unlit (pixels stay numpy until `load_scene`).
    Given the `surface` it colours and that surface has a per-frame scale and bias, the bitmap
    holds the linear values relit for frame number `index` (`relit_pixels`; the renderer
    replaces them frame by frame)."""
    relit = surface is not None and surface.colour_scale_bias is not None
    return {
        "type": "area",
        "radiance": {
            "type": "bitmap",
            "data": relit_pixels(linear_pixels(texture), surface, index) if relit else texture.pixels,
            "raw": relit or not texture.srgb,
            "filter_type": "bilinear",
            "wrap_mode": "clamp",
        },
    }


def emitter_data_key(index: int) -> str:
    """The Mitsuba parameter that holds the `index`-th surface's texture values."""
    return f"{shape_key(index)}.emitter.radiance.data"


@dataclass(frozen=True)
class MeshLayout:
    """A surface de-indexed for Mitsuba, in the surface's own space.

    Attributes:
        positions: (V, 3) float64 local positions, three per triangle (plus the back copy of a
            double-sided mesh).
        texcoords: (V, 2) float32 Mitsuba texture coordinates (v flipped).
        faces: (V / 3, 3) uint32 vertex indices.
    """

    positions: np.ndarray
    texcoords: np.ndarray
    faces: np.ndarray

    def world_positions(self, to_world: np.ndarray) -> np.ndarray:
        """(V, 3) float32 positions moved by a (4, 4) column-vector matrix."""
        m = np.asarray(to_world, dtype=np.float64)
        return (self.positions @ m[:3, :3].T + m[:3, 3]).astype(np.float32)

    def hidden_positions(self, cam_to_world: np.ndarray) -> np.ndarray:
        """(V, 3) float32 positions that no camera ray reaches: the mesh shrunk 1000× and put
        behind the camera (USD camera +Z), for frames where it is invisible.

        A mesh cannot simply collapse to a point: the JIT variants refuse an area emitter of
        zero area ("DiscreteDistribution: no probability mass found")."""
        m = np.asarray(cam_to_world, dtype=np.float64)
        centre = self.positions.mean(axis=0)
        size = float(np.linalg.norm(self.positions.max(0) - self.positions.min(0))) or 1.0
        behind = m[:3, 3] + m[:3, 2] * (1.0 + size)
        return ((self.positions - centre) * 1e-3 + behind).astype(np.float32)

    def positions_at(self, surface: Surface, camera: CameraTrack, index: int) -> np.ndarray:
        """(V, 3) float32 world positions of `surface` at frame number `index`."""
        if surface.visible_at(index):
            return self.world_positions(surface.to_world[index])
        return self.hidden_positions(camera.cam_to_world[index])


def mesh_layout(surface: Surface) -> MeshLayout:
    """De-index `surface` (and add the back copy when it is double-sided)."""
    tri = surface.triangles
    pos = surface.points[tri].reshape(-1, 3)
    uv = surface.st.reshape(-1, 2).astype(np.float32).copy()
    uv[:, 1] = 1.0 - uv[:, 1]
    if surface.double_sided and len(tri):
        corners = surface.points[tri]  # (F, 3, 3)
        normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
        diag = float(np.linalg.norm(surface.points.max(0) - surface.points.min(0)))
        back = corners[:, ::-1, :] - DOUBLE_SIDED_OFFSET * diag * normal[:, None, :]
        pos = np.concatenate([pos, back.reshape(-1, 3)])
        uv = np.concatenate([uv, uv.reshape(-1, 3, 2)[:, ::-1, :].reshape(-1, 2)])
    faces = np.arange(len(pos), dtype=np.uint32).reshape(-1, 3)
    return MeshLayout(pos, np.ascontiguousarray(uv), faces)


def shape_key(index: int) -> str:
    """The scene-dict key (and Mitsuba id) of the `index`-th surface."""
    return f"mesh{index:03d}"


def scene_dict(shot: ShotData, index: int = 0, sampler: str = "independent") -> dict:
    """The whole scene for frame number `index` of `shot`, as plain Python/numpy values
    (`sampler`: one of `SAMPLERS`).

    Shapes appear as `{"type": "walkcap_mesh", "name", "positions", "texcoords", "faces",
    "emitter"}` entries keyed by `shape_key(i)`; `load_scene` turns them into `mi.Mesh`
    objects (Mitsuba has no plugin that takes arrays).
    """
    d: dict = {"type": "scene", "integrator": dict(INTEGRATOR), "sensor": sensor_dict(shot.camera, index, sampler)}
    for i, surface in enumerate(shot.surfaces):
        layout = mesh_layout(surface)
        d[shape_key(i)] = {
            "type": "walkcap_mesh",
            "name": surface.path,
            "positions": layout.positions_at(surface, shot.camera, index),
            "texcoords": layout.texcoords,
            "faces": layout.faces,
            "emitter": emitter_dict(surface.texture, surface, index),
        }
    return d


def _to_mitsuba(mi, value, key: str = ""):
    """Convert a plain scene-dict value into what `mi.load_dict` takes."""
    if isinstance(value, dict):
        kind = value.get("type")
        if kind == "walkcap_mesh":
            return _mesh(mi, key, value)
        if kind == "bitmap" and "data" in value:
            out = {k: v for k, v in value.items() if k != "data"}
            out["bitmap"] = mi.Bitmap(np.ascontiguousarray(value["data"]))
            return out
        return {k: _to_mitsuba(mi, v, k) for k, v in value.items()}
    if key == "to_world":
        return mi.ScalarTransform4f(np.asarray(value, dtype=np.float64).tolist())
    return value


def _mesh(mi, key: str, spec: dict):
    positions = np.asarray(spec["positions"], dtype=np.float32)
    faces = np.asarray(spec["faces"], dtype=np.uint32)
    props = mi.Properties()
    props["emitter"] = mi.load_dict(_to_mitsuba(mi, spec["emitter"]))
    mesh = mi.Mesh(key, vertex_count=len(positions), face_count=len(faces), props=props,
                   has_vertex_normals=False, has_vertex_texcoords=True)
    params = mi.traverse(mesh)
    # type(params[k])(flat numpy) is the form that works in both scalar and JIT variants.
    params["vertex_positions"] = type(params["vertex_positions"])(positions.ravel())
    params["faces"] = type(params["faces"])(faces.ravel())
    params["vertex_texcoords"] = type(params["vertex_texcoords"])(
        np.asarray(spec["texcoords"], dtype=np.float32).ravel())
    params.update()
    return mesh


def load_scene(d: dict):
    """Build the Mitsuba scene of a `scene_dict` (the Mitsuba variant must be set already)."""
    import mitsuba as mi

    return mi.load_dict({k: _to_mitsuba(mi, v, k) for k, v in d.items()})
