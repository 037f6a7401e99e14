"""Diagnostic plot of the recognize stage for `walkcap report`: similarity over pose, per frame.

One PNG: on top, the whole similarity matrix s(k, p) (frames × poses, eq. 8) with each frame's
p_sim (dots; hollow where the frame did not count in the fit) and the fitted gait line p_fit
(eq. 9) drawn over it, with its mirror p_fit + ½ dashed (the left/right alternative that was
rejected); below, s over p for a few evenly spaced frames, with p_sim and p_fit marked. A good
recognition shows one bright diagonal band with the line on it and single peaks under the
solid marks.

Matplotlib's object API with the Agg canvas (no pyplot state, no display); written atomically.
"""

from __future__ import annotations

import io
import os

import numpy as np

from pipeline.atomic import write_bytes
from stages.recognize.core import RecognizeResult


def _wrapped_line(p: np.ndarray) -> np.ndarray:
    """Break a wrapped pose track where it jumps from ~1 to ~0 (NaN between) for plotting."""
    p = np.asarray(p, dtype=np.float64)
    out = p.copy()
    jumps = np.abs(np.diff(p)) > 0.5
    out[1:][jumps] = np.nan
    return out


def similarity_figure_png(result: RecognizeResult, frames: list[int] | None = None, panels: int = 8,
                          dpi: int = 110) -> bytes:
    """The recognize diagnostic plot as PNG bytes.

    Args:
        result: what `recognize` returned.
        frames: frames for the per-frame panels (default: `panels` evenly spaced fitted frames).
        panels: number of per-frame panels when `frames` is None.
        dpi: resolution.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    s = np.asarray(result.similarity, dtype=np.float64)
    n = s.shape[0]
    poses = np.asarray(result.poses)
    fit = result.fit
    used = fit.weight > 0
    if frames is None:
        candidates = np.flatnonzero(used) if used.any() else np.arange(n)
        frames = [int(candidates[i]) for i in np.linspace(0, len(candidates) - 1, min(panels, len(candidates))).round().astype(int)]
    cols = 4
    rows = int(np.ceil(len(frames) / cols))
    fig = Figure(figsize=(11, 4.2 + 2.0 * rows), dpi=dpi)
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(1 + rows, cols, height_ratios=[2.4] + [1.0] * rows, hspace=0.55, wspace=0.25)
    ax = fig.add_subplot(grid[0, :])
    k = np.arange(n)
    ax.imshow(s.T, origin="lower", aspect="auto", extent=(-0.5, n - 0.5, 0.0, 1.0), cmap="magma")
    ax.plot(k, _wrapped_line(fit.p_fit), color="cyan", lw=1.4, label=f"p_fit (T = {fit.period_frames:.2f} frames)")
    ax.plot(k, _wrapped_line(np.mod(fit.p_fit + 0.5, 1.0)), color="cyan", lw=0.9, ls="--", label="p_fit + ½ (mirror)")
    ax.scatter(k[used], result.p_sim[used], s=9, color="lime", label="p_sim (fitted)", zorder=3)
    ax.scatter(k[~used], result.p_sim[~used], s=9, facecolors="none", edgecolors="lime", lw=0.6,
               label="p_sim (not used)", zorder=3)
    ax.set_xlim(-0.5, n - 0.5)
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("frame k")
    ax.set_ylabel("pose p")
    # Titles at a fixed height (y=1): nothing is drawn above the axes, and matplotlib's automatic
    # placement measures every tick label of every panel to find that out (a third of the draw).
    ax.set_title(f"recognize: s(k, p) (eq. 8); phase {fit.phase:.3f}, residual {fit.residual_rms:.3f} cycles, "
                 f"inliers {fit.inlier_fraction:.0%}, L/R confidence {fit.lr_confidence:.2f}", fontsize=9, y=1.0)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.6)
    for i, f in enumerate(frames):
        a = fig.add_subplot(grid[1 + i // cols, i % cols])
        a.plot(np.r_[poses, 1.0], np.r_[s[f], s[f, 0]], color="k", lw=1.0)
        a.axvline(result.p_sim[f], color="green", ls="--", lw=1.0)
        a.axvline(fit.p_fit[f], color="tab:blue", lw=1.2)
        a.axvline(np.mod(fit.p_fit[f] + 0.5, 1.0), color="tab:blue", lw=0.7, ls=":")
        a.set_xlim(0.0, 1.0)
        a.set_xticks([0.0, 0.5, 1.0])
        a.yaxis.set_major_locator(MaxNLocator(3))
        a.set_title(f"frame {f}" + ("" if used[f] else " (not used)"), fontsize=8, y=1.0)
        a.tick_params(labelsize=7)
        if i % cols == 0:
            a.set_ylabel("s", fontsize=8)
        if i // cols == rows - 1:
            a.set_xlabel("p  (green: p_sim, blue: p_fit)", fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def write_similarity_plot(path: str | os.PathLike, result: RecognizeResult, frames: list[int] | None = None) -> None:
    """Write the diagnostic plot to `path` (PNG), atomically."""
    write_bytes(path, similarity_figure_png(result, frames))


__all__ = ["similarity_figure_png", "write_similarity_plot"]
