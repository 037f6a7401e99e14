"""The walker's silhouette of any stage, rendered by the Mitsuba bridge, without copying the run.

`render_silhouettes(stage_path, ...)` writes a throw-away root layer into a temporary
directory. That root sublayers, strongest first, a small override layer and the stage's own
root layer (by its absolute path: nothing of the run directory is copied or edited). The
override layer
- makes every Mesh outside `/Shot/Walker` invisible (the background plane and whatever an
  override layer added), and
- binds a flat white, texture-backed material to `/Shot/Walker` with `strongerThanDescendants`
  strength, so every walker mesh renders white, whatever it was bound to (dark texels would
  otherwise fall under the threshold).
Then it renders that root with `renders.render.render_frames` and thresholds each pixel's
linear value at 0.5: a pixel is walker when more than half of its samples hit a part (the
film's box filter makes the value exactly the hit fraction of the pixel's samples).

Why a temporary root and not a copy: `renders.shot_reader` confines texture paths to the
directory of the root layer it renders. With the root in the temporary directory, the only
texture it reads is the white one written there; the stage's own textures are never read,
because every mesh that carries them is invisible or rebound. The scene is fully loaded
(textures read into memory) once `render_silhouettes` returns, so the temporary directory is
deleted at once and nothing is left behind even if the caller stops iterating early.

Time code k is frame k; the throw-away root copies the stage root's frame range, fps and axis
metadata, so USD composes the stage without rescaling its time samples.

One pass instead of two (`render_with_silhouettes`, for `walkcap compare` on the JIT variants):
the stage renders with `UnlitCoverage`, an integrator that returns what `INTEGRATOR` returns
(the emission of the surface each camera ray hits) plus one AOV channel, 1 where the ray hit a
mesh under /Shot/Walker; the film's box filter makes that channel each pixel's fraction of
walker hits, thresholded at `SILHOUETTE_THRESHOLD` as above. It differs from the two-pass
silhouette only where something outside the walker hides it (that pass removes every other
mesh; this one sees what the camera sees, as the video's detected mask does) and in the sample
count (the stage render's). In scalar_rgb a Python integrator runs per ray and is far slower,
so there the two passes stay.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdShade

from pipeline.errors import BadInputError
from pipeline.progress import ProgressFn
from pipeline.usd import prims
from pipeline.usd.stage import open_stage
from renders.render import DEFAULT_SPP, FrameRender
from renders.scene import shape_key

SILHOUETTE_THRESHOLD = 0.5
"""A pixel is walker when more than this fraction of its samples hit a walker part."""

WHITE_MATERIAL = f"{prims.WALKER}/SilhouetteLooks/white"
"""The flat white material the override layer defines (inside the throw-away layer only)."""

_ROOT_NAME = "silhouette_root.usda"
_OVERRIDE_NAME = "silhouette_override.usda"
_WHITE_NAME = "white.png"


def _copy_root_metadata(src: Sdf.Layer, dst: Sdf.Layer) -> None:
    """Frame range, rates and axis metadata of `src` onto `dst` (a mismatched
    timeCodesPerSecond would make USD rescale the sublayer's time samples)."""
    tcps = src.timeCodesPerSecond if src.HasTimeCodesPerSecond() else None
    fps = src.framesPerSecond if src.HasFramesPerSecond() else None
    if tcps is not None:
        dst.timeCodesPerSecond = tcps
    if fps is not None:
        dst.framesPerSecond = fps
    if src.HasStartTimeCode():
        dst.startTimeCode = src.startTimeCode
    if src.HasEndTimeCode():
        dst.endTimeCode = src.endTimeCode
    for key in ("upAxis", "metersPerUnit"):
        if src.pseudoRoot.HasInfo(key):
            dst.pseudoRoot.SetInfo(key, src.pseudoRoot.GetInfo(key))
    dst.defaultPrim = src.defaultPrim or prims.SHOT.lstrip("/")


def write_silhouette_root(stage_path: str | os.PathLike, directory: str | os.PathLike) -> Path:
    """Write the throw-away silhouette root (and its override layer and white texture) into
    `directory`; return the root layer's path. The stage itself is only read.

    Raises:
        BadInputError: the stage cannot be opened, has no `/Shot/Walker`, or a walker mesh
            stays bound to something other than the white material (an ancestor of the walker
            binding a material with `strongerThanDescendants`).
    """
    from pipeline.images import write_rgb8
    from pipeline.usd.materials import author_texture_material, texture_of

    stage_path = Path(stage_path).resolve()
    directory = Path(directory)
    source = open_stage(stage_path)
    src_root = source.GetRootLayer()
    if not source.GetPrimAtPath(prims.WALKER):
        raise BadInputError(f"{stage_path}: no walker at {prims.WALKER}; there is no silhouette to render")

    write_rgb8(directory / _WHITE_NAME, np.full((1, 1, 3), 255, np.uint8))
    override = Sdf.Layer.CreateNew(str(directory / _OVERRIDE_NAME))
    _copy_root_metadata(src_root, override)
    override.Save()
    root = Sdf.Layer.CreateNew(str(directory / _ROOT_NAME))
    _copy_root_metadata(src_root, root)
    root.subLayerPaths = [f"./{_OVERRIDE_NAME}", src_root.realPath or str(stage_path)]
    root.Save()

    stage = Usd.Stage.Open(root)
    stage.SetEditTarget(override)
    walker_root = Sdf.Path(prims.WALKER)
    walker_meshes = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        if prim.GetPath().HasPrefix(walker_root):
            walker_meshes.append(prim)
        else:
            UsdGeom.Imageable(prim).CreateVisibilityAttr().Set(UsdGeom.Tokens.invisible)
    white = author_texture_material(stage, WHITE_MATERIAL, f"./{_WHITE_NAME}")
    UsdShade.MaterialBindingAPI.Apply(stage.GetPrimAtPath(prims.WALKER)).Bind(
        white, UsdShade.Tokens.strongerThanDescendants)
    override.Save()
    for prim in walker_meshes:
        found = texture_of(prim)
        if found is None or not found[0].path.endswith(_WHITE_NAME):
            raise BadInputError(
                f"{stage_path}: {prim.GetPath()} keeps its own material over the silhouette override "
                "(an ancestor binds a material strongerThanDescendants); the silhouette cannot be rendered"
            )
    return directory / _ROOT_NAME


class SilhouetteRender:
    """An iterator of `(frame index, bool (H, W))` walker silhouettes (made by `render_silhouettes`).

    Attributes: `frames`, `width`, `height`, `variant`, `spp` (as `renders.render.FrameRender`),
    and `render` (the FrameRender underneath, for its timings).
    """

    def __init__(self, render: FrameRender):
        self.render = render
        self.frames = render.frames
        self.width, self.height = render.width, render.height
        self.variant, self.spp = render.variant, render.spp

    def __iter__(self) -> SilhouetteRender:
        return self

    def __next__(self) -> tuple[int, np.ndarray]:
        k, image = next(self.render)
        return k, image.max(axis=2) > SILHOUETTE_THRESHOLD

    def __len__(self) -> int:
        return len(self.frames)


def render_silhouettes(
    stage_path: str | os.PathLike,
    frames: range | None = None,
    size: tuple[int, int] | None = None,
    spp: int = DEFAULT_SPP,
    variant: str = "auto",
    threads: int | None = None,
    progress: ProgressFn | None = None,
    work_dir: str | os.PathLike | None = None,
) -> SilhouetteRender:
    """Render the walker's silhouette of `stage_path` through /Shot/Camera, frame by frame.

    Args:
        stage_path: root layer of a walkcap stage (a capture's walker.usda, a synth's
            truth.usda, a remix); it is only read.
        frames, size, spp, variant, threads, progress: as `renders.render.render_frames`.
        work_dir: where the temporary directory goes (default: the system's temp dir).

    Returns:
        An iterator of (frame, bool (H, W)): True where more than half of a pixel's samples
        hit a walker part (pixel centres at half-integers, walkcap's convention). Everything
        is checked, and the scene loaded, before this returns.

    Raises:
        UsageError: bad frames, size, spp, threads or variant (from `render_frames`).
        BadInputError: a missing or unreadable stage, one without a walker or a camera.
    """
    if work_dir is not None:
        Path(work_dir).mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="walkcap-silhouette-", dir=work_dir))
    try:
        root = write_silhouette_root(stage_path, tmp)
        render = FrameRender(root, frames, size, spp, variant, threads, progress)
    finally:
        # The scene holds its textures in memory now: the layers and the PNG can go.
        shutil.rmtree(tmp, ignore_errors=True)
    return SilhouetteRender(render)


_INTEGRATORS: dict = {}


def _coverage_integrator_class(mi):
    """`UnlitCoverage` for the active variant (Mitsuba classes are per variant)."""
    cls = _INTEGRATORS.get(mi.variant())
    if cls is None:
        class UnlitCoverage(mi.SamplingIntegrator):
            """Emission of the surface a camera ray hits, plus an AOV: 1 if that surface is one of
            `walker` (ShapePtr literals), else 0."""

            def __init__(self, props, walker):
                super().__init__(props)
                self.walker = walker

            def sample(self, scene, sampler, ray, medium=None, active=True):
                si = scene.ray_intersect(ray, active)
                hit = active & si.is_valid()
                emitted = si.emitter(scene, hit).eval(si, hit)
                on_walker = mi.Bool(False)
                for shape in self.walker:
                    on_walker |= si.shape == shape
                return emitted, hit, [mi.Float(on_walker & hit)]

            def aov_names(self):
                return ["walker"]

            def to_string(self):
                return "UnlitCoverage[]"

        cls = _INTEGRATORS[mi.variant()] = UnlitCoverage
    return cls


class _CoverageRender(FrameRender):
    """A FrameRender whose frames are (H, W, 4): linear RGB and the walker-hit fraction."""

    def _render(self, frame: int) -> np.ndarray:
        mi = self._mi
        integrator = getattr(self, "_coverage", None)
        if integrator is None or integrator[0] != mi.variant():
            walker = Sdf.Path(prims.WALKER)
            by_id = {s.id(): s for s in self._scene.shapes()}
            shapes = [mi.ShapePtr(by_id[shape_key(i)]) for i, surface in enumerate(self.shot.surfaces)
                      if Sdf.Path(surface.path).HasPrefix(walker)]
            integrator = self._coverage = (mi.variant(), _coverage_integrator_class(mi)(mi.Properties(), shapes))
        image = mi.render(self._scene, spp=self.spp, seed=frame % (1 << 32), integrator=integrator[1])
        return np.array(image, dtype=np.float32)


class RenderWithSilhouettes:
    """An iterator of `(frame, linear float32 (H, W, 3), bool (H, W) silhouette)` from ONE render
    per frame (made by `render_with_silhouettes`). Attributes: `render` (the FrameRender
    underneath: `frames`, `width`, `height`, `variant`, `spp`, timings, `settings()`)."""

    def __init__(self, render: FrameRender):
        self.render = render

    def __iter__(self) -> RenderWithSilhouettes:
        return self

    def __next__(self) -> tuple[int, np.ndarray, np.ndarray]:
        k, image = next(self.render)
        return k, np.ascontiguousarray(image[:, :, :3]), image[:, :, 3] > SILHOUETTE_THRESHOLD

    def __len__(self) -> int:
        return len(self.render.frames)


def render_with_silhouettes(
    stage_path: str | os.PathLike,
    frames: range | None = None,
    size: tuple[int, int] | None = None,
    spp: int = DEFAULT_SPP,
    variant: str = "auto",
    threads: int | None = None,
    report: dict | None = None,
    sampler: str = "independent",
) -> RenderWithSilhouettes:
    """Render `stage_path` and its walker's silhouette in one pass per frame (JIT variants).

    Args and errors as `renders.render.render_frames` (`report` gets its settings, with the
    integrator named; `sampler` as there). The image is what `render_frames` renders (the same emitted texels at
    the same sample positions, to a float rounding); the silhouette is True where more than
    half of a pixel's samples hit a mesh under /Shot/Walker.

    Raises:
        UsageError: as render_frames, or the variant is scalar_rgb (use `render_silhouettes`).
    """
    from pipeline.errors import UsageError

    render = _CoverageRender(stage_path, frames, size, spp, variant, threads, None, report, sampler=sampler)
    if not render.variant.startswith(("llvm", "cuda")):
        raise UsageError(f"one-pass silhouettes need a JIT variant (llvm/cuda), not {render.variant}")
    if report is not None:
        report["integrator"] = "UnlitCoverage: emitted texture only, plus the walker-hit fraction as an AOV"
    return RenderWithSilhouettes(render)


__all__ = ["SILHOUETTE_THRESHOLD", "RenderWithSilhouettes", "SilhouetteRender", "render_silhouettes",
           "render_with_silhouettes", "write_silhouette_root"]
