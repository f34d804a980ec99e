"""FlyingThings3D (SceneFlow), with the two test protocols of the EdgeStereo paper.

Directory layout (as the SceneFlow archives unpack)::

    root/frames_cleanpass/{TRAIN,TEST}/{A,B,C}/NNNN/left/NNNN.png    (frames_finalpass/... likewise)
    root/frames_cleanpass/{TRAIN,TEST}/{A,B,C}/NNNN/right/NNNN.png
    root/disparity/{TRAIN,TEST}/{A,B,C}/NNNN/left/NNNN.pfm            left-view disparity, float32 PFM

Protocols (the paper evaluates FlyingThings3D both ways, after earlier work):

- ``protocol=1``: pairs where more than 25 % of the ground-truth pixels exceed 300 are dropped
  (decided once, at construction, by reading every ground truth of the split);
- ``protocol=2``: only pixels with ground truth below 192 are valid.
"""
from __future__ import annotations

import glob
import os

import numpy as np

from .base import FileStereoDataset, StereoRecord, require_dir
from .pfm import read_pfm

__all__ = ["FlyingThings3D", "read_sceneflow_disparity"]

PROTOCOL1_MAX_DISP = 300.0
PROTOCOL1_MAX_FRACTION = 0.25
PROTOCOL2_MAX_DISP = 192.0


def read_sceneflow_disparity(path) -> tuple[np.ndarray, np.ndarray]:
    """SceneFlow PFM -> ``(disparity float32[H, W], valid = finite)``."""
    d = read_pfm(path)
    if d.ndim != 2:
        raise ValueError(f"{os.fspath(path)}: expected a 1-channel (Pf) disparity PFM, got 3 channels")
    return d, np.isfinite(d)


def _protocol1_keeps(disparity: np.ndarray, valid: np.ndarray) -> bool:
    n = int(valid.sum())
    return n > 0 and (disparity[valid] > PROTOCOL1_MAX_DISP).sum() <= PROTOCOL1_MAX_FRACTION * n


def _protocol2_valid(disparity: np.ndarray, valid: np.ndarray) -> np.ndarray:
    return valid & (np.where(valid, disparity, np.inf) < PROTOCOL2_MAX_DISP)


class FlyingThings3D(FileStereoDataset):
    """FlyingThings3D pairs of one split (``"train"`` or ``"test"``) and pass (``"clean"`` or ``"final"``)."""

    def __init__(self, root, split: str = "train", pass_name: str = "clean", protocol: int | None = None,
                 progress=None):
        """``progress``: wraps the records read by protocol 1's scan (e.g. ``tqdm``), to show it."""
        splits = {"train": "TRAIN", "test": "TEST"}
        if split not in splits:
            raise ValueError(f"split: expected one of {tuple(splits)}, got {split!r}")
        if pass_name not in ("clean", "final"):
            raise ValueError(f"pass_name: expected 'clean' or 'final', got {pass_name!r}")
        if protocol not in (None, 1, 2):
            raise ValueError(f"protocol: expected None, 1 or 2, got {protocol!r}")
        root = require_dir(root, "FlyingThings3D root")
        frames = require_dir(os.path.join(root, f"frames_{pass_name}pass", splits[split]), "FlyingThings3D frames")
        disp_root = require_dir(os.path.join(root, "disparity", splits[split]), "FlyingThings3D disparity")
        records = []
        for left in sorted(glob.glob(os.path.join(frames, "*", "*", "left", "*.png"))):
            rel = os.path.relpath(left, frames)  # A/0000/left/0006.png
            letter, seq, _, fname = rel.split(os.sep)
            records.append(
                StereoRecord(
                    name=f"{splits[split]}/{letter}/{seq}/{os.path.splitext(fname)[0]}",
                    left=left,
                    right=os.path.join(frames, letter, seq, "right", fname),
                    disparity=os.path.join(disp_root, letter, seq, "left", os.path.splitext(fname)[0] + ".pfm"),
                )
            )
        super().__init__(
            records,
            read_sceneflow_disparity,
            f"FlyingThings3D {split}/{pass_name} under {root}",
            valid_fn=_protocol2_valid if protocol == 2 else None,
        )
        self.protocol = protocol
        self.dropped: list[str] = []
        if protocol == 1:
            scan = self.records if progress is None else progress(self.records)
            keep = [_protocol1_keeps(*read_sceneflow_disparity(r.disparity)) for r in scan]
            self.dropped = [r.name for r, k in zip(self.records, keep) if not k]
            self.records = [r for r, k in zip(self.records, keep) if k]
            if not self.records:
                raise ValueError(f"{self.what}: protocol 1 dropped every pair")
