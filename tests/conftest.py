"""Shared fixtures: the optional real data in ../shared/data and the bpy environment."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("WALKCAP_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data (or $WALKCAP_SHARED_DATA); the test is skipped visibly when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real-data tier: {SHARED_DATA} is absent")
    return SHARED_DATA


@pytest.fixture(scope="session")
def bpy_python() -> str:
    """The Python of the separate bpy (Blender) environment named by $WALKCAP_BPY_PYTHON."""
    path = os.environ.get("WALKCAP_BPY_PYTHON", "")
    if not path or not Path(path).exists():
        pytest.skip("blender tier: set WALKCAP_BPY_PYTHON to a Python with bpy==5.0.1 (see .ci/run)")
    return path


@pytest.fixture(scope="session")
def shot_root(tmp_path_factory) -> Path:
    """Where the synthetic recognize/capture shots are made once per session (or kept across
    sessions in $WALKCAP_TEST_SHOT_CACHE)."""
    cache = os.environ.get("WALKCAP_TEST_SHOT_CACHE")
    if cache:
        Path(cache).mkdir(parents=True, exist_ok=True)
        return Path(cache)
    return tmp_path_factory.mktemp("recognize_shots")
