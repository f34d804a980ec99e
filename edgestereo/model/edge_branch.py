"""The edge branch (Table 1, "Edge branch"): left image only, on top of the shared stem.

``max_pool1`` then ResNet-50 stages 2-4 (``conv2_*`` at 1/4, ``conv3_*`` at 1/8 by a stride,
``conv4_*`` at 1/8 dilated by 2 instead of a stride). Side branches on ``conv1_3``,
``conv2_{n}``, ``conv3_{n}``, ``conv4_{n}``: two 3x3 conv blocks (in/64, 64/32), bilinear
upsampling to 1/2, concatenation (4 x 32 = 128), ``conv_edge`` 1x1 128/128 and
``edge_score`` 1x1 128/1 (no BN/ReLU); ``edge_map`` is its sigmoid.

Beyond Table 1: each side branch also gets ``edge_side{k}_score``, a 1x1 32/1 conv (no
BN/ReLU) on its upsampled features, the side output that RCF-style deep supervision
puts a loss on (``edge_side_logits``).
"""
from __future__ import annotations

import torch
import torch.nn as nn

from .layers import ConvBlock, Upsample, add_stage, scaled


class EdgeBranch(nn.Module):
    """``Tensor[B, 128 w, H, W]`` (conv1_3a at 1/2) -> dict of
    ``logits`` ``Tensor[B, 1, H, W]``, ``side_logits`` (4 x ``Tensor[B, 1, H, W]``) and
    ``features`` (``conv_edge``, ``Tensor[B, 128 w, H, W]``, for the edge feature embedding).
    H, W must be multiples of 4 (the model pads its input for this)."""

    def __init__(self, width: float = 1.0, blocks=(3, 4, 6)):
        super().__init__()
        s = lambda c: scaled(c, width)  # noqa: E731
        self.max_pool1 = nn.MaxPool2d(3, stride=2, padding=1)
        self.stage_names = [
            add_stage(self, "conv2", blocks[0], s(128), 256, width),
            add_stage(self, "conv3", blocks[1], s(256), 512, width, stride=2),
            add_stage(self, "conv4", blocks[2], s(512), 1024, width, dilation=2),
        ]
        # Side inputs (Table 1 channels) and their upsampling factor to 1/2.
        sides = [(128, 1), (256, 2), (512, 4), (1024, 4)]
        for k, (cin, factor) in enumerate(sides, start=1):
            self.add_module(f"edge_side{k}_conv1", ConvBlock(s(cin), s(64)))
            self.add_module(f"edge_side{k}_conv2", ConvBlock(s(64), s(32)))
            if factor > 1:
                self.add_module(f"edge_side{k}_up", Upsample(factor))
            self.add_module(f"edge_side{k}_score", ConvBlock(s(32), 1, kernel=1, plain=True))
        self.conv_edge = ConvBlock(4 * s(32), s(128), kernel=1)
        self.edge_score = ConvBlock(s(128), 1, kernel=1, plain=True)
        self.edge_map = nn.Sigmoid()
        self.out_channels = s(128)

    def _side(self, k: int, x):
        x = getattr(self, f"edge_side{k}_conv2")(getattr(self, f"edge_side{k}_conv1")(x))
        up = getattr(self, f"edge_side{k}_up", None)
        x = x if up is None else up(x)
        return x, getattr(self, f"edge_side{k}_score")(x)

    def forward(self, conv1_3):
        taps = [conv1_3]
        x = self.max_pool1(conv1_3)
        for names in self.stage_names:
            for name in names:
                x = getattr(self, name)(x)
            taps.append(x)  # conv2_n, conv3_n, conv4_n
        sides = [self._side(k, t) for k, t in enumerate(taps, start=1)]
        features = self.conv_edge(torch.cat([f for f, _ in sides], dim=1))
        logits = self.edge_score(features)
        return {
            "logits": logits,
            "edge": self.edge_map(logits),
            "side_logits": [score for _, score in sides],
            "features": features,
        }
