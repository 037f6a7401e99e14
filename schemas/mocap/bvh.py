"""Biovision Hierarchy (BVH) reader and forward kinematics to world joint positions.

A BVH file has a HIERARCHY section (a tree of joints, each with an OFFSET from its parent, a
CHANNELS list and children; a leaf may be an ``End Site`` that has an offset but no channels)
and a MOTION section (``Frames: N``, ``Frame Time: t`` and N lines of channel values, in the
order the channels were declared walking the tree depth-first).

Conventions (as in Blender's importer and Holden's ``BVH.py``, which wrote the Xia et al. 2015
files we test on):

- Rotation channels are Euler angles in degrees. For a joint declaring rotation channels
  ``A B C`` the local rotation is ``R = R_A · R_B · R_C`` (column vectors: C is applied first),
  whatever the order; each ``R_axis`` is right-handed about that parent-frame axis.
- Position channels, where a joint has them (usually only the root), give that axis of the
  joint's local translation *in place of* the OFFSET (the root's OFFSET is almost always 0, so
  adding instead would give the same answer on ordinary files).
- A joint's world transform is its parent's world transform times ``T(translation) · R``.
- Units are whatever the file used (inches, centimetres, metres): nothing is scaled here.

End Sites become joints named ``<parent>_end`` with no channels, so that a segment's distal end
is available (a toe tip, the head top) where the file gives one.

Parse errors raise ValueError naming the source and the 1-based line number.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

_CHANNEL_NAMES = {
    "xposition": "Xposition",
    "yposition": "Yposition",
    "zposition": "Zposition",
    "xrotation": "Xrotation",
    "yrotation": "Yrotation",
    "zrotation": "Zrotation",
}

FPS_SNAP_TOLERANCE = 5e-4
"""Relative tolerance within which 1 / frame time is snapped to the nearest integer rate: files
print 1/120 s as 0.008333, which is 120.005 Hz taken literally."""


@dataclass(frozen=True)
class BvhJoint:
    """One joint (or End Site) of a BVH hierarchy.

    Attributes:
        name: joint name as in the file; End Sites are ``<parent name>_end``.
        parent: index of the parent joint in `Bvh.joints`, -1 for the root.
        offset: (x, y, z) rest translation from the parent, file units.
        channels: channel names in file order (e.g. ``("Zrotation", "Yrotation", "Xrotation")``).
        end_site: True for an End Site (no channels, no children).
    """

    name: str
    parent: int
    offset: tuple[float, float, float]
    channels: tuple[str, ...]
    end_site: bool = False


@dataclass(frozen=True)
class Bvh:
    """A parsed BVH file.

    Attributes:
        joints: joints in file (depth-first) order; parents come before their children.
        frame_time_s: seconds per frame as written in the file.
        motion: (T, C) float64 channel values, file order (degrees and file units).
        source: file name or ``"<string>"``, for messages.
    """

    joints: tuple[BvhJoint, ...]
    frame_time_s: float
    motion: np.ndarray
    source: str = "<string>"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def frame_count(self) -> int:
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        """Frames per second: 1 / frame time, snapped to an integer within `FPS_SNAP_TOLERANCE`."""
        raw = 1.0 / self.frame_time_s
        nearest = round(raw)
        if nearest > 0 and abs(raw - nearest) <= FPS_SNAP_TOLERANCE * raw:
            return float(nearest)
        return raw

    def index(self, name: str) -> int:
        """Index of the joint called `name` (exact match); KeyError if absent."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"{self.source}: no joint named {name!r}") from None

    def channel_columns(self) -> tuple[tuple[int, int], ...]:
        """(first column, channel count) of each joint in `motion`."""
        out, col = [], 0
        for j in self.joints:
            out.append((col, len(j.channels)))
            col += len(j.channels)
        return tuple(out)


# ---------------------------------------------------------------------------- parsing


def _tokens(lines: list[str], start: int, stop: int) -> list[tuple[str, int]]:
    """Whitespace tokens of lines[start:stop] with their 1-based line numbers; braces split off."""
    out = []
    for i in range(start, stop):
        for tok in lines[i].replace("{", " { ").replace("}", " } ").split():
            out.append((tok, i + 1))
    return out


def parse_bvh(text: str, source: str = "<string>") -> Bvh:
    """Parse BVH text; raises ValueError with `source` and line number on malformed input."""
    lines = text.splitlines()
    motion_line = next((i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    if motion_line is None:
        raise ValueError(f"{source}: no MOTION section")
    tokens = _tokens(lines, 0, motion_line)
    pos = 0

    def fail(msg: str, line: int) -> ValueError:
        return ValueError(f"{source}:{line}: {msg}")

    def take(expect: str | None = None) -> tuple[str, int]:
        nonlocal pos
        if pos >= len(tokens):
            last = tokens[-1][1] if tokens else 1
            raise fail(f"unexpected end of HIERARCHY (expected {expect or 'more'})", last)
        tok, line = tokens[pos]
        if expect is not None and tok.upper() != expect.upper():
            raise fail(f"expected {expect!r}, found {tok!r}", line)
        pos += 1
        return tok, line

    def number() -> float:
        tok, line = take()
        try:
            return float(tok)
        except ValueError:
            raise fail(f"expected a number, found {tok!r}", line) from None

    joints: list[BvhJoint] = []

    def joint_block(name: str, parent: int, end_site: bool, line: int) -> None:
        take("{")
        take("OFFSET")
        offset = (number(), number(), number())
        channels: tuple[str, ...] = ()
        index = len(joints)
        if not end_site:
            tok, ln = take("CHANNELS")
            count_tok, ln = take()
            if not count_tok.isdigit():
                raise fail(f"expected a channel count, found {count_tok!r}", ln)
            chans = []
            for _ in range(int(count_tok)):
                ctok, cln = take()
                canonical = _CHANNEL_NAMES.get(ctok.lower())
                if canonical is None:
                    raise fail(f"unknown channel {ctok!r} (valid: {', '.join(_CHANNEL_NAMES.values())})", cln)
                chans.append(canonical)
            if len(set(chans)) != len(chans):
                raise fail(f"joint {name!r} repeats a channel: {' '.join(chans)}", ln)
            channels = tuple(chans)
        joints.append(BvhJoint(name, parent, offset, channels, end_site))
        while True:
            tok, ln = take()
            up = tok.upper()
            if tok == "}":
                return
            if end_site:
                raise fail(f"End Site of {joints[parent].name!r} cannot have {tok!r}", ln)
            if up == "JOINT":
                child, cln = take()
                joint_block(child, index, False, cln)
            elif up == "END":
                take("Site")
                joint_block(f"{name}_end", index, True, ln)
            else:
                raise fail(f"expected JOINT, End Site or '}}', found {tok!r}", ln)

    take("HIERARCHY")
    tok, line = take("ROOT")
    root_name, line = take()
    joint_block(root_name, -1, False, line)
    if pos < len(tokens):
        tok, line = tokens[pos]
        raise fail(f"unexpected {tok!r} after the root joint (only one ROOT is supported)", line)
    names = [j.name for j in joints]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"{source}: duplicate joint names: {', '.join(dupes)}")

    # MOTION: "Frames: N", "Frame Time: t", then one line of channel values per frame.
    n_channels = sum(len(j.channels) for j in joints)
    i = motion_line + 1

    def header(label: str) -> tuple[str, int]:
        nonlocal i
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines):
            raise fail(f"missing {label!r} line", i)
        ln = lines[i].strip()
        key, sep, value = ln.partition(":")
        if not sep or " ".join(key.split()).lower() != label.lower():
            raise fail(f"expected '{label}: ...', found {ln!r}", i + 1)
        i += 1
        return value.strip(), i

    value, ln = header("Frames")
    try:
        n_frames = int(value)
    except ValueError:
        raise fail(f"bad frame count {value!r}", ln) from None
    value, ln = header("Frame Time")
    try:
        frame_time = float(value)
    except ValueError:
        raise fail(f"bad frame time {value!r}", ln) from None
    if not (frame_time > 0 and np.isfinite(frame_time)):
        raise fail(f"frame time must be positive, got {value!r}", ln)
    if n_frames < 1:
        raise fail(f"frame count must be at least 1, got {n_frames}", ln - 1)

    rows = []
    for k in range(i, len(lines)):
        ln = lines[k].strip()
        if not ln:
            continue
        parts = ln.split()
        if len(parts) != n_channels:
            raise fail(f"frame {len(rows) + 1} has {len(parts)} values, expected {n_channels}", k + 1)
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise fail(f"frame {len(rows) + 1} holds a value that is not a number", k + 1) from None
    if len(rows) != n_frames:
        raise ValueError(f"{source}: declares {n_frames} frames but holds {len(rows)} (truncated or padded file)")
    motion = np.asarray(rows, dtype=np.float64).reshape(n_frames, n_channels)
    if not np.isfinite(motion).all():
        raise ValueError(f"{source}: motion holds non-finite values")
    return Bvh(tuple(joints), frame_time, motion, source)


def read_bvh(path: str | Path) -> Bvh:
    """Read and parse a BVH file (see `parse_bvh`)."""
    path = Path(path)
    return parse_bvh(path.read_text(encoding="utf-8", errors="replace"), source=path.name)


# ---------------------------------------------------------------------------- kinematics


def _axis_rotations(axis: str, degrees: np.ndarray) -> np.ndarray:
    """(T, 3, 3) right-handed rotations about X, Y or Z by `degrees` (T,)."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    if axis == "X":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "Y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def bvh_local_transforms(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Joint-local rotations (T, J, 3, 3) and translations (T, J, 3, file units) of every frame."""
    t_count = bvh.frame_count
    n = len(bvh.joints)
    rot = np.broadcast_to(np.eye(3), (t_count, n, 3, 3)).copy()
    trans = np.broadcast_to(np.array([j.offset for j in bvh.joints]), (t_count, n, 3)).copy()
    for j, ((col, count), joint) in enumerate(zip(bvh.channel_columns(), bvh.joints)):
        for k, channel in enumerate(joint.channels):
            values = bvh.motion[:, col + k]
            axis = channel[0]
            if channel.endswith("position"):
                trans[:, j, "XYZ".index(axis)] = values
            else:
                rot[:, j] = rot[:, j] @ _axis_rotations(axis, values)
    return rot, trans


def bvh_forward_kinematics(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """World joint rotations (T, J, 3, 3) and positions (T, J, 3), file units, every frame."""
    local_r, local_t = bvh_local_transforms(bvh)
    world_r = np.empty_like(local_r)
    world_t = np.empty_like(local_t)
    for j, joint in enumerate(bvh.joints):  # parents precede children in file order
        p = joint.parent
        if p < 0:
            world_r[:, j] = local_r[:, j]
            world_t[:, j] = local_t[:, j]
        else:
            world_r[:, j] = world_r[:, p] @ local_r[:, j]
            world_t[:, j] = world_t[:, p] + np.einsum("tab,tb->ta", world_r[:, p], local_t[:, j])
    return world_r, world_t


def bvh_world_positions(bvh: Bvh) -> np.ndarray:
    """(T, J, 3) world joint positions, file units (End Sites included)."""
    return bvh_forward_kinematics(bvh)[1]


def bvh_rest_positions(bvh: Bvh) -> np.ndarray:
    """(J, 3) world joint positions of the rest pose (all channels zero, offsets only)."""
    pos = np.zeros((len(bvh.joints), 3))
    for j, joint in enumerate(bvh.joints):
        if joint.parent >= 0:
            pos[j] = pos[joint.parent] + np.asarray(joint.offset)
        else:
            pos[j] = np.asarray(joint.offset)
    return pos
