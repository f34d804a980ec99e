"""Pure-torch reference versions of the three ops.

Written for clarity, not speed: they are the oracle every kernel is tested against,
the fallback on devices without a kernel (CUDA, MPS), and the ``ops="reference"``
backend of the ``edgestereo`` model. Semantics, argument checks and error messages
are the same as those of the native ops in :mod:`edgestereo_ops`; the formulas are
documented there.

Half precision (bfloat16, float16): the inputs are converted (exactly) to float32, the
op runs in float32 (float32 accumulation), and each element of the output, and through
autograd of each gradient, is rounded once, to nearest even, to the inputs' dtype: the
rounding contract of :mod:`edgestereo_ops._precision`, which the native path keeps. Under
``torch.autocast("cpu")`` the inputs are first cast as that module says (bfloat16 for
correlation and warping, float32 for the smoothness loss).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from ._checks import (
    check_correlation_args,
    check_smoothness_args,
    check_warp_args,
)
from ._precision import HALF_DTYPES, autocast_inputs

__all__ = ["correlation1d", "disparity_warp", "edge_aware_smoothness"]


def correlation1d(
    left: torch.Tensor,
    right: torch.Tensor,
    max_disp: int,
    min_disp: int = 0,
    stride: int = 1,
    groups: int = 1,
) -> torch.Tensor:
    """out[b, (g,) i, y, x] = mean_c left[b, c, y, x] * right[b, c, y, x - d_i], 0 off the row."""
    left, right = autocast_inputs("correlation1d", (left, right))
    check_correlation_args(left, right, max_disp, min_disp, stride, groups)
    if left.dtype in HALF_DTYPES:
        with _no_autocast():
            return _rounded(correlation1d(left.float(), right.float(), max_disp, min_disp, stride, groups), left.dtype)
    b, c, h, w = left.shape
    lg = left.reshape(b, groups, c // groups, h, w)
    rg = right.reshape(b, groups, c // groups, h, w)
    planes = []
    for d in range(min_disp, max_disp + 1, stride):
        # Pixels x whose partner x - d lies inside [0, W).
        lo, hi = max(d, 0), min(w, w + d)
        if lo < hi:
            prod = (lg[..., lo:hi] * rg[..., lo - d : hi - d]).mean(dim=2)
            planes.append(F.pad(prod, (lo, w - hi)))
        else:
            planes.append(left.new_zeros(b, groups, h, w))
    out = torch.stack(planes, dim=2)  # [B, G, D, H, W]
    return out[:, 0] if groups == 1 else out


def disparity_warp(
    features: torch.Tensor,
    disparity: torch.Tensor,
    padding_mode: str = "zeros",
    return_mask: bool = False,
):
    """Linear interpolation of each row of ``features`` at x - disparity (a gather)."""
    features, disparity = autocast_inputs("disparity_warp", (features, disparity))
    disparity = check_warp_args(features, disparity, padding_mode)
    if features.dtype in HALF_DTYPES:
        with _no_autocast():
            result = disparity_warp(features.float(), disparity.float(), padding_mode, return_mask)
        return _rounded(result, features.dtype)
    b, c, h, w = features.shape
    x = torch.arange(w, dtype=features.dtype, device=features.device).view(1, 1, 1, w)
    xs = x - disparity  # [B, 1, H, W]
    finite = torch.isfinite(xs)
    if padding_mode == "border":
        # Clamped positions pass no gradient, and neither do the borders themselves
        # (as in grid_sample; torch.clamp would pass one at xs == 0 and xs == W - 1).
        inside = (xs > 0) & (xs < w - 1)
        xs = torch.where(inside, xs, xs.detach().clamp(0, max(w - 1, 0)))
    # A non-finite or far-away position must never become an index: park it two
    # pixels off the row, where both taps are invalid (its gradient is 0 there).
    xs = torch.where(finite, xs, torch.full_like(xs, -2.0)).clamp(-2.0, w + 1.0)
    x0f = torch.floor(xs)
    wgt = xs - x0f
    x0 = x0f.long()
    x1 = x0 + 1
    v0 = (x0 >= 0) & (x0 < w)
    v1 = (x1 >= 0) & (x1 < w)
    if w > 0:
        f0 = torch.gather(features, 3, x0.clamp(0, w - 1).expand(b, c, h, w))
        f1 = torch.gather(features, 3, x1.clamp(0, w - 1).expand(b, c, h, w))
        out = (1 - wgt) * f0 * v0 + wgt * f1 * v1
    else:
        out = features.clone()
    if not return_mask:
        return out
    mask = finite & (xs >= 0) & (xs <= w - 1)
    return out, mask.to(features.dtype)


def edge_aware_smoothness(
    disparity: torch.Tensor,
    edge: torch.Tensor,
    beta: float = 2.0,
    mask: torch.Tensor | None = None,
    reduction: str = "mean",
) -> torch.Tensor:
    """(1/N) sum |dx d| exp(-beta |dx E|) + |dy d| exp(-beta |dy E|) over terms inside the image."""
    disparity, edge = autocast_inputs("edge_aware_smoothness", (disparity, edge))
    check_smoothness_args(disparity, edge, beta, mask, reduction)
    if disparity.dtype in HALF_DTYPES:
        with _no_autocast():
            return _rounded(edge_aware_smoothness(disparity.float(), edge.float(), beta, mask, reduction), disparity.dtype)
    ddx = disparity[..., :, 1:] - disparity[..., :, :-1]
    dex = edge[..., :, 1:] - edge[..., :, :-1]
    ddy = disparity[..., 1:, :] - disparity[..., :-1, :]
    dey = edge[..., 1:, :] - edge[..., :-1, :]
    if mask is not None:
        valid = mask.bool()
        vx = valid[..., :, 1:] & valid[..., :, :-1]
        vy = valid[..., 1:, :] & valid[..., :-1, :]
        # Masked-out differences are zeroed before abs/exp as well as the terms
        # after: a single torch.where keeps an invalid pixel's NaN out of the loss
        # but not out of the gradient (0 * NaN in the backward of abs and exp).
        ddx, dex = torch.where(vx, ddx, 0.0), torch.where(vx, dex, 0.0)
        ddy, dey = torch.where(vy, ddy, 0.0), torch.where(vy, dey, 0.0)
    tx = ddx.abs() * torch.exp(-beta * dex.abs())
    ty = ddy.abs() * torch.exp(-beta * dey.abs())
    if mask is not None:
        # Masked-out terms do not exist (also when beta = inf makes them 0 * NaN).
        tx = torch.where(vx, tx, torch.zeros_like(tx))
        ty = torch.where(vy, ty, torch.zeros_like(ty))
    # Per pixel: its x-term (to the right neighbour) plus its y-term (to the one below).
    per_pixel = F.pad(tx, (0, 1)) + F.pad(ty, (0, 0, 0, 1))
    if reduction == "none":
        return per_pixel
    total = per_pixel.sum()
    if reduction == "sum":
        return total
    n = valid.sum() if mask is not None else disparity.numel()
    if mask is not None:
        # An all-invalid mask gives 0, not 0/0.
        return total / n.clamp(min=1).to(total.dtype)
    return total / max(n, 1)


def _no_autocast():
    """The float32 computation of a half input runs as float32, also inside an autocast
    region (which would cast its inputs back to the op's autocast dtype)."""
    return torch.autocast("cpu", enabled=False)


def _rounded(result, dtype):
    """A float32 result (a tensor or a tuple of them) rounded once to ``dtype``; autograd
    through ``.to`` converts the incoming gradient exactly and rounds the outgoing one."""
    if isinstance(result, tuple):
        return tuple(t.to(dtype) for t in result)
    return result.to(dtype)
