"""Pure-torch formulations people use today instead of our ops, measured beside them."""
from __future__ import annotations

import torch
import torch.nn.functional as F


def correlation1d_bmm(left: torch.Tensor, right: torch.Tensor, max_disp: int, min_disp: int = 0):
    """Correlation as one batched matmul per row (all W x W pairs), then the band.

    The usual "fast" pure-torch formulation: it computes W / D times the needed
    FLOPs and allocates a B*H*W*W temporary.
    """
    b, c, h, w = left.shape
    lr = left.permute(0, 2, 3, 1).reshape(b * h, w, c)
    rr = right.permute(0, 2, 1, 3).reshape(b * h, c, w)
    full = torch.bmm(lr, rr) / c  # [B*H, x, j]
    x = torch.arange(w)
    disps = torch.arange(min_disp, max_disp + 1)
    j = x.view(1, w) - disps.view(-1, 1)  # [D, W]
    valid = (j >= 0) & (j < w)
    band = full[:, x.view(1, w).expand_as(j), j.clamp(0, w - 1)] * valid  # [B*H, D, W]
    return band.view(b, h, -1, w).permute(0, 2, 1, 3)


def grid_sample_warp(features: torch.Tensor, disparity: torch.Tensor, padding_mode: str = "zeros"):
    """disparity_warp with grid_sample: the grid from x - disparity and the exact row
    (its time includes building the grid, as a user swapping it in has to)."""
    b, _, h, w = features.shape
    x = torch.arange(w, dtype=features.dtype).view(1, 1, w)
    y = torch.arange(h, dtype=features.dtype).view(1, h, 1)
    gx = 2 * (x - disparity[:, 0]) / max(w - 1, 1) - 1
    gy = (2 * y / max(h - 1, 1) - 1).expand(b, h, w)
    grid = torch.stack([gx, gy], dim=-1)
    return F.grid_sample(features, grid, mode="bilinear", padding_mode=padding_mode,
                         align_corners=True)
