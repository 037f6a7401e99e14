"""Which Mitsuba variant to render with: the fastest one that works here, probed safely.

Mitsuba ships every variant in its wheel, but whether one *works* depends on the machine:
`cuda_ad_rgb` needs an NVIDIA driver, and `llvm_ad_rgb` needs a usable libLLVM. Dr.Jit refuses
LLVM 14 with an exception, but LLVM 15 and 16 abort the whole process (SIGABRT, no Python
exception) on the first kernel that uses `dr.minimum`. So a variant is never tried in this
process first: a child Python imports Mitsuba, sets the variant and renders a tiny emissive
scene (which compiles the kernels that crash), and only a child that exits cleanly with the
right pixel counts as a working variant. Answers are cached for the life of the process.

Preference order is speed: cuda_ad_rgb, then llvm_ad_rgb, then scalar_rgb (DESIGN §5:
llvm ≈ 5× scalar on the walker scene; scalar always works).
"""

from __future__ import annotations

import subprocess
import sys
import threading
from dataclasses import dataclass

from pipeline.errors import UsageError

PREFERENCE: tuple[str, ...] = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
"""RGB variants walkcap renders with, fastest first."""

CHOICES: tuple[str, ...] = ("auto", "scalar_rgb", "llvm_ad_rgb", "cuda_ad_rgb")
"""Values of `walkcap render --variant`."""

PROBE_TIMEOUT_S = 120.0
"""A cold Dr.Jit kernel cache can take seconds to compile the probe; a hung child is a failure."""

_OK_MARK = "walkcap-variant-ok"

_PROBE_SCRIPT = r"""
import sys
import mitsuba as mi
mi.set_variant(sys.argv[1])
import drjit as dr
import numpy as np
scene = mi.load_dict({
    "type": "scene",
    "integrator": {"type": "path", "max_depth": 1},
    "sensor": {"type": "perspective", "fov": 40.0,
               "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 3], target=[0, 0, 0], up=[0, 1, 0]),
               "film": {"type": "hdrfilm", "width": 8, "height": 8, "rfilter": {"type": "box"}},
               "sampler": {"type": "independent", "sample_count": 2}},
    "quad": {"type": "rectangle",
             "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [0.5, 0.25, 1.0]}}},
})
image = mi.render(scene, spp=2)
clipped = dr.minimum(image, 0.75)  # the op that aborts LLVM 15/16
pixel = np.array(clipped)[4, 4]
if np.allclose(pixel, [0.5, 0.25, 0.75], atol=1e-4):
    print("walkcap-variant-ok")
else:
    print("wrong pixel", pixel)
"""


@dataclass(frozen=True)
class VariantProbe:
    """The outcome of trying one variant in a child process."""

    variant: str
    works: bool
    detail: str
    """Why it failed (the child's last line of output, its signal or a timeout); '' if it works."""


_lock = threading.Lock()
_probes: dict[str, VariantProbe] = {}


def _run_probe(variant: str, timeout_s: float) -> VariantProbe:
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE_SCRIPT, variant],
            capture_output=True, text=True, timeout=timeout_s, check=False,
        )
    except subprocess.TimeoutExpired:
        return VariantProbe(variant, False, f"the probe did not finish in {timeout_s:.0f} s")
    except OSError as exc:
        return VariantProbe(variant, False, f"could not start the probe ({exc})")
    if done.returncode == 0 and _OK_MARK in done.stdout:
        return VariantProbe(variant, True, "")
    lines = [ln.strip() for ln in (done.stderr + "\n" + done.stdout).splitlines() if ln.strip()]
    last = lines[-1][:200] if lines else ""
    if done.returncode < 0:
        why = f"the probe process was killed by signal {-done.returncode}"
        return VariantProbe(variant, False, f"{why} ({last})" if last else why)
    return VariantProbe(variant, False, last or f"the probe exited with status {done.returncode}")


def probe_variant(variant: str, timeout_s: float = PROBE_TIMEOUT_S) -> VariantProbe:
    """Whether `variant` renders correctly on this machine (tried once per process, in a child)."""
    if variant not in PREFERENCE:
        raise UsageError(f"unknown Mitsuba variant {variant!r}; valid: {', '.join(CHOICES)}")
    with _lock:
        if variant not in _probes:
            _probes[variant] = _run_probe(variant, timeout_s)
        return _probes[variant]


def working_variants() -> tuple[str, ...]:
    """Every variant of `PREFERENCE` that works here, fastest first (probes all of them)."""
    return tuple(v for v in PREFERENCE if probe_variant(v).works)


def choose_variant(requested: str = "auto") -> str:
    """The variant to render with.

    'auto' is the fastest working one (probing stops at the first that works). An explicit
    variant must work, else UsageError naming the ones that do.
    """
    if requested not in CHOICES:
        raise UsageError(f"unknown Mitsuba variant {requested!r}; valid: {', '.join(CHOICES)}")
    if requested == "auto":
        for variant in PREFERENCE:
            if probe_variant(variant).works:
                return variant
        raise UsageError(
            "no Mitsuba variant works on this machine (" + "; ".join(
                f"{v}: {probe_variant(v).detail}" for v in PREFERENCE) + "); reinstall mitsuba"
        )
    probe = probe_variant(requested)
    if probe.works:
        return requested
    others = working_variants()
    usable = ", ".join(others) if others else "none"
    hint = ""
    if requested == "llvm_ad_rgb":
        hint = " (llvm_ad_rgb needs a libLLVM Dr.Jit can use: 14 is refused, 15/16 crash; install Debian's libllvm19)"
    raise UsageError(
        f"Mitsuba variant {requested} does not work here: {probe.detail}{hint}; "
        f"working variants: {usable} (or use --variant auto)"
    )


def activate(variant: str):
    """Set `variant` in this process (after `choose_variant`) and return the mitsuba module."""
    import mitsuba as mi  # heavy: imported only when rendering

    if mi.variant() != variant:
        mi.set_variant(variant)
    return mi


def clear_cache() -> None:
    """Forget every probe (tests)."""
    with _lock:
        _probes.clear()
