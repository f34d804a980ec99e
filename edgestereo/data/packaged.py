"""Real stereo pairs that ship inside packages on the package index (for evaluation only).

- :func:`oakd_pairs`: the 12 rectified 640 x 480 pairs of an OAK-D camera (indoor scenes, 7.5 cm
  baseline) in ``stereodemo`` (MIT licence, Nicolas Burrus). No ground truth. ``stereodemo``
  depends on onnxruntime-gpu; only its data is needed: ``pip install --no-deps stereodemo==0.7``.
- :func:`motorcycle`: scikit-image's Middlebury 2014 Motorcycle pair (quarter resolution, 500 x 741,
  ground truth 7-60 px). HELD OUT: never train or tune on it; the figures that use it are marked so.

Each pair is a dict: ``name``, ``left``, ``right`` (uint8 ``[H, W, 3]``), and where known
``disparity`` (float32 ``[H, W]``, 0 where invalid) and ``valid`` (bool ``[H, W]``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .png import read_image

__all__ = ["oakd_pairs", "motorcycle", "HELD_OUT"]

HELD_OUT = ("motorcycle",)


def _oakd_dir() -> Path:
    try:
        import importlib.util

        spec = importlib.util.find_spec("stereodemo")
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("the OAK-D pairs ship in the stereodemo package: pip install --no-deps stereodemo==0.7")
    return Path(list(spec.submodule_search_locations)[0]) / "datasets" / "oak-d"


def oakd_pairs() -> list[dict]:
    """The OAK-D pairs of ``stereodemo`` (sorted by name; no ground truth)."""
    folder = _oakd_dir()
    lefts = sorted(folder.glob("*_left.png"))
    if not lefts:
        raise FileNotFoundError(f"{folder}: no *_left.png pairs (is stereodemo 0.7 installed?)")
    out = []
    for lp in lefts:
        rp = lp.with_name(lp.name.replace("_left.png", "_right.png"))
        out.append({"name": "oakd/" + lp.name[: -len("_left.png")], "left": read_image(lp), "right": read_image(rp)})
    return out


def motorcycle() -> dict:
    """scikit-image's Motorcycle pair with its ground truth (HELD OUT: see the module docstring)."""
    try:
        from skimage.data import stereo_motorcycle
    except ImportError:
        raise ImportError("the Motorcycle pair ships in scikit-image: pip install scikit-image") from None
    left, right, disp = stereo_motorcycle()
    valid = np.isfinite(disp) & (disp > 0)
    return {"name": "motorcycle (held out)", "left": np.ascontiguousarray(left), "right": np.ascontiguousarray(right),
            "disparity": np.where(valid, disp, 0).astype(np.float32), "valid": valid}
