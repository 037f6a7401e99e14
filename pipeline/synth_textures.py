"""Procedural, cloth-like textures for the synthetic walker's parts (pure numpy, seeded).

Each part gets a garment: a shirt (torso, upper arms), trousers (thighs, shanks), skin (head,
forearms, with hair on the head), shoes (feet). A garment texture is a base colour modulated
by a woven micro-pattern, a low-frequency fold/shading field and, for some shirts, stripes, so
that every part carries the intensity texture that gradient-based tracking needs (paper §VI
tracks by brightness constancy; flat parts would be untrackable). Textures are uint8 sRGB,
square, in USD `st` layout (row 0 of the array is the top of the image, i.e. v = 1).
"""

from __future__ import annotations

import numpy as np

from schemas.body import JOINT_NAMES

GARMENT_OF_PART: dict[str, str] = {
    "torso": "shirt",
    "l_upper_arm": "shirt",
    "r_upper_arm": "shirt",
    "head": "head",
    "l_forearm": "skin",
    "r_forearm": "skin",
    "l_thigh": "trousers",
    "r_thigh": "trousers",
    "l_shank": "trousers",
    "r_shank": "trousers",
    "l_foot": "shoes",
    "r_foot": "shoes",
}


def smooth_noise(rng: np.random.Generator, size: int, cutoff: float) -> np.ndarray:
    """Periodic band-limited noise (size, size) in about [-1, 1]: white noise low-passed in
    the Fourier domain (cutoff in cycles per image). Periodic so that u wraps seamlessly."""
    white = rng.standard_normal((size, size))
    f = np.fft.fftfreq(size) * size
    r = np.sqrt(f[:, None] ** 2 + f[None, :] ** 2)
    spectrum = np.fft.fft2(white) * np.exp(-0.5 * (r / cutoff) ** 2)
    field = np.real(np.fft.ifft2(spectrum))
    return field / (np.abs(field).max() + 1e-12)


def _hsv_to_rgb(h: float, s: float, v: float) -> np.ndarray:
    i = int(h * 6.0) % 6
    f = h * 6.0 - int(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    return np.array([(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i])


def garment_palette(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Base sRGB colours (floats in [0, 1]) of the garments of one walker."""
    return {
        "shirt": _hsv_to_rgb(rng.uniform(0, 1), rng.uniform(0.35, 0.75), rng.uniform(0.55, 0.9)),
        "trousers": _hsv_to_rgb(rng.uniform(0.55, 0.68), rng.uniform(0.3, 0.6), rng.uniform(0.25, 0.5)),
        "skin": _hsv_to_rgb(rng.uniform(0.03, 0.09), rng.uniform(0.3, 0.55), rng.uniform(0.55, 0.9)),
        "hair": _hsv_to_rgb(rng.uniform(0.05, 0.1), rng.uniform(0.3, 0.7), rng.uniform(0.1, 0.35)),
        "shoes": _hsv_to_rgb(rng.uniform(0, 1), rng.uniform(0.0, 0.3), rng.uniform(0.1, 0.3)),
    }


def garment_texture(
    garment: str, palette: dict[str, np.ndarray], rng: np.random.Generator, size: int = 256, stripes: bool = False
) -> np.ndarray:
    """uint8 (size, size, 3) sRGB texture of one garment."""
    v, u = np.meshgrid(np.linspace(1, 0, size, endpoint=False), np.arange(size) / size, indexing="ij")
    folds = smooth_noise(rng, size, cutoff=3.0)
    grain = smooth_noise(rng, size, cutoff=24.0)
    if garment in ("shirt", "trousers"):
        base = palette[garment]
        # A weave coarse enough to resolve at video resolution (a finer one only aliases).
        weave_f = 14 if garment == "shirt" else 18
        weave = 0.5 * (np.sin(2 * np.pi * weave_f * u) * np.sin(2 * np.pi * weave_f * v))
        shade = 1.0 + 0.22 * folds + 0.08 * grain + 0.06 * weave
        if stripes and garment == "shirt":
            shade *= 1.0 - 0.35 * (np.sin(2 * np.pi * 10 * v) > 0.4)
        img = base[None, None, :] * shade[..., None]
    elif garment == "skin":
        img = palette["skin"][None, None, :] * (1.0 + 0.08 * folds + 0.04 * grain)[..., None]
    elif garment == "head":
        skin = palette["skin"][None, None, :] * (1.0 + 0.08 * folds)[..., None]
        hair = palette["hair"][None, None, :] * (1.0 + 0.25 * grain)[..., None]
        # Hair over the crown (v > 0.62) and down the back of the head (u near 0.5, the -X
        # side of the head's frame, is the back).
        back = np.cos(2 * np.pi * (u - 0.5))
        hair_mask = (v > 0.62 - 0.25 * np.clip(back, 0, 1)) & (v > 0.3)
        img = np.where(hair_mask[..., None], hair, skin)
        # Eyes and mouth on the face side (u ≈ 0, local +X = forward), so that head rotation
        # is visible.
        du = np.minimum(np.abs(u), np.abs(1 - u))
        for dv_eye in (0.045,):
            eye = (np.abs(v - 0.5) < 0.025) & (np.abs(du - dv_eye) < 0.02)
            img = np.where(eye[..., None], palette["hair"][None, None, :] * 0.6, img)
        mouth = (np.abs(v - 0.3) < 0.015) & (du < 0.04)
        img = np.where(mouth[..., None], np.array([0.55, 0.25, 0.25])[None, None, :], img)
    elif garment == "shoes":
        img = palette["shoes"][None, None, :] * (1.0 + 0.3 * grain + 0.15 * folds)[..., None]
        # The sole faces the foot frame's local +X (down), which is u = 0 (see schemas.geometry).
        sole = np.minimum(u, 1.0 - u) < 0.14
        img = np.where(sole[..., None], np.array([0.85, 0.82, 0.75])[None, None, :], img)
    else:
        raise ValueError(f"unknown garment {garment!r}; valid: {sorted(set(GARMENT_OF_PART.values()))}")
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


def walker_textures(seed: int, size: int = 256) -> dict[str, np.ndarray]:
    """One uint8 (size, size, 3) sRGB texture per part, deterministic in `seed`."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7E47]))
    palette = garment_palette(rng)
    stripes = bool(rng.uniform() < 0.5)
    return {
        name: garment_texture(GARMENT_OF_PART[name], palette, rng, size, stripes=stripes)
        for name in JOINT_NAMES
    }
