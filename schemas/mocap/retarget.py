"""BVH motion → `schemas.motion.Motion` on the 12-part walker (retargeting by segment directions).

Why directions and not joint angles: BVH files differ in rest pose (T-pose, A-pose, the CMU
"zero" pose), in joint axes, in Euler order and in unit. Copying joint angles would need all of
that to agree with our rig. Instead we run the file's own forward kinematics to world joint
positions (rest pose and channel conventions then no longer matter), and for each of our parts
build a full 3-D world rotation whose local +Y points along the corresponding BVH segment
(proximal joint → distal joint) and whose local +Z follows the body's lateral axis (the walker's
right: the left→right vector of the hips or shoulders, made perpendicular to the segment).
Joint-local rotations are then parent⁻¹ · child, and bone offsets are our own body's, so the
result is a Motion of *our* skeleton whose every part points the way the captured one did.

Mapping (names are matched case-insensitively, ignoring ``_ - . :`` and namespace prefixes such
as ``mixamorig:``; the first alias present wins; ``Left``/``L`` and ``Right``/``R`` may be
prefix or suffix):

| our part      | proximal (pivot)               | distal                              | lateral reference    |
|---------------|--------------------------------|-------------------------------------|----------------------|
| `torso`       | midpoint of the two hip joints | midpoint of the two shoulder joints | hips + shoulders L→R |
| `head`        | Neck (Neck1, LowerNeck)        | Head, or its End Site if non-zero   | shoulders L→R        |
| `*_upper_arm` | LeftArm (UpArm, UpperArm, Humerus; Shoulder if none of those) | LeftForeArm | shoulders L→R |
| `*_forearm`   | LeftForeArm (LowArm, LowerArm, Elbow, Radius) | LeftHand (Wrist)     | shoulders L→R        |
| `*_thigh`     | LeftUpLeg (UpperLeg, Thigh, Hip, Femur) | LeftLeg (LowLeg, LowerLeg, Knee, Shin, Tibia) | hips L→R |
| `*_shank`     | LeftLeg …                      | LeftFoot (Ankle)                    | hips L→R             |
| `*_foot`      | LeftFoot …                     | LeftToeBase (Toe, Toes, Ball), else the foot's End Site | hips L→R |

Joints we do not model are absorbed, not lost: the spine chain (LowerBack, Spine, Spine1, …)
collapses into the one rigid torso, whose axis is the hip-centre → shoulder-centre line, so a
spine bend shows up as torso lean; clavicles (CMU-style LeftShoulder) only move our shoulder
pivot through the shoulder positions; hands and fingers collapse into the forearms (the forearm
points at the wrist), toes into the feet (the foot points at the toe base); Hips/LHipJoint
carry no segment of their own. `Hips` rotation is therefore not copied: the torso's rotation
comes from the positions like every other part's.

Root translation: our torso centre is the midpoint of the hip-centre midpoint and the shoulder
midpoint of the BVH, scaled by (our leg length / the BVH's leg length), leg length being
hip joint → knee → ankle. This makes the retarget unit-free (inches, centimetres or metres).

Degenerate frames: where a limb lies within ~15° of the lateral axis (arms in a T-pose) the
lateral reference cannot fix the twist; there the part's +Z comes instead from its parent's
frame swung minimally onto the segment (no added twist), blended in smoothly between 15° and 30°.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from schemas.body import JOINT_INDEX, JOINT_NAMES, PARENTS, REST_Z_ANGLES, Body
from schemas.kinematics import matrix_to_quat, quat_about_y, quat_about_z, quat_multiply, quat_to_matrix
from schemas.mocap.bvh import Bvh, bvh_world_positions, read_bvh
from schemas.mocap.gait_events import heel_strikes
from schemas.mocap.sagittal import Landmarks
from schemas.motion import Motion, place_on_ground

_SIDE_WORDS = {"l": ("left", "l"), "r": ("right", "r")}

_SIDED_ALIASES: dict[str, tuple[str, ...]] = {
    "hip": ("upleg", "upperleg", "thigh", "hip", "femur"),
    "knee": ("leg", "lowleg", "lowerleg", "knee", "shin", "calf", "tibia"),
    "ankle": ("foot", "ankle"),
    "toe": ("toebase", "toe", "toes", "ball"),
    "shoulder": ("arm", "uparm", "upperarm", "humerus", "shoulder"),
    "elbow": ("forearm", "lowarm", "lowerarm", "elbow", "radius"),
    "wrist": ("hand", "wrist"),
}
"""Normalised alias stems per sided landmark, in priority order (``shoulder`` last because in
CMU-style files ``LeftShoulder`` is the clavicle, and ``LeftArm`` the shoulder joint)."""

_CENTRE_ALIASES: dict[str, tuple[str, ...]] = {
    "neck": ("neck", "neck1", "lowerneck", "neck01"),
    "head": ("head",),
}

_CHAIN_CHECKS = (("hip", "knee"), ("knee", "ankle"), ("ankle", "toe"), ("shoulder", "elbow"), ("elbow", "wrist"))

LANDMARK_KEYS: tuple[str, ...] = tuple(f"{s}_{k}" for k in _SIDED_ALIASES for s in ("l", "r")) + ("neck", "head")
"""Landmarks `resolve_bvh_landmarks` finds: ``l_hip``, ``r_hip``, …, ``neck``, ``head``."""


def _normalise(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.rsplit(":", 1)[-1].lower())


def _candidates(key: str) -> list[str]:
    if key in _CENTRE_ALIASES:
        return list(_CENTRE_ALIASES[key])
    side, stem_key = key.split("_", 1)
    out = []
    for stem in _SIDED_ALIASES[stem_key]:
        for word in _SIDE_WORDS[side]:
            out.extend([word + stem, stem + word])
    return out


def _is_ancestor(bvh: Bvh, ancestor: int, joint: int) -> bool:
    j = bvh.joints[joint].parent
    while j >= 0:
        if j == ancestor:
            return True
        j = bvh.joints[j].parent
    return False


def resolve_bvh_landmarks(bvh: Bvh) -> dict[str, int]:
    """Joint index of every landmark in `LANDMARK_KEYS` (see the module's mapping table).

    ``*_toe`` falls back to the ankle joint's End Site, ``head`` to the head's End Site when
    that has a non-zero offset (the head top is a better distal end than the skull base).

    Raises:
        ValueError: naming every landmark that no joint matches (with the aliases tried), or a
            matched pair that is not proximal → distal in the hierarchy.
    """
    by_norm: dict[str, int] = {}
    for i, j in enumerate(bvh.joints):
        if not j.end_site:
            by_norm.setdefault(_normalise(j.name), i)
    found: dict[str, int] = {}
    missing: list[str] = []
    for key in LANDMARK_KEYS:
        hit = next((by_norm[c] for c in _candidates(key) if c in by_norm), None)
        if hit is None and key.endswith("_toe") and f"{key[0]}_ankle" in found:
            ankle = found[f"{key[0]}_ankle"]
            ends = [i for i, j in enumerate(bvh.joints) if j.end_site and j.parent == ankle]
            hit = ends[0] if ends and np.linalg.norm(bvh.joints[ends[0]].offset) > 0 else None
        if hit is None:
            missing.append(key)
        else:
            found[key] = hit
    if missing:
        tried = "; ".join(f"{k} (e.g. {', '.join(_example_names(k))})" for k in missing)
        present = ", ".join(j.name for j in bvh.joints if not j.end_site)
        raise ValueError(f"{bvh.source}: BVH lacks joints for {tried}. Joints present: {present}")
    head_ends = [i for i, j in enumerate(bvh.joints) if j.end_site and j.parent == found["head"]]
    if head_ends and np.linalg.norm(bvh.joints[head_ends[0]].offset) > 0:
        found["head"] = head_ends[0]
    for side in ("l", "r"):
        for a, b in _CHAIN_CHECKS:
            ia, ib = found[f"{side}_{a}"], found[f"{side}_{b}"]
            if not _is_ancestor(bvh, ia, ib):
                raise ValueError(
                    f"{bvh.source}: {bvh.joints[ia].name} ({side}_{a}) is not above "
                    f"{bvh.joints[ib].name} ({side}_{b}) in the hierarchy"
                )
    if not _is_ancestor(bvh, found["neck"], found["head"]):
        raise ValueError(f"{bvh.source}: {bvh.joints[found['neck']].name} (neck) is not above the head")
    return found


_EXAMPLES: dict[str, tuple[str, ...]] = {
    "hip": ("UpLeg", "Hip", "Thigh"), "knee": ("Leg", "Knee", "LowLeg"), "ankle": ("Foot", "Ankle"),
    "toe": ("ToeBase", "Toe"), "shoulder": ("Arm", "UpArm", "Shoulder"), "elbow": ("ForeArm", "Elbow", "LowArm"),
    "wrist": ("Hand", "Wrist"), "neck": ("Neck", "Neck1"), "head": ("Head",),
}


def _example_names(key: str) -> list[str]:
    """Typical spellings of a landmark's joint, for error messages."""
    if key in _CENTRE_ALIASES:
        return list(_EXAMPLES[key])
    side, stem_key = key.split("_", 1)
    word = "Left" if side == "l" else "Right"
    return [word + stem for stem in _EXAMPLES[stem_key]]


def bvh_landmarks(bvh: Bvh, positions: np.ndarray | None = None, up: str = "Y") -> tuple[Landmarks, dict[str, np.ndarray]]:
    """Sagittal-angle landmarks (file units) and the neck/head tracks of a BVH.

    Args:
        bvh: the parsed file.
        positions: (T, J, 3) world positions from `bvh_world_positions` (computed if None).
        up: the file's up axis, ``"Y"`` (BVH convention) or ``"Z"``; returned positions are Y-up.

    Returns:
        (landmarks, {"neck": (T, 3), "head": (T, 3)}).
    """
    idx = resolve_bvh_landmarks(bvh)
    pos = _to_y_up(bvh_world_positions(bvh) if positions is None else positions, up)
    lm = Landmarks(**{k: pos[:, idx[k]] for k in LANDMARK_KEYS if k not in ("neck", "head")})
    return lm, {"neck": pos[:, idx["neck"]], "head": pos[:, idx["head"]]}


def _to_y_up(positions: np.ndarray, up: str) -> np.ndarray:
    p = np.asarray(positions, dtype=np.float64)
    if up.upper() == "Y":
        return p
    if up.upper() == "Z":
        # Rotate -90° about X: +Z (up) → +Y, +Y → -Z; a proper rotation, so handedness is kept.
        return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)
    raise ValueError(f"up axis must be 'Y' or 'Z', got {up!r}")


# ---------------------------------------------------------------------------- frames


@dataclass(frozen=True)
class _Segment:
    proximal: str
    distal: str
    lateral: str  # "hips", "shoulders" or "both"


_SEGMENTS: dict[str, _Segment] = {
    "head": _Segment("neck", "head", "shoulders"),
    "l_upper_arm": _Segment("l_shoulder", "l_elbow", "shoulders"),
    "l_forearm": _Segment("l_elbow", "l_wrist", "shoulders"),
    "r_upper_arm": _Segment("r_shoulder", "r_elbow", "shoulders"),
    "r_forearm": _Segment("r_elbow", "r_wrist", "shoulders"),
    "l_thigh": _Segment("l_hip", "l_knee", "hips"),
    "l_shank": _Segment("l_knee", "l_ankle", "hips"),
    "l_foot": _Segment("l_ankle", "l_toe", "hips"),
    "r_thigh": _Segment("r_hip", "r_knee", "hips"),
    "r_shank": _Segment("r_knee", "r_ankle", "hips"),
    "r_foot": _Segment("r_ankle", "r_toe", "hips"),
}

_DEGENERATE_LO = np.sin(np.radians(15.0))
_DEGENERATE_HI = np.sin(np.radians(30.0))


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        raise ValueError(f"{what} has zero length in some frame")
    return v / n


def _perp(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    return v - np.sum(v * axis, axis=-1, keepdims=True) * axis


def _swing(v: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotate v (T, 3) by the smallest rotation taking unit a onto unit b (T, 3) (Rodrigues)."""
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    c = np.sum(a * b, axis=-1, keepdims=True)
    k = axis / np.where(s < 1e-12, 1.0, s)
    rotated = v * c + np.cross(k, v) * s + k * np.sum(k * v, axis=-1, keepdims=True) * (1.0 - c)
    return np.where(s < 1e-12, v, rotated)


def _frame(y: np.ndarray, z_ref: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations with columns X = Y × Z, Y = y, Z = z_ref ⊥ y (both unit)."""
    z = _unit(_perp(z_ref, y), "lateral axis")
    return np.stack([np.cross(y, z), y, z], axis=-1)


def world_part_rotations(tracks: dict[str, np.ndarray]) -> np.ndarray:
    """World rotations (T, 12, 3, 3) of our parts from landmark tracks (Y-up, any unit).

    `tracks` holds every key of `LANDMARK_KEYS`, each (T, 3). See the module docstring.
    """
    hip_lat = _unit(tracks["r_hip"] - tracks["l_hip"], "left hip → right hip")
    sh_lat = _unit(tracks["r_shoulder"] - tracks["l_shoulder"], "left shoulder → right shoulder")
    lateral = {"hips": hip_lat, "shoulders": sh_lat}
    hip_mid = 0.5 * (tracks["l_hip"] + tracks["r_hip"])
    sh_mid = 0.5 * (tracks["l_shoulder"] + tracks["r_shoulder"])
    t_count = hip_mid.shape[0]
    out = np.empty((t_count, 12, 3, 3))
    out[:, 0] = _frame(_unit(sh_mid - hip_mid, "hip centre → shoulder centre"), hip_lat + sh_lat)
    rest = quat_to_matrix(quat_about_z(np.asarray(REST_Z_ANGLES)))
    for j in range(1, 12):
        seg = _SEGMENTS[JOINT_NAMES[j]]
        y = _unit(tracks[seg.distal] - tracks[seg.proximal], f"segment {seg.proximal} → {seg.distal}")
        lat = _perp(lateral[seg.lateral], y)
        lat_norm = np.linalg.norm(lat, axis=-1, keepdims=True)
        parent = out[:, PARENTS[j]]
        # Fallback twist: the parent's frame swung minimally onto the segment (rest relation kept).
        rest_world = parent @ rest[j]
        z_swing = _swing(rest_world[..., 2], rest_world[..., 1], y)
        w = np.clip((lat_norm - _DEGENERATE_LO) / (_DEGENERATE_HI - _DEGENERATE_LO), 0.0, 1.0)
        z_ref = w * lat / np.maximum(lat_norm, 1e-12) + (1.0 - w) * _perp(z_swing, y)
        bad = np.linalg.norm(_perp(z_ref, y), axis=-1, keepdims=True) < 1e-6
        z_ref = np.where(bad, z_swing, z_ref)
        out[:, j] = _frame(y, z_ref)
    return out


def _continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs along time (axis 0) so consecutive frames are in one hemisphere."""
    q = q.copy()
    for t in range(1, len(q)):
        flip = np.sum(q[t] * q[t - 1], axis=-1) < 0
        q[t, flip] *= -1.0
    return q


def bvh_to_motion(bvh: Bvh, body: Body, fps: float | None = None, up: str = "Y") -> Motion:
    """Retarget a BVH walk onto our 12-part walker (see the module docstring).

    Args:
        bvh: the parsed file (any rest pose, channel order, frame rate and unit).
        body: our walker; its bone offsets and leg length are used.
        fps: output frame rate (resampled with `Motion.resample`, slerp); None keeps the file's.
        up: the file's up axis (``"Y"``, the BVH convention, or ``"Z"``).

    Returns:
        Motion at `fps`: joint-local rotations (T, 12, 4), translations (T, 12, 3) metres.

    Raises:
        ValueError: missing or misordered joints (named), degenerate segments.
    """
    lm, centre = bvh_landmarks(bvh, up=up)
    tracks = {k: getattr(lm, k) for k in LANDMARK_KEYS if k not in centre} | centre
    world = world_part_rotations(tracks)
    local = world.copy()
    for j in range(1, 12):
        local[:, j] = np.swapaxes(world[:, PARENTS[j]], -1, -2) @ world[:, j]
    quats = _continuous(matrix_to_quat(local))
    scale = body.leg_length_m / lm.leg_length()
    translations = np.broadcast_to(body.rest_offsets, (bvh.frame_count, 12, 3)).copy()
    translations[:, JOINT_INDEX["torso"]] = scale * 0.5 * (lm.pelvis + lm.shoulder_mid)
    motion = Motion(fps=bvh.fps, rotations=quats, translations=translations)
    if fps is not None and float(fps) != motion.fps:
        motion = motion.resample(float(fps))
    return motion


def load_bvh_motion(path: str | Path, body: Body, fps: float | None = None, up: str = "Y") -> Motion:
    """`bvh_to_motion` of the file at `path`."""
    return bvh_to_motion(read_bvh(path), body, fps=fps, up=up)


# ---------------------------------------------------------------------------- placement


def _infer_body(motion: Motion) -> Body:
    """The Body whose bone offsets `motion` carries (non-root translations are rest offsets)."""
    unit_thigh = Body(1.0).rest_offsets[JOINT_INDEX["l_shank"], 1]
    return Body(float(np.median(motion.translations[:, JOINT_INDEX["l_shank"], 1])) / unit_thigh)


def align_walk(motion: Motion, direction: int = 1, body: Body | None = None) -> Motion:
    """Turn a walk about +Y to travel along +X (`direction` +1) or -X (-1), start at x = z = 0
    and stand on y = 0.

    The mean horizontal walking direction is the root's start → end displacement. Root
    rotation and translation are both rotated, so the whole walk turns rigidly. Grounding is
    `place_on_ground(per_frame=False)`: one vertical shift, keeping the capture's own bob.

    Args:
        motion: the walk.
        direction: +1 or -1.
        body: the walker the motion was built for (its feet are grounded); None infers it from
            the motion's thigh bone offset.
    """
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    root = motion.translations[:, JOINT_INDEX["torso"]]
    dx, dz = root[-1, 0] - root[0, 0], root[-1, 2] - root[0, 2]
    if np.hypot(dx, dz) < 1e-6:
        raise ValueError("the motion does not travel horizontally: no walking direction to align")
    heading = np.arctan2(-dz, dx)  # d = Ry(heading) · (+X)
    angle = -heading + (0.0 if direction > 0 else np.pi)
    turn = quat_about_y(np.array(angle))
    rot = motion.rotations.copy()
    rot[:, 0] = quat_multiply(np.broadcast_to(turn, rot[:, 0].shape), rot[:, 0])
    c, s = np.cos(angle), np.sin(angle)
    tr = motion.translations.copy()
    x, z = root[:, 0], root[:, 2]
    tr[:, 0, 0] = c * x + s * z
    tr[:, 0, 2] = -s * x + c * z
    tr[:, 0, 0] -= tr[0, 0, 0]
    tr[:, 0, 2] -= tr[0, 0, 2]
    return place_on_ground(Motion(motion.fps, rot, tr), body or _infer_body(motion), per_frame=False)


def left_heel_strikes(motion: Motion) -> np.ndarray:
    """Left heel strikes of a walk in fractional frames, sorted (Zeni: the left ankle furthest
    ahead of the hip midpoint along the walking direction). ValueError if the walk has fewer
    than two, i.e. not one full cycle."""
    _, pos = motion.joint_world()
    pelvis = 0.5 * (pos[:, JOINT_INDEX["l_thigh"]] + pos[:, JOINT_INDEX["r_thigh"]])
    travel = pelvis[-1] - pelvis[0]
    travel[1] = 0.0
    if np.linalg.norm(travel) < 1e-6:
        raise ValueError("the motion does not travel horizontally: no gait cycle to find")
    direction = travel / np.linalg.norm(travel)
    strikes = np.sort(heel_strikes(pos[:, JOINT_INDEX["l_foot"]], pelvis, direction, motion.fps))
    if len(strikes) < 2:
        raise ValueError(
            f"found {len(strikes)} left heel strike(s) in {motion.duration_s:.2f} s; "
            "a walk needs at least one full gait cycle"
        )
    return strikes


def gait_pose_track(motion: Motion) -> tuple[np.ndarray, float]:
    """Per-frame gait pose p(k) ∈ [0, 1) of a walk, from its left heel strikes.

    p = 0 at each left heel strike and rises linearly to the next; before the first and after
    the last strike it continues at the neighbouring cycle's rate.

    Returns:
        (p (T,), mean cycle duration in seconds).
    """
    strikes = left_heel_strikes(motion)
    k = np.arange(motion.frame_count, dtype=np.float64)
    cycle_index = np.interp(k, strikes, np.arange(len(strikes)))
    first, last = strikes[1] - strikes[0], strikes[-1] - strikes[-2]
    before, after = k < strikes[0], k > strikes[-1]
    cycle_index[before] = (k[before] - strikes[0]) / first
    cycle_index[after] = len(strikes) - 1 + (k[after] - strikes[-1]) / last
    period_s = float(np.mean(np.diff(strikes))) / motion.fps
    return np.mod(cycle_index, 1.0), period_s


def loop_walk(motion: Motion, duration_s: float) -> Motion:
    """Extend a walk to at least `duration_s` by repeating its whole gait cycles.

    The span between the first and the last left heel strike (a whole number of cycles) is
    replayed after the end with the root advanced by that span's horizontal displacement per
    repetition, so the walker keeps going at the same speed. The joint rotations at the seam
    are those of two heel strikes, which agree to the cycle-to-cycle variation of the source.
    A walk already long enough is returned unchanged.
    """
    if motion.duration_s >= duration_s:
        return motion
    strikes = left_heel_strikes(motion)
    a, b = strikes[0] / motion.fps, strikes[-1] / motion.fps
    span = b - a
    times = np.arange(int(np.ceil(duration_s * motion.fps)) + 1) / motion.fps
    reps = np.where(times > b, np.ceil((times - b) / span), 0.0)
    base = motion.sample(times - reps * span)
    ends = motion.sample(np.array([a, b]))
    step = ends.translations[1, 0] - ends.translations[0, 0]
    step[1] = 0.0
    tr = base.translations.copy()
    tr[:, 0] += reps[:, None] * step
    return Motion(motion.fps, base.rotations, tr)
