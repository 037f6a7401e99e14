"""Build the deterministic gait prior (`schemas/gait_prior.json`) from real motion capture.

Cheng & Moura §III model walking by mean joint-angle curves over one normalised gait cycle. We
measure those curves on real walks instead of copying a textbook figure:

Sources (``--mocap`` folder, default ``../shared/data/mocap`` next to the repository)
    - ``cmu/cmu35WalkJog.mat`` + ``cmu/35.asf``: CMU subject 35, 33 trials at 30 Hz (every 4th
      frame of 120 Hz). The walks are told from the jogs by their Froude number
      Fr = v² / (g·L) (v mean horizontal pelvis speed, L leg length): humans change from walking
      to running near Fr ≈ 0.5 (Alexander, "Optimization and gaits in the locomotion of
      vertebrates", Physiol. Rev. 69, 1989), and these trials fall far on either side of it
      (walks ≈ 0.13–0.20, jogs ≈ 1.1–1.5). This finds 23 walks (01–16, 28–34) and 10 jogs (17–26)
      — trial 17 is a jog, although data/README.md lists only 19–26 as jogging.
    - ``xia/neutral_01_000.bvh``: a neutral walk of another subject (Xia et al. 2015), 120 Hz,
      in CMU's length unit (the data was captured at CMU; 1/0.45 inch, giving a 0.83 m leg).

Per trial
    forward kinematics → world joint centres in metres (`schemas.mocap.asf_amc`,
    `schemas.mocap.bvh`) → clinical sagittal angles (`schemas.mocap.sagittal`: segments
    projected onto the plane of the walking direction and the vertical; ankle neutral from the
    skeleton's standing rest pose) → heel strikes of each foot by Zeni et al. 2008 (maxima of
    ankle − pelvis along the walking direction; `schemas.mocap.gait_events`) → cycles from one
    strike to the next of the same foot → each angle resampled to S = 100 samples at
    p = i / 100 (cubic spline), p = 0 at the strike.

Right side
    A right cycle (right strike → right strike, right-side angles, same trunk) is another sample
    of the same curve: the prior assumes left/right symmetry (right = left at p + 0.5), and
    averaging both sides gives the symmetric curve that assumption needs with twice the data.

Implausible cycles (dropped, and counted in ``sources``)
    duration outside 0.6–2.0 s or more than 20 % from the trial's median cycle; not exactly one
    strike of the other foot in the cycle, or one outside 40–60 % of it (a missed or spurious
    event); knee range outside 30–90°, or knee peak in the first half (no swing peak); any
    non-finite value.

Weighting
    Equal weight per subject, then per trial within a subject, then per cycle within a trial.
    Cycles of one trial are not independent, and 23 CMU trials of one person should not
    outvote the only other person 23:1: the prior is meant for walkers in general. The curves'
    std, the period statistics and the stride use the same weights. (Weighting every cycle
    equally instead would give essentially CMU subject 35 alone, whose knee stays flexed at
    ≈ 11° at heel strike and ≈ 27° through stance.)

Outputs
    curves (left-side convention of `schemas.gait`), per-sample std, stride_per_leg (pelvis
    travel per cycle / leg length, leg = hip joint → knee → ankle of that skeleton),
    period_s mean/std, cycle_count (left + right cycles used), and ``sources``: one entry per
    trial (file, trial id, subject, kind, Froude number, cycles used per side, rejections).

Reproducible: no randomness; `prior_to_dict` rounds the curves and the JSON is written with
sorted keys, so a rerun reproduces the committed file byte for byte (``--check`` verifies it).

Usage: ``python -m schemas.build_gait_prior [--mocap DIR] [-o FILE] [--check]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.gait import CURVE_NAMES, GaitPrior, prior_to_dict
from schemas.mocap.asf_amc import asf_joint_positions, read_asf, read_cmu35_walkjog_mat
from schemas.mocap.bvh import bvh_rest_positions, bvh_world_positions, read_bvh
from schemas.mocap.gait_events import cycle_phase, cycles, heel_strikes, time_normalise
from schemas.mocap.retarget import bvh_landmarks
from schemas.mocap.sagittal import Landmarks, rest_ankle_neutral, sagittal_angles, walking_direction

SAMPLES = 100
"""Samples per cycle, S: p = i / S."""

GRAVITY = 9.81
WALK_MAX_FROUDE = 0.5
"""Walk/run boundary in Froude number (Alexander 1989)."""

CMU_ASF = "cmu/35.asf"
CMU_MAT = "cmu/cmu35WalkJog.mat"
XIA_BVH = "xia/neutral_01_000.bvh"
XIA_METRES_PER_UNIT = 0.0254 / 0.45
"""The Xia et al. files keep CMU's ASF length unit (1/0.45 inch)."""

CMU_LANDMARK_BONES = {
    "hip": "hipjoint", "knee": "femur", "ankle": "tibia", "toe": "foot",
    "shoulder": "clavicle", "elbow": "humerus", "wrist": "radius",
}
"""Landmark → the CMU bone whose distal end it is (prefixed l / r)."""

PERIOD_RANGE_S = (0.6, 2.0)
PERIOD_TOLERANCE = 0.2
CONTRALATERAL_PHASE = (0.4, 0.6)
KNEE_RANGE_DEG = (30.0, 90.0)


@dataclass(frozen=True)
class Trial:
    """One recording, as world joint centres in metres (Y up)."""

    file: str
    trial: str
    subject: str
    fps: float
    landmarks: Landmarks
    ankle_neutral_deg: tuple[float, float]

    @property
    def leg_length_m(self) -> float:
        return self.landmarks.leg_length()

    @property
    def froude(self) -> float:
        """Fr = v² / (g·L), v the mean horizontal pelvis speed over the trial."""
        p = self.landmarks.pelvis
        dist = np.hypot(p[-1, 0] - p[0, 0], p[-1, 2] - p[0, 2])
        v = dist / ((len(p) - 1) / self.fps)
        return float(v * v / (GRAVITY * self.leg_length_m))

    @property
    def kind(self) -> str:
        return "walk" if self.froude < WALK_MAX_FROUDE else "jog"


@dataclass(frozen=True)
class Cycle:
    """One accepted gait cycle, time-normalised."""

    side: str
    start: float
    end: float
    duration_s: float
    stride_per_leg: float
    curves: dict[str, np.ndarray]


def _cmu_landmarks(names: tuple[str, ...], positions: np.ndarray) -> Landmarks:
    return Landmarks(**{
        f"{s}_{k}": positions[:, names.index(s + bone)] for k, bone in CMU_LANDMARK_BONES.items() for s in "lr"
    })


def load_cmu_trials(mocap_dir: Path) -> list[Trial]:
    """Every trial of cmu35WalkJog.mat (walks and jogs), in file order."""
    skel = read_asf(mocap_dir / CMU_ASF)
    names, rest = asf_joint_positions(skel, np.zeros((1, len(skel.channel_names))))
    neutral = rest_ankle_neutral(_cmu_landmarks(names, rest))
    out = []
    for t in read_cmu35_walkjog_mat(mocap_dir / CMU_MAT, skel):
        names, pos = asf_joint_positions(skel, t.channels)
        lm = _cmu_landmarks(names, pos).scaled(skel.metres_per_unit)
        out.append(Trial(Path(CMU_MAT).name, t.trial, "CMU 35", t.fps, lm, neutral))
    return out


def load_xia_trials(mocap_dir: Path) -> list[Trial]:
    """The Xia et al. neutral walk."""
    bvh = read_bvh(mocap_dir / XIA_BVH)
    lm, _ = bvh_landmarks(bvh, bvh_world_positions(bvh))
    rest, _ = bvh_landmarks(bvh, bvh_rest_positions(bvh)[None])
    trial = Path(XIA_BVH).stem
    return [Trial(Path(XIA_BVH).name, trial, "Xia 2015 neutral", bvh.fps, lm.scaled(XIA_METRES_PER_UNIT),
                  rest_ankle_neutral(rest))]


def _side_curves(angles: dict[str, np.ndarray], side: str) -> dict[str, np.ndarray]:
    return {"trunk": angles["trunk"], **{k: angles[f"{side}_{k}"] for k in CURVE_NAMES if k != "trunk"}}


def analyse_trial(trial: Trial, samples: int = SAMPLES) -> tuple[list[Cycle], list[str]]:
    """Accepted cycles of both feet and a reason for each rejected one."""
    lm = trial.landmarks
    window = int(round(trial.fps))  # ≈ one stride: cancels the pelvis's side-to-side sway
    direction = walking_direction(lm.pelvis, window_frames=window)
    angles = sagittal_angles(lm, direction=direction, ankle_neutral_deg=trial.ankle_neutral_deg)
    strikes = {s: heel_strikes(lm.side("ankle", s), lm.pelvis, direction, trial.fps) for s in "lr"}
    spans = {s: cycles(strikes[s]) for s in "lr"}
    durations = [(b - a) / trial.fps for s in "lr" for a, b in spans[s]]
    median = float(np.median(durations)) if durations else 0.0
    frames = np.arange(len(lm.pelvis), dtype=np.float64)
    accepted, rejected = [], []
    for side in "lr":
        other = "r" if side == "l" else "l"
        series = _side_curves(angles, side)
        for a, b in spans[side]:
            dur = (b - a) / trial.fps
            tag = f"{side} cycle at frame {a:.1f}"
            if not PERIOD_RANGE_S[0] <= dur <= PERIOD_RANGE_S[1]:
                rejected.append(f"{tag}: duration {dur:.2f} s outside {PERIOD_RANGE_S}")
                continue
            if abs(dur - median) > PERIOD_TOLERANCE * median:
                rejected.append(f"{tag}: duration {dur:.2f} s vs trial median {median:.2f} s")
                continue
            contra = cycle_phase(strikes[other], a, b)
            if len(contra) != 1 or not CONTRALATERAL_PHASE[0] <= contra[0] <= CONTRALATERAL_PHASE[1]:
                rejected.append(f"{tag}: other foot strikes at {np.round(contra, 2).tolist()} of the cycle")
                continue
            curves = {k: time_normalise(v, a, b, samples) for k, v in series.items()}
            knee = curves["knee"]
            if not all(np.isfinite(c).all() for c in curves.values()):
                rejected.append(f"{tag}: non-finite angles")
                continue
            if not KNEE_RANGE_DEG[0] <= np.ptp(knee) <= KNEE_RANGE_DEG[1] or np.argmax(knee) < samples // 2:
                rejected.append(f"{tag}: knee range {np.ptp(knee):.0f} deg, peak at p={np.argmax(knee) / samples:.2f}")
                continue
            p0 = np.array([np.interp(a, frames, lm.pelvis[:, i]) for i in (0, 2)])
            p1 = np.array([np.interp(b, frames, lm.pelvis[:, i]) for i in (0, 2)])
            stride = float(np.linalg.norm(p1 - p0)) / trial.leg_length_m
            accepted.append(Cycle(side, a, b, dur, stride, curves))
    return accepted, rejected


def _weighted_mean_std(values: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and std over axis 0 (`weights` sum to 1). Plain numpy sums, not BLAS, so
    the result does not depend on a BLAS library's threading or blocking."""
    w = weights.reshape((-1,) + (1,) * (values.ndim - 1))
    mean = np.sum(w * values, axis=0)
    var = np.sum(w * (values - mean) ** 2, axis=0)
    return mean, np.sqrt(np.maximum(var, 0.0))


def build_prior(mocap_dir: Path, samples: int = SAMPLES) -> GaitPrior:
    """The gait prior from every walking trial under `mocap_dir` (see the module docstring).

    Raises:
        ValueError: unreadable inputs, or no usable cycle.
    """
    trials = load_cmu_trials(mocap_dir) + load_xia_trials(mocap_dir)
    per_trial: list[tuple[Trial, list[Cycle]]] = []
    sources = []
    for t in trials:
        entry = {
            "file": t.file, "trial": t.trial, "subject": t.subject, "fps": round(t.fps, 6),
            "kind": t.kind, "froude": round(t.froude, 4), "cycles_left": 0, "cycles_right": 0,
        }
        if t.kind == "walk":
            used, rejected = analyse_trial(t, samples)
            entry["cycles_left"] = sum(c.side == "l" for c in used)
            entry["cycles_right"] = sum(c.side == "r" for c in used)
            entry["rejected"] = rejected
            if used:
                per_trial.append((t, used))
        else:
            entry["excluded"] = f"jogging: Froude number >= {WALK_MAX_FROUDE}"
        sources.append(entry)
    if not per_trial:
        raise ValueError(f"{mocap_dir}: no usable walking cycle")

    subjects = sorted({t.subject for t, _ in per_trial})
    trials_of = {s: sum(t.subject == s for t, _ in per_trial) for s in subjects}
    weights, all_cycles = [], []
    for t, used in per_trial:
        for c in used:
            weights.append(1.0 / (len(subjects) * trials_of[t.subject] * len(used)))
            all_cycles.append(c)
    w = np.asarray(weights)
    w = w / w.sum()
    curves, std = {}, {}
    for name in CURVE_NAMES:
        curves[name], std[name] = _weighted_mean_std(np.stack([c.curves[name] for c in all_cycles]), w)
    period_mean, period_std = _weighted_mean_std(np.array([c.duration_s for c in all_cycles]), w)
    stride_mean, _ = _weighted_mean_std(np.array([c.stride_per_leg for c in all_cycles]), w)
    return GaitPrior(
        curves_deg=curves,
        std_deg=std,
        stride_per_leg=float(stride_mean),
        period_s_mean=float(period_mean),
        period_s_std=float(period_std),
        cycle_count=len(all_cycles),
        sources=tuple(sources),
    )


def prior_json(prior: GaitPrior) -> str:
    """The committed file's exact text."""
    return json.dumps(prior_to_dict(prior), indent=1, sort_keys=True) + "\n"


def knee_vs_reference(prior: GaitPrior, csv_path: Path) -> tuple[float, float]:
    """RMS difference (deg) of the prior's knee curve from a reference (CSV ``t,y``, t in [0, 1])
    and the swing-peak timing difference (fraction of a cycle, wrapped)."""
    ref = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    t, y = ref[:, 0], ref[:, 1]
    ours = prior.curve("knee", t)
    rms = float(np.sqrt(np.mean((ours - y) ** 2)))
    fine = np.arange(1000) / 1000.0
    d = fine[np.argmax(prior.curve("knee", fine))] - t[np.argmax(y)]
    return rms, float(abs((d + 0.5) % 1.0 - 0.5))


def _default_mocap() -> Path:
    env = os.environ.get("WALKCAP_SHARED_DATA")
    base = Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"
    return base / "mocap"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m schemas.build_gait_prior", description=__doc__.split("\n")[0])
    parser.add_argument("--mocap", type=Path, default=_default_mocap(), help="folder holding cmu/ and xia/")
    parser.add_argument("-o", "--output", type=Path, default=Path(__file__).with_name("gait_prior.json"))
    parser.add_argument("--check", action="store_true", help="exit 1 if OUTPUT differs from a fresh build")
    args = parser.parse_args(argv)
    try:
        prior = build_prior(args.mocap)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    text = prior_json(prior)
    if args.check:
        try:
            same = args.output.read_bytes() == text.encode("utf-8")
        except OSError:
            same = False
        print(f"{args.output}: {'up to date' if same else 'DIFFERS from a fresh build'}", file=sys.stderr)
        return 0 if same else 1
    args.output.write_bytes(text.encode("utf-8"))
    walks = [s for s in prior.sources if s["kind"] == "walk"]
    used = [s for s in walks if s["cycles_left"] + s["cycles_right"] > 0]
    print(f"wrote {args.output}: {prior.cycle_count} cycles from {len(used)} of {len(walks)} walking trials "
          f"({len(prior.sources) - len(walks)} jogging trials excluded); period "
          f"{prior.period_s_mean:.3f} ± {prior.period_s_std:.3f} s; stride/leg {prior.stride_per_leg:.3f}")
    csv = args.mocap.parent / "gait" / "schwartz2008_kneeflex_mean.csv"
    if csv.is_file():
        rms, dt = knee_vs_reference(prior, csv)
        print(f"knee vs Schwartz 2008: RMS {rms:.2f} deg, swing peak timing off by {100 * dt:.1f} % of a cycle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
