"""The 12-part body model of Cheng & Moura §III (the "knowledge database": body part geometry).

Twelve rigid parts: head, torso, two upper arms, two forearms (hand included), two thighs,
two shanks, two feet. Each part is a truncated cone of elliptical section closed by a
half-ellipsoid cap at each end. One joint per part (the torso joint is the skeleton's root and
sits at the torso centre; the other eleven sit at the anatomical pivots: neck, shoulders,
elbows, hips, knees, ankles), so the skeleton has 12 joints in the USD contract's order.

Frames (skeleton space, metres, right-handed, Y up)
--------------------------------------------------
At rest the walker faces +X, +Y is up and +Z is the walker's own right, so the left-side parts
(`l_`) sit at -Z. Sagittal (in-plane) motion is rotation about each joint's local +Z axis; seen
from the walker's right side (+Z looking towards -Z, forward to the right) a positive angle is
counter-clockwise: a limb that hangs down swings forward, an upright segment tilts backward.

Each joint's local +Y points along its part, towards the child joint (Blender draws bones along
local +Y). Limbs that hang down at rest (upper arms, thighs) carry a rest rotation of 180° about
Z; the foot, which points forward, a further 90°. No joint frame is mirrored (every rest matrix
is a rotation, det = +1), as DCC importers require.

Dimensions
----------
All lengths are fractions of the walker's standing height H (default 1.70 m), from the
Drillis & Contini segment proportions as tabulated by D. A. Winter, *Biomechanics and Motor
Control of Human Movement* (4th ed., 2009), Fig. 4.1, with section sizes chosen to match the
same table's widths (shoulder 0.259 H, hips 0.191 H, foot width 0.055 H):

| landmark / part           | value (× H) | source or reason                               |
|---------------------------|-------------|------------------------------------------------|
| crown                     | 1.000       | definition                                     |
| neck pivot (C7)           | 0.818       | Winter: shoulder (acromion) height              |
| shoulder joint centre     | 0.800       | just below the acromion                         |
| torso centre (root joint) | 0.674       | midway between hip line and shoulder line       |
| hip joint centre          | 0.530       | Winter: greater trochanter                      |
| knee                      | 0.285       | Winter                                          |
| ankle                     | 0.039       | Winter                                          |
| shoulder joint half-width | 0.120       | biacromial 0.259 less the deltoid               |
| hip joint half-width      | 0.050       | hip joint centres ≈ 0.1 H apart                 |
| upper arm (shoulder→elbow)| 0.186       | Winter                                          |
| forearm + hand axis       | 0.200       | elbow→wrist 0.146 + half the hand (0.108)       |
| thigh (hip→knee)          | 0.245       | Winter                                          |
| shank (knee→ankle)        | 0.246       | Winter                                          |
| foot (heel→toe)           | 0.155       | Winter 0.152                                    |

The per-part cone and cap sizes are in `PARTS` below (semi-axes: `a` in the part's sagittal
direction, local X; `b` lateral, local Z).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

DEFAULT_HEIGHT_M = 1.70
"""Standing height of the model walker when nothing else is known (metres)."""

JOINT_PATHS: tuple[str, ...] = (
    "torso",
    "torso/head",
    "torso/l_upper_arm",
    "torso/l_upper_arm/l_forearm",
    "torso/r_upper_arm",
    "torso/r_upper_arm/r_forearm",
    "torso/l_thigh",
    "torso/l_thigh/l_shank",
    "torso/l_thigh/l_shank/l_foot",
    "torso/r_thigh",
    "torso/r_thigh/r_shank",
    "torso/r_thigh/r_shank/r_foot",
)
"""The USD contract's joint paths (DESIGN §4), parents before children."""

JOINT_NAMES: tuple[str, ...] = tuple(p.rsplit("/", 1)[-1] for p in JOINT_PATHS)
"""Leaf names, globally unique (Blender names bones by them). Part i is driven by joint i."""

PARENTS: tuple[int, ...] = tuple(
    -1 if "/" not in p else JOINT_PATHS.index(p.rsplit("/", 1)[0]) for p in JOINT_PATHS
)
"""Parent joint index of each joint (-1 for the root)."""

JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}

CHAINS: dict[str, tuple[str, ...]] = {
    "head_torso": ("torso", "head"),
    "l_arm": ("l_upper_arm", "l_forearm"),
    "r_arm": ("r_upper_arm", "r_forearm"),
    "l_leg": ("l_thigh", "l_shank", "l_foot"),
    "r_leg": ("r_thigh", "r_shank", "r_foot"),
}
"""The limb chains that articulated tracking handles one at a time (paper §VI)."""

PIVOT_NAMES: dict[str, str] = {
    "torso": "torso centre",
    "head": "neck",
    "l_upper_arm": "left shoulder",
    "l_forearm": "left elbow",
    "r_upper_arm": "right shoulder",
    "r_forearm": "right elbow",
    "l_thigh": "left hip",
    "l_shank": "left knee",
    "l_foot": "left ankle",
    "r_thigh": "right hip",
    "r_shank": "right knee",
    "r_foot": "right ankle",
}
"""What each joint's origin is, anatomically."""


@dataclass(frozen=True)
class PartSpec:
    """One rigid part: a truncated elliptical cone with half-ellipsoid caps, in its joint's frame.

    All lengths are fractions of the walker's height. The cone axis runs from `start` to `end`
    in the joint's local X-Y plane; its section at `start` has semi-axes `start_radii`
    (a along local X, b along local Z), at `end` `end_radii`. The caps extend the axis by
    `cap_lengths` (proximal, distal) beyond `start` and `end`.
    """

    name: str
    start: tuple[float, float]
    end: tuple[float, float]
    start_radii: tuple[float, float]
    end_radii: tuple[float, float]
    cap_lengths: tuple[float, float]


_TORSO_HALF = (0.818 - 0.530) / 2.0

PARTS: tuple[PartSpec, ...] = (
    PartSpec("torso", (0.0, -_TORSO_HALF + 0.03), (0.0, _TORSO_HALF - 0.03),
             (0.060, 0.095), (0.062, 0.110), (0.03, 0.03)),
    PartSpec("head", (0.0, 0.0), (0.005, 0.125), (0.032, 0.030), (0.058, 0.047), (0.010, 0.057)),
    PartSpec("l_upper_arm", (0.0, 0.0), (0.0, 0.186), (0.030, 0.030), (0.023, 0.023), (0.025, 0.012)),
    PartSpec("l_forearm", (0.0, 0.0), (0.0, 0.200), (0.022, 0.022), (0.014, 0.022), (0.010, 0.030)),
    PartSpec("r_upper_arm", (0.0, 0.0), (0.0, 0.186), (0.030, 0.030), (0.023, 0.023), (0.025, 0.012)),
    PartSpec("r_forearm", (0.0, 0.0), (0.0, 0.200), (0.022, 0.022), (0.014, 0.022), (0.010, 0.030)),
    PartSpec("l_thigh", (0.0, 0.0), (0.0, 0.245), (0.055, 0.052), (0.034, 0.034), (0.030, 0.020)),
    PartSpec("l_shank", (0.0, 0.0), (0.0, 0.246), (0.034, 0.033), (0.022, 0.022), (0.015, 0.012)),
    PartSpec("l_foot", (0.020, -0.025), (0.020, 0.090), (0.019, 0.024), (0.012, 0.030), (0.020, 0.020)),
    PartSpec("r_thigh", (0.0, 0.0), (0.0, 0.245), (0.055, 0.052), (0.034, 0.034), (0.030, 0.020)),
    PartSpec("r_shank", (0.0, 0.0), (0.0, 0.246), (0.034, 0.033), (0.022, 0.022), (0.015, 0.012)),
    PartSpec("r_foot", (0.020, -0.025), (0.020, 0.090), (0.019, 0.024), (0.012, 0.030), (0.020, 0.020)),
)
"""Part geometry in joint order (part i hangs on joint i)."""

# Rest offsets of each joint from its parent, in the parent's local frame (× H). The parent
# frames of limbs hang down (local +Y = world -Y), so a child further down the limb is at +Y.
_REST_OFFSETS: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.674, 0.0),           # torso centre, in skeleton space (the root)
    (0.0, 0.818 - 0.674, 0.0),   # neck, from the torso centre
    (0.0, 0.800 - 0.674, -0.120),  # left shoulder (left is -Z)
    (0.0, 0.186, 0.0),           # left elbow, down the upper arm
    (0.0, 0.800 - 0.674, 0.120),
    (0.0, 0.186, 0.0),
    (0.0, 0.530 - 0.674, -0.050),  # left hip
    (0.0, 0.245, 0.0),           # left knee, down the thigh
    (0.0, 0.246, 0.0),           # left ankle, down the shank
    (0.0, 0.530 - 0.674, 0.050),
    (0.0, 0.245, 0.0),
    (0.0, 0.246, 0.0),
)

REST_Z_ANGLES: tuple[float, ...] = (
    0.0,        # torso: upright
    0.0,        # head: upright
    np.pi, 0.0,  # left arm hangs down; forearm continues it
    np.pi, 0.0,
    np.pi, 0.0, np.pi / 2,  # thigh hangs down; shank continues; foot turns forward
    np.pi, 0.0, np.pi / 2,
)
"""Rest rotation of each joint relative to its parent, as an angle about local Z (radians)."""

SAGITTAL_DOF = 14
"""Front-parallel walking model: torso centre (u, v) plus 12 in-plane joint angles."""


@dataclass(frozen=True)
class Body:
    """A walker of a given height: rest pose and part geometry in metres.

    `height_m` scales every proportion in `PARTS` and the rest offsets.
    """

    height_m: float = DEFAULT_HEIGHT_M

    def __post_init__(self) -> None:
        if not (0.3 <= self.height_m <= 3.0) or not np.isfinite(self.height_m):
            raise ValueError(f"walker height {self.height_m!r} m is outside 0.3..3.0 m")

    @property
    def rest_offsets(self) -> np.ndarray:
        """(12, 3) float64, metres: each joint's rest translation in its parent's frame."""
        return np.asarray(_REST_OFFSETS, dtype=np.float64) * self.height_m

    @property
    def rest_z_angles(self) -> np.ndarray:
        """(12,) float64, radians: each joint's rest rotation about its local Z."""
        return np.asarray(REST_Z_ANGLES, dtype=np.float64)

    def part(self, index: int) -> PartSpec:
        """Part `index`'s spec in metres (the table scaled by the height)."""
        p = PARTS[index]
        s = self.height_m
        return PartSpec(
            p.name,
            (p.start[0] * s, p.start[1] * s),
            (p.end[0] * s, p.end[1] * s),
            (p.start_radii[0] * s, p.start_radii[1] * s),
            (p.end_radii[0] * s, p.end_radii[1] * s),
            (p.cap_lengths[0] * s, p.cap_lengths[1] * s),
        )

    @property
    def leg_length_m(self) -> float:
        """Hip-joint centre to ankle (thigh + shank), metres: the unit of several error budgets."""
        return float(self.rest_offsets[JOINT_INDEX["l_shank"], 1] + self.rest_offsets[JOINT_INDEX["l_foot"], 1])

    @property
    def hip_height_m(self) -> float:
        """Height of the hip joint centres above the ground in the rest pose, metres."""
        return 0.530 * self.height_m


def scaled_part_spec(spec: PartSpec, scale: float) -> PartSpec:
    """`spec` with its in-plane (sagittal) semi-axis `a` times `scale` at both ends; the lateral
    `b` and the caps' lengths kept. The stages measure a walker's own part widths in the side
    view, which sees `a` only."""
    (a0, b0), (a1, b1) = spec.start_radii, spec.end_radii
    return replace(spec, start_radii=(a0 * scale, b0), end_radii=(a1 * scale, b1))


def part_names() -> tuple[str, ...]:
    """Part names in joint order (identical to `JOINT_NAMES`)."""
    return tuple(p.name for p in PARTS)


assert part_names() == JOINT_NAMES, "each part must hang on the joint of the same name"
