"""Acclaim ASF skeletons, AMC motions and the CMU subject-35 channel matrix (cmu35WalkJog.mat).

ASF (skeleton) and AMC (motion) are the Acclaim formats of the CMU Graphics Lab Motion Capture
Database. The forward kinematics follows the Acclaim convention as implemented by CMU's own
viewer (J. Barbič's ``amc_viewer``) and GPmat's ``acclaim2xyz``:

- Each bone has a rest ``direction`` (unit vector in the global rest frame), a ``length`` and an
  ``axis`` (Euler angles, degrees, with an order such as ``XYZ``) that orients the bone's local
  frame C relative to the global frame.
- An Euler triple with order ``ABC`` means ``R = R_C · R_B · R_A`` (column vectors: A first), the
  same for C and for the motion rotation M built from the bone's dof values (missing dofs are 0).
- Global rotation of a bone: ``G = G_parent · C · M · C⁻¹``; its distal end sits at
  ``parent end + length · G · direction``. The root's C comes from ``:root orientation`` and its
  translation from the TX TY TZ channels plus ``:root position``.

Lengths are in the file's units. CMU files declare ``:units length 0.45``, which by the CMU
convention means one unit is 1/0.45 inch (`AsfSkeleton.metres_per_unit`).

The channel matrix layout (`AsfSkeleton.channel_names`) is the root's channels in their
``:root order`` followed by every bone that has dofs, in ASF bonedata order, each with its dofs
in declared order. That is the column layout of GPmat's ``acclaimLoadChannels`` and therefore of
``cmu35WalkJog.mat``, whose ``Y`` / ``Ytest`` rows hold every 4th AMC frame (120 → 30 Hz) of the
trials listed in `CMU35_MAT_TRIALS` (the order of GPmat's ``lvmLoadData('cmu35WalkJog')``;
``lbls`` / ``lblstest`` one-hot-encode the trial of each row).

Parse errors raise ValueError naming the source and the 1-based line number.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

CMU35_MAT_TRIALS: dict[str, tuple[str, ...]] = {
    "Y": ("01", "02", "03", "04", "05", "06", "07", "08", "09", "10", "11", "12", "13", "14",
          "15", "16", "17", "19", "20", "21", "22", "23", "24", "25", "26", "28", "30", "31",
          "32", "33", "34"),
    "Ytest": ("18", "29"),
}
"""Trial number of each one-hot label column of cmu35WalkJog.mat (GPmat ``lvmLoadData.m``,
case ``'cmu35WalkJog'``: ``examples`` and ``testExamples``)."""

CMU35_MAT_FPS = 30.0
"""cmu35WalkJog.mat keeps every 4th frame of the 120 Hz AMC recordings."""

_INCH_M = 0.0254


@dataclass(frozen=True)
class AsfBone:
    """One bone of an ASF skeleton.

    Attributes:
        name: bone name (e.g. ``lfemur``).
        parent: parent bone name, ``"root"`` for bones attached to the root.
        direction: (3,) unit vector of the bone in the global rest frame.
        length: bone length, file units.
        axis_deg: (3,) Euler angles of the bone's local frame C, degrees.
        axis_order: Euler order of `axis_deg` and of the dof rotations, e.g. ``"XYZ"``.
        dofs: degrees of freedom in AMC value order, e.g. ``("rx", "ry", "rz")``.
    """

    name: str
    parent: str
    direction: tuple[float, float, float]
    length: float
    axis_deg: tuple[float, float, float]
    axis_order: str
    dofs: tuple[str, ...]


@dataclass(frozen=True)
class AsfSkeleton:
    """A parsed ASF skeleton.

    Attributes:
        name: the ``:name`` field.
        length_unit: the ``:units length`` value (CMU: 0.45).
        angles_in_degrees: ``:units angle`` is ``deg`` (True) or ``rad``.
        root_order: root channel order, e.g. ``("TX", "TY", "TZ", "RX", "RY", "RZ")``.
        root_axis_order: Euler order of the root rotation channels, e.g. ``"XYZ"``.
        root_position: (3,) root offset, file units.
        root_orientation_deg: (3,) root C frame, Euler angles in ``root_axis_order``.
        bones: bones in ASF bonedata order.
        source: file name, for messages.
    """

    name: str
    length_unit: float
    angles_in_degrees: bool
    root_order: tuple[str, ...]
    root_axis_order: str
    root_position: tuple[float, float, float]
    root_orientation_deg: tuple[float, float, float]
    bones: tuple[AsfBone, ...]
    source: str = "<string>"

    @property
    def metres_per_unit(self) -> float:
        """CMU convention: a file unit is 1 / `length_unit` inches."""
        return _INCH_M / self.length_unit

    @property
    def bone_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bones)

    def bone(self, name: str) -> AsfBone:
        for b in self.bones:
            if b.name == name:
                return b
        raise KeyError(f"{self.source}: no bone named {name!r}")

    @property
    def channel_names(self) -> tuple[str, ...]:
        """``"root.TX"``, …, ``"lfemur.rx"``, …: the AMC channel matrix columns."""
        out = [f"root.{c}" for c in self.root_order]
        for b in self.bones:
            out.extend(f"{b.name}.{d}" for d in b.dofs)
        return tuple(out)

    def topological_order(self) -> tuple[int, ...]:
        """Bone indices with every parent before its children (breadth-first from the root)."""
        children: dict[str, list[int]] = {}
        for i, b in enumerate(self.bones):
            children.setdefault(b.parent, []).append(i)
        order: list[int] = []
        queue = ["root"]
        while queue:
            name = queue.pop(0)
            for i in children.get(name, []):
                order.append(i)
                queue.append(self.bones[i].name)
        return tuple(order)


@dataclass(frozen=True)
class AmcMotion:
    """An AMC motion as a channel matrix.

    Attributes:
        channels: (T, C) float64, columns in `AsfSkeleton.channel_names` order (angles in the
            file's unit, translations in file units).
        frame_numbers: (T,) int64, the AMC frame numbers.
        fps: frame rate (AMC files do not store it; CMU records at 120 Hz).
        source: file name, for messages.
    """

    channels: np.ndarray
    frame_numbers: np.ndarray
    fps: float
    source: str = "<string>"

    @property
    def frame_count(self) -> int:
        return int(self.channels.shape[0])


@dataclass(frozen=True)
class MatTrial:
    """One trial of cmu35WalkJog.mat.

    Attributes:
        trial: CMU trial id, e.g. ``"35_01"``.
        channels: (T, 62) float64 raw AMC channels (`AsfSkeleton.channel_names` of 35.asf).
        fps: 30.0 (every 4th frame of 120 Hz).
        split: ``"Y"`` or ``"Ytest"``, the matrix the rows came from.
    """

    trial: str
    channels: np.ndarray
    fps: float
    split: str


# ---------------------------------------------------------------------------- ASF parsing


def _floats(parts: list[str], count: int, source: str, line: int, what: str) -> tuple[float, ...]:
    if len(parts) < count:
        raise ValueError(f"{source}:{line}: {what} needs {count} numbers, found {len(parts)}")
    try:
        return tuple(float(p) for p in parts[:count])
    except ValueError:
        raise ValueError(f"{source}:{line}: {what} holds a value that is not a number: {' '.join(parts)}") from None


def parse_asf(text: str, source: str = "<string>") -> AsfSkeleton:
    """Parse ASF text; raises ValueError with `source` and line number on malformed input."""
    lines = text.splitlines()
    name = ""
    length_unit = 1.0
    degrees = True
    root_order: tuple[str, ...] = ("TX", "TY", "TZ", "RX", "RY", "RZ")
    root_axis = "XYZ"
    root_position = (0.0, 0.0, 0.0)
    root_orientation = (0.0, 0.0, 0.0)
    raw_bones: list[dict] = []
    parents: dict[str, str] = {}
    section = ""
    bone: dict | None = None
    seen_hierarchy = False
    for number, raw in enumerate(lines, start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        key = parts[0].lower()
        if key.startswith(":"):
            if bone is not None:
                raise ValueError(f"{source}:{bone['line']}: bone block not closed with 'end'")
            section = key
            if key == ":name" and len(parts) > 1:
                name = parts[1]
            elif key == ":hierarchy":
                seen_hierarchy = True
            continue
        if section == ":units":
            if key == "length":
                length_unit = _floats(parts[1:], 1, source, number, "units length")[0]
                if not length_unit > 0:
                    raise ValueError(f"{source}:{number}: units length must be positive")
            elif key == "angle":
                if len(parts) < 2 or parts[1].lower() not in ("deg", "rad"):
                    raise ValueError(f"{source}:{number}: units angle must be deg or rad")
                degrees = parts[1].lower() == "deg"
        elif section == ":root":
            if key == "order":
                root_order = tuple(p.upper() for p in parts[1:])
                if sorted(root_order) != sorted(set(root_order)) or not set(root_order) <= {
                    "TX", "TY", "TZ", "RX", "RY", "RZ"
                }:
                    raise ValueError(f"{source}:{number}: bad root order {' '.join(parts[1:])!r}")
            elif key == "axis":
                root_axis = _axis_order(parts[1] if len(parts) > 1 else "", source, number)
            elif key == "position":
                root_position = _floats(parts[1:], 3, source, number, "root position")
            elif key == "orientation":
                root_orientation = _floats(parts[1:], 3, source, number, "root orientation")
        elif section == ":bonedata":
            if key == "begin":
                bone = {"line": number, "dofs": (), "axis": (0.0, 0.0, 0.0), "order": "XYZ"}
            elif key == "end":
                if bone is None:
                    raise ValueError(f"{source}:{number}: 'end' without 'begin'")
                for required in ("name", "direction", "length"):
                    if required not in bone:
                        raise ValueError(f"{source}:{bone['line']}: bone block lacks {required!r}")
                raw_bones.append(bone)
                bone = None
            elif bone is None:
                raise ValueError(f"{source}:{number}: {parts[0]!r} outside a begin/end bone block")
            elif key == "name":
                if len(parts) != 2:
                    raise ValueError(f"{source}:{number}: 'name' needs exactly one bone name")
                bone["name"] = parts[1]
            elif key == "direction":
                d = np.asarray(_floats(parts[1:], 3, source, number, "direction"))
                norm = np.linalg.norm(d)
                if not norm > 0:
                    raise ValueError(f"{source}:{number}: zero bone direction")
                bone["direction"] = tuple(float(v) for v in d / norm)
            elif key == "length":
                bone["length"] = _floats(parts[1:], 1, source, number, "length")[0]
            elif key == "axis":
                bone["axis"] = _floats(parts[1:], 3, source, number, "axis")
                bone["order"] = _axis_order(parts[4] if len(parts) > 4 else "XYZ", source, number)
            elif key == "dof":
                dofs = tuple(p.lower() for p in parts[1:])
                if not set(dofs) <= {"rx", "ry", "rz", "tx", "ty", "tz", "l"} or len(set(dofs)) != len(dofs):
                    raise ValueError(f"{source}:{number}: bad dof list {' '.join(parts[1:])!r}")
                bone["dofs"] = dofs
            elif key in ("id", "limits", "bodymass", "cofmass") or key.startswith("("):
                pass  # limits run over several "(lo hi)" lines; none of these matter for FK
            else:
                raise ValueError(f"{source}:{number}: unknown bone field {parts[0]!r}")
        elif section == ":hierarchy":
            if key in ("begin", "end"):
                continue
            parent = parts[0]
            for child in parts[1:]:
                if child in parents:
                    raise ValueError(f"{source}:{number}: bone {child!r} has two parents")
                parents[child] = parent
    if bone is not None:
        raise ValueError(f"{source}:{bone['line']}: bone block not closed with 'end'")
    if not raw_bones:
        raise ValueError(f"{source}: no :bonedata bones")
    if not seen_hierarchy:
        raise ValueError(f"{source}: no :hierarchy section")
    names = [b["name"] for b in raw_bones]
    if len(set(names)) != len(names):
        raise ValueError(f"{source}: duplicate bone names")
    known = set(names) | {"root"}
    missing = [n for n in names if n not in parents]
    if missing:
        raise ValueError(f"{source}: bones missing from :hierarchy: {', '.join(missing)}")
    strays = sorted({p for p in parents.values() if p not in known} | {c for c in parents if c not in known})
    if strays:
        raise ValueError(f"{source}: :hierarchy names unknown bones: {', '.join(strays)}")
    bones = tuple(
        AsfBone(b["name"], parents[b["name"]], b["direction"], float(b["length"]), tuple(b["axis"]), b["order"],
                tuple(b["dofs"]))
        for b in raw_bones
    )
    skel = AsfSkeleton(name, length_unit, degrees, root_order, root_axis, tuple(root_position),
                       tuple(root_orientation), bones, source)
    if len(skel.topological_order()) != len(bones):
        raise ValueError(f"{source}: :hierarchy is not a tree rooted at 'root' (cycle or detached bones)")
    return skel


def _axis_order(token: str, source: str, line: int) -> str:
    order = token.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"{source}:{line}: bad Euler order {token!r} (expected a permutation of XYZ)")
    return order


def read_asf(path: str | Path) -> AsfSkeleton:
    """Read and parse an ASF file (see `parse_asf`)."""
    path = Path(path)
    return parse_asf(path.read_text(encoding="utf-8", errors="replace"), source=path.name)


# ---------------------------------------------------------------------------- AMC parsing


def parse_amc(text: str, skeleton: AsfSkeleton, fps: float = 120.0, source: str = "<string>") -> AmcMotion:
    """Parse AMC text against `skeleton` into a channel matrix (see `AmcMotion`).

    Every frame must give every bone that has dofs, with exactly its dof count; frame numbers
    must increase by one.
    """
    layout: dict[str, tuple[int, int]] = {"root": (0, len(skeleton.root_order))}
    col = len(skeleton.root_order)
    for b in skeleton.bones:
        if b.dofs:
            layout[b.name] = (col, len(b.dofs))
            col += len(b.dofs)
    n_channels = col
    frames: list[np.ndarray] = []
    numbers: list[int] = []
    filled: set[str] = set()
    current: np.ndarray | None = None
    frame_line = 0

    def close() -> None:
        if current is None:
            return
        missing = [n for n in layout if n not in filled]
        if missing:
            raise ValueError(f"{source}:{frame_line}: frame {numbers[-1]} lacks {', '.join(missing)}")
        frames.append(current)

    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith(":"):
            if current is not None:
                raise ValueError(f"{source}:{number}: header line {line!r} after motion data")
            if line.upper() == ":RADIANS" and skeleton.angles_in_degrees:
                raise ValueError(f"{source}:{number}: AMC in radians but the ASF uses degrees")
            continue
        parts = line.split()
        if len(parts) == 1 and parts[0].isdigit():
            close()
            frame = int(parts[0])
            if numbers and frame != numbers[-1] + 1:
                raise ValueError(f"{source}:{number}: frame {frame} follows frame {numbers[-1]}")
            numbers.append(frame)
            current = np.zeros(n_channels)
            filled = set()
            frame_line = number
            continue
        if current is None:
            raise ValueError(f"{source}:{number}: bone values before the first frame number")
        bone_name = parts[0]
        if bone_name not in layout:
            raise ValueError(f"{source}:{number}: unknown or dof-less bone {bone_name!r}")
        start, count = layout[bone_name]
        if len(parts) - 1 != count:
            raise ValueError(f"{source}:{number}: {bone_name} has {len(parts) - 1} values, expected {count}")
        try:
            current[start:start + count] = [float(p) for p in parts[1:]]
        except ValueError:
            raise ValueError(f"{source}:{number}: {bone_name} holds a value that is not a number") from None
        filled.add(bone_name)
    close()
    if not frames:
        raise ValueError(f"{source}: no frames")
    channels = np.stack(frames)
    if not np.isfinite(channels).all():
        raise ValueError(f"{source}: non-finite channel values")
    return AmcMotion(channels, np.asarray(numbers, dtype=np.int64), float(fps), source)


def read_amc(path: str | Path, skeleton: AsfSkeleton, fps: float = 120.0) -> AmcMotion:
    """Read and parse an AMC file against `skeleton` (see `parse_amc`)."""
    path = Path(path)
    return parse_amc(path.read_text(encoding="utf-8", errors="replace"), skeleton, fps, source=path.name)


def read_cmu35_walkjog_mat(path: str | Path, skeleton: AsfSkeleton) -> tuple[MatTrial, ...]:
    """The trials of cmu35WalkJog.mat (GPmat), split by their one-hot labels.

    Args:
        path: the .mat file (MATLAB v5; variables Y, lbls, Ytest, lblstest).
        skeleton: the subject's ASF (35.asf); its channel layout must match the columns.

    Returns:
        One `MatTrial` per label column, ``Y`` trials first, in `CMU35_MAT_TRIALS` order.
    """
    from scipy.io import loadmat  # scipy is a dependency; imported here to keep import light

    path = Path(path)
    try:
        data = loadmat(str(path))
    except Exception as exc:  # scipy raises several types for corrupt files
        raise ValueError(f"{path.name}: cannot read as a MATLAB file ({exc})") from None
    n_channels = len(skeleton.channel_names)
    out = []
    for split, label_key in (("Y", "lbls"), ("Ytest", "lblstest")):
        if split not in data or label_key not in data:
            raise ValueError(f"{path.name}: lacks {split!r} or {label_key!r}")
        y = np.asarray(data[split], dtype=np.float64)
        labels = np.asarray(data[label_key])
        trials = CMU35_MAT_TRIALS[split]
        if y.ndim != 2 or y.shape[1] != n_channels:
            raise ValueError(f"{path.name}: {split} is {y.shape}, expected (T, {n_channels}) for {skeleton.source}")
        if labels.shape != (y.shape[0], len(trials)) or not np.all(labels.sum(axis=1) == 1):
            raise ValueError(f"{path.name}: {label_key} is not a one-hot ({y.shape[0]}, {len(trials)}) matrix")
        which = np.argmax(labels, axis=1)
        for k, trial in enumerate(trials):
            rows = np.flatnonzero(which == k)
            if len(rows) == 0 or np.any(np.diff(rows) != 1):
                raise ValueError(f"{path.name}: rows of trial {trial} are empty or not contiguous")
            out.append(MatTrial(f"35_{trial}", y[rows].copy(), CMU35_MAT_FPS, split))
    return tuple(out)


# ---------------------------------------------------------------------------- kinematics


def _euler(angles: np.ndarray, order: str) -> np.ndarray:
    """(..., 3, 3) rotation R = R_{order[2]} · R_{order[1]} · R_{order[0]}; angles (..., 3) radians
    given for X, Y, Z (not in `order`)."""
    angles = np.asarray(angles, dtype=np.float64)
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for axis in order:
        a = angles[..., "XYZ".index(axis)]
        c, s = np.cos(a), np.sin(a)
        r = np.broadcast_to(np.eye(3), a.shape + (3, 3)).copy()
        i, j = [(1, 2), (2, 0), (0, 1)]["XYZ".index(axis)]
        r[..., i, i] = c
        r[..., j, j] = c
        r[..., i, j] = -s
        r[..., j, i] = s
        out = r @ out
    return out


def asf_joint_positions(skeleton: AsfSkeleton, channels: np.ndarray) -> tuple[tuple[str, ...], np.ndarray]:
    """World positions of the root and of every bone's distal end, per frame.

    Args:
        skeleton: the ASF skeleton.
        channels: (T, C) channel matrix in `skeleton.channel_names` order (AMC or .mat rows).

    Returns:
        (names, positions): ``names[0] == "root"`` then bone names in topological order;
        positions (T, N, 3) in file units (× `metres_per_unit` for metres). A bone's proximal
        end is its parent's entry (e.g. the knee is ``lfemur``, the hip centre ``lhipjoint``).
    """
    channels = np.asarray(channels, dtype=np.float64)
    names_in = skeleton.channel_names
    if channels.ndim != 2 or channels.shape[1] != len(names_in):
        raise ValueError(f"channels must be (T, {len(names_in)}) for {skeleton.source}, got {channels.shape}")
    to_rad = np.pi / 180.0 if skeleton.angles_in_degrees else 1.0
    t_count = channels.shape[0]
    col = {n: i for i, n in enumerate(names_in)}

    root_trans = np.broadcast_to(np.asarray(skeleton.root_position), (t_count, 3)).copy()
    root_angles = np.zeros((t_count, 3))
    for c in skeleton.root_order:
        axis = "XYZ".index(c[1])
        if c[0] == "T":
            root_trans[:, axis] += channels[:, col[f"root.{c}"]]
        else:
            root_angles[:, axis] = channels[:, col[f"root.{c}"]] * to_rad
    c_root = _euler(np.asarray(skeleton.root_orientation_deg) * to_rad, skeleton.root_axis_order)
    m_root = _euler(root_angles, skeleton.root_axis_order)
    global_rot = {"root": c_root @ m_root @ c_root.T}
    position = {"root": root_trans}

    names = ["root"]
    for i in skeleton.topological_order():
        b = skeleton.bones[i]
        angles = np.zeros((t_count, 3))
        length = np.full(t_count, b.length)
        for d in b.dofs:
            v = channels[:, col[f"{b.name}.{d}"]]
            if d == "l":
                length = length + v
            elif d[0] == "r":
                angles[:, "xyz".index(d[1])] = v * to_rad
            # translation dofs (tx, ty, tz) do not occur in CMU skeletons; ignored deliberately
        c = _euler(np.asarray(b.axis_deg) * to_rad, b.axis_order)
        g = global_rot[b.parent] @ c @ _euler(angles, b.axis_order) @ c.T
        global_rot[b.name] = g
        position[b.name] = position[b.parent] + length[:, None] * (g @ np.asarray(b.direction))
        names.append(b.name)
    return tuple(names), np.stack([position[n] for n in names], axis=1)
