"""The report's plots as PNG bytes: joint angles over frames, and the camera over frames.

Matplotlib's object API with the Agg canvas (no pyplot state, no display), as in
`stages/recognize/plot.py`. Inputs are plain arrays (`pipeline.report_skeleton` computes them).
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence

import numpy as np

_LEFT = "tab:orange"
_RIGHT = "tab:blue"


def _figure(width_in: float, height_in: float, dpi: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index runs where `flags` is True."""
    f = np.asarray(flags, dtype=bool)
    edges = np.flatnonzero(np.diff(np.r_[0, f.astype(np.int8), 0]))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _mark_frames(ax, frames: np.ndarray, hidden: np.ndarray | None, cycle_starts: Sequence[int],
                 anchors: Sequence[int], complements: Sequence[int], legend: bool) -> None:
    if hidden is not None:
        for i, (a, b) in enumerate(_runs(hidden)):
            ax.axvspan(frames[a] - 0.5, frames[b - 1] + 0.5, color="0.88", lw=0, zorder=0,
                       label="walker not fully visible" if legend and i == 0 else None)
    # Cycle starts as wide pale bars behind everything: an anchor (p ≈ 0) usually falls on
    # one, and both must stay visible.
    for i, k in enumerate(cycle_starts):
        ax.axvline(k, color="#9ec5ff", lw=4.0, ls="-", zorder=0.5, label="gait cycle start (p wraps to 0)"
                   if legend and i == 0 else None)
    for i, k in enumerate(anchors):
        ax.axvline(k, color="tab:green", lw=1.2, ls="--", zorder=1, label="anchor (p ≈ 0)" if legend and i == 0 else None)
    for i, k in enumerate(complements):
        ax.axvline(k, color="tab:purple", lw=1.2, ls=":", zorder=1,
                   label="complement anchor (p ≈ ½)" if legend and i == 0 else None)


def joint_angles_png(
    frames: Sequence[int],
    angles: Mapping[str, np.ndarray],
    fps: float,
    cycle_starts: Sequence[int] = (),
    anchors: Sequence[int] = (),
    complement_anchors: Sequence[int] = (),
    hidden: np.ndarray | None = None,
    dpi: int = 100,
) -> bytes:
    """Hip, knee, shoulder and elbow angles (degrees) of both sides over frames, as PNG bytes.

    Args:
        frames: (T,) frame numbers (stage time codes).
        angles: `pipeline.report_skeleton.joint_angles_image` output: "l_hip", "r_hip",
            "l_knee", … → (T,) degrees (NaN allowed).
        fps: frames per second (for the title).
        cycle_starts, anchors, complement_anchors: frames to mark.
        hidden: (T,) bool, frames where the walker is not fully visible (shaded), or None.
    """
    k = np.asarray(frames, dtype=np.float64)
    joints = ("hip", "knee", "shoulder", "elbow")
    fig = _figure(11.0, 9.0, dpi)
    axes = fig.subplots(len(joints), 1, sharex=True)
    for row, (ax, joint) in enumerate(zip(axes, joints)):
        _mark_frames(ax, k, hidden, cycle_starts, anchors, complement_anchors, legend=row == 0)
        ax.plot(k, angles[f"l_{joint}"], color=_LEFT, lw=1.4, label="left")
        ax.plot(k, angles[f"r_{joint}"], color=_RIGHT, lw=1.4, label="right")
        ax.set_ylabel(f"{joint} (°)")
        ax.grid(True, axis="y", color="0.9", lw=0.6)
        if len(k):
            ax.set_xlim(k[0] - 0.5, k[-1] + 0.5)
    for j, k0 in enumerate(cycle_starts):
        axes[0].annotate(f"cycle {j + 1}", (k0, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -10),
                         textcoords="offset points", fontsize=7, color="#2a5db0")
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, framealpha=0.9)
    axes[-1].set_xlabel(f"frame (time code; {fps:g} fps)")
    axes[0].set_title("in-image joint angles of the projected skeleton (flexion positive)", fontsize=10)
    return _png(fig)


def camera_png(
    frames: Sequence[int],
    pan_deg: np.ndarray,
    tilt_deg: np.ndarray,
    roll_deg: np.ndarray,
    focal_px: np.ndarray,
    focal_mm: np.ndarray,
    width: int,
    dpi: int = 100,
) -> bytes:
    """Pan, tilt, roll (degrees) and focal length (pixels at `width`, and mm on a 36 mm wide
    filmback) of the shot camera over frames, as PNG bytes."""
    k = np.asarray(frames, dtype=np.float64)
    fig = _figure(11.0, 6.5, dpi)
    a_angle, a_roll, a_focal = fig.subplots(3, 1, sharex=True)
    pan = np.asarray(pan_deg)
    tilt = np.asarray(tilt_deg)
    # Angles relative to frame 0 on a shared axis: absolute pan depends on the world's
    # arbitrary orientation; what the report shows is how the camera moved.
    a_angle.plot(k, pan - pan[0], color="tab:blue", lw=1.4, label=f"pan − {pan[0]:.2f}°")
    a_angle.plot(k, tilt - tilt[0], color="tab:red", lw=1.4, label=f"tilt − {tilt[0]:.2f}°")
    a_angle.set_ylabel("pan, tilt (°)")
    a_angle.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    a_roll.plot(k, roll_deg, color="tab:gray", lw=1.4)
    a_roll.set_ylabel("roll (°)")
    a_focal.plot(k, focal_px, color="tab:green", lw=1.4)
    a_focal.set_ylabel(f"focal (px at {width} wide)")
    mm = a_focal.secondary_yaxis("right", functions=(lambda f: f / width * 36.0, lambda m: m / 36.0 * width))
    mm.set_ylabel("mm (36 mm filmback)")
    for ax in (a_angle, a_roll, a_focal):
        ax.grid(True, color="0.9", lw=0.6)
        # A static camera gives flat lines; keep the axis readable instead of autoscaling noise.
        lo, hi = ax.get_ylim()
        if hi - lo < 1e-3:
            mid = 0.5 * (lo + hi)
            ax.set_ylim(mid - 0.5, mid + 0.5)
    if len(k):
        a_focal.set_xlim(k[0] - 0.5, k[-1] + 0.5)
    a_focal.set_xlabel("frame (time code)")
    a_angle.set_title(f"camera /Shot/Camera: pan {np.ptp(pan):.2f}°, tilt {np.ptp(tilt):.2f}° range; "
                      f"focal {float(np.min(focal_mm)):.1f}–{float(np.max(focal_mm)):.1f} mm", fontsize=10)
    return _png(fig)


__all__ = ["camera_png", "joint_angles_png"]
