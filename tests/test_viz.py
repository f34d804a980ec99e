"""Pictures: a picture sheet leaves matplotlib's global state (backend, rcParams) as it was."""
from __future__ import annotations

import matplotlib
import numpy as np

from edgestereo.viz import picture_sheet


def test_picture_sheet_changes_no_global_matplotlib_state(tmp_path):
    before = matplotlib.get_backend()
    matplotlib.use("svg")  # what a notebook or a GUI session would have chosen
    try:
        params = dict(matplotlib.rcParams)
        gt = np.linspace(0, 10, 12 * 16).reshape(12, 16)
        path = picture_sheet(tmp_path / "sheet.png", np.zeros((12, 16, 3), np.uint8), gt, gt + 1, gt / 10, "t")
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert matplotlib.get_backend() == "svg" and dict(matplotlib.rcParams) == params
    finally:
        matplotlib.use(before)
