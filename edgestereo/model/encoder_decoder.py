"""Encoder (16 bottlenecks on the hybrid feature) and decoder (initial disparity), Table 1.

Encoder: ``res2_*`` 289/256 at 1/4, ``res3_*`` 256/512 with a stride (1/8), ``res4_*``
512/1024 and ``res5_*`` 1024/2048 at 1/8, dilated by 2 and 4 where ResNet-50 would
stride (the resolution stays at 1/8), then ``disp_conv5_4`` 3x3 2048/512.

Decoder: as many ``disp_deconv*`` as it takes to reach the pyramid's coarsest scale
(RP_2: ``disp_deconv1`` 512/256 to 1/4 and ``disp_deconv2`` 256/128 to 1/2; RP_4: only
``disp_deconv1``; RP_8: none), then ``disp_conv6`` 3x3 to 32 channels and
``disp_{s}`` 3x3 32/1 (no BN/ReLU), the initial disparity at 1/s, in pixels of 1/s.

``head_relu=False`` [ours] drops the ReLU of ``disp_conv6`` (conv + BN only): the initial
disparity is then an affine map of the BN'd features instead of ``bias + sum_c w_c relu(h_c)``.
With few channels (8 in the ``small`` preset) that sum can settle with every ``w_c < 0``, after
which the output can never exceed the bias, and no gradient can lift it: the shipped ``small``
weights of 2026-12-17 predict at most their bias (20.6 px) at 1/4 on scenes up to 96 px, and an
overfit run on constant shifts stalled at exactly its bias for every shift above it
(``bench/overfit.py``, docs/training_small.md).

Without a residual pyramid (Table 3's no_RP, and the first network of cascade) the decoder
"consists of 3 deconvolutional blocks and 1 convolutional layer to produce a full-size
disparity map": ``disp_deconv1`` 512/256, ``disp_deconv2`` 256/128, ``disp_deconv3`` 128/32
and ``disp_1`` 3x3 32/1 (no BN/ReLU). The paper gives no channels for ``disp_deconv3``; 32 is
ours, the width every regression layer of Table 1 reads.
"""
from __future__ import annotations

import torch.nn as nn

from .layers import ConvBlock, DeconvBlock, add_stage, scaled


class Encoder(nn.Module):
    """``hybrid_feature`` ``Tensor[B, C_in, H, W]`` (1/4, H and W even) ->
    ``disp_conv5_4`` ``Tensor[B, 512 w, H / 2, W / 2]`` (1/8)."""

    def __init__(self, in_channels: int, width: float = 1.0, blocks=(3, 4, 6, 3)):
        super().__init__()
        s = lambda c: scaled(c, width)  # noqa: E731
        self.names = (
            add_stage(self, "res2", blocks[0], in_channels, 256, width)
            + add_stage(self, "res3", blocks[1], s(256), 512, width, stride=2)
            + add_stage(self, "res4", blocks[2], s(512), 1024, width, dilation=2)
            + add_stage(self, "res5", blocks[3], s(1024), 2048, width, dilation=4)
        )
        self.disp_conv5_4 = ConvBlock(s(2048), s(512))
        self.out_channels = s(512)

    def forward(self, x):
        for name in self.names:
            x = getattr(self, name)(x)
        return self.disp_conv5_4(x)


class Decoder(nn.Module):
    """``disp_conv5_4`` ``Tensor[B, 512 w, H, W]`` (1/8) -> initial disparity
    ``Tensor[B, 1, 8 H / s, 8 W / s]`` at 1/s, ``s = coarsest`` (1, 2, 4 or 8; 1 is no_RP's)."""

    def __init__(self, coarsest: int, width: float = 1.0, head_relu: bool = True):
        super().__init__()
        s = lambda c: scaled(c, width)  # noqa: E731
        chans = [512, 256, 128, 32]  # channels at 1/8, 1/4, 1/2 (Table 1), 1 (no_RP, ours)
        n_deconv = {8: 0, 4: 1, 2: 2, 1: 3}[coarsest]
        self.names = []
        for i in range(n_deconv):
            name = f"disp_deconv{i + 1}"
            self.add_module(name, DeconvBlock(s(chans[i]), s(chans[i + 1])))
            self.names.append(name)
        if coarsest > 1:
            self.disp_conv6 = ConvBlock(s(chans[n_deconv]), s(32))
            if not head_relu:
                self.disp_conv6[2] = nn.Identity()
            self.names.append("disp_conv6")
        self.add_module(f"disp_{coarsest}", ConvBlock(s(32), 1, plain=True))
        self.names.append(f"disp_{coarsest}")

    def forward(self, x):
        for name in self.names:
            x = getattr(self, name)(x)
        return x
