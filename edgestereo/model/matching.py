"""Matching module and edge feature embedding (Table 1), producing the hybrid feature at 1/4.

``conv_trans`` 3x3 128/128 on conv1_3a/b (one module for both streams: the correlation
compares the two views in one feature space, so they must go through the same map);
``corr_1d`` = Corr_1d(conv_trans_a, conv_trans_b) over displacements 0..max_disp at 1/2
(97 channels for max_disp = 96); ``pool_corr`` 3x3 stride 2 on concat(conv_trans_a,
corr_1d) (225 channels, 1/4); ``conv_edge_trans`` 3x3 stride 2 128/64 on conv_edge (1/4);
``hybrid_feature`` = concat(pool_corr, conv_edge_trans) (289 channels; 225 without the
edge feature embedding, ``embed_edge=False``).

``pool_corr`` is an average pool (the paper does not say which): averaging a cost volume
over a 3x3 window is box-filter cost aggregation, which keeps the mean matching score
of each displacement and passes gradient to all nine pixels, where a max pool would
keep one noisy extreme per window (and feed gradient to one pixel in nine). Border
windows average only the pixels inside the image (``count_include_pad=False``), so
the borders of the cost volume are not darkened.

``norm="cosine"`` [ours] correlates the features divided by their norm over channels, so
``corr_1d`` holds cosine similarities in [-1, 1] (the paper's is the plain dot product, "none").
A dot product rewards large features at every displacement alike; in short CPU training the
network learned features whose raw volume no longer picked the match (docs/training_small.md,
"What the network learned to match"). ``forward(..., return_volume=True)`` also returns
``corr_1d``, for a loss on the volume itself (:class:`edgestereo.losses.VolumeLoss`).

:func:`volume_prior` [ours] reads a disparity out of a cosine volume (a soft argmax after box
aggregation); with ``EdgeStereo(coarse_prior=True)`` the coarse head regresses a residual over
it instead of the whole disparity. Why: in short CPU runs the encoder-decoder did not learn to
find the volume's maximum (docs/training_small.md); the soft argmax is that readout, trained
through the volume loss and the disparity losses alike.
"""
from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from edgestereo_ops import Correlation1d

from .layers import Concat, ConvBlock, scaled


PRIOR_TEMPERATURE = 10.0  # softmax(10 cos): cosines lie in [-1, 1]; the VolumeLoss default alike


def volume_prior(volume: torch.Tensor, scale: int) -> torch.Tensor:
    """Soft-argmax disparity of a cosine volume at 1/2, ``Tensor[B, D, H, W]`` (channel k:
    displacement k), at scale 1/``scale`` (2, 4 or 8), in pixels of that scale:
    ``Tensor[B, 1, H / (scale / 2), W / (scale / 2)]``. Each halving is ``pool_corr``'s 3x3
    average (stride 2, the model's grid), so at 1/4 and 1/8 the scores are box-aggregated first;
    then ``sum_k k softmax(t s)_k`` with ``t`` = :data:`PRIOR_TEMPERATURE`, scaled to 1/``scale``."""
    x = volume
    for _ in range(scale.bit_length() - 2):  # 2 -> 0 halvings, 4 -> 1, 8 -> 2
        x = F.avg_pool2d(x, 3, stride=2, padding=1, count_include_pad=False)
    k = torch.arange(x.shape[1], dtype=x.dtype, device=x.device).view(1, -1, 1, 1)
    expected = (torch.softmax(PRIOR_TEMPERATURE * x, dim=1) * k).sum(1, keepdim=True)
    return expected * (2.0 / scale)


class MatchingModule(nn.Module):
    """``conv1_3`` of both streams ``Tensor[2B, 128 w, H, W]`` (left images first) and, with
    the edge feature embedding (``use_edge``), ``conv_edge`` ``Tensor[B, 128 w, H, W]`` ->
    ``hybrid_feature`` ``Tensor[B, out_channels, H / 2, W / 2]`` (H, W even). ``in_channels``:
    the stem's channels (default ``128 w``, Table 1's)."""

    def __init__(self, ops: str, max_disp: int = 96, use_edge: bool = True,
                 width: float = 1.0, in_channels: int | None = None, norm: str = "none"):
        super().__init__()
        self.norm = norm
        s = lambda c: scaled(c, width)  # noqa: E731
        self.conv_trans = ConvBlock(s(128) if in_channels is None else in_channels, s(128))
        self.corr_1d = Correlation1d(max_disp, ops=ops)
        self.pool_corr = nn.AvgPool2d(3, stride=2, padding=1, count_include_pad=False)
        self.use_edge = use_edge
        if use_edge:
            self.conv_edge_trans = ConvBlock(s(128), s(64), stride=2)
        self.hybrid_feature = Concat()
        self.out_channels = s(128) + self.corr_1d.num_displacements + (s(64) if use_edge else 0)

    def _volume(self, trans):
        if self.norm == "cosine":
            # corr_1d averages over channels: unit vectors times sqrt(C) give the cosine.
            trans = F.normalize(trans, dim=1, eps=1e-6) * math.sqrt(trans.shape[1])
        a, b = trans.chunk(2)
        return self.corr_1d(a, b)

    def forward(self, conv1_3, conv_edge=None, return_volume: bool = False):
        trans = self.conv_trans(conv1_3)
        corr = self._volume(trans)
        trans_a = trans[: trans.shape[0] // 2]  # the left images' features
        pooled = self.pool_corr(torch.cat([trans_a, corr], dim=1))
        if self.use_edge:
            hybrid = self.hybrid_feature(pooled, self.conv_edge_trans(conv_edge))
        else:
            hybrid = self.hybrid_feature(pooled)
        return (hybrid, corr) if return_volume else hybrid
