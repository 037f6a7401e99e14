"""One self-contained HTML page: inline CSS, images and video as `data:` URIs, no scripts.

Nothing on the page refers to another file or the network (every `src=` is a `data:` URI, the
only `href`s are `#section` links), so `index.html` can be mailed, archived or opened from a
USB stick and shows the same thing. Every text that comes from a run (file names, warnings,
validator messages) is HTML-escaped.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

_CSS = """
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       margin: 0; color: #1d2025; background: #f4f5f7; }
header { background: #22303f; color: #fff; padding: 14px 28px; }
header h1 { margin: 0; font-size: 21px; font-weight: 600; }
header p { margin: 4px 0 0; color: #c6d0db; }
nav { padding: 8px 28px; background: #e6e9ee; font-size: 13px; }
nav a { color: #22303f; margin-right: 14px; text-decoration: none; white-space: nowrap; }
nav a.off { color: #8a929c; }
main { padding: 4px 28px 40px; max-width: 1240px; }
section { background: #fff; border-radius: 6px; padding: 12px 18px 16px; margin: 14px 0;
          box-shadow: 0 1px 2px rgba(0,0,0,.08); }
h2 { font-size: 17px; margin: 2px 0 10px; }
h3 { font-size: 14px; margin: 12px 0 6px; }
table { border-collapse: collapse; margin: 6px 0 10px; font-size: 13px; }
th, td { border-bottom: 1px solid #e2e5ea; padding: 3px 10px 3px 0; text-align: left; vertical-align: top; }
th { color: #4b5563; font-weight: 600; }
table.kv td:first-child { color: #4b5563; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
img, video { max-width: 100%; height: auto; display: block; margin: 6px 0; }
.unavailable { color: #8a5a00; background: #fff6e0; border-left: 4px solid #e0a800; padding: 6px 10px; }
.ok { color: #17703a; font-weight: 600; }
.bad { color: #b3261e; font-weight: 600; }
.warn { color: #8a5a00; }
.note { color: #5b6470; font-size: 13px; }
ul.findings { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: 12px; }
.bar { background: #5b8def; height: 10px; display: inline-block; vertical-align: middle; }
"""


def esc(text: object) -> str:
    """`text` as HTML-escaped text."""
    return html.escape(str(text), quote=True)


def data_uri(data: bytes, mime: str) -> str:
    """`data:<mime>;base64,…` for `data`."""
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def img(data: bytes, alt: str, mime: str = "image/png") -> str:
    """An <img> with the image inline."""
    return f'<img src="{data_uri(data, mime)}" alt="{esc(alt)}">'


def video(mp4: bytes, poster_jpeg: bytes | None, label: str) -> str:
    """A looping, muted <video> with the H.264 MP4 inline (and an inline poster frame, which a
    browser without H.264 still shows)."""
    poster = f' poster="{data_uri(poster_jpeg, "image/jpeg")}"' if poster_jpeg else ""
    return (f'<video controls loop muted playsinline preload="auto"{poster} aria-label="{esc(label)}">'
            f'<source src="{data_uri(mp4, "video/mp4")}" type="video/mp4">'
            "your browser cannot play H.264 video</video>")


def table(header: Sequence[str] | None, rows: Iterable[Sequence[object]], numeric: Sequence[bool] | None = None,
          css_class: str | None = None) -> str:
    """A <table> (no header row when `header` is None); cells are escaped unless they are `Raw`."""
    numeric = list(numeric or [])
    cls_attr = f' class="{esc(css_class)}"' if css_class else ""
    out = [f"<table{cls_attr}>" + ("<tr>" + "".join(f"<th>{esc(h)}</th>" for h in header) + "</tr>" if header else "")]
    for row in rows:
        cells = []
        for i, cell in enumerate(row):
            cls = ' class="num"' if i < len(numeric) and numeric[i] else ""
            text = cell.html if isinstance(cell, Raw) else esc(cell)
            cells.append(f"<td{cls}>{text}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "".join(out)


@dataclass(frozen=True)
class Raw:
    """HTML that `table` puts in a cell as it is (built from escaped parts by the caller)."""

    html: str


@dataclass(frozen=True)
class Section:
    """One section of the page.

    Attributes:
        key: its anchor id (and its key in report.json's `sections`).
        title: its heading.
        body: HTML of its content (shown only when available).
        reason: why it is unavailable, or None when it is available.
    """

    key: str
    title: str
    body: str = ""
    reason: str | None = None

    @property
    def available(self) -> bool:
        return self.reason is None


def unavailable(key: str, title: str, reason: str) -> Section:
    return Section(key, title, "", reason)


def page(title: str, subtitle: str, sections: Sequence[Section]) -> str:
    """The whole HTML document."""
    nav = "".join(f'<a href="#{esc(s.key)}"{"" if s.available else " class=off"}>{esc(s.title)}</a>'
                  for s in sections)
    parts = []
    for s in sections:
        body = s.body if s.available else f'<p class="unavailable">Unavailable: {esc(s.reason)}</p>'
        parts.append(f'<section id="{esc(s.key)}"><h2>{esc(s.title)}</h2>{body}</section>')
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>"
        f"<header><h1>{esc(title)}</h1><p>{esc(subtitle)}</p></header>"
        f"<nav>{nav}</nav><main>{''.join(parts)}</main></body></html>\n"
    )


__all__ = ["Raw", "Section", "data_uri", "esc", "img", "page", "table", "unavailable", "video"]
