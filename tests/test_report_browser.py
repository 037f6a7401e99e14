"""The report opens in a browser: headless Chromium renders `index.html` to a screenshot.

Needs `chromium` on PATH (Debian: `apt-get install --no-install-recommends chromium`); the test
is skipped, visibly and with that reason, where it is absent. It checks that the page drew (the
header band), that its inline PNG plots decoded (the joint-angle plot's orange and blue
curves are on screen) and that nothing was fetched from outside (Chromium is run offline).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from tests.test_report import build_run

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = [
    pytest.mark.slow,  # a capture-free run directory, a render and a browser start: ~10-25 s
    pytest.mark.skipif(CHROMIUM is None, reason="browser check: `chromium` is not on PATH "
                       "(apt-get install --no-install-recommends chromium)"),
]


def _near(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 12) -> int:
    return int(np.count_nonzero(np.all(np.abs(img.astype(np.int16) - np.array(rgb)) <= tol, axis=2)))


def test_report_renders_in_headless_chromium(tmp_path):
    from pipeline.images import read_rgb8

    run = build_run(tmp_path)
    assert main(["report", str(run), "--no-compare"]) == 0
    shot = tmp_path / "report.png"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>",  # offline: any fetch would fail
           f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}", "--window-size=1280,4000",
           (run / "report" / "index.html").resolve().as_uri()]
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    img = read_rgb8(Path(shot))
    assert img.shape == (4000, 1280, 3)
    header = img[5:60, 5:1275]
    assert _near(header, (0x22, 0x30, 0x3F), 4) > 0.8 * header.shape[0] * header.shape[1]
    # The joint-angle plot (an inline PNG): matplotlib's tab:orange and tab:blue curves.
    assert _near(img, (255, 127, 14)) > 500
    assert _near(img, (31, 119, 180)) > 500
    # Many colours: images drew, not just text on a flat background.
    assert len(np.unique(img.reshape(-1, 3)[::7], axis=0)) > 2000
