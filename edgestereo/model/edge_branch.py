"""The edge branch (Table 1, "Edge Detection Sub-network"): left image only, on top of the shared stem.

``max_pool1`` then ResNet-50 stages 2-4 (``conv2_*`` at 1/4, ``conv3_*`` at 1/8 by a stride,
``conv4_*`` at 1/8 dilated by 2 instead of a stride). Four side branches, named after the layer
they start from as in Table 1 (``conv1_3``, ``conv2_3``, ``conv3_4``, ``conv4_6`` with the
full model's blocks; the last block of each stage in general, e.g. ``conv2_1`` in the tiny
preset)::

    {tap}_edge_1   3x3 conv block, in/64
    {tap}_edge     3x3 conv block, 64/32
    {tap}_edge_i   bilinear interpolation to 1/2 (x2 for conv2, x4 for conv3 and conv4;
                   the conv1_3 side is already at 1/2 and has none)

then ``conv_edge`` 1x1 128/128 on their concatenation (4 x 32 channels, in that order),
``edge_score`` 1x1 128/1 (no BN/ReLU) and ``edge_map``, its sigmoid.

Beyond Table 1: each side branch also gets ``{tap}_edge_score``, a 1x1 32/1 conv (no BN/ReLU)
on its interpolated features, the side output that RCF-style deep supervision puts a loss on
(``side_logits``).

Checkpoints written before the Table 1 names (``edge_side{k}_conv1``, ``edge_side{k}_conv2``,
``edge_side{k}_score`` for side k = 1..4) still load: :meth:`EdgeBranch._load_from_state_dict`
renames those keys.
"""
from __future__ import annotations

import torch
import torch.nn as nn

from .layers import ConvBlock, Upsample, add_stage, scaled

# Side inputs (Table 1 channels) and their interpolation factor to 1/2, side 1 first.
SIDES = ((128, 1), (256, 2), (512, 4), (1024, 4))


def side_layer_names(tap: str) -> dict[str, str]:
    """The layers of the side branch on layer ``tap`` (Table 1's names, plus our score)."""
    return {"conv1": f"{tap}_edge_1", "conv2": f"{tap}_edge", "interp": f"{tap}_edge_i",
            "score": f"{tap}_edge_score"}


class EdgeBranch(nn.Module):
    """``Tensor[B, C, H, W]`` (the stem's output at 1/2, ``C = in_channels``) -> dict of
    ``logits`` ``Tensor[B, 1, H, W]``, ``side_logits`` (4 x ``Tensor[B, 1, H, W]``) and
    ``features`` (``conv_edge``, ``Tensor[B, 128 w, H, W]``, for the edge feature embedding).
    H, W must be multiples of 4 (the model pads its input for this). ``stem_tap`` names the
    stem's last layer (``conv1_3`` for Table 1's stem), the first side branch's input."""

    def __init__(self, width: float = 1.0, blocks=(3, 4, 6), in_channels: int | None = None,
                 stem_tap: str = "conv1_3"):
        super().__init__()
        s = lambda c: scaled(c, width)  # noqa: E731
        cin = s(128) if in_channels is None else in_channels
        self.max_pool1 = nn.MaxPool2d(3, stride=2, padding=1)
        self.stage_names = [
            add_stage(self, "conv2", blocks[0], cin, 256, width),
            add_stage(self, "conv3", blocks[1], s(256), 512, width, stride=2),
            add_stage(self, "conv4", blocks[2], s(512), 1024, width, dilation=2),
        ]
        self.taps = [stem_tap] + [names[-1] for names in self.stage_names]
        self.sides = [side_layer_names(t) for t in self.taps]
        side_in = [cin] + [s(c) for c, _ in SIDES[1:]]
        for names, c, (_, factor) in zip(self.sides, side_in, SIDES):
            self.add_module(names["conv1"], ConvBlock(c, s(64)))
            self.add_module(names["conv2"], ConvBlock(s(64), s(32)))
            if factor > 1:
                self.add_module(names["interp"], Upsample(factor))
            self.add_module(names["score"], ConvBlock(s(32), 1, kernel=1, plain=True))
        self.conv_edge = ConvBlock(4 * s(32), s(128), kernel=1)
        self.edge_score = ConvBlock(s(128), 1, kernel=1, plain=True)
        self.edge_map = nn.Sigmoid()
        self.out_channels = s(128)

    def _side(self, names: dict, x):
        x = getattr(self, names["conv2"])(getattr(self, names["conv1"])(x))
        interp = getattr(self, names["interp"], None)
        x = x if interp is None else interp(x)
        return x, getattr(self, names["score"])(x)

    def forward(self, stem_out):
        taps = [stem_out]
        x = self.max_pool1(stem_out)
        for names in self.stage_names:
            for name in names:
                x = getattr(self, name)(x)
            taps.append(x)  # conv2_n, conv3_n, conv4_n
        sides = [self._side(names, t) for names, t in zip(self.sides, taps)]
        features = self.conv_edge(torch.cat([f for f, _ in sides], dim=1))
        logits = self.edge_score(features)
        return {
            "logits": logits,
            "edge": self.edge_map(logits),
            "side_logits": [score for _, score in sides],
            "features": features,
        }

    def legacy_names(self) -> dict[str, str]:
        """Old layer name -> Table 1 name, for checkpoints written before the renaming."""
        old = {}
        for k, names in enumerate(self.sides, start=1):
            old.update({f"edge_side{k}_conv1": names["conv1"], f"edge_side{k}_conv2": names["conv2"],
                        f"edge_side{k}_score": names["score"]})
        return old

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # Rename the old side-branch keys in place before the default loader looks for ours.
        for old, new in self.legacy_names().items():
            for key in [k for k in state_dict if k.startswith(f"{prefix}{old}.")]:
                renamed = f"{prefix}{new}." + key[len(prefix) + len(old) + 1:]
                if renamed not in state_dict:
                    state_dict[renamed] = state_dict.pop(key)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)
