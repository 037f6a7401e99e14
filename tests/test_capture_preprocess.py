"""Acceptance of the integrated preprocess stage (issue 3), measured from the written USD.

Every figure here is read back from what a capture wrote: the background plane's authored
corners projected through the authored /Shot/Camera (tests.support.truth.background_homographies
on both the truth stage and the capture's walker.usda), the plane's texture warped through the
same projection, and masks/walker.mkv. Each shot is synthesised and captured once per module.

Slow tier: `walkcap synth` panzoom (150 frames) and static (90 frames) shots at 320×240, against
their truth stages. Real-data tier: the static Sports2D clip, and a virtual pan-and-zoom crop of
it with an exact window truth. Run with `-s` to see the measured figures.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stages.preprocess.pixels import (
    apply_homography,
    corner_error,
    homography_ours_to_cv,
)

SYNTH_SIZE = (320, 240)


# -- reading a capture back ---------------------------------------------------------------------


def capture_preprocess(video: Path, out: Path) -> dict:
    """Run the model and preprocess stages only (default CaptureConfig) into `out`; run.json's dict."""
    import stages.preprocess
    from pipeline.capture_config import CaptureConfig
    from pipeline.model_layer import MODEL_SPEC
    from pipeline.runner import capture

    return capture(video, out, CaptureConfig(), [stages.preprocess.SPEC], MODEL_SPEC, progress_enabled=False)


def synthesise(out: Path, camera: str, frames: int, direction: str = "right") -> Path:
    from pipeline.cli import main

    w, h = SYNTH_SIZE
    assert main(["synth", "-o", str(out), "--frames", str(frames), "--camera", camera,
                 "--direction", direction, "--size", f"{w}x{h}"]) == 0
    return out


def background_texture(stage) -> Path:
    """The file of the UsdUVTexture feeding /Shot/Background's bound material (resolved)."""
    from pxr import Usd, UsdShade

    from pipeline.usd import prims

    prim = stage.GetPrimAtPath(prims.BACKGROUND)
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    assert material, "no material bound to the background plane"
    for p in Usd.PrimRange(material.GetPrim()):
        shader = UsdShade.Shader(p)
        if shader and shader.GetIdAttr().Get() == "UsdUVTexture":
            asset = shader.GetInput("file").Get()
            assert asset and asset.resolvedPath, f"unresolved background texture {asset}"
            return Path(asset.resolvedPath)
    raise AssertionError("the background material has no UsdUVTexture")


def plane_to_frames(stage_path: Path) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """(texture RGB8, (T, 3, 3) texture pixels → frame-k pixels, (width, height) of the stage's raster).

    Texture pixels are corner-origin, row 0 at the top: st (s, t) ↔ (s·W, (1 − t)·H). The plane is
    one planar quad, so its image (and the texture's, perspective-correct) is exactly the
    homography through the projected corners.
    """
    from pxr import Usd, UsdGeom

    from pipeline.images import read_rgb8
    from pipeline.usd import prims
    from pipeline.usd.camera import read_camera
    from pipeline.usd.shot_info import read_resolution
    from tests.support.truth import background_corners

    stage = Usd.Stage.Open(str(stage_path))
    w, h = read_resolution(stage)
    n = int(stage.GetEndTimeCode()) + 1
    cam = read_camera(stage, w, h, range(n))
    corners = background_corners(stage)
    st = np.array(UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(prims.BACKGROUND)).GetPrimvar("st").Get(), np.float64)
    tex = read_rgb8(background_texture(stage))
    th, tw = tex.shape[:2]
    tex_px = np.column_stack([st[:, 0] * tw, (1.0 - st[:, 1]) * th])
    out = np.empty((n, 3, 3))
    for k in range(n):
        pk, depth = cam.project(corners, k)
        assert np.all(depth > 0), f"frame {k}: a background corner is behind the camera"
        out[k], _ = cv2.findHomography(tex_px, pk, 0)
    return tex, out, (w, h)


def warp_into_frame(image: np.ndarray, g: np.ndarray, size: tuple[int, int], ss: int = 4):
    """`image` warped by `g` (image pixels → frame pixels, walkcap convention) into a `size`
    raster, box-filtered from an ss× supersampled warp (as the box-filter renderer does);
    returns (float32 RGB, bool: the pixel lies wholly on the image)."""
    w, h = size
    g_ss = homography_ours_to_cv(np.diag([ss, ss, 1.0]) @ g)
    big = cv2.warpPerspective(image, g_ss, (w * ss, h * ss), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    cover = cv2.warpPerspective(np.ones(image.shape[:2], np.float32), g_ss, (w * ss, h * ss), flags=cv2.INTER_NEAREST)
    img = cv2.resize(big.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    valid = cv2.resize(cover, (w, h), interpolation=cv2.INTER_AREA) > 0.999
    return img, valid


def psnr(mse: float) -> float:
    return float(10 * np.log10(255.0 ** 2 / max(mse, 1e-12)))


def read_walker_masks(run_dir: Path) -> np.ndarray:
    from pipeline.mask_video import iter_masks

    return np.stack(list(iter_masks(run_dir / "masks" / "walker.mkv")))


def corner_motion(hs: np.ndarray, width: float, height: float) -> np.ndarray:
    """Per frame: the largest distance a raster corner moves under the frame-k → frame-0 map."""
    c = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    return np.array([np.max(np.linalg.norm(apply_homography(hk, c) - c, axis=1)) for hk in hs])


def corner_errors(est: np.ndarray, truth: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame corner errors of frame-k → frame-0 maps: (in frame-0 pixels, in frame-k pixels:
    max over corners c of |est⁻¹·truth(c) − c|)."""
    c = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    e0 = np.array([corner_error(est[k], truth[k], width, height) for k in range(len(est))])
    ek = np.array([np.max(np.linalg.norm(apply_homography(np.linalg.inv(est[k]) @ truth[k], c) - c, axis=1))
                   for k in range(len(est))])
    return e0, ek


def magnification(h: np.ndarray, width: int, height: int) -> np.ndarray:
    """(4,) at each raster corner: the largest stretch (singular value of the Jacobian) of `h`,
    i.e. how many frame-0 pixels one frame-k pixel there spans."""
    c = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    out = []
    for p in c:
        q = h @ np.array([p[0], p[1], 1.0])
        x = q[:2] / q[2]
        jac = (h[:2, :2] - np.outer(x, h[2, :2])) / q[2]
        out.append(np.linalg.svd(jac, compute_uv=False)[0])
    return np.array(out)


def mask_iou(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-frame IoU; NaN where the truth walker is not in view."""
    inter = (est & truth).sum(axis=(1, 2))
    union = (est | truth).sum(axis=(1, 2))
    return np.where(truth.any(axis=(1, 2)), inter / np.maximum(union, 1), np.nan)


# -- synthetic shots ----------------------------------------------------------------------------


def synthetic_case(root: Path, camera: str, frames: int, direction: str = "right") -> dict:
    from tests.support.truth import background_homographies, walker_masks

    shot = synthesise(root / "shot", camera, frames, direction)
    run_dir = root / "capture"
    run = capture_preprocess(shot / "video.mp4", run_dir)
    assert run["stages"]["preprocess"]["status"] == "done"
    truth_masks = np.stack([m for _, m in walker_masks(shot / "truth.usda", root, range(frames), SYNTH_SIZE)])
    return {
        "shot": shot, "run_dir": run_dir, "run": run,
        "h_truth": background_homographies(shot / "truth.usda"),
        "h_capture": background_homographies(run_dir / "walker.usda"),
        "truth_masks": truth_masks,
        "walker_masks": read_walker_masks(run_dir),
    }


@pytest.fixture(scope="module")
def panzoom(tmp_path_factory) -> dict:
    return synthetic_case(tmp_path_factory.mktemp("panzoom"), "panzoom", 150)


@pytest.fixture(scope="module")
def static_left(tmp_path_factory) -> dict:
    return synthetic_case(tmp_path_factory.mktemp("static"), "static", 90, "left")


@pytest.mark.slow
def test_synthetic_panzoom_camera_from_the_usd(panzoom):
    w, h = SYNTH_SIZE
    ht, hc = panzoom["h_truth"], panzoom["h_capture"]
    assert hc.shape == ht.shape == (150, 3, 3)
    e0, ek = corner_errors(hc, ht, w, h)
    mag = np.array([magnification(ht[k], w, h) for k in range(len(ht))])
    k0, kk = int(e0.argmax()), int(ek.argmax())
    print(f"\n[panzoom 150 @ {w}x{h}] corner error, frame-k px: median {np.median(ek):.3f} max {ek.max():.3f} "
          f"(frame {kk}); frame-0 px: median {np.median(e0):.3f} max {e0.max():.3f} (frame {k0}: there one "
          f"frame-k pixel at the corners stretches to {mag[k0].min():.1f}–{mag[k0].max():.1f} frame-0 pixels, "
          f"error ratio frame-0/frame-k {e0[k0] / max(ek[k0], 1e-9):.1f}); stretch over the clip "
          f"{mag.min():.2f}–{mag.max():.2f}, per-frame max: median {np.median(mag.max(axis=1)):.2f}")
    assert np.median(ek) <= 0.3, np.median(ek)
    assert ek.max() <= 1.5, (ek.max(), kk)
    assert np.median(e0) <= 0.3, np.median(e0)
    # Also in frame-0 pixels, where the last frames' corners (a 56° pan) are magnified ~30×.
    assert e0.max() <= 1.5, (e0.max(), k0)


@pytest.mark.slow
def test_synthetic_panzoom_mosaic_and_walker_mask(panzoom):
    w, h = SYNTH_SIZE
    tex_c, g_c, size_c = plane_to_frames(panzoom["run_dir"] / "walker.usda")
    tex_t, g_t, size_t = plane_to_frames(panzoom["shot"] / "truth.usda")
    assert size_c == size_t == (w, h)
    walker = panzoom["truth_masks"]
    per_frame, sq_out, n_out, sq_all, n_all = [], 0.0, 0, 0.0, 0
    for k in range(0, len(g_c), 10):
        img_c, val_c = warp_into_frame(tex_c, g_c[k], (w, h))
        img_t, val_t = warp_into_frame(tex_t, g_t[k], (w, h))
        both = val_c & val_t
        away = both & ~cv2.dilate(walker[k].astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        d2 = ((img_c - img_t) ** 2).mean(axis=2)
        per_frame.append(psnr(d2[away].mean()))
        sq_out, n_out = sq_out + d2[away].sum(), n_out + away.sum()
        sq_all, n_all = sq_all + d2[both].sum(), n_all + both.sum()
        assert both.mean() > 0.95, f"frame {k}: the planes cover only {both.mean():.2f} of the frame"
    p_out, p_all = psnr(sq_out / n_out), psnr(sq_all / n_all)
    iou = mask_iou(panzoom["walker_masks"], walker)
    print(f"\n[panzoom mosaic] PSNR vs the truth texture in frames 0,10,…,140 outside the walker: pooled "
          f"{p_out:.2f} dB (per frame median {np.median(per_frame):.2f}, min {min(per_frame):.2f} at frame "
          f"{10 * int(np.argmin(per_frame))}); whole "
          f"union incl. walker pixels {p_all:.2f} dB")
    print(f"[panzoom walker] IoU vs truth silhouettes: median {np.nanmedian(iou):.3f}, "
          f"p10 {np.nanpercentile(iou, 10):.3f}, min {np.nanmin(iou):.3f} over {np.isfinite(iou).sum()} frames")
    assert p_out >= 35.0, p_out
    assert np.nanmedian(iou) >= 0.90, np.nanmedian(iou)


@pytest.mark.slow
def test_synthetic_static_camera_and_walker_mask(static_left):
    w, h = SYNTH_SIZE
    hc = static_left["h_capture"]
    moved = corner_motion(hc, w, h)
    e0, _ = corner_errors(hc, static_left["h_truth"], w, h)
    iou = mask_iou(static_left["walker_masks"], static_left["truth_masks"])
    print(f"\n[static left 90] corner motion (processing = full px): max {moved.max():.3f}, median "
          f"{np.median(moved):.3f}; vs truth max {e0.max():.3f}; walker IoU median {np.nanmedian(iou):.3f}, "
          f"p10 {np.nanpercentile(iou, 10):.3f}")
    assert moved.max() <= 1.0, moved.max()
    assert np.nanmedian(iou) >= 0.90, np.nanmedian(iou)


# -- real data ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sports2d_capture(shared_data, tmp_path_factory) -> dict:
    run_dir = tmp_path_factory.mktemp("sports2d") / "capture"
    video = shared_data / "video" / "sports2d_demo.mp4"
    run = capture_preprocess(video, run_dir)
    assert run["stages"]["preprocess"]["status"] == "done"
    return {"video": video, "run_dir": run_dir, "run": run}


@pytest.mark.slow
@pytest.mark.realdata
def test_sports2d_static_camera_from_the_usd(sports2d_capture):
    from pxr import Usd

    from pipeline.usd.shot_info import read_resolution
    from tests.support.truth import background_homographies

    path = sports2d_capture["run_dir"] / "walker.usda"
    fw, fh = read_resolution(Usd.Stage.Open(str(path)))
    from pipeline.mask_video import iter_masks

    ph, pw = next(iter_masks(sports2d_capture["run_dir"] / "masks" / "walker.mkv")).shape
    moved_full = corner_motion(background_homographies(path), fw, fh)
    moved_proc = corner_motion(background_homographies(path, pw / fw), pw, pw / fw * fh)  # x scale (y differs < 0.1 %)
    print(f"\n[sports2d {fw}x{fh}, processed {pw}x{ph}] corner motion vs frame 0: full-frame px max "
          f"{moved_full.max():.3f} median {np.median(moved_full):.3f}; processing px max {moved_proc.max():.3f}")
    assert len(moved_full) == 230
    assert moved_full.max() <= 1.0, moved_full.max()  # full-frame pixels (the stricter measure)


@pytest.mark.slow
@pytest.mark.realdata
def test_sports2d_walker_is_the_woman_never_the_man(sports2d_capture):
    from tests.test_preprocess_walker import (
        MAN_KEYS,
        WOMAN_FULLY_IN_VIEW,
        WOMAN_KEYS,
        _interp_keys,
    )

    masks = read_walker_masks(sports2d_capture["run_dir"])
    assert masks.shape == (230, 360, 640)  # the keyed boxes' raster
    per_frame = json.loads((sports2d_capture["run_dir"] / "run.json").read_text())["stages"]["preprocess"]["per_frame"]
    present = np.array(per_frame["walker_present"])
    assert np.array_equal(present, masks.any(axis=(1, 2))), "run.json walker_present disagrees with walker.mkv"
    misses, on_man = [], []
    man_share = np.zeros(len(masks))
    for k in range(len(masks)):
        ys, xs = np.nonzero(masks[k])
        if not len(xs):
            if k in WOMAN_FULLY_IN_VIEW:
                misses.append(k)
            continue
        cx, cy = xs.mean() + 0.5, ys.mean() + 0.5
        x0, y0, x1, y1 = _interp_keys(MAN_KEYS, min(k, 229))
        man_share[k] = np.mean((xs + 0.5 >= x0) & (xs + 0.5 <= x1) & (ys + 0.5 >= y0) & (ys + 0.5 <= y1))
        if x0 <= cx <= x1 and y0 <= cy <= y1:
            on_man.append(k)
        if k in WOMAN_FULLY_IN_VIEW:
            left, right = _interp_keys(WOMAN_KEYS, k)
            box_ok = xs.min() < right + 15 and xs.max() + 1 > left - 15
            if not (left - 15 <= cx <= right + 15 and 180 <= cy <= 350 and box_ok):
                misses.append(k)
    print(f"\n[sports2d walker] present in {present.sum()}/230 frames, {present[WOMAN_FULLY_IN_VIEW].sum()}/"
          f"{len(WOMAN_FULLY_IN_VIEW)} of the woman's fully-in-view frames; not on her: {misses}; centroid on "
          f"the man: {on_man}; largest share of walker pixels inside the man's box {man_share.max():.3f}")
    assert not misses, f"frames where the walker is not the woman: {misses}"
    assert not on_man, f"frames where the walker is the man: {on_man}"


@pytest.mark.slow
@pytest.mark.realdata
def test_sports2d_background_plate_psnr(sports2d_capture):
    from pipeline.mask_video import iter_masks
    from pipeline.video import iter_frames

    run_dir = sports2d_capture["run_dir"]
    tex, g, (fw, fh) = plane_to_frames(run_dir / "walker.usda")
    movers = iter_masks(run_dir / "masks" / "movers.mkv")
    first = next(movers)
    ph, pw = first.shape
    s = np.diag([pw / fw, ph / fh, 1.0])  # full → processing raster (corner-origin: exact)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))  # 3 px
    values, away_frac = [], []
    for k, (frame, moving) in enumerate(zip(iter_frames(sports2d_capture["video"]), itertools.chain([first], movers))):
        small = cv2.resize(frame, (pw, ph), interpolation=cv2.INTER_AREA).astype(np.float32)
        plate, valid = warp_into_frame(tex, s @ g[k], (pw, ph), ss=2)
        away = valid & ~cv2.dilate(moving.astype(np.uint8), kernel).astype(bool)
        away_frac.append(away.mean())
        values.append(psnr(((plate - small) ** 2).mean(axis=2)[away].mean()))
    values = np.array(values)
    print(f"\n[sports2d plate] PSNR vs the frames ({pw}x{ph}) outside the movers (dilated 3 px), 230 frames: "
          f"median {np.median(values):.2f} dB, min {values.min():.2f} (frame {values.argmin()}), "
          f"p10 {np.percentile(values, 10):.2f}; compared fraction median {np.median(away_frac):.2f}")
    assert len(values) == 230
    assert np.median(values) >= 30.0, np.median(values)


def virtual_capture(shared_data, root: Path, follow: bool = False) -> tuple[dict, np.ndarray]:
    """The virtual pan-zoom (`follow`: the window framing the woman whole) encoded and captured
    into root/capture: run.json's dict and the frame k → frame 0 truth."""
    from pipeline.video import VideoWriter
    from tests.test_preprocess_registration import virtual_pan_zoom

    frames, truth = virtual_pan_zoom(shared_data, follow=follow)
    path = root / "virtual.mp4"
    with VideoWriter(path, 640, 360, 30, crf=18) as vw:
        for f in frames():
            vw.write(f)
    return capture_preprocess(path, root / "capture"), truth


def check_virtual_camera(root: Path, run: dict, truth: np.ndarray, label: str) -> None:
    from tests.support.truth import background_homographies

    est = background_homographies(root / "capture" / "walker.usda")
    e0, ek = corner_errors(est, truth, 640, 360)
    print(f"\n[{label} 640x360] corner error frame-0 px: median {np.median(e0):.3f} max {e0.max():.3f} "
          f"(frame {e0.argmax()}); frame-k px: median {np.median(ek):.3f} max {ek.max():.3f}; "
          f"{run['stages']['preprocess']['notes']}")
    assert np.median(e0) <= 0.5, np.median(e0)
    assert e0.max() <= 2.0, e0.max()


@pytest.mark.slow
@pytest.mark.realdata
def test_virtual_pan_zoom_camera_from_the_usd(shared_data, tmp_path_factory):
    root = tmp_path_factory.mktemp("virtual")
    run, truth = virtual_capture(shared_data, root)
    check_virtual_camera(root, run, truth, "virtual pan-zoom")


WOMAN_Y = (180.0, 350.0)
"""The woman's head and feet on the static clip's 640×360 raster (her keyed boxes are x only)."""


@pytest.mark.slow
@pytest.mark.realdata
def test_virtual_follow_camera_walker_is_the_woman(shared_data, tmp_path_factory):
    """Under a moving camera that frames her whole the walker is the woman too: each mask's
    centroid, taken back through the window onto the static clip's 640×360 raster (the keyed
    boxes'), is on her wherever the window shows her whole (1.3 of her keyed widths inside it,
    head to feet), never on the man. (The registration clip's tighter window cuts her at the
    hips in every frame: a walker never seen whole cannot be placed.)"""
    from tests.test_preprocess_registration import (
        VIRTUAL_HALF,
        virtual_pan_zoom_windows,
    )
    from tests.test_preprocess_walker import (
        MAN_KEYS,
        WOMAN_FULLY_IN_VIEW,
        WOMAN_KEYS,
        _interp_keys,
    )

    root = tmp_path_factory.mktemp("virtual_follow")
    run, truth = virtual_capture(shared_data, root, follow=True)
    check_virtual_camera(root, run, truth, "virtual follow")
    masks = read_walker_masks(root / "capture")
    to_clip = np.diag([640 / VIRTUAL_HALF[0], 360 / VIRTUAL_HALF[1], 1.0])
    windows = virtual_pan_zoom_windows(len(masks), follow=True)
    in_window, misses, on_man = [], [], []
    for k, mask in enumerate(masks):
        crop_to_clip = to_clip @ np.linalg.inv(windows[k])
        left, right = _interp_keys(WOMAN_KEYS, k)
        margin = 0.15 * (right - left)
        (win_left, win_top, _), (win_right, win_bottom, _) = crop_to_clip @ [0.0, 0.0, 1.0], crop_to_clip @ [640.0, 360.0, 1.0]
        whole = (k in WOMAN_FULLY_IN_VIEW and win_left <= left - margin and right + margin <= win_right
                 and win_top <= WOMAN_Y[0] and WOMAN_Y[1] <= win_bottom)
        ys, xs = np.nonzero(mask)
        if whole:
            in_window.append(k)
        if not len(xs):
            if whole:
                misses.append(k)
            continue
        cx, cy, _ = crop_to_clip @ [xs.mean() + 0.5, ys.mean() + 0.5, 1.0]
        x0, y0, x1, y1 = _interp_keys(MAN_KEYS, min(k, 229))
        if x0 <= cx <= x1 and y0 <= cy <= y1:
            on_man.append(k)
        if whole and not (left - 15 <= cx <= right + 15 and WOMAN_Y[0] <= cy <= WOMAN_Y[1]):
            misses.append(k)
    print(f"[virtual follow walker] the woman whole in the window in {len(in_window)} frames "
          f"({in_window[0] if in_window else '-'}..{in_window[-1] if in_window else '-'}); not on her: {misses}; "
          f"on the man: {on_man}")
    assert len(in_window) >= 30, in_window
    assert not misses, f"frames where the walker is not the woman: {misses}"
    assert not on_man, f"frames where the walker is the man: {on_man}"
