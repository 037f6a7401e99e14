"""The interpreter exits without nanobind's leak report when colour-science and torch are both loaded.

`walkcap capture` loads both (preprocess: pipeline.colourspace → colour, which imports OpenImageIO;
recognize: torch). torch's module globals outlive shutdown and, through a copy of typing's
namespace, hold colour's @overload stubs and with them OpenImageIO.ImageSpec, so nanobind printed
"nanobind: leaked 2 instances! ... TypeDesc" at every exit. pipeline/colourspace.py empties the
overload registry at exit; this runs the same imports (and an OpenImageIO write) in a fresh
interpreter, which is where the report appears.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CODE = """
import sys
import numpy as np
import pipeline.colourspace
import stages.recognize.core  # torch, cv2
from pipeline.images import write_rgb8
write_rgb8(sys.argv[1], np.zeros((8, 8, 3), np.uint8))
"""


def test_exit_without_nanobind_leak_report(tmp_path):
    proc = subprocess.run([sys.executable, "-c", CODE, str(tmp_path / "x.png")], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "x.png").is_file()
    assert "nanobind: leaked" not in proc.stderr, proc.stderr
