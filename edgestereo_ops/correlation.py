"""1-D correlation (the stereo cost volume): function, nn.Module, and the fake and
autograd registrations of the dispatcher op ``edgestereo_ops::correlation1d``."""
from __future__ import annotations

import torch

from . import reference
from ._checks import (
    check_no_forward_ad,
    check_correlation_args,
    check_correlation_backward_args,
    check_correlation_params,
    correlation_shape,
    num_displacements,
)
from ._module import OpModule
from ._precision import autocast_inputs
from ._lib import _ops, native_runs, register_autocast, register_autograd, register_fake

__all__ = ["correlation1d", "Correlation1d"]


def correlation1d(
    left: torch.Tensor,
    right: torch.Tensor,
    max_disp: int,
    min_disp: int = 0,
    stride: int = 1,
    groups: int = 1,
) -> torch.Tensor:
    r"""1-D (horizontal) correlation of two feature maps: the cost volume of a stereo net.

    For displacements :math:`d_i = \text{min\_disp} + i \cdot \text{stride} \le
    \text{max\_disp}` (D of them), pixel x of ``left`` is compared with pixel
    :math:`x - d_i` of ``right``, the left-view disparity convention (a positive d
    looks to the left in the right image):

    .. math::
        \text{out}[b, i, y, x] = \frac{1}{C} \sum_{c=0}^{C-1}
            \text{left}[b, c, y, x] \cdot \text{right}[b, c, y, x - d_i]

    and 0 where :math:`x - d_i` falls outside :math:`[0, W)`. Output channel i holds
    displacement :math:`d_i`, in increasing order. The sum is normalised by the
    channel count (a mean, not a sum).

    With ``groups=G`` (C divisible by G), each group of C/G consecutive channels is
    correlated on its own, normalised by C/G, and the output is
    ``Tensor[B, G, D, H, W]`` (group-wise correlation, as in GwcNet).

    Differentiable in both inputs. Runs the native CPU kernel on CPU tensors and the
    pure-torch reference (same semantics) on other devices and where the compiled
    library did not load.

    Args:
        left: ``Tensor[B, C, H, W]``, float32, float64, bfloat16 or float16. Half types:
            computed and accumulated in float32 (the inputs converted exactly), each
            output and gradient element rounded once to nearest even to the inputs'
            dtype (the native kernels load half values into float32 registers and
            round each result once on store, so they agree with the reference to the
            float32 kernel's own tolerance). Under ``torch.autocast("cpu")``
            float32/half inputs run in bfloat16 and the output is bfloat16
            (:mod:`edgestereo_ops._precision`).
        right: ``Tensor[B, C, H, W]``, same shape, dtype and device as ``left``.
        max_disp: the largest displacement (inclusive).
        min_disp: the smallest displacement (may be negative).
        stride: step between displacements, >= 1.
        groups: number of channel groups, a divisor of C.

    Returns:
        ``Tensor[B, D, H, W]`` (``groups=1``) or ``Tensor[B, G, D, H, W]``.

    Example:
        >>> left, right = torch.randn(2, 1, 32, 4, 64).unbind(0)
        >>> correlation1d(left, right, max_disp=96).shape
        torch.Size([1, 97, 4, 64])
    """
    # Autocast first: it also reconciles a float32/half mix, as autocast ops do.
    left, right = autocast_inputs("correlation1d", (left, right))
    check_correlation_args(left, right, max_disp, min_disp, stride, groups)
    if not native_runs(left):
        return reference.correlation1d(left, right, max_disp, min_disp, stride, groups)
    check_no_forward_ad("correlation1d", left, right)
    out = _ops.correlation1d(left, right, max_disp, min_disp, stride, groups)
    return out.squeeze(1) if groups == 1 else out


class Correlation1d(OpModule):
    """:func:`correlation1d` as a module. ``Correlation1d(96)`` gives 97 channels;
    ``ops="reference"`` runs the pure-torch reference."""

    op = "correlation1d"

    def __init__(self, max_disp: int, min_disp: int = 0, stride: int = 1, groups: int = 1,
                 ops: str = "native"):
        super().__init__(ops)
        check_correlation_params(max_disp, min_disp, stride, groups)
        self.max_disp, self.min_disp, self.stride, self.groups = max_disp, min_disp, stride, groups

    @property
    def num_displacements(self) -> int:
        return num_displacements(self.max_disp, self.min_disp, self.stride)

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        return self.call(left, right, self.max_disp, self.min_disp, self.stride, self.groups)

    def extra_repr(self) -> str:
        return (
            f"max_disp={self.max_disp}, min_disp={self.min_disp}, stride={self.stride}, "
            f"groups={self.groups}" + self._ops_repr()
        )


# --- dispatcher registrations: fake (meta) kernels and autograd -------------------


@register_fake("correlation1d")
def _correlation1d_fake(left, right, max_disp, min_disp, stride, groups):
    check_correlation_args(left, right, max_disp, min_disp, stride, groups, op=True)
    return left.new_empty(correlation_shape(left, max_disp, min_disp, stride, groups))


@register_fake("correlation1d_backward")
def _correlation1d_backward_fake(
    grad_output, left, right, max_disp, min_disp, stride, groups, need_left, need_right
):
    check_correlation_backward_args(grad_output, left, right, max_disp, min_disp, stride, groups)
    grad_left = left.new_empty(left.shape) if need_left else left.new_empty((0,))
    grad_right = left.new_empty(left.shape) if need_right else left.new_empty((0,))
    return grad_left, grad_right


def _setup_context(ctx, inputs, output):
    left, right, max_disp, min_disp, stride, groups = inputs
    ctx.args = (max_disp, min_disp, stride, groups)
    # The gradient of left needs right and vice versa: keep only what is needed.
    need_left, need_right = ctx.needs_input_grad[0], ctx.needs_input_grad[1]
    ctx.save_for_backward(left if need_right else None, right if need_left else None)


def _backward(ctx, grad_output):
    left, right = ctx.saved_tensors
    need_left, need_right = ctx.needs_input_grad[0], ctx.needs_input_grad[1]
    # The kernel reads `left` only for grad_right and `right` only for grad_left; an
    # unsaved one is stood in for by the other (it then only supplies the shape).
    left = left if left is not None else right
    right = right if right is not None else left
    grad_left, grad_right = _ops.correlation1d_backward(
        grad_output, left, right, *ctx.args, need_left, need_right
    )
    return (
        grad_left if need_left else None,
        grad_right if need_right else None,
        None,
        None,
        None,
        None,
    )


register_autograd("correlation1d", _backward, _setup_context)
register_autocast("correlation1d")


# --- double backward: the backward op is differentiable too ----------------------
#
# grad_left = corrL(G, right) and grad_right = corrR(G, left) are bilinear, so the
# backward of the backward is again the forward op and the backward op (formulas in
# docs/second_order.md): with gg_left, gg_right the incoming gradients of grad_left and
# grad_right,
#   d/dG     = correlation1d(gg_left, right) + correlation1d(left, gg_right)
#   d/dleft  = corrL(G, gg_right),  d/dright = corrR(G, gg_left)   (one backward call).
# Every call is again differentiable: any order of derivative follows.


def _backward_setup_context(ctx, inputs, output):
    grad_output, left, right, max_disp, min_disp, stride, groups, need_left, need_right = inputs
    ctx.args = (max_disp, min_disp, stride, groups)
    ctx.need = (need_left, need_right)
    ctx.save_for_backward(grad_output, left, right)


def _backward_backward(ctx, gg_left, gg_right):
    grad_output, left, right = ctx.saved_tensors
    need_left, need_right = ctx.need
    # An output that was not computed (an empty placeholder) has no gradient; and only
    # then may its partner input be a stand-in (see _backward), which is never read.
    gg_left = gg_left if need_left else None
    gg_right = gg_right if need_right else None
    grad_grad = None
    if ctx.needs_input_grad[0]:
        if gg_left is not None:
            grad_grad = _ops.correlation1d(gg_left, right, *ctx.args)
        if gg_right is not None:
            term = _ops.correlation1d(left, gg_right, *ctx.args)
            grad_grad = term if grad_grad is None else grad_grad + term
    want_left = gg_right is not None and ctx.needs_input_grad[1]
    want_right = gg_left is not None and ctx.needs_input_grad[2]
    grad_left = grad_right = None
    if want_left or want_right:
        # The kernel reads `right` for grad_left and `left` for grad_right; a missing one
        # is stood in for by the other (shape only).
        a = gg_left if gg_left is not None else gg_right
        b = gg_right if gg_right is not None else gg_left
        grad_left, grad_right = _ops.correlation1d_backward(
            grad_output, a, b, *ctx.args, want_left, want_right
        )
    return (
        grad_grad,
        grad_left if want_left else None,
        grad_right if want_right else None,
        None, None, None, None, None, None,
    )


register_autograd("correlation1d_backward", _backward_backward, _backward_setup_context)
