"""Colour management: video/texture code values ↔ linear light, with colour-science.

walkcap treats 8-bit video frames and colour textures as sRGB-encoded Rec.709-primaries RGB
(what consumer cameras and displays assume) and does all photometric work (mosaics, texture
merging, rendering, error metrics) on linear values. The 8-bit decode uses a 256-entry lookup
table computed once by colour-science's sRGB EOTF, so per-frame cost is one gather.
"""

from __future__ import annotations

import atexit
import os
import typing
from functools import lru_cache

import numpy as np

os.environ.setdefault("COLOUR_SCIENCE__FILTER_USAGE_WARNINGS", "True")
import colour  # noqa: E402  (after the warning filter above)

# Empty typing's @overload registry at exit, or nanobind reports "leaked 2 instances ... TypeDesc"
# whenever torch is loaded too. The chain: colour.io.image registers @overload stubs whose
# __globals__ hold OpenImageIO.ImageSpec (whose methods hold TypeDesc defaults);
# torch.fx.operator_schemas copies every name in dir(typing), this registry included, into
# _type_eval_globals; torch's module globals outlive interpreter shutdown (never collected), so the
# registry, the stubs and ImageSpec are never freed. The registry only serves typing.get_overloads().
atexit.register(typing.clear_overloads)


@lru_cache(maxsize=1)
def _srgb8_lut() -> np.ndarray:
    codes = np.arange(256, dtype=np.float64) / 255.0
    return np.asarray(colour.models.eotf_sRGB(codes), dtype=np.float32)


def srgb8_to_linear(image: np.ndarray) -> np.ndarray:
    """uint8 sRGB code values (any shape) → float32 linear in [0, 1]."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise TypeError(f"expected uint8 sRGB code values, got {image.dtype}")
    return _srgb8_lut()[image]


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """sRGB-encoded floats in [0, 1] → linear floats (float32)."""
    return np.asarray(colour.models.eotf_sRGB(np.clip(values, 0.0, 1.0)), dtype=np.float32)


def linear_to_srgb(values: np.ndarray) -> np.ndarray:
    """Linear floats → sRGB-encoded floats in [0, 1] (float32); values are clipped to [0, 1]."""
    return np.asarray(colour.models.eotf_inverse_sRGB(np.clip(values, 0.0, 1.0)), dtype=np.float32)


def linear_to_srgb8(values: np.ndarray) -> np.ndarray:
    """Linear floats → uint8 sRGB code values (rounded to nearest)."""
    return np.clip(np.rint(linear_to_srgb(values) * 255.0), 0, 255).astype(np.uint8)


def srgb8_to_lab(image: np.ndarray) -> np.ndarray:
    """uint8 sRGB (..., 3) → CIE L*a*b* (D65), float64."""
    xyz = colour.sRGB_to_XYZ(image.astype(np.float64) / 255.0)
    return colour.XYZ_to_Lab(xyz)


def delta_e2000(lab_a: np.ndarray, lab_b: np.ndarray) -> np.ndarray:
    """CIEDE2000 colour difference of two L*a*b* arrays (..., 3)."""
    return np.asarray(colour.delta_E(lab_a, lab_b, method="CIE 2000"))
