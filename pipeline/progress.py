"""Progress on stderr, frames as the unit, drawn only when stderr is a terminal.

Library code takes an optional `progress(done, total)` callback and never imports this; the
commands create a `FrameProgress` and pass its `update` method down.
"""

from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

ProgressFn = Callable[[int, int], None]


def no_progress(done: int, total: int) -> None:
    """A progress callback that does nothing."""


class FrameProgress:
    """A one-line bar: `render  120/240 frames  14.2 fps  eta 8 s`.

    Disabled (no output at all) when the stream is not a TTY or `enabled` is False, so logs and
    CI stay clean.
    """

    def __init__(self, label: str, stream: TextIO | None = None, enabled: bool | None = None):
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.start = time.monotonic()
        self._last_draw = 0.0
        self._drawn = False

    def update(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if done < total and now - self._last_draw < 0.1:
            return
        self._last_draw = now
        elapsed = max(now - self.start, 1e-9)
        rate = done / elapsed
        eta = (total - done) / rate if rate > 0 else float("inf")
        eta_text = f"eta {eta:.0f} s" if eta != float("inf") else ""
        self.stream.write(f"\r{self.label}  {done}/{total} frames  {rate:.1f} fps  {eta_text}\033[K")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()

    def __enter__(self) -> FrameProgress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
