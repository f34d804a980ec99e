"""Predictions without learned weights, which the demo and bench/shipped_accuracy.py measure
the network against: a constant, winner-take-all on the raw correlation volume, and
winner-take-all on a box-aggregated volume of normalised pixels."""
from __future__ import annotations

import torch
import torch.nn.functional as F


def constant_prediction(gt_mean: float, like: torch.Tensor) -> torch.Tensor:
    """Predicts one disparity everywhere (the training set's mean ground truth)."""
    return torch.full_like(like, float(gt_mean))


def patch_features(image: torch.Tensor, radius: int = 2) -> torch.Tensor:
    """``Tensor[B, 3, H, W]`` -> ``Tensor[B, 3 (2r+1)^2, H, W]``: each pixel's RGB patch,
    mean-subtracted and scaled to unit norm (so that correlation is normalised
    cross-correlation, insensitive to brightness and contrast)."""
    k = 2 * radius + 1
    b, c, h, w = image.shape
    patches = F.unfold(F.pad(image, (radius,) * 4, mode="replicate"), k).view(b, c * k * k, h, w)
    patches = patches - patches.mean(1, keepdim=True)
    return patches / patches.norm(dim=1, keepdim=True).clamp(min=1e-6)


def winner_take_all(left: torch.Tensor, right: torch.Tensor, max_disp: int, ops: str = "native") -> torch.Tensor:
    """Disparity ``Tensor[B, 1, H, W]`` = argmax_d of the raw correlation volume of image patches.

    The classic local stereo baseline: no learning, no aggregation, no smoothing.
    """
    from edgestereo_ops import registry

    corr = registry.implementation("correlation1d", ops)
    volume = corr(patch_features(left), patch_features(right), max_disp)  # [B, D, H, W], d = 0..max_disp
    # Where x - d leaves the image the volume is 0; a real match scores higher.
    return volume.argmax(dim=1, keepdim=True).to(left.dtype)


def normalised_pixels(image: torch.Tensor, window: int = 9) -> torch.Tensor:
    """``Tensor[B, 3, H, W]`` -> the same, each pixel's colour minus its ``window`` x ``window``
    local mean, divided by the local standard deviation (per channel): the mean-removed,
    contrast-normalised pixels whose products summed over a window give zero-mean normalised
    cross-correlation."""
    pad = window // 2
    pool = lambda x: F.avg_pool2d(F.pad(x, (pad,) * 4, mode="replicate"), window, stride=1)  # noqa: E731
    mean = pool(image)
    std = (pool(image * image) - mean * mean).clamp(min=0).sqrt()
    return (image - mean) / (std + 1e-2)  # 1e-2: flat regions stay near 0 instead of amplifying noise


def winner_take_all_box(left: torch.Tensor, right: torch.Tensor, max_disp: int, window: int = 9,
                        ops: str = "native") -> torch.Tensor:
    """Disparity ``Tensor[B, 1, H, W]``: argmax_d of the ``correlation1d`` volume of
    :func:`normalised_pixels`, aggregated over a ``window`` x ``window`` box.

    The classic local method with box aggregation: no learning, no smoothing, no
    left-right check. Displacements ``0..max_disp``; where ``x - d`` leaves the image the
    volume is 0 (a real match scores higher).
    """
    from edgestereo_ops import registry

    corr = registry.implementation("correlation1d", ops)
    volume = corr(normalised_pixels(left, window), normalised_pixels(right, window), max_disp)
    pad = window // 2
    volume = F.avg_pool2d(F.pad(volume, (pad,) * 4, mode="replicate"), window, stride=1)
    return volume.argmax(dim=1, keepdim=True).to(left.dtype)
