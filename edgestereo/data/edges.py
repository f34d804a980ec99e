"""An edge-detection dataset: images with edge-probability maps (stage 1 of training).

Two layouts are read:

1. A pair list, as HED/RCF distribute BSDS500 and PASCAL-Context (``list_file`` given)::

       root/train_pair.lst        one pair per line: "<image path> <edge map path>", relative to root
       root/<image path>          e.g. train/aug_data/0.0_1_0/100075.jpg
       root/<edge map path>       e.g. train/aug_gt/0.0_1_0/100075.png, 8-bit, p / 255 = probability

   A line with only an image path (e.g. ``test.lst``) gives a sample without ``"edge"``.
2. Two directories (``list_file=None``)::

       root/images/<stem>.{jpg,jpeg,png}
       root/edges/<stem>.png

Samples are ``{"image": Tensor[3, H, W], "edge": Tensor[1, H, W] in [0, 1], "name": str}``. The
edge values are probabilities (the fraction of annotators marking the pixel); the loss decides
which count as positive (see :func:`edgestereo.losses.class_balanced_bce`).
"""
from __future__ import annotations

import os

from torch.utils.data import Dataset

from .base import image_to_tensor, map_to_tensor, require_dir, require_files
from .png import read_edge_map, read_image

__all__ = ["EdgeDataset"]

_IMAGE_EXTS = (".jpg", ".jpeg", ".png")


class EdgeDataset(Dataset):
    def __init__(self, root, list_file: str | None = "train_pair.lst"):
        root = require_dir(root, "edge dataset root")
        self.pairs: list[tuple[str, str | None]] = []
        if list_file is not None:
            lst = os.path.join(root, list_file)
            require_files([lst])
            with open(lst) as f:
                for lineno, line in enumerate(f, 1):
                    parts = line.split()
                    if not parts:
                        continue
                    if len(parts) > 2:
                        raise ValueError(f"{lst}:{lineno}: expected '<image> [<edge map>]', got {line.strip()!r}")
                    image = os.path.join(root, parts[0])
                    self.pairs.append((image, os.path.join(root, parts[1]) if len(parts) == 2 else None))
        else:
            images = require_dir(os.path.join(root, "images"), "edge dataset images")
            edges = os.path.join(root, "edges")
            for fname in sorted(os.listdir(images)):
                stem, ext = os.path.splitext(fname)
                if ext.lower() in _IMAGE_EXTS:
                    self.pairs.append((os.path.join(images, fname), os.path.join(edges, stem + ".png")))
        if not self.pairs:
            raise ValueError(f"edge dataset under {root}: no images found")
        for image, edge in self.pairs:
            require_files((image, edge))
        self.root = root

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, index: int) -> dict:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index: expected 0 <= index < {len(self)}, got {index}")
        image_path, edge_path = self.pairs[index]
        image = read_image(image_path)
        sample = {"image": image_to_tensor(image), "name": os.path.relpath(image_path, self.root)}
        if edge_path is not None:
            edge = read_edge_map(edge_path)
            if edge.shape != image.shape[:2]:
                raise ValueError(f"{edge_path}: edge map size {edge.shape} differs from the image {image.shape[:2]}")
            sample["edge"] = map_to_tensor(edge)
        return sample
