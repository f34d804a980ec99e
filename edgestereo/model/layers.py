"""Building blocks named in Table 1: conv/deconv blocks, bottlenecks, resizing. (The two
ops, Corr_1d and the warp, are the modules of :mod:`edgestereo_ops`.)

Grid convention (used by every resize in the model): a stride-2 3x3 convolution with
padding 1 centres output pixel ``i`` on input pixel ``2 i``, and the 3x3 stride-2
transposed convolution puts its centre tap of input ``i`` on output ``2 i``. So pixel
``i`` at scale 1/s sits on input pixel ``s i``, and :func:`upsample` interpolates with
exactly that mapping (``x_coarse = x_fine / s``) instead of ``F.interpolate``'s
half-pixel grid, which would shift every upsampled disparity by a quarter pixel.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F



def scaled(channels: int, width: float) -> int:
    """A Table 1 channel count scaled by ``width``, never below 1."""
    return max(1, int(round(channels * width)))


class ConvBlock(nn.Sequential):
    """Table 1 "Conv": conv k x k (+ BatchNorm + ReLU unless ``plain``). ``Tensor[B, C, H, W]
    -> Tensor[B, C', H / stride, W / stride]`` (H, W even when stride is 2)."""

    def __init__(self, cin, cout, kernel=3, stride=1, dilation=1, plain=False):
        pad = dilation * (kernel // 2)
        # BatchNorm makes the conv bias redundant; plain (output) layers keep theirs.
        layers = [nn.Conv2d(cin, cout, kernel, stride, pad, dilation, bias=plain)]
        if not plain:
            layers += [nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]
        super().__init__(*layers)


class DeconvBlock(nn.Sequential):
    """Table 1 "Deconv": transposed conv 3x3 stride 2 + BatchNorm + ReLU, exactly 2x:
    ``Tensor[B, C, H, W] -> Tensor[B, C', 2 H, 2 W]``."""

    def __init__(self, cin, cout):
        super().__init__(
            nn.ConvTranspose2d(cin, cout, 3, stride=2, padding=1, output_padding=1, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
        )


class Bottleneck(nn.Module):
    """ResNet-50 bottleneck: 1x1 (cin -> mid), 3x3 (stride, dilation), 1x1 (mid -> cout), with a
    projection shortcut when the shape changes. The stride sits on the 3x3 so that the
    block follows the same pixel grid as every other stride-2 layer.
    ``Tensor[B, cin, H, W] -> Tensor[B, cout, H / stride, W / stride]``."""

    def __init__(self, cin, cout, mid, stride=1, dilation=1):
        super().__init__()
        self.conv1 = ConvBlock(cin, mid, kernel=1)
        self.conv2 = ConvBlock(mid, mid, kernel=3, stride=stride, dilation=dilation)
        self.conv3 = nn.Sequential(nn.Conv2d(mid, cout, 1, bias=False), nn.BatchNorm2d(cout))
        self.shortcut = None
        if cin != cout or stride != 1:
            self.shortcut = nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm2d(cout)
            )

    def forward(self, x):
        identity = x if self.shortcut is None else self.shortcut(x)
        return F.relu(self.conv3(self.conv2(self.conv1(x))) + identity)


def add_stage(container: nn.Module, prefix: str, n: int, cin: int, cout: int, width: float,
              stride: int = 1, dilation: int = 1) -> list[str]:
    """Adds bottlenecks ``{prefix}_1 .. {prefix}_n`` (Table 1 names) to ``container``.

    ``cin`` is the actual input channel count, ``cout`` the Table 1 output count (scaled
    here, and its bottleneck width ``cout / 4``); the first block changes the shape.
    Returns the names in order.
    """
    names = []
    mid = scaled(cout // 4, width)
    for i in range(n):
        name = f"{prefix}_{i + 1}"
        block_in = cin if i == 0 else scaled(cout, width)
        container.add_module(name, Bottleneck(block_in, scaled(cout, width), mid,
                                              stride if i == 0 else 1, dilation))
        names.append(name)
    return names


def upsample(x: torch.Tensor, factor: int) -> torch.Tensor:
    """Bilinear ``Tensor[B, C, H, W] -> Tensor[B, C, factor H, factor W]`` on the model's grid:
    fine pixel ``k`` samples coarse position ``k / factor``; past the last coarse pixel
    (the last ``factor - 1`` fine pixels) the edge value is held."""
    if factor == 1:
        return x
    h, w = x.shape[-2:]
    y = F.interpolate(x, size=((h - 1) * factor + 1, (w - 1) * factor + 1),
                      mode="bilinear", align_corners=True)
    return F.pad(y, (0, factor - 1, 0, factor - 1), mode="replicate")


class Upsample(nn.Module):
    """:func:`upsample` as a module; ``disparity=True`` also multiplies the values by the
    factor (a disparity is measured in pixels of its own scale)."""

    def __init__(self, factor: int, disparity: bool = False):
        super().__init__()
        self.factor = factor
        self.disparity = disparity

    def forward(self, x):
        y = upsample(x, self.factor)
        return y * self.factor if self.disparity else y

    def extra_repr(self):
        return f"factor={self.factor}, disparity={self.disparity}"


class Concat(nn.Module):
    """Channel concatenation, a module so that Table 1's concat rows can be hooked."""

    def forward(self, *xs):
        return torch.cat(xs, dim=1)


class Add(nn.Module):
    """Sum of two tensors (``disp_s = up_disp + disp_res_s``), hookable like :class:`Concat`."""

    def forward(self, a, b):
        return a + b
