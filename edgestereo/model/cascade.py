"""Table 3's ``cascade`` model: a second network cascaded on no_RP to predict a full-size residual.

The paper gives one sentence ("similar to iResNet, an additional network is cascaded on
no_RP to predict full-size residual signals"), so the layers here are ours, built from what
Table 1 and iResNet's refinement share: the full-resolution features and the same warp and
correlation as the residual pyramid's full-size step, then an hourglass with shortcut
connections (the kind of cascaded refinement network the paper contrasts the residual
pyramid with), at width 1::

    disp_ref          Deconv 3x3 s2  C/32    stem output (1/2) -> full size, both views
    w_disp_ref_a      Warp           32/32   disp_ref_b with the no_RP disparity d
    corr_1d_res       Corr           32/21   disp_ref_a, w_disp_ref_a (displacements -10..10)
    casc_conv1        Conv 3x3       54/64   corr_1d_res, d, disp_ref_a               1
    casc_conv2        Conv 3x3 s2    64/128                                           1/2
    casc_conv3        Conv 3x3 s2    128/256                                          1/4
    casc_conv3_2      Conv 3x3       256/256                                          1/4
    casc_deconv2      Deconv 3x3 s2  256/128                                          1/2
    casc_deconv1      Deconv 3x3 s2  256/64  casc_deconv2, casc_conv2                 1
    casc_conv_res     Conv 3x3       128/32  casc_deconv1, casc_conv1                 1
    casc_res          Conv 3x3       32/1    (no BN/ReLU): the residual r
    disp_cascade      Sum            d + r

Every conv/deconv is a block (conv, BatchNorm, ReLU) but ``casc_res``.
"""
from __future__ import annotations

import torch
import torch.nn as nn

from edgestereo_ops import Correlation1d, DisparityWarp

from .layers import Add, ConvBlock, DeconvBlock, scaled
from .pyramid import RESIDUAL_RANGE


class CascadeRefinement(nn.Module):
    """The stem's output of both views ``Tensor[2B, C, H, W]`` (1/2, left first) and the full-size
    disparity ``Tensor[B, 1, 2H, 2W]`` -> the refined disparity, same shape (H, W multiples of 4)."""

    def __init__(self, ops: str, width: float = 1.0, in_channels: int | None = None):
        super().__init__()
        s = lambda c: scaled(c, width)  # noqa: E731
        self.disp_ref = DeconvBlock(s(128) if in_channels is None else in_channels, s(32))
        self.w_disp_ref_a = DisparityWarp(ops=ops)
        self.corr_1d_res = Correlation1d(RESIDUAL_RANGE, -RESIDUAL_RANGE, ops=ops)
        self.casc_conv1 = ConvBlock(self.corr_1d_res.num_displacements + 1 + s(32), s(64))
        self.casc_conv2 = ConvBlock(s(64), s(128), stride=2)
        self.casc_conv3 = ConvBlock(s(128), s(256), stride=2)
        self.casc_conv3_2 = ConvBlock(s(256), s(256))
        self.casc_deconv2 = DeconvBlock(s(256), s(128))
        self.casc_deconv1 = DeconvBlock(2 * s(128), s(64))
        self.casc_conv_res = ConvBlock(2 * s(64), s(32))
        self.casc_res = ConvBlock(s(32), 1, plain=True)
        self.disp_cascade = Add()

    def forward(self, stem_out, disp):
        ref_a, ref_b = self.disp_ref(stem_out).chunk(2)
        warped_b = self.w_disp_ref_a(ref_b, disp)
        c1 = self.casc_conv1(torch.cat([self.corr_1d_res(ref_a, warped_b), disp, ref_a], dim=1))
        c2 = self.casc_conv2(c1)
        x = self.casc_conv3_2(self.casc_conv3(c2))
        x = self.casc_deconv1(torch.cat([self.casc_deconv2(x), c2], dim=1))
        x = self.casc_conv_res(torch.cat([x, c1], dim=1))
        return self.disp_cascade(disp, self.casc_res(x))
