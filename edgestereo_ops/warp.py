"""Horizontal disparity warping: function, nn.Module, and the fake and autograd
registrations of the dispatcher op ``edgestereo_ops::disparity_warp``."""
from __future__ import annotations

import torch
from torch import nn

from . import reference
from ._checks import PADDING_MODES, check_warp_args
from ._lib import _ops

__all__ = ["disparity_warp", "DisparityWarp"]


def disparity_warp(
    features: torch.Tensor,
    disparity: torch.Tensor,
    padding_mode: str = "zeros",
    return_mask: bool = False,
):
    r"""Warps each row of ``features`` by ``disparity`` with linear interpolation along x.

    With :math:`x_s = x - \text{disparity}[b, 0, y, x]` (a positive disparity looks to
    the left, the left-view convention: warping right-image features by the left
    disparity gives left-view features), :math:`x_0 = \lfloor x_s \rfloor` and
    :math:`w = x_s - x_0`:

    .. math::
        \text{out}[b, c, y, x] = (1 - w)\, F[b, c, y, x_0] + w\, F[b, c, y, x_0 + 1]

    - ``padding_mode="zeros"``: a tap outside :math:`[0, W)` contributes 0, so a sample
      half outside the row fades out;
    - ``padding_mode="border"``: :math:`x_s` is first clamped to :math:`[0, W - 1]`
      (a finite 1e30 gives the border value).

    These are exactly ``grid_sample(features, grid, mode="bilinear",
    align_corners=True, padding_mode=...)`` with the grid built from :math:`x_s` and the
    exact row :math:`y`, at half the work and without the normalisation.

    A non-finite disparity (NaN, +-inf) samples nothing, in both modes: output 0,
    gradients 0, mask 0. No disparity value, however large, becomes an index outside
    the row: validity is tested in floating point before any integer conversion.

    Gradients: to ``features``, a scatter of ``grad * (1 - w)`` and ``grad * w`` to the
    two taps along the row; to ``disparity``, minus the slope between the taps,
    :math:`-\sum_c \text{grad}[c] \cdot (F'[x_0 + 1] - F'[x_0])` with :math:`F'` zero
    outside the row. It is 0 where no tap is inside, and in ``"border"`` mode wherever
    the position is clamped, the borders :math:`x_s = 0` and :math:`x_s = W - 1`
    included (as in grid_sample). At integer :math:`x_s` the slope jumps; the value
    used there is the one-sided slope to the right (that of :math:`x_0 = x_s`).

    Args:
        features: ``Tensor[B, C, H, W]``, float32 or float64.
        disparity: ``Tensor[B, 1, H, W]`` or ``Tensor[B, H, W]``, same dtype and device.
        padding_mode: ``"zeros"`` or ``"border"``.
        return_mask: also return the validity mask.

    Returns:
        ``Tensor[B, C, H, W]``; with ``return_mask=True`` also the mask
        ``Tensor[B, 1, H, W]`` (same dtype, not differentiable): 1 where the sample
        position is finite and within :math:`[0, W - 1]` after the clamping of
        ``"border"`` mode (so both taps with nonzero weight are inside the row),
        else 0. In ``"border"`` mode it is 0 only for non-finite disparities.

    Runs the native CPU kernel on CPU tensors and the pure-torch reference (same
    semantics) on other devices.

    Example:
        >>> feats = torch.arange(5.0).view(1, 1, 1, 5)
        >>> disparity_warp(feats, torch.full((1, 1, 5), 1.5))
        tensor([[[[0.0000, 0.0000, 0.5000, 1.5000, 2.5000]]]])
    """
    disparity4 = check_warp_args(features, disparity, padding_mode)
    if not isinstance(return_mask, bool):
        raise TypeError(f"return_mask: expected a bool, got {type(return_mask).__name__}")
    if features.device.type != "cpu":
        return reference.disparity_warp(features, disparity4, padding_mode, return_mask)
    out, mask = _ops.disparity_warp(features, disparity4, padding_mode, return_mask)
    return (out, mask) if return_mask else out


class DisparityWarp(nn.Module):
    """:func:`disparity_warp` as a module: ``DisparityWarp("border")(features, disparity)``."""

    def __init__(self, padding_mode: str = "zeros"):
        super().__init__()
        if padding_mode not in PADDING_MODES:
            raise ValueError(f"padding_mode: expected one of {PADDING_MODES}, got {padding_mode!r}")
        self.padding_mode = padding_mode

    def forward(self, features: torch.Tensor, disparity: torch.Tensor, return_mask: bool = False):
        return disparity_warp(features, disparity, self.padding_mode, return_mask)

    def extra_repr(self) -> str:
        return f"padding_mode={self.padding_mode!r}"


# --- dispatcher registrations: fake (meta) kernels and autograd -------------------


def _check_fake(features, disparity, padding_mode):
    torch._check(features.dim() == 4, lambda: "features: expected a 4-D tensor [B, C, H, W]")
    torch._check(disparity.dim() == 4, lambda: "disparity: expected a 4-D tensor [B, 1, H, W]")
    b, _, h, w = features.shape
    torch._check(
        disparity.shape[0] == b and disparity.shape[1] == 1
        and disparity.shape[2] == h and disparity.shape[3] == w,
        lambda: "disparity: expected shape [B, 1, H, W] matching features",
    )
    torch._check(features.dtype == disparity.dtype, lambda: "disparity: expected the dtype of features")
    torch._check(padding_mode in PADDING_MODES, lambda: "padding_mode: expected 'zeros' or 'border'")


@torch.library.register_fake("edgestereo_ops::disparity_warp")
def _disparity_warp_fake(features, disparity, padding_mode, return_mask):
    _check_fake(features, disparity, padding_mode)
    b, c, h, w = features.shape
    mask = features.new_empty((b, 1, h, w)) if return_mask else features.new_empty((0,))
    return features.new_empty((b, c, h, w)), mask


@torch.library.register_fake("edgestereo_ops::disparity_warp_backward")
def _disparity_warp_backward_fake(
    grad_output, features, disparity, padding_mode, need_features, need_disparity
):
    _check_fake(features, disparity, padding_mode)
    torch._check(grad_output.shape == features.shape, lambda: "grad_output: expected the shape of features")
    grad_features = features.new_empty(features.shape) if need_features else features.new_empty((0,))
    grad_disparity = disparity.new_empty(disparity.shape) if need_disparity else features.new_empty((0,))
    return grad_features, grad_disparity


def _setup_context(ctx, inputs, output):
    features, disparity, padding_mode, _ = inputs
    ctx.padding_mode = padding_mode
    ctx.mark_non_differentiable(output[1])
    # The feature values are only needed for the disparity gradient.
    need_disparity = ctx.needs_input_grad[1]
    ctx.features_shape = features.shape
    ctx.save_for_backward(features if need_disparity else None, disparity)


def _backward(ctx, grad_output, _grad_mask):
    features, disparity = ctx.saved_tensors
    need_features, need_disparity = ctx.needs_input_grad[0], ctx.needs_input_grad[1]
    if features is None:
        # The kernel only reads the shape then: a zero-stride stand-in, no memory.
        features = disparity.new_zeros(()).expand(ctx.features_shape)
    grad_features, grad_disparity = _ops.disparity_warp_backward(
        grad_output, features, disparity, ctx.padding_mode, need_features, need_disparity
    )
    return (
        grad_features if need_features else None,
        grad_disparity if need_disparity else None,
        None,
        None,
    )


torch.library.register_autograd(
    "edgestereo_ops::disparity_warp", _backward, setup_context=_setup_context
)
