"""What every dataset yields, and the shared machinery of the file-based ones.

A stereo sample is a dict of tensors (so that ``default_collate`` batches it)::

    "left", "right": float32 Tensor[3, H, W], RGB in [0, 1] (8-bit value / 255)
    "disparity":     float32 Tensor[1, H, W], left-view disparity in pixels, 0 where invalid
    "valid":         bool    Tensor[1, H, W], pixels with ground truth (and inside the protocol)
    "name":          str, identifies the pair (relative path or scene name)
    optional "edge": float32 Tensor[1, H, W] in [0, 1], ground-truth edges of the left image
    optional "noc":  bool    Tensor[1, H, W], left pixels also visible in the right image

Test splits without ground truth have no "disparity"/"valid". An edge sample is
``{"image": Tensor[3, H, W], "edge": Tensor[1, H, W], "name": str}``.

Images stay in [0, 1]: normalisation (mean/std) is the model's business, not the data's.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
import torch
from torch.utils.data import Dataset

from .png import read_image

__all__ = ["StereoRecord", "FileStereoDataset", "image_to_tensor", "map_to_tensor", "require_dir", "require_files"]


def image_to_tensor(image: np.ndarray) -> torch.Tensor:
    """uint8 ``[H, W, 3]`` -> float32 ``Tensor[3, H, W]`` in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1))).float().div_(255.0)


def map_to_tensor(values: np.ndarray, dtype=torch.float32) -> torch.Tensor:
    """``[H, W]`` -> ``Tensor[1, H, W]``."""
    return torch.from_numpy(np.ascontiguousarray(values)).to(dtype).unsqueeze(0)


def require_dir(path, what: str) -> str:
    path = os.fspath(path)
    if not os.path.isdir(path):
        raise FileNotFoundError(f"{path}: no such directory ({what})")
    return path


def check_index(index: int, length: int) -> None:
    """``IndexError`` unless ``index`` is a valid (possibly negative) index of ``length`` items."""
    if not -length <= index < length:
        raise IndexError(f"index: expected 0 <= index < {length}, got {index}")


def require_files(paths) -> None:
    """Raise ``FileNotFoundError`` naming the first path that is not a file."""
    for p in paths:
        if p is not None and not os.path.isfile(p):
            raise FileNotFoundError(f"{p}: missing file")


@dataclass(frozen=True)
class StereoRecord:
    name: str
    left: str
    right: str
    disparity: Optional[str] = None  # None: no ground truth (test split)


class FileStereoDataset(Dataset):
    """A list of :class:`StereoRecord` read on demand.

    ``read_gt(path) -> (disparity float32[H, W], valid bool[H, W])`` decodes the benchmark's
    ground-truth format; ``valid_fn(disparity, valid) -> valid`` can narrow it further (e.g. a
    test protocol). Every file is checked to exist at construction, so a broken tree fails
    early with the missing file's name.
    """

    def __init__(
        self,
        records: list[StereoRecord],
        read_gt: Callable[[str], tuple[np.ndarray, np.ndarray]],
        what: str,
        valid_fn: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None,
    ):
        if not records:
            raise ValueError(f"{what}: no stereo pairs found")
        for r in records:
            require_files((r.left, r.right, r.disparity))
        self.records = list(records)
        self.read_gt = read_gt
        self.valid_fn = valid_fn
        self.what = what

    def __len__(self) -> int:
        return len(self.records)

    def load_gt(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """The (disparity, valid) arrays of pair ``index``, protocol applied, invalid pixels set to 0."""
        r = self.records[index]
        disp, valid = self.read_gt(r.disparity)
        if self.valid_fn is not None:
            valid = self.valid_fn(disp, valid)
        return np.where(valid, disp, 0.0).astype(np.float32), valid

    def __getitem__(self, index: int) -> dict:
        check_index(index, len(self))
        r = self.records[index]
        left, right = read_image(r.left), read_image(r.right)
        if left.shape != right.shape:
            raise ValueError(f"{r.right}: size {right.shape[:2]} differs from the left image {r.left} {left.shape[:2]}")
        sample = {"left": image_to_tensor(left), "right": image_to_tensor(right), "name": r.name}
        if r.disparity is not None:
            disp, valid = self.load_gt(index)
            if disp.shape != left.shape[:2]:
                raise ValueError(
                    f"{r.disparity}: ground truth size {disp.shape} differs from the image {r.left} {left.shape[:2]}"
                )
            sample["disparity"] = map_to_tensor(disp)
            sample["valid"] = map_to_tensor(valid, torch.bool)
        return sample
