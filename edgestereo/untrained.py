"""Predictions without learned weights, which the demo measures the network against: a
constant, and winner-take-all on the raw correlation volume."""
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
