"""One level of the residual pyramid (Table 1, "disp_ref" .. "disp_1"), at any scale 1/s.

``disp_ref`` turns conv1_3a/b into 32-channel features of scale 1/s; ``up_disp_{2s}``
upsamples the coarser disparity by 2 (values x2); ``w_disp_ref_a`` warps the right
features to the left view with it; ``corr_1d_res`` correlates left and warped right
over displacements -10..10 (21 channels); concat(corr_1d_res, up_disp, disp_ref_a)
(54 channels) goes through ``disp_res_conv{s}_1`` 1x1 54/64, ``disp_res_conv{s}_2`` 3x3
64/64, ``disp_res_conv{s}_3`` 3x3 64/32 and ``disp_res_{s}`` 3x3 32/1 (no BN/ReLU);
``disp_{s}`` = up_disp + disp_res_{s}.

Where the features of each scale come from (Table 1 gives only the full-resolution
ones): always from conv1_3a/b, the finest features both views share (the edge branch
and the encoder run on the left view or the hybrid feature only), with one block per
scale and one module for both views, as the correlation needs:

- 1/1: ``disp_ref`` = Deconv 128/32 (Table 1);
- 1/2: ``disp_ref`` = Conv 3x3 128/32 (conv1_3 is already at 1/2);
- 1/4: ``disp_ref`` = Conv 3x3 stride 2 128/32 (RP_8 only; a learned stride-2 block like
  every other downsampling in the network, rather than a pool).

No pyramid needs 1/8 features: the coarsest scale is where the initial disparity is
regressed, and residuals are only added at finer ones.
"""
from __future__ import annotations

import torch
import torch.nn as nn

from edgestereo_ops import Correlation1d, DisparityWarp

from .layers import Add, ConvBlock, DeconvBlock, Upsample, scaled

RESIDUAL_RANGE = 10  # displacements -10..10 of Corr_1d_res


def feature_block(scale: int, cin: int, cout: int) -> nn.Module:
    """conv1_3 (1/2) -> features at 1/scale."""
    if scale == 1:
        return DeconvBlock(cin, cout)
    if scale == 2:
        return ConvBlock(cin, cout)
    if scale == 4:
        return ConvBlock(cin, cout, stride=2)
    raise ValueError(f"scale: expected 1, 2 or 4, got {scale}")


class ResidualStep(nn.Module):
    """conv1_3 of both streams ``Tensor[2B, C, H, W]`` (1/2, left first; ``C = in_channels``,
    default Table 1's ``128 w``) and the coarser
    disparity ``Tensor[B, 1, H_c, W_c]`` at 1/(2s) -> ``disp_{s}`` ``Tensor[B, 1, 2 H_c, 2 W_c]``."""

    def __init__(self, scale: int, ops: str, width: float = 1.0, in_channels: int | None = None):
        super().__init__()
        s = lambda c: scaled(c, width)  # noqa: E731
        self.scale = scale
        self.disp_ref = feature_block(scale, s(128) if in_channels is None else in_channels, s(32))
        self.add_module(f"up_disp_{2 * scale}", Upsample(2, disparity=True))
        self.w_disp_ref_a = DisparityWarp(ops=ops)
        self.corr_1d_res = Correlation1d(RESIDUAL_RANGE, -RESIDUAL_RANGE, ops=ops)
        cin = self.corr_1d_res.num_displacements + 1 + s(32)
        self.add_module(f"disp_res_conv{scale}_1", ConvBlock(cin, s(64), kernel=1))
        self.add_module(f"disp_res_conv{scale}_2", ConvBlock(s(64), s(64)))
        self.add_module(f"disp_res_conv{scale}_3", ConvBlock(s(64), s(32)))
        self.add_module(f"disp_res_{scale}", ConvBlock(s(32), 1, plain=True))
        self.add_module(f"disp_{scale}", Add())
        self.head = [f"disp_res_conv{scale}_{i}" for i in (1, 2, 3)] + [f"disp_res_{scale}"]

    def forward(self, conv1_3, disp_coarse):
        ref_a, ref_b = self.disp_ref(conv1_3).chunk(2)
        up = getattr(self, f"up_disp_{2 * self.scale}")(disp_coarse)
        warped_b = self.w_disp_ref_a(ref_b, up)
        x = torch.cat([self.corr_1d_res(ref_a, warped_b), up, ref_a], dim=1)
        for name in self.head:
            x = getattr(self, name)(x)
        return getattr(self, f"disp_{self.scale}")(up, x)
