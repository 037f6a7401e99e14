"""Clinical sagittal-plane joint angles from world joint positions.

The angles are those of the gait prior's table in `schemas.gait` (degrees):

| angle      | definition (segment vectors point distally)                          | positive means      |
|------------|-----------------------------------------------------------------------|---------------------|
| `trunk`    | pelvis → shoulder-midpoint vector from vertical                       | leans forward       |
| `hip`      | thigh (hip → knee) from the torso's downward axis                     | thigh forward       |
| `knee`     | thigh angle minus shank (knee → ankle) angle                          | knee flexed         |
| `ankle`    | foot (ankle → toe) from perpendicular to the shank, minus the neutral | dorsiflexion        |
| `shoulder` | upper arm (shoulder → elbow) from the torso's downward axis           | arm forward         |
| `elbow`    | forearm (elbow → wrist) angle minus upper-arm angle                   | elbow flexed        |

"Angle" of a limb segment is its direction measured from straight down, counter-clockwise in the
walker's right-side view (forward to the right, up up), i.e. positive when the distal end is
ahead of the proximal one. These are exactly the in-plane joint angles θ of
`schemas.kinematics` for the thigh, shank (θ = −knee), foot, upper arm and forearm, and the
torso's θ = −trunk, so a prior built from them drives the model without conversion.

Why projection: mocap walks are not planar (pelvic obliquity, hip ab/adduction, toe-out, arm
abduction), so every segment vector is first projected onto the sagittal plane spanned by the
walking direction d (horizontal, from the pelvis's horizontal motion smoothed over about one
stride so that the pelvis's side-to-side sway cancels) and the vertical u (the data's up axis);
the angle is measured inside that plane. The lateral axis is d × u (the walker's right).

The ankle's 90° neutral depends on where the data puts the "toe" (CMU's ``lfoot`` bone and
BVH ``LeftToeBase`` end at the metatarsal heads, below the ankle centre), so callers pass the
raw foot-to-shank angle of the skeleton's standing rest pose as `ankle_neutral_deg`
(`rest_ankle_neutral`), making the rest stance read 0° dorsiflexion.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

SIDES = ("l", "r")
ANGLE_NAMES: tuple[str, ...] = ("trunk",) + tuple(
    f"{s}_{a}" for a in ("hip", "knee", "ankle", "shoulder", "elbow") for s in SIDES
)
"""Keys of `sagittal_angles`'s result: ``trunk`` then ``l_hip``, ``r_hip``, ``l_knee``, …"""


@dataclass(frozen=True)
class Landmarks:
    """World positions (T, 3) of the joint centres the sagittal angles need, any unit.

    ``*_hip`` are the hip joint centres, ``*_toe`` the forefoot end of the foot segment
    (metatarsal heads or toe tip), ``*_wrist`` the distal end of the forearm.
    """

    l_hip: np.ndarray
    r_hip: np.ndarray
    l_knee: np.ndarray
    r_knee: np.ndarray
    l_ankle: np.ndarray
    r_ankle: np.ndarray
    l_toe: np.ndarray
    r_toe: np.ndarray
    l_shoulder: np.ndarray
    r_shoulder: np.ndarray
    l_elbow: np.ndarray
    r_elbow: np.ndarray
    l_wrist: np.ndarray
    r_wrist: np.ndarray

    def __post_init__(self) -> None:
        shape = None
        for f in fields(self):
            v = np.asarray(getattr(self, f.name), dtype=np.float64)
            if v.ndim != 2 or v.shape[1] != 3:
                raise ValueError(f"landmark {f.name} must be (T, 3), got {v.shape}")
            if shape is not None and v.shape != shape:
                raise ValueError(f"landmark {f.name} is {v.shape}, others are {shape}")
            shape = v.shape
            object.__setattr__(self, f.name, v)

    @property
    def frame_count(self) -> int:
        return int(self.l_hip.shape[0])

    @property
    def pelvis(self) -> np.ndarray:
        """(T, 3) midpoint of the hip joint centres."""
        return 0.5 * (self.l_hip + self.r_hip)

    @property
    def shoulder_mid(self) -> np.ndarray:
        """(T, 3) midpoint of the shoulder joint centres."""
        return 0.5 * (self.l_shoulder + self.r_shoulder)

    def side(self, name: str, side: str) -> np.ndarray:
        """Landmark `name` (e.g. ``"knee"``) of `side` (``"l"`` or ``"r"``)."""
        return getattr(self, f"{side}_{name}")

    def scaled(self, factor: float) -> "Landmarks":
        """All positions multiplied by `factor` (e.g. file units → metres)."""
        return Landmarks(**{f.name: getattr(self, f.name) * factor for f in fields(self)})

    def leg_length(self) -> float:
        """Mean over frames and sides of |hip → knee| + |knee → ankle|, in the data's unit."""
        total = 0.0
        for s in SIDES:
            hip, knee, ankle = self.side("hip", s), self.side("knee", s), self.side("ankle", s)
            total += np.mean(np.linalg.norm(knee - hip, axis=1) + np.linalg.norm(ankle - knee, axis=1))
        return float(total / 2.0)


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError(f"{what} is zero somewhere; cannot normalise")
    return v / n


def walking_direction(pelvis: np.ndarray, up: np.ndarray = (0.0, 1.0, 0.0), window_frames: int = 30) -> np.ndarray:
    """Horizontal unit walking direction per frame, (T, 3).

    The pelvis displacement over ±`window_frames`/2 frames (clipped at the ends), with its
    vertical component removed. A window of about one stride cancels the pelvis's lateral sway.
    Raises ValueError if the pelvis does not move horizontally within some window.
    """
    pelvis = np.asarray(pelvis, dtype=np.float64)
    up = _unit(np.asarray(up, dtype=np.float64), "up axis")
    t = len(pelvis)
    half = max(1, int(window_frames) // 2)
    idx = np.arange(t)
    d = pelvis[np.minimum(idx + half, t - 1)] - pelvis[np.maximum(idx - half, 0)]
    d = d - (d @ up)[:, None] * up
    if np.any(np.linalg.norm(d, axis=1) < 1e-9):
        raise ValueError("the pelvis does not move horizontally: no walking direction")
    return _unit(d, "walking direction")


def _plane_coordinates(v: np.ndarray, forward: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward and up components of vectors v (T, 3): their projection onto the sagittal plane."""
    return np.einsum("ta,ta->t", v, forward), v @ up


def segment_angle_from_down(v: np.ndarray, forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Sagittal angle of vectors v (T, 3) from straight down, degrees, positive forward. (T,)"""
    f, u = _plane_coordinates(v, forward, up)
    return np.degrees(np.arctan2(f, -u))


def _wrap(deg: np.ndarray) -> np.ndarray:
    return (np.asarray(deg) + 180.0) % 360.0 - 180.0


def sagittal_angles(
    lm: Landmarks,
    direction: np.ndarray | None = None,
    up: np.ndarray = (0.0, 1.0, 0.0),
    ankle_neutral_deg: tuple[float, float] = (0.0, 0.0),
    window_frames: int = 30,
) -> dict[str, np.ndarray]:
    """Clinical sagittal angles of both sides (see the module table), degrees.

    Args:
        lm: joint positions, T frames.
        direction: walking direction, (3,) or (T, 3) (made horizontal and unit); None: from
            the pelvis motion (`walking_direction` with `window_frames`).
        up: the data's vertical axis.
        ankle_neutral_deg: raw (foot-from-perpendicular-to-shank) angle of the left and right
            foot at the 90° neutral, subtracted so that the neutral reads 0.
        window_frames: smoothing window of the walking direction, frames (≈ one stride).

    Returns:
        `ANGLE_NAMES` → (T,) float64 degrees.
    """
    up_v = _unit(np.asarray(up, dtype=np.float64), "up axis")
    t = lm.frame_count
    if direction is None:
        fwd = walking_direction(lm.pelvis, up_v, window_frames)
    else:
        fwd = np.broadcast_to(np.asarray(direction, dtype=np.float64), (t, 3))
        fwd = _unit(fwd - (fwd @ up_v)[:, None] * up_v, "walking direction")

    def seg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return segment_angle_from_down(b - a, fwd, up_v)

    # Trunk: pelvis → shoulder midpoint from vertical; the torso's downward axis is therefore
    # at -trunk from straight down, and hip/shoulder flexion are measured from it.
    f, u = _plane_coordinates(lm.shoulder_mid - lm.pelvis, fwd, up_v)
    trunk = np.degrees(np.arctan2(f, u))
    out = {"trunk": trunk}
    torso_down = -trunk
    for k, s in enumerate(SIDES):
        thigh = seg(lm.side("hip", s), lm.side("knee", s))
        shank = seg(lm.side("knee", s), lm.side("ankle", s))
        foot = seg(lm.side("ankle", s), lm.side("toe", s))
        upper = seg(lm.side("shoulder", s), lm.side("elbow", s))
        fore = seg(lm.side("elbow", s), lm.side("wrist", s))
        out[f"{s}_hip"] = _wrap(thigh - torso_down)
        out[f"{s}_knee"] = _wrap(thigh - shank)
        out[f"{s}_ankle"] = _wrap(foot - shank - 90.0 - ankle_neutral_deg[k])
        out[f"{s}_shoulder"] = _wrap(upper - torso_down)
        out[f"{s}_elbow"] = _wrap(fore - upper)
    return {k: out[k] for k in ANGLE_NAMES}


def rest_ankle_neutral(rest: Landmarks, up: np.ndarray = (0.0, 1.0, 0.0)) -> tuple[float, float]:
    """Raw ankle angle (foot from perpendicular to the shank), degrees, of a standing rest pose.

    `rest` holds one frame (or several identical ones). Forward is up × (left hip → right hip)
    (the rest pose does not walk). Pass the result as `sagittal_angles(ankle_neutral_deg=…)`.
    """
    up_v = _unit(np.asarray(up, dtype=np.float64), "up axis")
    fwd = np.cross(up_v, rest.r_hip[0] - rest.l_hip[0])
    raw = sagittal_angles(rest, direction=fwd, up=up_v)
    return float(raw["l_ankle"][0]), float(raw["r_ankle"][0])
