"""KITTI stereo 2012 and 2015.

Directory layouts (as the official archives unpack)::

    KITTI 2012                                    KITTI 2015
    root/training/colored_0/NNNNNN_10.png  left   root/training/image_2/NNNNNN_10.png
    root/training/colored_1/NNNNNN_10.png  right  root/training/image_3/NNNNNN_10.png
    root/training/disp_occ/NNNNNN_10.png   GT     root/training/disp_occ_0/NNNNNN_10.png
    root/training/disp_noc/NNNNNN_10.png   GT     root/training/disp_noc_0/NNNNNN_10.png
                                                  root/training/obj_map/NNNNNN_10.png  objects
    root/testing/colored_{0,1}/...                root/testing/image_{2,3}/...

Ground truth is a 16-bit PNG, ``d = p / 256`` and ``p = 0`` for "no ground truth"
(:func:`~edgestereo.data.png.read_kitti_disparity`). Only the ``_10`` frames have ground truth.

Splits: ``"train"`` (training pairs minus the validation indices), ``"val"``, ``"trainval"``
(all training pairs) and ``"test"`` (no ground truth). For KITTI 2012 the validation indices
default to the EdgeStereo paper's 34 pairs (:data:`KITTI2012_VAL_INDICES`, from its footnote).
For KITTI 2015 the paper uses the 160 / 40 split of Luo et al. (2016) without listing it, and
Luo et al.'s code draws it as a random permutation of the 200 pairs, so ``"train"``/``"val"`` on
2015 need ``val_indices`` (the 40 validation pair numbers).

``obj_map=True`` (KITTI 2015 training pairs) adds ``"obj_map"``, a bool ``Tensor[1, H, W]``
that is true on foreground objects (the benchmark's ``obj_map`` PNG: 0 = background, > 0 = an
object), for D1-bg / D1-fg (:func:`edgestereo.metrics.kitti_regions`).
"""
from __future__ import annotations

import glob
import os
import re

import numpy as np
import torch
from PIL import Image

from .base import FileStereoDataset, StereoRecord, map_to_tensor, require_dir, require_files
from .png import read_kitti_disparity

__all__ = ["KITTIStereo", "KITTI2012_VAL_INDICES"]

KITTI2012_VAL_INDICES = (
    3, 15, 33, 34, 36, 45, 59, 60, 69, 71, 72, 80, 85, 88, 104, 108, 115, 146, 149, 150,
    159, 161, 162, 163, 170, 172, 173, 175, 178, 179, 181, 185, 187, 188,
)  # fmt: skip

_DIRS = {
    2012: {"left": "colored_0", "right": "colored_1", "occ": "disp_occ", "noc": "disp_noc"},
    2015: {"left": "image_2", "right": "image_3", "occ": "disp_occ_0", "noc": "disp_noc_0"},
}
_SPLITS = ("train", "val", "trainval", "test")
_FRAME = re.compile(r"^(\d{6})_10\.png$")


class KITTIStereo(FileStereoDataset):
    """KITTI ``year`` (2012 or 2015) pairs of ``split``; ``gt="occ"`` (all pixels) or ``"noc"`` (non-occluded)."""

    def __init__(self, root, year: int = 2015, split: str = "trainval", gt: str = "occ", val_indices=None,
                 obj_map: bool = False):
        if year not in _DIRS:
            raise ValueError(f"year: expected 2012 or 2015, got {year!r}")
        if obj_map and (year != 2015 or split == "test"):
            raise ValueError(f"obj_map: only KITTI 2015 training pairs have object maps, not {year} {split}")
        if split not in _SPLITS:
            raise ValueError(f"split: expected one of {_SPLITS}, got {split!r}")
        if gt not in ("occ", "noc"):
            raise ValueError(f"gt: expected 'occ' or 'noc', got {gt!r}")
        if val_indices is None and year == 2012:
            val_indices = KITTI2012_VAL_INDICES
        if val_indices is None and split in ("train", "val"):
            raise ValueError(f"val_indices: KITTI {year} has no default validation split; pass the indices")
        val = set(int(i) for i in (val_indices or ()))
        dirs = _DIRS[year]
        root = require_dir(root, f"KITTI {year} root")
        part = require_dir(os.path.join(root, "testing" if split == "test" else "training"), f"KITTI {year} {split}")
        left_dir = require_dir(os.path.join(part, dirs["left"]), f"KITTI {year} left images")
        records = []
        for left in sorted(glob.glob(os.path.join(left_dir, "*_10.png"))):
            fname = os.path.basename(left)
            m = _FRAME.match(fname)
            if m is None:
                continue
            index = int(m.group(1))
            if (split == "train" and index in val) or (split == "val" and index not in val):
                continue
            records.append(
                StereoRecord(
                    name=fname[:-4],
                    left=left,
                    right=os.path.join(part, dirs["right"], fname),
                    disparity=None if split == "test" else os.path.join(part, dirs[gt], fname),
                )
            )
        if split == "val":  # a validation pair that is not there is an error, not a smaller split
            found = {int(r.name[:6]) for r in records}
            for i in sorted(val - found):
                raise FileNotFoundError(f"{os.path.join(left_dir, f'{i:06d}_10.png')}: missing validation pair")
        super().__init__(records, read_kitti_disparity, f"KITTI {year} {split} under {root}")
        self.year, self.split = year, split
        self.obj_maps = None
        if obj_map:
            self.obj_maps = [os.path.join(part, "obj_map", r.name + ".png") for r in records]
            require_files(self.obj_maps)

    def __getitem__(self, index: int) -> dict:
        sample = super().__getitem__(index)
        if self.obj_maps is not None:
            path = self.obj_maps[index]
            with Image.open(path) as img:
                fg = np.asarray(img) > 0
            if fg.ndim != 2 or fg.shape != tuple(sample["left"].shape[-2:]):
                raise ValueError(f"{path}: object map of shape {fg.shape}, expected {tuple(sample['left'].shape[-2:])}")
            sample["obj_map"] = map_to_tensor(fg, torch.bool)
        return sample
