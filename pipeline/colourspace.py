"""Colour management: video/texture code values ↔ linear light, with colour-science.

walkcap treats 8-bit video frames and colour textures as sRGB-encoded Rec.709-primaries RGB
(what consumer cameras and displays assume) and does all photometric work (mosaics, texture
merging, rendering, error metrics) on linear values. The 8-bit decode uses a 256-entry lookup
table computed once by colour-science's sRGB EOTF, so per-frame cost is one gather.

Importing colour-science costs over a second of CPU per process, so it is imported on first
use. The 8-bit tables (`srgb8_to_linear`'s decode, `linear16_to_srgb8_table`'s encode of the
65536 linear values k / 65535, and the 255 decision thresholds of `linear_to_srgb8`'s encode)
are colour-science's output stored in `assets/srgb8_tables.npz` (`build_srgb8_tables`,
checked against colour-science by tests/test_colourspace.py; `python -m pipeline.colourspace`
rewrites it), so the 8-bit conversions never import it.

The stored thresholds also make the 8-bit encode the same on every machine, which
colour-science's is not quite: numpy's power function takes a different SIMD path on a CPU with
AVX-512 and can round its result the other way, so there the float64 that sits exactly on a
code's boundary can encode one code apart (31 of the 255 thresholds computed on such a CPU are
one float64 step below the stored ones). Every other float encodes identically.
"""

from __future__ import annotations

import atexit
import os
import typing
from functools import lru_cache
from pathlib import Path

import numpy as np

TABLES_FILE = Path(__file__).parent / "assets" / "srgb8_tables.npz"

# Empty typing's @overload registry at exit, or nanobind reports "leaked 2 instances ... TypeDesc"
# whenever torch is loaded too. The chain: colour.io.image registers @overload stubs whose
# __globals__ hold OpenImageIO.ImageSpec (whose methods hold TypeDesc defaults);
# torch.fx.operator_schemas copies every name in dir(typing), this registry included, into
# _type_eval_globals; torch's module globals outlive interpreter shutdown (never collected), so the
# registry, the stubs and ImageSpec are never freed. The registry only serves typing.get_overloads().
atexit.register(typing.clear_overloads)


def _colour():
    """colour-science, imported on first use (about a second)."""
    os.environ.setdefault("COLOUR_SCIENCE__FILTER_USAGE_WARNINGS", "True")
    import colour  # (after the warning filter above)

    return colour


def build_srgb8_tables() -> dict[str, np.ndarray]:
    """The 8-bit tables from colour-science: 'decode' (256,) float32 linear value of each sRGB
    code; 'encode16' (65536,) uint8 encode of k / 65535; 'thresholds' (255,) float64, entry
    c - 1 the smallest float64 in [0, 1] that encodes to a code ≥ c (bisection over the
    float64 bit patterns; the encode is a monotone step function of the linear value)."""
    codes = np.arange(256, dtype=np.float64) / 255.0
    decode = np.asarray(_colour().models.eotf_sRGB(codes), dtype=np.float32)
    encode16 = _encode_colour(np.arange(65536, dtype=np.float64) / 65535.0)
    target = np.arange(1, 256)
    lo = np.zeros(255, np.int64)  # _encode_colour(lo) < c <= _encode_colour(hi), as float64 bits
    hi = np.full(255, np.float64(1.0).view(np.int64), np.int64)
    while (hi - lo > 1).any():
        mid = (lo + hi) // 2
        up = _encode_colour(mid.view(np.float64)).astype(np.int64) >= target
        hi, lo = np.where(up, mid, hi), np.where(up, lo, mid)
    return {"decode": decode, "encode16": encode16, "thresholds": hi.view(np.float64)}


def _encode_colour(values: np.ndarray) -> np.ndarray:
    """`linear_to_srgb8` computed by colour-science (the reference its stored thresholds come from)."""
    return np.clip(np.rint(linear_to_srgb(values) * 255.0), 0, 255).astype(np.uint8)


@lru_cache(maxsize=1)
def _tables() -> dict[str, np.ndarray]:
    with np.load(TABLES_FILE) as data:
        return {name: data[name] for name in data.files}


def _srgb8_lut() -> np.ndarray:
    return _tables()["decode"]


def srgb8_thresholds() -> np.ndarray:
    """(255,) float64: entry c - 1 is the smallest float64 in [0, 1] that `linear_to_srgb8`
    encodes to a code ≥ c (colour-science's, stored)."""
    return _tables()["thresholds"]


def linear16_to_srgb8_table() -> np.ndarray:
    """(65536,) uint8: entry k is `linear_to_srgb8(k / 65535)` (an encode of linear values held
    as uint16 × 65535 is one gather)."""
    return _tables()["encode16"]


def srgb8_to_linear(image: np.ndarray) -> np.ndarray:
    """uint8 sRGB code values (any shape) → float32 linear in [0, 1]."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise TypeError(f"expected uint8 sRGB code values, got {image.dtype}")
    return _srgb8_lut()[image]


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """sRGB-encoded floats in [0, 1] → linear floats (float32)."""
    return np.asarray(_colour().models.eotf_sRGB(np.clip(values, 0.0, 1.0)), dtype=np.float32)


def linear_to_srgb(values: np.ndarray) -> np.ndarray:
    """Linear floats → sRGB-encoded floats in [0, 1] (float32); values are clipped to [0, 1]."""
    return np.asarray(_colour().models.eotf_inverse_sRGB(np.clip(values, 0.0, 1.0)), dtype=np.float32)


def linear_to_srgb8(values: np.ndarray) -> np.ndarray:
    """Linear floats → uint8 sRGB code values (rounded to nearest), clipped to [0, 1] first.

    colour-science's encode, by its 255 decision thresholds (stored): the code of a value is
    the number of thresholds at or below it, the same code for every float (NaN gives 0, as
    the cast of colour-science's NaN does)."""
    x = np.asarray(values, dtype=np.float64)
    code = np.searchsorted(srgb8_thresholds(), np.clip(x, 0.0, 1.0), side="right").astype(np.uint8)
    nan = np.isnan(x)
    if nan.any():
        code[nan] = 0
    return code


def srgb8_to_lab(image: np.ndarray) -> np.ndarray:
    """uint8 sRGB (..., 3) → CIE L*a*b* (D65), float64."""
    colour = _colour()
    xyz = colour.sRGB_to_XYZ(image.astype(np.float64) / 255.0)
    return colour.XYZ_to_Lab(xyz)


def delta_e2000(lab_a: np.ndarray, lab_b: np.ndarray) -> np.ndarray:
    """CIEDE2000 colour difference of two L*a*b* arrays (..., 3)."""
    return np.asarray(_colour().delta_E(lab_a, lab_b, method="CIE 2000"))


if __name__ == "__main__":  # rewrite the stored tables from colour-science
    np.savez_compressed(TABLES_FILE, **build_srgb8_tables())
    print(f"wrote {TABLES_FILE}")
