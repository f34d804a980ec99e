"""Horizontal disparity warping: function, nn.Module, and the fake and autograd
registrations of the dispatcher op ``edgestereo_ops::disparity_warp``."""
from __future__ import annotations

import torch

from . import reference
from ._checks import (
    check_bool,
    check_no_forward_ad,
    check_padding_mode,
    check_warp_args,
    check_warp_backward_args,
)
from ._module import OpModule
from ._precision import autocast_inputs
from ._lib import _ops, native_runs, register_autocast, register_autograd, register_fake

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
        features: ``Tensor[B, C, H, W]``, float32, float64, bfloat16 or float16. Half
            types: computed in float32 (the inputs converted exactly), each output and
            gradient element rounded once to nearest even to the inputs' dtype (the
            native kernels load half values into float32 registers and round each
            result once on store: bitwise the float32 kernel's result on the converted
            inputs, rounded). Under ``torch.autocast("cpu")`` float32/half inputs run
            in bfloat16 and the outputs are bfloat16 (:mod:`edgestereo_ops._precision`).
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
    semantics) on other devices and where the compiled library did not load.

    Example:
        >>> feats = torch.arange(5.0).view(1, 1, 1, 5)
        >>> disparity_warp(feats, torch.full((1, 1, 5), 1.5))
        tensor([[[[0.0000, 0.0000, 0.5000, 1.5000, 2.5000]]]])
    """
    # Autocast first: it also reconciles a float32/half mix, as autocast ops do.
    features, disparity = autocast_inputs("disparity_warp", (features, disparity))
    disparity4 = check_warp_args(features, disparity, padding_mode)
    check_bool("return_mask", return_mask)
    if not native_runs(features):
        return reference.disparity_warp(features, disparity4, padding_mode, return_mask)
    check_no_forward_ad("disparity_warp", features, disparity4)
    out, mask = _ops.disparity_warp(features, disparity4, padding_mode, return_mask)
    return (out, mask) if return_mask else out


class DisparityWarp(OpModule):
    """:func:`disparity_warp` as a module: ``DisparityWarp("border")(features, disparity)``;
    ``ops="reference"`` runs the pure-torch reference."""

    op = "disparity_warp"

    def __init__(self, padding_mode: str = "zeros", ops: str = "native"):
        super().__init__(ops)
        self.padding_mode = check_padding_mode(padding_mode)

    def forward(self, features: torch.Tensor, disparity: torch.Tensor, return_mask: bool = False):
        return self.call(features, disparity, self.padding_mode, return_mask)

    def extra_repr(self) -> str:
        return f"padding_mode={self.padding_mode!r}" + self._ops_repr()


# --- dispatcher registrations: fake (meta) kernels and autograd -------------------


@register_fake("disparity_warp")
def _disparity_warp_fake(features, disparity, padding_mode, return_mask):
    check_warp_args(features, disparity, padding_mode, op=True)
    b, c, h, w = features.shape
    mask = features.new_empty((b, 1, h, w)) if return_mask else features.new_empty((0,))
    return features.new_empty((b, c, h, w)), mask


@register_fake("disparity_warp_backward")
def _disparity_warp_backward_fake(
    grad_output, features, disparity, padding_mode, need_features, need_disparity
):
    check_warp_backward_args(grad_output, features, disparity, padding_mode)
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


register_autograd("disparity_warp", _backward, _setup_context)
register_autocast("disparity_warp")


# --- double backward: through the reference -----------------------------------------
#
# The backward op is differentiated through the reference's autograd (torch.func.vjp of
# its vjp): the exact second-order terms of docs/second_order.md, at the reference's
# speed, and differentiable again (any order). The first order stays the kernel's.


def _backward_setup_context(ctx, inputs, output):
    grad_output, features, disparity, padding_mode, need_features, need_disparity = inputs
    ctx.padding_mode = padding_mode
    ctx.need = (need_features, need_disparity)
    ctx.save_for_backward(grad_output, features, disparity)


def _backward_backward(ctx, gg_features, gg_disparity):
    grad_output, features, disparity = ctx.saved_tensors
    need_features, need_disparity = ctx.need

    def first_order(grad, f, d):
        _, pull = torch.func.vjp(lambda f, d: reference.disparity_warp(f, d, ctx.padding_mode), f, d)
        return pull(grad)

    # An output that was not computed (an empty placeholder) contributes nothing.
    gg = (gg_features if need_features else torch.zeros_like(features),
          gg_disparity if need_disparity else torch.zeros_like(disparity))
    _, pull = torch.func.vjp(first_order, grad_output, features, disparity)
    grad_grad, grad_features, grad_disparity = pull(gg)
    # Without need_disparity `features` may be a stand-in (see _backward): nothing of
    # what was computed depends on its values then.
    return (grad_grad, grad_features if need_disparity else None, grad_disparity, None, None, None)


register_autograd("disparity_warp_backward", _backward_backward, _backward_setup_context)
