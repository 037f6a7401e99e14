"""Mitsuba variant choice: probed in a child process, fastest working first, clear refusals."""

from __future__ import annotations

import glob
import subprocess
import sys

import pytest

from pipeline.errors import UsageError
from renders import variants


def test_auto_picks_a_working_variant_in_preference_order():
    chosen = variants.choose_variant("auto")
    assert chosen in variants.PREFERENCE
    working = variants.working_variants()
    assert working and chosen == working[0]
    assert "scalar_rgb" in working  # scalar always works


def test_explicit_variant_that_does_not_work_names_the_working_ones(monkeypatch):
    monkeypatch.setattr(variants, "_probes", {})
    real = variants._run_probe

    def fake(variant, timeout_s):
        if variant == "llvm_ad_rgb":
            return variants.VariantProbe(variant, False, "the probe process was killed by signal 6")
        return real(variant, timeout_s)

    monkeypatch.setattr(variants, "_run_probe", fake)
    with pytest.raises(UsageError) as err:
        variants.choose_variant("llvm_ad_rgb")
    text = str(err.value)
    assert "llvm_ad_rgb does not work here" in text and "scalar_rgb" in text and "signal 6" in text
    assert variants.choose_variant("scalar_rgb") == "scalar_rgb"


def test_unknown_variant_is_a_usage_error_listing_the_choices():
    with pytest.raises(UsageError, match="valid: auto, scalar_rgb, llvm_ad_rgb, cuda_ad_rgb"):
        variants.choose_variant("scalar_spectral")


def test_probe_answers_are_cached_per_process(monkeypatch):
    monkeypatch.setattr(variants, "_probes", {})
    calls = []
    monkeypatch.setattr(variants, "_run_probe", lambda v, t: calls.append(v) or variants.VariantProbe(v, True, ""))
    variants.probe_variant("scalar_rgb")
    variants.probe_variant("scalar_rgb")
    assert calls == ["scalar_rgb"]


_LLVM15 = sorted(glob.glob("/usr/lib/*-linux-gnu/libLLVM-15.so*"))


@pytest.mark.skipif(not _LLVM15, reason="no libLLVM 15 on this machine to reproduce the abort with")
def test_a_crashing_llvm_is_caught_by_the_child_not_this_process(monkeypatch):
    """LLVM 15 aborts the process on the first dr.minimum kernel: the probe survives it."""
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", _LLVM15[0])
    probe = variants._run_probe("llvm_ad_rgb", 120.0)
    assert not probe.works and probe.detail


def test_importing_the_command_does_not_import_mitsuba():
    code = "import sys, renders.command, renders.variants; print('mitsuba' in sys.modules, 'pxr' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
