"""Middlebury stereo (the MiddEval3 layout, also the 2014 scenes).

Directory layout::

    root/trainingQ/<Scene>/im0.png         left image   (trainingF / trainingH / trainingQ:
    root/trainingQ/<Scene>/im1.png         right image   full, half, quarter resolution)
    root/trainingQ/<Scene>/disp0GT.pfm     left disparity, PFM, inf = no ground truth
    root/trainingQ/<Scene>/mask0nocc.png   optional: 255 non-occluded, 128 occluded, 0 invalid
    root/testQ/<Scene>/im0.png, im1.png    no ground truth

The 2014 archives (``root/<Scene>-perfect/im0.png, im1.png, disp0.pfm``) are read with
``resolution=None`` and ``split="training"``: each scene directory directly under ``root``
holding ``im0.png``. ``nocc=True`` also drops the pixels ``mask0nocc.png`` marks occluded.
"""
from __future__ import annotations

import os

import numpy as np

from .base import FileStereoDataset, StereoRecord, require_dir, require_files
from .pfm import read_pfm
from .png import read_edge_map

__all__ = ["Middlebury", "read_middlebury_disparity"]


def read_middlebury_disparity(path) -> tuple[np.ndarray, np.ndarray]:
    """Middlebury PFM -> ``(disparity float32[H, W], valid = finite)``; ``inf`` marks no ground truth."""
    d = read_pfm(path)
    if d.ndim != 2:
        raise ValueError(f"{os.fspath(path)}: expected a 1-channel (Pf) disparity PFM, got 3 channels")
    return d, np.isfinite(d)


class Middlebury(FileStereoDataset):
    """Middlebury scenes of ``split`` (``"training"`` or ``"test"``) at ``resolution`` ``"F"``, ``"H"`` or ``"Q"``."""

    def __init__(self, root, split: str = "training", resolution: str | None = "Q", nocc: bool = False):
        if split not in ("training", "test"):
            raise ValueError(f"split: expected 'training' or 'test', got {split!r}")
        if resolution not in ("F", "H", "Q", None):
            raise ValueError(f"resolution: expected 'F', 'H', 'Q' or None, got {resolution!r}")
        root = require_dir(root, "Middlebury root")
        base = root if resolution is None else require_dir(os.path.join(root, f"{split}{resolution}"), "Middlebury split")
        records, self.masks = [], {}
        for scene in sorted(os.listdir(base)):
            d = os.path.join(base, scene)
            if not os.path.isfile(os.path.join(d, "im0.png")):
                continue
            gt = None
            if split == "training":
                # MiddEval3 names it disp0GT.pfm, the 2014 archives disp0.pfm.
                gt = os.path.join(d, "disp0GT.pfm")
                if not os.path.isfile(gt) and os.path.isfile(os.path.join(d, "disp0.pfm")):
                    gt = os.path.join(d, "disp0.pfm")
                if nocc:
                    self.masks[gt] = os.path.join(d, "mask0nocc.png")
                    require_files([self.masks[gt]])
            records.append(StereoRecord(scene, os.path.join(d, "im0.png"), os.path.join(d, "im1.png"), gt))
        super().__init__(records, self._read_gt, f"Middlebury {split}{resolution or ''} under {root}")

    def _read_gt(self, path):
        disp, valid = read_middlebury_disparity(path)
        if path in self.masks:
            mask = read_edge_map(self.masks[path])  # any 8-bit grey map as p / 255; 255 = non-occluded
            if mask.shape != disp.shape:
                raise ValueError(f"{self.masks[path]}: mask size {mask.shape} differs from {path} {disp.shape}")
            valid = valid & (mask > 0.99)
        return disp, valid
