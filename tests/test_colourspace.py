"""pipeline.colourspace's stored 8-bit tables are colour-science's own output, the 8-bit encode
by its thresholds gives colour-science's codes, and the 8-bit conversions do not import
colour-science (over a second of CPU per process).

colour-science's encode is itself not the same bits on every CPU: numpy's power function rounds
differently on its AVX-512 path, which moves some thresholds by one float64 step (the module
docstring; `NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"` gives the stored thresholds back on
such a CPU). The stored thresholds must therefore match this machine's within one step, and the
encode must match colour-science's for every float except those within one step of a boundary.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from pipeline import colourspace

REPO = Path(__file__).resolve().parents[1]

THRESHOLD_STEPS = 1
"""How many float64 steps this machine's colour-science may put a threshold from the stored one."""


def _float64_steps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed float64 steps from `b` to `a` (both non-negative)."""
    return a.astype(np.float64).view(np.int64) - b.astype(np.float64).view(np.int64)


def test_stored_tables_are_colour_sciences():
    stored = colourspace._tables()
    fresh = colourspace.build_srgb8_tables()
    assert sorted(stored) == sorted(fresh)
    for name, table in fresh.items():
        assert stored[name].dtype == table.dtype and stored[name].shape == table.shape, name
        if name == "thresholds":
            assert np.abs(_float64_steps(stored[name], table)).max() <= THRESHOLD_STEPS
            assert np.all(np.diff(stored[name]) > 0)
        else:
            assert np.array_equal(stored[name], table), name


def test_encode_by_thresholds_is_colour_sciences_for_every_float():
    th = colourspace._tables()["thresholds"]
    rng = np.random.default_rng(0)
    x = np.concatenate([th, np.nextafter(th, 0.0), np.nextafter(th, 2.0), [0.0, -0.0, 1.0, -1.0, 2.0, np.inf, -np.inf],
                        rng.random(100_000), rng.random(100_000) ** 4, rng.normal(0.5, 0.6, 100_000)])
    for values in (x, x.astype(np.float32), x[:300_000].reshape(-1, 1000, 3)):
        ours = colourspace.linear_to_srgb8(values).astype(np.int64)
        theirs = colourspace._encode_colour(values).astype(np.int64)
        differ = ours != theirs
        if differ.any():
            # Only at a boundary, by one code: the float sits within a step of a threshold.
            v = np.asarray(values, dtype=np.float64)[differ]
            steps = _float64_steps(v[:, None], th[None, :])
            assert np.all(np.abs(steps).min(axis=1) <= THRESHOLD_STEPS)
            assert np.all(np.abs(ours[differ] - theirs[differ]) == 1)


def test_tables_agree_with_the_float_functions():
    codes = np.arange(256, dtype=np.uint8)
    assert np.array_equal(colourspace.srgb8_to_linear(codes), colourspace.srgb_to_linear(codes / 255.0))
    k = np.arange(65536)
    assert np.array_equal(colourspace.linear16_to_srgb8_table()[k], colourspace._encode_colour(k / 65535.0))


def test_tables_need_no_colour_science():
    code = ("import sys; import numpy as np; from pipeline.colourspace import srgb8_to_linear, linear16_to_srgb8_table; "
            "from pipeline.colourspace import linear_to_srgb8; "
            "srgb8_to_linear(np.zeros(3, np.uint8)); linear16_to_srgb8_table(); linear_to_srgb8(np.zeros(3)); "
            "import stages.preprocess.mosaic as m; m._colour_tables(); print('colour' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
