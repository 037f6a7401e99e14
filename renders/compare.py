"""Render-vs-video metrics: pure numpy/OpenCV/colour-science over arrays (no pxr, no mitsuba).

Conventions (every function says which it takes):
- Images come in as linear Rec.709 RGB float32 (H, W, 3) — the render as Mitsuba returns it,
  the video frame decoded and linearised — and the photometric scores are taken on their
  sRGB-encoded values in [0, 1] (`encode`), the convention PSNR and SSIM figures are usually
  quoted in: 1.0 is code value 255, so a PSNR here is the PSNR of the 8-bit frames (without
  the rounding to whole code values).
- PSNR = 10·log10(1 / MSE), the MSE taken over every channel of the pixels in the region;
  +inf when the images are identical there, NaN when the region is empty.
- SSIM: Wang, Bovik, Sheikh & Simoncelli 2004 (IEEE TIP 13(4)), on luma
  Y' = 0.2126 R' + 0.7152 G' + 0.0722 B' of the sRGB-encoded values (one channel: structure
  lives in luma, and it keeps the figure comparable to greyscale SSIM), with an 11×11
  Gaussian window of σ = 1.5, K1 = 0.01, K2 = 0.03, dynamic range L = 1, population
  (not sample) statistics. The SSIM map is computed over the whole frame (cv2.GaussianBlur,
  borders reflected) and a region's SSIM is the mean of the map over its pixels.
- ΔE: CIEDE2000 (`colour.delta_E(..., method="CIE 2000")`) between CIE L*a*b* (D65) values
  obtained from linear Rec.709 RGB through XYZ; a region's ΔE is the mean over its pixels.
- Masks are bool (H, W); a box is (x0, y0, x1, y1) in pixels, x1/y1 exclusive (numpy slices).

Regions (`frame_metrics`):
- whole frame;
- background: outside the union of the detected walker mask, the rendered walker silhouette
  and the movers mask (those that exist), dilated by `background_margin_px`, so that neither
  the walker, its blur and mask errors, nor other people count against the background;
- walker box: the bounding box of detected ∪ rendered walker, padded by `box_pad_px` and
  clipped to the frame (absent when neither shows a walker pixel);
- walker pixels (for ΔE): detected ∩ rendered, the rendered silhouette first eroded by one
  pixel so that pixels mixed with the background at its edge do not count; the rendered
  silhouette alone when no detected mask is given.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass

import cv2
import numpy as np

os.environ.setdefault("COLOUR_SCIENCE__FILTER_USAGE_WARNINGS", "True")
import colour

SSIM_WINDOW = 11
SSIM_SIGMA = 1.5
SSIM_K1 = 0.01
SSIM_K2 = 0.03
LUMA_709 = np.array([0.2126, 0.7152, 0.0722], dtype=np.float64)
"""Rec.709 luma weights, applied to sRGB-encoded (not linear) values as Y' is defined."""

BACKGROUND_MARGIN_PX = 4
"""Dilation of the walker/movers union before the background region is taken (pixels)."""
BOX_PAD_PX = 4
"""Padding of the walker box (pixels)."""

_SRGB = colour.RGB_COLOURSPACES["sRGB"]


def _check_image(name: str, image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{name} must be (H, W, 3), got {image.shape}")
    return image


def _check_pair(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b = _check_image("a", a), _check_image("b", b)
    if a.shape != b.shape:
        raise ValueError(f"images differ in shape: {a.shape} and {b.shape}")
    return a, b


def _check_mask(mask: np.ndarray | None, shape: tuple[int, int], name: str = "mask") -> np.ndarray | None:
    if mask is None:
        return None
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != shape:
        raise ValueError(f"{name} must be {shape}, got {mask.shape}")
    return mask


def encode(linear: np.ndarray) -> np.ndarray:
    """Linear Rec.709 RGB (any shape) → sRGB-encoded float32 in [0, 1] (clipped first)."""
    return np.asarray(colour.models.eotf_inverse_sRGB(np.clip(linear, 0.0, 1.0)), dtype=np.float32)


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR in dB of two sRGB-encoded (H, W, 3) images in [0, 1] over `mask` (None: all pixels).

    +inf when they are identical over the region, NaN when the region is empty.
    """
    a, b = _check_pair(a, b)
    mask = _check_mask(mask, a.shape[:2])
    d = a.astype(np.float64) - b.astype(np.float64)
    if mask is not None:
        d = d[mask]
    if d.size == 0:
        return math.nan
    mse = float(np.mean(d * d))
    return math.inf if mse == 0.0 else 10.0 * math.log10(1.0 / mse)


def luma(encoded: np.ndarray) -> np.ndarray:
    """Y' (H, W) float64 of sRGB-encoded (H, W, 3) values (Rec.709 weights)."""
    return np.asarray(_check_image("image", encoded), dtype=np.float64) @ LUMA_709


def ssim_map(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel SSIM (H, W) float64 of two sRGB-encoded (H, W, 3) images in [0, 1], on luma
    (Wang et al. 2004: 11×11 Gaussian window σ = 1.5, K1 = 0.01, K2 = 0.03, L = 1)."""
    a, b = _check_pair(a, b)
    x, y = luma(a), luma(b)
    c1, c2 = SSIM_K1**2, SSIM_K2**2

    def blur(v: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(v, (SSIM_WINDOW, SSIM_WINDOW), SSIM_SIGMA, borderType=cv2.BORDER_REFLECT)

    mx, my = blur(x), blur(y)
    sxx = blur(x * x) - mx * mx
    syy = blur(y * y) - my * my
    sxy = blur(x * y) - mx * my
    num = (2 * mx * my + c1) * (2 * sxy + c2)
    den = (mx * mx + my * my + c1) * (sxx + syy + c2)
    return num / den


def region_mean(values: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean of a (H, W) map over `mask` (None: all of it); NaN for an empty region."""
    values = np.asarray(values)
    mask = _check_mask(mask, values.shape)
    sel = values if mask is None else values[mask]
    return float(np.mean(sel)) if sel.size else math.nan


def ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean SSIM of two sRGB-encoded (H, W, 3) images over `mask` (None: the whole frame)."""
    return region_mean(ssim_map(a, b), mask)


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two bool (H, W) masks; NaN when both are empty."""
    a = np.asarray(a, dtype=bool)
    b = _check_mask(b, a.shape, "b")
    union = int(np.count_nonzero(a | b))
    return math.nan if union == 0 else int(np.count_nonzero(a & b)) / union


def linear_to_lab(linear: np.ndarray) -> np.ndarray:
    """Linear Rec.709 RGB (..., 3) → CIE L*a*b* (..., 3) float64, D65 white (L* = 100 for 1, 1, 1)."""
    xyz = colour.RGB_to_XYZ(np.asarray(linear, dtype=np.float64), _SRGB, apply_cctf_decoding=False)
    return np.asarray(colour.XYZ_to_Lab(xyz, _SRGB.whitepoint), dtype=np.float64)


def delta_e2000(lab_a: np.ndarray, lab_b: np.ndarray) -> np.ndarray:
    """CIEDE2000 colour difference of two L*a*b* arrays (..., 3) → (...)."""
    return np.asarray(colour.delta_E(lab_a, lab_b, method="CIE 2000"), dtype=np.float64)


def mean_delta_e(a_linear: np.ndarray, b_linear: np.ndarray, mask: np.ndarray) -> float:
    """Mean CIEDE2000 between two linear Rec.709 (H, W, 3) images over `mask`; NaN if empty."""
    a, b = _check_pair(a_linear, b_linear)
    mask = _check_mask(mask, a.shape[:2])
    if not mask.any():
        return math.nan
    return float(np.mean(delta_e2000(linear_to_lab(a[mask]), linear_to_lab(b[mask]))))


def _disk(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def background_region(shape: tuple[int, int], *masks: np.ndarray | None,
                      margin_px: int = BACKGROUND_MARGIN_PX) -> np.ndarray:
    """bool (H, W): pixels outside the union of `masks` (None entries skipped) dilated by a
    disk of radius `margin_px`."""
    union = np.zeros(shape, dtype=bool)
    for i, m in enumerate(masks):
        m = _check_mask(m, shape, f"mask {i}")
        if m is not None:
            union |= m
    if margin_px > 0 and union.any():
        union = cv2.dilate(union.astype(np.uint8), _disk(margin_px)).astype(bool)
    return ~union


def mask_box(mask: np.ndarray, pad_px: int = BOX_PAD_PX) -> tuple[int, int, int, int] | None:
    """(x0, y0, x1, y1) bounding box of a bool (H, W) mask, padded and clipped to the frame
    (x1, y1 exclusive); None when the mask is empty."""
    mask = np.asarray(mask, dtype=bool)
    ys = np.flatnonzero(mask.any(axis=1))
    xs = np.flatnonzero(mask.any(axis=0))
    if ys.size == 0:
        return None
    h, w = mask.shape
    return (max(int(xs[0]) - pad_px, 0), max(int(ys[0]) - pad_px, 0),
            min(int(xs[-1]) + 1 + pad_px, w), min(int(ys[-1]) + 1 + pad_px, h))


def box_mask(shape: tuple[int, int], box: tuple[int, int, int, int] | None) -> np.ndarray:
    """bool (H, W), True inside `box` (none when it is None)."""
    out = np.zeros(shape, dtype=bool)
    if box is not None:
        x0, y0, x1, y1 = box
        out[y0:y1, x0:x1] = True
    return out


def walker_pixels(rendered: np.ndarray, detected: np.ndarray | None) -> np.ndarray:
    """bool (H, W): the rendered silhouette eroded by one pixel, ∩ the detected mask if given."""
    rendered = np.asarray(rendered, dtype=bool)
    inner = cv2.erode(rendered.astype(np.uint8), np.ones((3, 3), np.uint8),
                      borderType=cv2.BORDER_REPLICATE).astype(bool)
    return inner if detected is None else inner & _check_mask(detected, rendered.shape, "detected")


@dataclass(frozen=True)
class FrameMetrics:
    """Scores of one frame (NaN where a score is undefined: an empty region, no detected mask).

    Attributes:
        psnr, psnr_background, psnr_walker_box: dB over the whole frame, the background region
            and the walker box (sRGB-encoded values; +inf where identical).
        ssim, ssim_background, ssim_walker_box: mean SSIM (luma) over the same regions.
        iou: rendered silhouette vs detected walker mask (NaN without a detected mask or when
            both are empty).
        delta_e: mean CIEDE2000 over the walker pixels.
        walker_box: (x0, y0, x1, y1) or None.
        rendered_px, detected_px: walker pixel counts (detected_px -1 without a mask).
        background_px, walker_px: pixel counts of the background region and the ΔE region.
    """

    psnr: float
    psnr_background: float
    psnr_walker_box: float
    ssim: float
    ssim_background: float
    ssim_walker_box: float
    iou: float
    delta_e: float
    walker_box: tuple[int, int, int, int] | None
    rendered_px: int
    detected_px: int
    background_px: int
    walker_px: int

    def as_dict(self) -> dict:
        return asdict(self)


def frame_metrics(
    video_linear: np.ndarray,
    render_linear: np.ndarray,
    rendered_walker: np.ndarray,
    detected_walker: np.ndarray | None = None,
    movers: np.ndarray | None = None,
    background_margin_px: int = BACKGROUND_MARGIN_PX,
    box_pad_px: int = BOX_PAD_PX,
) -> FrameMetrics:
    """Every score of one frame.

    Args:
        video_linear: the video frame, linear Rec.709 RGB float32 (H, W, 3).
        render_linear: the render of the same frame, same form.
        rendered_walker: bool (H, W) walker silhouette of the render.
        detected_walker: bool (H, W) walker mask detected in the video, or None.
        movers: bool (H, W) mask of every mover in the video, or None.
        background_margin_px, box_pad_px: see the module docstring.
    """
    video_linear, render_linear = _check_pair(video_linear, render_linear)
    shape = video_linear.shape[:2]
    rendered = _check_mask(rendered_walker, shape, "rendered_walker")
    detected = _check_mask(detected_walker, shape, "detected_walker")
    movers = _check_mask(movers, shape, "movers")
    a, b = encode(video_linear), encode(render_linear)
    smap = ssim_map(a, b)
    background = background_region(shape, detected, rendered, movers, margin_px=background_margin_px)
    walker_union = rendered if detected is None else rendered | detected
    box = mask_box(walker_union, box_pad_px)
    in_box = box_mask(shape, box)
    pixels = walker_pixels(rendered, detected)
    return FrameMetrics(
        psnr=psnr(a, b),
        psnr_background=psnr(a, b, background),
        psnr_walker_box=psnr(a, b, in_box),
        ssim=region_mean(smap),
        ssim_background=region_mean(smap, background),
        ssim_walker_box=region_mean(smap, in_box),
        iou=math.nan if detected is None else mask_iou(rendered, detected),
        delta_e=mean_delta_e(video_linear, render_linear, pixels),
        walker_box=box,
        rendered_px=int(np.count_nonzero(rendered)),
        detected_px=-1 if detected is None else int(np.count_nonzero(detected)),
        background_px=int(np.count_nonzero(background)),
        walker_px=int(np.count_nonzero(pixels)),
    )


def summarize(values, select: np.ndarray | None = None) -> dict:
    """Median, p10, p90, min, max, mean and count of the finite values (those `select`ed).

    NaN (undefined) values are left out. +inf (identical images) counts as larger than any
    finite value: with one present the quantiles are order statistics (inverted CDF) instead of
    interpolated, and the mean is taken over the finite values only. Every figure is None when
    no value is usable.
    """
    v = np.asarray(values, dtype=np.float64)
    if select is not None:
        v = v[np.asarray(select, dtype=bool)]
    v = v[~np.isnan(v)]
    finite = v[np.isfinite(v)]
    if v.size == 0:
        return {"median": None, "p10": None, "p90": None, "min": None, "max": None, "mean": None, "count": 0}

    # With ±inf among the values, interpolating would give NaN (inf - inf): take order
    # statistics (a value that occurs) instead.
    method = "linear" if finite.size == v.size else "inverted_cdf"

    def q(p: float) -> float:
        return float(np.quantile(v, p, method=method))

    return {
        "median": q(0.5), "p10": q(0.1), "p90": q(0.9),
        "min": float(v.min()), "max": float(v.max()),
        "mean": float(finite.mean()) if finite.size else None,
        "count": int(v.size),
    }


__all__ = [
    "BACKGROUND_MARGIN_PX", "BOX_PAD_PX", "FrameMetrics", "background_region", "box_mask", "delta_e2000",
    "encode", "frame_metrics", "linear_to_lab", "luma", "mask_box", "mask_iou", "mean_delta_e", "psnr",
    "region_mean", "ssim", "ssim_map", "summarize", "walker_pixels",
]
