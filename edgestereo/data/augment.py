"""Training augmentation of the EdgeStereo paper: random scaling, colour shift, contrast, random crop.

For a sample (see :mod:`edgestereo.data.base`), with draws from a ``numpy.random.Generator``:

1. scale ``s ~ U(max(lo, s_min), max(hi, s_min))``, ``s_min`` the smallest scale at which the image
   still covers the crop (so no padding is ever needed); ``(lo, hi) = (0.5, 2.0)``. The output
   size is ``round(s H) x round(s W)`` (at least the crop size); images are resized bilinearly
   (antialiased when shrinking), disparities with :func:`~edgestereo.data.resize.resize_disparity`
   (values times the horizontal factor, sparse ground truth never averaged), edge maps with
   :func:`~edgestereo.data.resize.resize_edge`, masks by nearest neighbour;
2. a random crop of ``crop_size = (h, w)`` (``(321, 513)`` in the paper), the same window for
   every key. With ``pad=True`` a sample smaller than the crop (stage 1's PASCAL images under
   513 x 513) is first padded on the bottom and right: images with their mean colour, edge
   maps with NaN (ignored by :func:`~edgestereo.losses.class_balanced_bce`), disparities as
   invalid. Without it such a sample is an error (the scaling above never leaves one);
3. contrast ``c ~ U(0.8, 1.2)`` and colour shift ``delta_k ~ U(-20, 20) / 255`` per channel:
   ``x' = clip(c (x - m) + m + delta, 0, 1)`` with ``m`` the image's mean. Left and right get the
   same draws, so that corresponding pixels stay alike (the matching cue).

Keys: ``left``, ``right``, ``image`` (images), ``disparity`` with ``valid``, ``edge``, ``noc``;
non-tensor entries (``name``) pass through. Any other tensor is an error (it could not be
transformed consistently).
"""
from __future__ import annotations


import numpy as np
import torch
from torch.utils.data import Dataset

from .resize import resize_disparity, resize_edge, resize_image, resize_mask

__all__ = ["StereoAugment", "AugmentedDataset"]

_IMAGES = ("left", "right", "image")
_KNOWN = _IMAGES + ("disparity", "valid", "edge", "noc")


def _pair(name, value, positive=True):
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a pair (lo, hi), got {value!r}") from None
    if not (a <= b) or (positive and a <= 0):
        raise ValueError(f"{name}: expected {'0 < ' if positive else ''}lo <= hi, got {value!r}")
    return float(a), float(b)


class StereoAugment:
    """Callable ``augment(sample, rng) -> sample``; see the module docstring.

    ``crop_size=None`` skips the crop; ``scale_range=None`` skips the scaling; ``color_shift`` is
    in [0, 1] image units (default 20 / 255); ``contrast_range=None`` skips the contrast change;
    ``pad=True`` pads samples smaller than the crop.
    """

    def __init__(
        self,
        crop_size=(321, 513),
        scale_range=(0.5, 2.0),
        color_shift: float = 20.0 / 255.0,
        contrast_range=(0.8, 1.2),
        pad: bool = False,
    ):
        if crop_size is not None:
            if len(crop_size) != 2 or any(isinstance(c, bool) or not isinstance(c, int) or c < 1 for c in crop_size):
                raise ValueError(f"crop_size: expected (height, width) positive ints or None, got {crop_size!r}")
            crop_size = (int(crop_size[0]), int(crop_size[1]))
        self.crop_size = crop_size
        self.scale_range = None if scale_range is None else _pair("scale_range", scale_range)
        if not (0.0 <= color_shift <= 1.0):
            raise ValueError(f"color_shift: expected a shift in [0, 1] image units, got {color_shift}")
        self.color_shift = float(color_shift)
        self.contrast_range = None if contrast_range is None else _pair("contrast_range", contrast_range)
        if not isinstance(pad, bool):
            raise TypeError(f"pad: expected a bool, got {pad!r}")
        self.pad = pad

    def __repr__(self) -> str:
        return (
            f"StereoAugment(crop_size={self.crop_size}, scale_range={self.scale_range}, "
            f"color_shift={self.color_shift:.4g}, contrast_range={self.contrast_range}, pad={self.pad})"
        )

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
        unknown = [k for k, v in sample.items() if isinstance(v, torch.Tensor) and k not in _KNOWN]
        if unknown:
            raise ValueError(f"sample: cannot augment tensors {unknown}; known keys are {_KNOWN}")
        images = [k for k in _IMAGES if k in sample]
        if not images:
            raise ValueError(f"sample: expected at least one image key of {_IMAGES}, got {list(sample)}")
        if ("disparity" in sample) != ("valid" in sample):
            raise ValueError("sample: expected 'disparity' and 'valid' together")
        h, w = sample[images[0]].shape[-2:]
        for k in _KNOWN:
            if k in sample and tuple(sample[k].shape[-2:]) != (h, w):
                raise ValueError(f"sample[{k!r}]: expected size {(h, w)}, got {tuple(sample[k].shape[-2:])}")
        out = dict(sample)
        if self.scale_range is not None:
            out = self._scale(out, rng, h, w)
        if self.crop_size is not None:
            out = self._crop(out, rng)
        return self._photometric(out, rng, images)

    def _scale(self, s: dict, rng, h: int, w: int) -> dict:
        lo, hi = self.scale_range
        need = 0.0 if self.crop_size is None else max(self.crop_size[0] / h, self.crop_size[1] / w)
        scale = rng.uniform(max(lo, need), max(hi, need))
        ch, cw = self.crop_size or (1, 1)
        size = (max(round(h * scale), ch), max(round(w * scale), cw))
        if size == (h, w):
            return s
        for k in _IMAGES:
            if k in s:
                s[k] = resize_image(s[k], size)
        if "disparity" in s:
            s["disparity"], s["valid"] = resize_disparity(s["disparity"], s["valid"], size)
        if "edge" in s:
            s["edge"] = resize_edge(s["edge"], size)
        if "noc" in s:
            s["noc"] = resize_mask(s["noc"], size)
        return s

    def _pad(self, s: dict, ph: int, pw: int) -> dict:
        fill = {"edge": float("nan"), "disparity": 0.0, "valid": False, "noc": False}
        for k in _KNOWN:
            if k not in s:
                continue
            x = s[k]
            out = x.new_full((*x.shape[:-2], x.shape[-2] + ph, x.shape[-1] + pw), fill.get(k, 0))
            if k in _IMAGES:  # the image's mean colour: zero after mean subtraction, as Caffe pads
                out[:] = x.mean(dim=(-2, -1), keepdim=True)
            out[..., : x.shape[-2], : x.shape[-1]] = x
            s[k] = out
        return s

    def _crop(self, s: dict, rng) -> dict:
        ch, cw = self.crop_size
        h, w = next(s[k] for k in _IMAGES if k in s).shape[-2:]
        if self.pad and (h < ch or w < cw):
            s = self._pad(s, max(ch - h, 0), max(cw - w, 0))
            h, w = max(h, ch), max(w, cw)
        if h < ch or w < cw:
            raise ValueError(f"crop_size: {self.crop_size} is larger than the (scaled) sample {(h, w)}")
        top, left = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
        for k in _KNOWN:
            if k in s:
                s[k] = s[k][..., top : top + ch, left : left + cw].contiguous()
        return s

    def _photometric(self, s: dict, rng, images) -> dict:
        if self.contrast_range is None and self.color_shift == 0.0:
            return s
        c = 1.0 if self.contrast_range is None else rng.uniform(*self.contrast_range)
        delta = torch.from_numpy(rng.uniform(-self.color_shift, self.color_shift, size=3)).float().view(3, 1, 1)
        for k in images:
            x = s[k]
            m = x.mean()
            s[k] = ((x - m) * c + m + delta.to(x.dtype)).clamp_(0.0, 1.0)
        return s


class AugmentedDataset(Dataset):
    """``dataset`` with ``augment`` applied; item ``i`` in epoch ``e`` draws from ``default_rng([seed, e, i])``.

    Deterministic per (seed, epoch, index), whatever the worker or the order of access, so that a
    resumed run sees the same augmentations. Call :meth:`set_epoch` at the start of each epoch.
    """

    def __init__(self, dataset, augment: StereoAugment, seed: int = 0):
        self.dataset, self.augment, self.seed, self.epoch = dataset, augment, int(seed), 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> dict:
        rng = np.random.default_rng([self.seed, self.epoch, index])
        return self.augment(self.dataset[index], rng)
