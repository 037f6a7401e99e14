"""Pictures of a render-vs-video comparison: the metrics over frames and a contact sheet.

- `metrics_figure_png(result)`: PSNR (whole frame, background, walker box), SSIM (same
  regions), silhouette IoU and walker ΔE2000 over frames, one panel each, frames where the
  walker is not fully visible shaded grey. Matplotlib's object API with the Agg canvas (no
  pyplot state, no display).
- `contact_sheet(rows)`: for a few frames, one row each: input | render | amplified absolute
  difference (sRGB code values × `DIFF_GAIN`), labelled with the frame number; a uint8
  image, composed with numpy and labelled with OpenCV so the pixels are the frames' own
  (no resampling).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

DIFF_GAIN = 4
"""The difference column shows |input − render| in 8-bit sRGB code values times this."""

_GAP = 4
_LABEL_H = 18
_BG = 32


@dataclass(frozen=True)
class SheetRow:
    """One contact-sheet row: uint8 (H, W, 3) sRGB frames of frame number `frame`."""

    frame: int
    video: np.ndarray
    render: np.ndarray


def difference_image(video: np.ndarray, render: np.ndarray, gain: int = DIFF_GAIN) -> np.ndarray:
    """uint8 (H, W, 3): |video − render| of two uint8 sRGB frames, times `gain`, clipped."""
    d = np.abs(video.astype(np.int16) - render.astype(np.int16)) * int(gain)
    return np.clip(d, 0, 255).astype(np.uint8)


def _text(img: np.ndarray, text: str, x: int, y: int, scale: float) -> None:
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (235, 235, 235), 1, cv2.LINE_AA)


def contact_sheet(rows: list[SheetRow], gain: int = DIFF_GAIN) -> np.ndarray:
    """The contact sheet as a uint8 (H, W, 3) sRGB image (rows top to bottom in the given order)."""
    if not rows:
        raise ValueError("a contact sheet needs at least one row")
    h, w = rows[0].video.shape[:2]
    scale = 0.45
    width = 3 * w + 4 * _GAP
    height = _LABEL_H + len(rows) * (h + _LABEL_H + _GAP) + _GAP
    sheet = np.full((height, width, 3), _BG, np.uint8)
    titles = ("input", "render", f"|input - render| x{gain}")
    for c, title in enumerate(titles):
        _text(sheet, title, _GAP + c * (w + _GAP) + 2, _LABEL_H - 5, scale)
    y = _LABEL_H
    for row in rows:
        if row.video.shape != (h, w, 3) or row.render.shape != (h, w, 3):
            raise ValueError(f"every row must hold ({h}, {w}, 3) frames")
        _text(sheet, f"frame {row.frame}", _GAP + 2, y + _LABEL_H - 5, scale)
        y += _LABEL_H
        for c, img in enumerate((row.video, row.render, difference_image(row.video, row.render, gain))):
            x = _GAP + c * (w + _GAP)
            sheet[y:y + h, x:x + w] = img
        y += h + _GAP
    return sheet


def _nan(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def metrics_figure_png(result: dict, dpi: int = 100) -> bytes:
    """The metrics-over-frames plot of a compare result (the compare.json dict) as PNG bytes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    pf = result["per_frame"]
    k = np.asarray(pf["frame"], dtype=np.int64)
    visible = pf.get("fully_visible")
    fig = Figure(figsize=(10, 9), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 1, sharex=True)
    panels = [
        ("PSNR (dB, sRGB)", [("psnr", "whole frame"), ("psnr_background", "background"),
                             ("psnr_walker_box", "walker box")]),
        ("SSIM (luma)", [("ssim", "whole frame"), ("ssim_background", "background"),
                         ("ssim_walker_box", "walker box")]),
        ("silhouette IoU", [("iou", "rendered vs detected")]),
        ("walker ΔE2000", [("delta_e", "mean over walker pixels")]),
    ]
    for ax, (label, series) in zip(axes, panels):
        if visible is not None:
            hidden = ~np.asarray(visible, dtype=bool)
            for a, b in _runs(hidden):
                ax.axvspan(k[a] - 0.5, k[b - 1] + 0.5, color="0.88", lw=0)
        drawn = False
        for key, name in series:
            v = _nan(pf[key])
            if np.isfinite(v).any():
                ax.plot(k, v, lw=1.1, marker="." if len(k) < 60 else None, ms=3, label=name)
                drawn = True
        if not drawn:
            ax.text(0.5, 0.5, "not available", transform=ax.transAxes, ha="center", va="center", color="0.4")
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, lw=0.4, alpha=0.5)
        if drawn and len(series) > 1:
            ax.legend(loc="lower right", fontsize=7, framealpha=0.6)
    axes[2].set_ylim(0.0, 1.02)
    axes[-1].set_xlabel("frame" + ("  (grey: walker not fully visible)" if visible is not None else ""))
    s = result["summary"]["all"]

    def med(key: str, fmt: str) -> str:
        m = s[key]["median"]
        return "n/a" if m is None else format(m, fmt)

    def short(path: str) -> str:
        p = Path(path)
        return f"{p.parent.name}/{p.name}" if p.parent.name else p.name

    fig.suptitle(
        f"walkcap compare: {short(result['stage'])} vs {short(result['video'])}\n"
        f"medians: PSNR {med('psnr', '.2f')} dB, background {med('psnr_background', '.2f')} dB, "
        f"walker box {med('psnr_walker_box', '.2f')} dB, SSIM {med('ssim', '.3f')}, "
        f"IoU {med('iou', '.3f')}, ΔE {med('delta_e', '.2f')}",
        fontsize=9,
    )
    fig.subplots_adjust(left=0.08, right=0.98, top=0.92, bottom=0.06, hspace=0.12)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index runs where `flags` is True."""
    out, start = [], None
    for i, f in enumerate(flags):
        if f and start is None:
            start = i
        elif not f and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, len(flags)))
    return out


__all__ = ["DIFF_GAIN", "SheetRow", "contact_sheet", "difference_image", "metrics_figure_png"]
