"""Distance, phase and edge maps of the model walkers and of the data (paper §V, eqs. 5–6).

Model side (once per shot, P templates):
- Γ_M, the distance map (eq. 5): Γ_M(x) = exp(−d(x) / α) where d(x) is the Euclidean distance
  from pixel x to the nearest model edge pixel, and Γ_M = 0 where d > δΓ. The paper weights
  data edges by a decreasing function of their distance to the model's contours, truncated at
  δΓ; we chose the exponential (a chamfer weight that is 1 on the contour and falls by e every
  α pixels). d is OpenCV's exact Euclidean distance transform, not a chamfer approximation.
- Φ_M, the phase map (eq. 6): the gradient orientation of the Gaussian-blurred (σ = β) model
  walker. The "model walker image" is layered: each limb chain's visible region is blurred on
  its own, and at each pixel the orientation is taken from the chain whose blurred boundary is
  steepest there. A single grey-level image would mix the orientations of a silhouette
  contour and an occlusion contour where they meet; per-chain layers keep each contour's own
  normal. Orientations are taken modulo π (contrast polarity is unknown in the data).

Data side (every frame, in the canonical raster):
- data edges: Canny on the canonical grey image (Gaussian σ = 1 px, Sobel, non-maximum
  suppression along the gradient direction quantised to 45°, double threshold), with the
  thresholds relative to the frame's own contrast (the 90th percentile of the gradient
  magnitude inside the walker's region), restricted to that region (the dilated walker mask,
  or the union of the model silhouettes when no mask exists). Hysteresis keeps a weak edge
  pixel that is connected to a strong one through at most `HYSTERESIS_STEPS` weak pixels
  (8-connected) instead of iterating to convergence: a fixed, small amount of work per frame,
  and the walker's contours are short at this scale anyway.
- Φ_D: gradient orientation of the Gaussian-blurred (σ = β) grey image, modulo π.

Implementation notes. The data side is batched torch over (N, H, W), device-agnostic; the
model side (P templates, once per shot and per obliquity group) uses OpenCV on the CPU, which
for a few hundred 90×76 maps is an order of magnitude faster than torch there, and hands
torch tensors to the device. The Gaussian
and Sobel filters are written as sums of shifted slices (they reproduce kornia's
gaussian_blur2d and spatial_gradient with replicated borders, which tests check): on a CPU,
convolution of N tiny single-channel rasters is tens of times slower than these elementwise
passes. Binary dilation is a separable OR over shifted slices.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from pipeline.distance import euclidean_distance

CANNY_SIGMA = 1.0
"""Standard deviation (canonical px) of Canny's own smoothing: one pixel, as is usual."""

HYSTERESIS_STEPS = 4
"""Weak edge pixels join the edge map when within this many 8-connected steps of a strong one."""

REFERENCE_QUANTILE = 0.9
"""The frame's reference gradient is this quantile of the magnitude inside the region."""


def _odd_kernel(sigma: float) -> int:
    return 2 * math.ceil(3.0 * sigma) + 1


def gaussian_kernel(sigma: float) -> torch.Tensor:
    """1-D Gaussian taps, (2·⌈3σ⌉ + 1,) float32, summing to 1."""
    r = _odd_kernel(sigma) // 2
    x = torch.arange(-r, r + 1, dtype=torch.float32)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def _replicate_pad(images: torch.Tensor, r: int) -> torch.Tensor:
    return F.pad(images[None], (r, r, r, r), mode="replicate")[0]


def gaussian_blur(images: torch.Tensor, sigma: float) -> torch.Tensor:
    """Gaussian blur of (N, H, W) float images, border pixels replicated → (N, H, W).

    Same result as kornia.filters.gaussian_blur2d(..., border_type="replicate") with a
    (2·⌈3σ⌉ + 1)² kernel, computed as two separable passes of shifted-slice sums: on CPU this
    is several times faster than a grouped convolution for the small rasters used here.
    """
    images = images.float()
    k = gaussian_kernel(sigma).tolist()
    r = len(k) // 2
    h, w = images.shape[-2:]
    p = _replicate_pad(images, r)
    rows = p[:, :, 0:w] * k[0]
    for i in range(1, len(k)):
        rows.add_(p[:, :, i:i + w], alpha=k[i])
    out = rows[:, 0:h] * k[0]
    for i in range(1, len(k)):
        out.add_(rows[:, i:i + h], alpha=k[i])
    return out


def gradient(images: torch.Tensor, normalized: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """Sobel gradient (gx, gy) of (N, H, W) images, each (N, H, W); x right, y down.

    Same as kornia.filters.spatial_gradient(mode="sobel") (replicated border); `normalized`
    divides by 8 (the kernel's absolute sum), as kornia does.
    """
    images = images.float()
    h, w = images.shape[-2:]
    p = _replicate_pad(images, 1)
    dx = p[:, :, 2:] - p[:, :, :-2]  # (N, H + 2, W)
    dy = p[:, 2:, :] - p[:, :-2, :]  # (N, H, W + 2)
    gx = dx[:, 0:h] + 2.0 * dx[:, 1:h + 1] + dx[:, 2:h + 2]
    gy = dy[:, :, 0:w] + 2.0 * dy[:, :, 1:w + 1] + dy[:, :, 2:w + 2]
    if normalized:
        gx, gy = gx * 0.125, gy * 0.125
    return gx, gy


def orientation(images: torch.Tensor, sigma: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Gradient orientation modulo π and magnitude of Gaussian-blurred (N, H, W) images.

    Returns:
        (phi (N, H, W) in [0, π) radians measured from +x towards +y (image y down),
        magnitude (N, H, W)).
    """
    gx, gy = gradient(gaussian_blur(images, sigma))
    return torch.remainder(torch.atan2(gy, gx), math.pi), torch.sqrt(gx * gx + gy * gy)


def dilate(mask: torch.Tensor, radius: int) -> torch.Tensor:
    """Binary dilation of (N, H, W) bool masks by a (2r+1)² square (separable)."""
    r = int(radius)
    if r <= 0:
        return mask
    h, w = mask.shape[-2:]
    p = F.pad(mask, (r, r, 0, 0))
    out = p[..., 0:w].clone()
    for i in range(1, 2 * r + 1):
        out |= p[..., i:i + w]
    p = F.pad(out, (0, 0, r, r))
    out = p[..., 0:h, :].clone()
    for i in range(1, 2 * r + 1):
        out |= p[..., i:i + h, :]
    return out


def distance_map(edges: torch.Tensor, alpha: float, delta_gamma: float) -> torch.Tensor:
    """Γ_M (eq. 5) of (P, H, W) bool edge maps → (P, H, W) float32 in [0, 1], same device.

    Γ = exp(−d / α) with d the Euclidean distance to the nearest edge pixel (the exact distance
    transform, `pipeline.distance`), 0 beyond δΓ. Computed once per shot on the CPU.
    """
    if edges.ndim != 3:
        raise ValueError(f"edges must be (P, H, W), got {tuple(edges.shape)}")
    e = edges.detach().cpu().numpy()
    out = np.zeros(e.shape, np.float32)
    for i in range(len(e)):
        if not e[i].any():
            continue
        d = euclidean_distance((~e[i]).astype(np.uint8))
        out[i] = np.where(d <= delta_gamma, np.exp(-d / alpha), 0.0)
    return torch.as_tensor(out, device=edges.device)


def model_phase_map(coverage: torch.Tensor, beta: float) -> torch.Tensor:
    """Φ_M (eq. 6) of layered model walkers: (P, C, H, W) chain coverage → (P, H, W) in [0, π).

    Each chain layer is blurred (σ = β, replicated border) and differentiated (Sobel); the
    orientation at a pixel is that of the layer with the steepest gradient there. Computed once
    per shot on the CPU with OpenCV (the same filters as `gaussian_blur` and `gradient`, up to
    float rounding), returned on the input's device.
    """
    if coverage.ndim != 4:
        raise ValueError(f"coverage must be (P, C, H, W), got {tuple(coverage.shape)}")
    cov = coverage.detach().cpu().numpy().astype(np.float32)
    p, c, h, w = cov.shape
    k = _odd_kernel(beta)
    out = np.zeros((p, h, w), np.float32)
    for i in range(p):
        best = np.full((h, w), -1.0, np.float32)
        bx = np.zeros((h, w), np.float32)
        by = np.zeros((h, w), np.float32)
        for j in range(c):
            if not cov[i, j].any():
                continue
            blurred = cv2.GaussianBlur(cov[i, j], (k, k), beta, borderType=cv2.BORDER_REPLICATE)
            gx = cv2.Sobel(blurred, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
            gy = cv2.Sobel(blurred, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
            mag = gx * gx + gy * gy
            better = mag > best
            best = np.where(better, mag, best)
            bx = np.where(better, gx, bx)
            by = np.where(better, gy, by)
        out[i] = np.mod(np.arctan2(by, bx), np.pi)
    return torch.as_tensor(out, device=coverage.device)


def model_support(silhouettes: torch.Tensor, radius: int) -> torch.Tensor:
    """(H, W) bool: where any model walker can be (union of (P, H, W) silhouettes, dilated)."""
    return dilate(silhouettes.any(dim=0, keepdim=True), radius)[0]


def region_quantile(values: torch.Tensor, region: torch.Tensor, q: float, bins: int = 256) -> torch.Tensor:
    """(N,) approximate q-quantile of non-negative `values` (N, H, W) inside `region` (N, H, W).

    A histogram on a square-root scale between 0 and each frame's maximum (relative error of
    a bin width, < 1 % of the maximum): batched, with no per-frame sort.
    """
    n = values.shape[0]
    v = values.reshape(n, -1)
    m = region.reshape(n, -1)
    vmax = torch.where(m, v, torch.zeros_like(v)).amax(dim=1).clamp(min=1e-12)
    t = torch.sqrt(v / vmax[:, None]).clamp(0.0, 1.0)
    idx = torch.clamp((t * bins).long(), 0, bins - 1)
    hist = torch.zeros((n, bins), device=values.device).scatter_add_(1, idx, m.float())
    cum = hist.cumsum(dim=1)
    total = cum[:, -1:]
    k = (cum >= q * total).float().argmax(dim=1)
    x = (k.float() + 0.5) / bins
    return torch.where(total[:, 0] >= 16, vmax * x * x, torch.zeros_like(vmax))


def canny(grey: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Canny edges of (N, H, W) images with per-frame thresholds low, high (N,) → (N, H, W) bool.

    Thresholds are in units of the unnormalised Sobel magnitude of the σ = 1 blurred image
    (the convention of kornia.filters.canny).
    """
    gx, gy = gradient(gaussian_blur(grey, CANNY_SIGMA), normalized=False)
    return canny_from_gradient(gx, gy, low, high)


def canny_from_gradient(gx: torch.Tensor, gy: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Non-maximum suppression and double threshold of a (N, H, W) gradient (see `canny`)."""
    mag = torch.sqrt(gx * gx + gy * gy)
    # Direction quantised to 0°, 45°, 90°, 135° (y down): compare with the two neighbours along it.
    angle = torch.remainder(torch.atan2(gy, gx), math.pi)
    sector = torch.remainder(torch.round(angle / (math.pi / 4)).long(), 4)
    h, w = gx.shape[-2:]
    p = F.pad(mag, (1, 1, 1, 1))

    def at(dy: int, dx: int) -> torch.Tensor:
        return p[:, 1 + dy:1 + dy + h, 1 + dx:1 + dx + w]

    keep = torch.zeros_like(mag, dtype=torch.bool)
    # (dx, dy) of the gradient direction per sector; strict on one side, >= on the other (as OpenCV).
    for s, (dx, dy) in enumerate(((1, 0), (1, 1), (0, 1), (-1, 1))):
        ok = (mag > at(-dy, -dx)) & (mag >= at(dy, dx))
        keep |= (sector == s) & ok
    keep &= mag > 0
    strong = keep & (mag > high[:, None, None])
    weak = keep & (mag > low[:, None, None])
    edges = strong
    for _ in range(HYSTERESIS_STEPS):
        edges = dilate(edges, 1) & weak
    return edges


def data_edges(
    grey: torch.Tensor,
    region: torch.Tensor,
    low: float,
    high: float,
    beta: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Data edges and data phase map (eq. 6 applied to the frame) in the canonical raster.

    Args:
        grey: (N, H, W) float32 grey images (any scale).
        region: (N, H, W) bool, the walker's region.
        low, high: Canny thresholds as fractions of the frame's reference gradient.
        beta: blur σ (px) of the phase map.

    Returns:
        (edges (N, H, W) bool, phi_d (N, H, W) float32 in [0, π)).
    """
    if grey.ndim != 3 or region.shape != grey.shape:
        raise ValueError(f"grey {tuple(grey.shape)} and region {tuple(region.shape)} must both be (N, H, W)")
    gx, gy = gradient(gaussian_blur(grey, CANNY_SIGMA), normalized=False)
    ref = region_quantile(torch.sqrt(gx * gx + gy * gy), region, REFERENCE_QUANTILE)
    edges = canny_from_gradient(gx, gy, low * ref, high * ref) & region & (ref > 1e-6)[:, None, None]
    phi, _ = orientation(grey, beta)
    return edges, phi


__all__ = [
    "canny",
    "canny_from_gradient",
    "data_edges",
    "dilate",
    "distance_map",
    "gaussian_blur",
    "gaussian_kernel",
    "gradient",
    "model_phase_map",
    "model_support",
    "orientation",
    "region_quantile",
]
