"""The gait model of Cheng & Moura §III: a deterministic prior and a stochastic model.

Deterministic prior
-------------------
Mean joint-angle curves over one normalized gait cycle p ∈ [0, 1), built from real motion
capture by `schemas/build_gait_prior.py` and committed as `schemas/gait_prior.json`. The curves
are clinical sagittal angles of the walker's LEFT side in degrees, p = 0 at left heel strike;
the right side is the same curve half a cycle later (p + 0.5):

| curve      | positive means                                   | drives joint (θ sign)   |
|------------|--------------------------------------------------|-------------------------|
| `trunk`    | torso leans forward from vertical                | torso (−), head (+)     |
| `hip`      | thigh flexed forward of the torso axis            | thigh (+)               |
| `knee`     | knee flexed (shank folds back)                    | shank (−)               |
| `ankle`    | dorsiflexion (toes up) from the 90° neutral       | foot (+)                |
| `shoulder` | upper arm flexed forward of the torso axis        | upper arm (+)           |
| `elbow`    | elbow flexed (forearm forward)                    | forearm (+)             |

(θ as in `schemas.kinematics`: counter-clockwise seen from the walker's right side; the head
counter-rotates the trunk lean so that it stays upright.) The file also keeps each curve's
standard deviation across cycles, the stride length per cycle over leg length, and the cycle
duration statistics of the source walks.

Stochastic model
----------------
Cycle durations follow Δ_m = Δ_{m-1} + ξ_m with ξ_m uniform in ±α0 (an AR(1) random walk), and
the posture at normalized pose p in cycle m is Θ(m, p) = Θ(m-1, p) + η(m, p) with η zero-mean
Gaussian; `StochasticGaitConfig` holds α0 and η's spread.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from schemas.body import JOINT_INDEX

PRIOR_FORMAT = "walkcap-gait-prior"
PRIOR_VERSION = 1
CURVE_NAMES: tuple[str, ...] = ("trunk", "hip", "knee", "ankle", "shoulder", "elbow")


@dataclass(frozen=True)
class GaitPrior:
    """Mean sagittal joint-angle curves over one cycle (left side; right = p + 0.5).

    Attributes:
        curves_deg: name → (S,) degrees at p = i / S, i = 0..S-1 (periodic, no repeat of p = 1).
        std_deg: name → (S,) standard deviation across cycles, degrees.
        stride_per_leg: distance walked in one cycle divided by leg length (hip joint to ankle).
        period_s_mean, period_s_std: cycle duration of the source walks, seconds.
        cycle_count: number of gait cycles averaged.
    """

    curves_deg: dict[str, np.ndarray]
    std_deg: dict[str, np.ndarray]
    stride_per_leg: float
    period_s_mean: float
    period_s_std: float
    cycle_count: int
    sources: tuple = field(default=())

    @property
    def samples_per_cycle(self) -> int:
        return len(self.curves_deg["knee"])

    def curve(self, name: str, p: np.ndarray) -> np.ndarray:
        """Curve `name` at poses p (any shape, wrapped into [0, 1)), degrees; periodic linear."""
        if name not in self.curves_deg:
            raise KeyError(f"unknown gait curve {name!r}; valid: {', '.join(CURVE_NAMES)}")
        y = self.curves_deg[name]
        s = len(y)
        x = np.mod(np.asarray(p, dtype=np.float64), 1.0) * s
        i0 = np.floor(x).astype(np.int64) % s
        w = x - np.floor(x)
        return (1.0 - w) * y[i0] + w * y[(i0 + 1) % s]

    def theta(self, p: np.ndarray) -> np.ndarray:
        """In-plane joint angles (..., 12), radians, of the prior walker at poses p (...)."""
        p = np.asarray(p, dtype=np.float64)
        out = np.zeros(p.shape + (12,))
        trunk = np.radians(self.curve("trunk", p))
        out[..., JOINT_INDEX["torso"]] = -trunk
        out[..., JOINT_INDEX["head"]] = trunk
        for side, shift in (("l", 0.0), ("r", 0.5)):
            q = p + shift
            out[..., JOINT_INDEX[f"{side}_thigh"]] = np.radians(self.curve("hip", q))
            out[..., JOINT_INDEX[f"{side}_shank"]] = -np.radians(self.curve("knee", q))
            out[..., JOINT_INDEX[f"{side}_foot"]] = np.radians(self.curve("ankle", q))
            out[..., JOINT_INDEX[f"{side}_upper_arm"]] = np.radians(self.curve("shoulder", q))
            out[..., JOINT_INDEX[f"{side}_forearm"]] = np.radians(self.curve("elbow", q))
        return out


def prior_to_dict(prior: GaitPrior) -> dict:
    """The JSON-ready form of a prior (the committed file's layout)."""
    return {
        "format": PRIOR_FORMAT,
        "version": PRIOR_VERSION,
        "convention": (
            "left-side clinical sagittal angles in degrees over one gait cycle, p = i/samples, "
            "p = 0 at left heel strike; right side = left at p + 0.5; see schemas/gait.py"
        ),
        "samples_per_cycle": prior.samples_per_cycle,
        "curves_deg": {k: [round(float(v), 4) for v in prior.curves_deg[k]] for k in CURVE_NAMES},
        "std_deg": {k: [round(float(v), 4) for v in prior.std_deg[k]] for k in CURVE_NAMES},
        "stride_per_leg": round(float(prior.stride_per_leg), 6),
        "period_s": {"mean": round(float(prior.period_s_mean), 6), "std": round(float(prior.period_s_std), 6)},
        "cycle_count": int(prior.cycle_count),
        "sources": list(prior.sources),
    }


def prior_from_dict(data: dict) -> GaitPrior:
    """Parse the committed file's layout; raises ValueError on anything unexpected."""
    if data.get("format") != PRIOR_FORMAT or data.get("version") != PRIOR_VERSION:
        raise ValueError(
            f"not a {PRIOR_FORMAT} v{PRIOR_VERSION} file (format={data.get('format')!r}, "
            f"version={data.get('version')!r})"
        )
    curves = {k: np.asarray(data["curves_deg"][k], dtype=np.float64) for k in CURVE_NAMES}
    std = {k: np.asarray(data["std_deg"][k], dtype=np.float64) for k in CURVE_NAMES}
    n = len(curves["knee"])
    if n < 8 or any(len(v) != n for v in list(curves.values()) + list(std.values())):
        raise ValueError("gait prior curves must all have the same length (>= 8)")
    return GaitPrior(
        curves_deg=curves,
        std_deg=std,
        stride_per_leg=float(data["stride_per_leg"]),
        period_s_mean=float(data["period_s"]["mean"]),
        period_s_std=float(data["period_s"]["std"]),
        cycle_count=int(data["cycle_count"]),
        sources=tuple(data.get("sources", ())),
    )


DEFAULT_PRIOR_FILE = "gait_prior.json"


def load_gait_prior(path: str | Path | None = None) -> GaitPrior:
    """Load a prior file (default: the one committed in `schemas/`)."""
    if path is None:
        text = resources.files("schemas").joinpath(DEFAULT_PRIOR_FILE).read_text(encoding="utf-8")
    else:
        text = Path(path).read_text(encoding="utf-8")
    return prior_from_dict(json.loads(text))


# ---------------------------------------------------------------------------- stochastic model


@dataclass(frozen=True)
class StochasticGaitConfig:
    """Parameters of the stochastic gait model (paper eq. 1–3)."""

    alpha0_frames: float = 2.0
    """Half-width α0 of the uniform cycle-duration increment ξ_m, in frames (eq. 1). Also the
    search radius, in frames, around each predicted anchor frame."""

    posture_sigma_deg: float = 2.0
    """Standard deviation of the posture increment η(m, p) between consecutive cycles, degrees
    (eq. 2): how far a joint angle at the same pose may drift from one cycle to the next."""


def sample_cycle_durations(
    first_frames: float, count: int, alpha0_frames: float, rng: np.random.Generator
) -> np.ndarray:
    """Cycle durations Δ_1..Δ_count (frames) of the AR(1) model Δ_m = Δ_{m-1} + ξ_m.

    Δ_1 = `first_frames`; ξ_m ~ U(-α0, α0). Durations are clipped at 1 frame.
    """
    if count < 1:
        return np.zeros(0)
    xi = rng.uniform(-alpha0_frames, alpha0_frames, size=count - 1)
    return np.maximum(first_frames + np.concatenate([[0.0], np.cumsum(xi)]), 1.0)


def predict_next_anchor(previous_anchor: float, previous_duration: float) -> float:
    """The AR(1) prediction of the next anchor frame: A_m ≈ A_{m-1} + Δ_{m-1} (E[ξ] = 0)."""
    return previous_anchor + previous_duration


def perturb_posture(theta: np.ndarray, sigma_rad: float, rng: np.random.Generator) -> np.ndarray:
    """Θ(m, p) = Θ(m-1, p) + η(m, p), η ~ N(0, σ²) per joint and pose (eq. 2)."""
    theta = np.asarray(theta, dtype=np.float64)
    return theta + rng.normal(0.0, sigma_rad, size=theta.shape)


def posture_log_prior(theta: np.ndarray, theta_previous_cycle: np.ndarray, sigma_rad: float) -> float:
    """Log density (up to a constant) of Θ(m, p) given Θ(m-1, p): the tracking prior of eq. 3."""
    d = np.asarray(theta) - np.asarray(theta_previous_cycle)
    return float(-0.5 * np.sum(d * d) / (sigma_rad * sigma_rad))
