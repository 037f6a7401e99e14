"""The committed gait prior (schemas/gait_prior.json) and the script that builds it.

Without ../shared/data: the committed file loads and its curves are physiologically plausible.
With it: a fresh build reproduces the file byte for byte, and the knee curve agrees with the
normative mean of Schwartz et al. 2008 (RMS ≤ 8°, swing peak within 5 % of a cycle).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from schemas import build_gait_prior
from schemas.gait import CURVE_NAMES, GaitPrior, load_gait_prior

COMMITTED = Path(build_gait_prior.__file__).with_name("gait_prior.json")


@pytest.fixture(scope="module")
def committed() -> GaitPrior:
    if not COMMITTED.is_file():
        pytest.skip(f"{COMMITTED} not built yet (python -m schemas.build_gait_prior)")
    return load_gait_prior()


@pytest.fixture(scope="module")
def rebuilt(shared_data) -> GaitPrior:
    """One fresh build from the real mocap (about a second); reused by the CLI tests below."""
    return build_gait_prior.build_prior(shared_data / "mocap")


@pytest.fixture()
def cli(rebuilt: GaitPrior, shared_data, monkeypatch):
    """The script's main(), with its build step answered by the module's one fresh build."""
    monkeypatch.setattr(build_gait_prior, "build_prior", lambda *args, **kwargs: rebuilt)
    mocap = str(shared_data / "mocap")
    return lambda *args: build_gait_prior.main(["--mocap", mocap, *args])


@pytest.fixture()
def fresh(cli, tmp_path: Path) -> Path:
    """A fresh build written by the script into a temporary file."""
    out = tmp_path / "gait_prior.json"
    assert cli("-o", str(out)) == 0
    return out


def test_committed_prior_loads_with_plausible_curves(committed: GaitPrior) -> None:
    assert committed.samples_per_cycle == 100
    for name in CURVE_NAMES:
        assert np.isfinite(committed.curves_deg[name]).all()
        assert (committed.std_deg[name] >= 0).all()
    knee, hip = committed.curves_deg["knee"], committed.curves_deg["hip"]
    assert -2.0 <= knee.min() and knee.max() <= 75.0 and knee.max() > 50.0
    assert np.argmax(knee) > 55  # swing peak in the second half of the cycle
    assert -30.0 <= hip.min() <= -5.0 and 15.0 <= hip.max() <= 40.0
    # Hip flexed forward at left heel strike (p = 0), extended before toe-off (p ≈ 0.5).
    assert hip[0] > 10.0 and hip[50] < -5.0
    ankle = committed.curves_deg["ankle"]
    assert -30.0 <= ankle.min() <= -10.0 and 5.0 <= ankle.max() <= 25.0 and abs(ankle[0]) < 8.0
    # Arms swing opposite to the legs: left arm back at left heel strike.
    assert committed.curves_deg["shoulder"][0] < 0.0 < committed.curves_deg["shoulder"][50]
    assert (committed.curves_deg["elbow"] > 0).all()
    assert np.abs(committed.curves_deg["trunk"]).max() < 15.0
    assert 1.2 < committed.stride_per_leg < 2.0
    assert 0.9 < committed.period_s_mean < 1.5 and 0.0 < committed.period_s_std < 0.3
    assert committed.cycle_count >= 20


def test_committed_sources_are_plain_json(committed: GaitPrior) -> None:
    json.dumps(list(committed.sources))  # raises if anything is not plain JSON
    used = [s for s in committed.sources if s["cycles_left"] + s["cycles_right"] > 0]
    assert sum(s["cycles_left"] + s["cycles_right"] for s in used) == committed.cycle_count
    assert all(s["kind"] == "walk" for s in used)


def test_rebuild_is_byte_identical(committed: GaitPrior, fresh: Path) -> None:
    assert fresh.read_bytes() == COMMITTED.read_bytes(), (
        "schemas/gait_prior.json is stale: rerun python -m schemas.build_gait_prior"
    )


def test_check_flag_detects_a_stale_file(cli, fresh: Path, tmp_path: Path) -> None:
    assert cli("-o", str(fresh), "--check") == 0
    stale = tmp_path / "stale.json"
    stale.write_bytes(fresh.read_bytes().replace(b'"cycle_count": ', b'"cycle_count": 1'))
    assert cli("-o", str(stale), "--check") == 1
    assert cli("-o", str(tmp_path / "absent.json"), "--check") == 1


def test_walks_and_jogs_are_told_apart(fresh: Path) -> None:
    sources = json.loads(fresh.read_text())["sources"]
    kinds = {s["trial"]: s["kind"] for s in sources}
    jogs = {f"35_{i:02d}" for i in range(17, 27)}
    assert {t for t, k in kinds.items() if k == "jog"} == jogs
    walks = [s for s in sources if s["kind"] == "walk"]
    assert len(walks) == 24  # 23 CMU walks (01–16, 28–34) + the Xia walk
    assert all(s["cycles_left"] + s["cycles_right"] >= 2 for s in walks)
    assert max(s["froude"] for s in walks) < 0.3 < 1.0 < min(s["froude"] for s in sources if s["kind"] == "jog")


def test_knee_matches_schwartz_2008(committed: GaitPrior, shared_data) -> None:
    rms, peak_error = build_gait_prior.knee_vs_reference(
        committed, shared_data / "gait" / "schwartz2008_kneeflex_mean.csv"
    )
    assert rms <= 8.0, f"knee RMS vs Schwartz 2008 = {rms:.2f} deg"
    assert peak_error <= 0.05, f"swing peak off by {100 * peak_error:.1f} % of a cycle"
