"""Edge-detection datasets: images with edge-probability maps (stage 1 of training).

The paper's stage 1 mixes Multicue (every image rotated to 0, 90, 180 and 270 degrees and
flipped at each angle) with PASCAL VOC Context (flipped), as RCF mixed BSDS500 with PASCAL:
:class:`MulticueEdges` and :class:`PascalContextEdges` read those two layouts,
:class:`EdgeVariants` makes the rotated and flipped copies, :class:`EdgeMix` concatenates.

:class:`EdgeDataset` reads two generic layouts:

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

import re

import numpy as np
import torch
from torch.utils.data import ConcatDataset, Dataset

from .base import check_index, image_to_tensor, map_to_tensor, require_dir, require_files
from .png import read_edge_map, read_image

__all__ = ["EdgeDataset", "MulticueEdges", "PascalContextEdges", "EdgeVariants", "EdgeMix"]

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
        check_index(index, len(self))
        image_path, edge_path = self.pairs[index]
        image = read_image(image_path)
        sample = {"image": image_to_tensor(image), "name": os.path.relpath(image_path, self.root)}
        if edge_path is not None:
            edge = read_edge_map(edge_path)
            if edge.shape != image.shape[:2]:
                raise ValueError(f"{edge_path}: edge map size {edge.shape} differs from the image {image.shape[:2]}")
            sample["edge"] = map_to_tensor(edge)
        return sample


def _edge_sample(image_path: str, edge: np.ndarray, name: str) -> dict:
    image = read_image(image_path)
    if edge.shape != image.shape[:2]:
        raise ValueError(f"{image_path}: image size {image.shape[:2]} differs from its edge map {edge.shape}")
    return {"image": image_to_tensor(image), "edge": map_to_tensor(edge), "name": name}


class MulticueEdges(Dataset):
    """Multicue (Mely et al. 2016) as its archive unpacks::

        root/images/<scene>_left_<frame>.png                        the video frames
        root/ground-truth/images/edges/<scene>_left_<frame>.<k>.png       one map per annotator k
        root/ground-truth/images/boundaries/<scene>_left_<frame>.<k>.png

    (``root`` is the ``multicue`` folder; its parent works too.) One sample per annotated frame
    (100 in the full dataset), ``kind="edges"`` or ``"boundaries"`` (the paper does not say
    which of the two annotations it trained on). The edge map is the fraction of annotators
    marking each pixel (a map's non-zero pixels are its marks; the archive stores 8- and
    16-bit PNGs), as HED and RCF turn BSDS500's several annotations into one probability map.
    """

    _GT = re.compile(r"^(?P<id>.+)\.(?P<k>\d+)\.png$")

    def __init__(self, root, kind: str = "edges"):
        if kind not in ("edges", "boundaries"):
            raise ValueError(f"kind: expected 'edges' or 'boundaries', got {kind!r}")
        root = require_dir(root, "Multicue root")
        if not os.path.isdir(os.path.join(root, "images")) and os.path.isdir(os.path.join(root, "multicue")):
            root = os.path.join(root, "multicue")
        gt_dir = require_dir(os.path.join(root, "ground-truth", "images", kind), f"Multicue {kind} ground truth")
        images = require_dir(os.path.join(root, "images"), "Multicue images")
        groups: dict[str, list[str]] = {}
        for fname in sorted(os.listdir(gt_dir)):
            m = self._GT.match(fname)
            if m is not None:
                groups.setdefault(m.group("id"), []).append(os.path.join(gt_dir, fname))
        if not groups:
            raise ValueError(f"{gt_dir}: no annotations named <image>.<annotator>.png")
        self.items = [(os.path.join(images, f"{i}.png"), maps, i) for i, maps in sorted(groups.items())]
        for image, _, _ in self.items:
            require_files([image])
        self.root, self.kind = root, kind

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> dict:
        check_index(index, len(self))
        image, maps, name = self.items[index]
        marks = [read_edge_map(m) > 0 for m in maps]
        if any(m.shape != marks[0].shape for m in marks):
            raise ValueError(f"{name}: the annotators' maps differ in size {sorted({m.shape for m in marks})}")
        return _edge_sample(image, np.mean(marks, axis=0).astype(np.float32), name)


class PascalContextEdges(Dataset):
    """PASCAL VOC Context edges as RCF distributes them (``PASCAL.tar.gz``)::

        root/aug_data/<folder>/<name>.jpg     images
        root/aug_gt/<folder>/<name>.png       8-bit edge maps, p / 255 = probability

    RCF's archive holds ``folder`` ``0.0_0`` (the images) and ``0.0_1`` (the same flipped).
    The default reads ``0.0_0`` only, so that the flips come from :class:`EdgeVariants` as for
    Multicue; ``folders=("0.0_0", "0.0_1")`` reads both from disk instead.
    """

    def __init__(self, root, folders=("0.0_0",)):
        root = require_dir(root, "PASCAL-Context root")
        if isinstance(folders, str):
            folders = (folders,)
        self.pairs = []
        for folder in folders:
            data = require_dir(os.path.join(root, "aug_data", folder), "PASCAL-Context images")
            gt = os.path.join(root, "aug_gt", folder)
            for fname in sorted(os.listdir(data)):
                stem, ext = os.path.splitext(fname)
                if ext.lower() in _IMAGE_EXTS:
                    self.pairs.append((os.path.join(data, fname), os.path.join(gt, stem + ".png"), f"{folder}/{stem}"))
        if not self.pairs:
            raise ValueError(f"PASCAL-Context under {root}: no images in aug_data/{'|'.join(folders)}")
        for image, edge, _ in self.pairs:
            require_files((image, edge))
        self.root = root

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, index: int) -> dict:
        check_index(index, len(self))
        image, edge, name = self.pairs[index]
        return _edge_sample(image, read_edge_map(edge), name)


class EdgeVariants(Dataset):
    """Every sample of ``dataset`` rotated by each angle of ``rotations`` (multiples of 90
    degrees, counter-clockwise) and, with ``flip``, also mirrored left-right at each angle: the
    paper's offline augmentation of Multicue (``rotations=(0, 90, 180, 270), flip=True``, 8
    copies) and PASCAL (``flip=True``, 2 copies). Item ``i`` is variant ``i % V`` of sample
    ``i // V``; rotations and flips are exact (no resampling)."""

    def __init__(self, dataset, rotations=(0,), flip: bool = False):
        rotations = tuple(int(r) for r in rotations)
        if not rotations or any(r not in (0, 90, 180, 270) for r in rotations) or len(set(rotations)) != len(rotations):
            raise ValueError(f"rotations: expected distinct angles among 0, 90, 180, 270, got {list(rotations)}")
        if not isinstance(flip, bool):
            raise TypeError(f"flip: expected a bool, got {flip!r}")
        self.dataset = dataset
        self.variants = [(r, f) for r in rotations for f in ((False, True) if flip else (False,))]

    def __len__(self) -> int:
        return len(self.dataset) * len(self.variants)

    def __getitem__(self, index: int) -> dict:
        check_index(index, len(self))
        base, v = divmod(index % len(self), len(self.variants))
        angle, flip = self.variants[v]
        sample = dict(self.dataset[base])
        for key in ("image", "edge"):
            x = torch.rot90(sample[key], angle // 90, dims=(-2, -1))
            sample[key] = (torch.flip(x, dims=(-1,)) if flip else x).contiguous()
        sample["name"] = f"{sample['name']}@{angle}{'f' if flip else ''}"
        return sample


class EdgeMix(ConcatDataset):
    """The concatenation of named edge datasets (``parts``: name -> dataset), sampled uniformly
    over all their items: the paper's mix of Multicue and PASCAL-Context."""

    def __init__(self, parts: dict):
        if not parts:
            raise ValueError("parts: expected at least one edge dataset")
        self.names = list(parts)
        super().__init__(list(parts.values()))
