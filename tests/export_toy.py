"""A small module calling each of the three ops with non-default arguments, shared by the
torch.export tests (test_export.py) and the ONNX tests (test_onnx.py)."""
from __future__ import annotations

import torch
from torch import nn

import edgestereo_ops

OPS = ("correlation1d", "disparity_warp", "edge_aware_smoothness")


class ThreeOps(nn.Module):
    """correlation1d with a negative min_disp, stride 2 and 2 groups; disparity_warp in
    border mode with its mask; the masked edge-aware smoothness; a little arithmetic
    between them so that the ops' outputs feed further computation."""

    def forward(self, left, right, disparity, edge, mask):
        volume = edgestereo_ops.correlation1d(left, right, 7, -3, 2, 2)  # [B, 2, 6, H, W]
        warped, valid = edgestereo_ops.disparity_warp(right, disparity, "border", return_mask=True)
        loss = edgestereo_ops.edge_aware_smoothness(disparity, edge, 1.5, mask)
        return volume, warped * valid, loss + volume.sum()


def toy_inputs(batch=2, channels=4, height=5, width=11, seed=0, dtype=torch.float32):
    """(left, right, disparity, edge, mask): odd width, a range wider than half the row, a
    disparity that reaches past both ends of the row, a bool mask."""
    g = torch.Generator().manual_seed(seed)
    left = torch.randn(batch, channels, height, width, generator=g, dtype=dtype)
    right = torch.randn(batch, channels, height, width, generator=g, dtype=dtype)
    disparity = torch.rand(batch, 1, height, width, generator=g, dtype=dtype) * (width + 4) - 2
    edge = torch.rand(batch, 1, height, width, generator=g, dtype=dtype)
    mask = torch.rand(batch, 1, height, width, generator=g) > 0.25
    return left, right, disparity, edge, mask
