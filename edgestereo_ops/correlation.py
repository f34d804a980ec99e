"""1-D correlation (the stereo cost volume): function, nn.Module, and the fake and
autograd registrations of the dispatcher op ``edgestereo_ops::correlation1d``."""
from __future__ import annotations

import torch
from torch import nn

from . import reference
from ._checks import check_correlation_args, check_int, num_displacements
from ._lib import _ops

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
    pure-torch reference (same semantics) on other devices.

    Args:
        left: ``Tensor[B, C, H, W]``, float32 or float64.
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
    check_correlation_args(left, right, max_disp, min_disp, stride, groups)
    if left.device.type != "cpu":
        return reference.correlation1d(left, right, max_disp, min_disp, stride, groups)
    out = _ops.correlation1d(left, right, max_disp, min_disp, stride, groups)
    return out.squeeze(1) if groups == 1 else out


class Correlation1d(nn.Module):
    """:func:`correlation1d` as a module. ``Correlation1d(96)`` gives 97 channels."""

    def __init__(self, max_disp: int, min_disp: int = 0, stride: int = 1, groups: int = 1):
        super().__init__()
        self.max_disp = check_int("max_disp", max_disp)
        self.min_disp = check_int("min_disp", min_disp)
        self.stride = check_int("stride", stride, 1)
        self.groups = check_int("groups", groups, 1)
        if max_disp < min_disp:
            raise ValueError(f"max_disp: expected max_disp >= min_disp ({min_disp}), got {max_disp}")

    @property
    def num_displacements(self) -> int:
        return num_displacements(self.max_disp, self.min_disp, self.stride)

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        return correlation1d(left, right, self.max_disp, self.min_disp, self.stride, self.groups)

    def extra_repr(self) -> str:
        return (
            f"max_disp={self.max_disp}, min_disp={self.min_disp}, stride={self.stride}, "
            f"groups={self.groups}"
        )


# --- dispatcher registrations: fake (meta) kernels and autograd -------------------


@torch.library.register_fake("edgestereo_ops::correlation1d")
def _correlation1d_fake(left, right, max_disp, min_disp, stride, groups):
    torch._check(left.dim() == 4, lambda: f"left: expected a 4-D tensor, got {left.dim()}-D")
    torch._check(left.shape == right.shape, lambda: "right: expected the shape of left")
    torch._check(left.dtype == right.dtype, lambda: "right: expected the dtype of left")
    torch._check(max_disp >= min_disp, lambda: "max_disp: expected max_disp >= min_disp")
    torch._check(stride >= 1, lambda: "stride: expected an int >= 1")
    b, c, h, w = left.shape
    torch._check(c % groups == 0, lambda: "groups: expected a divisor of C")
    d = num_displacements(max_disp, min_disp, stride)
    return left.new_empty((b, groups, d, h, w))


@torch.library.register_fake("edgestereo_ops::correlation1d_backward")
def _correlation1d_backward_fake(
    grad_output, left, right, max_disp, min_disp, stride, groups, need_left, need_right
):
    torch._check(left.shape == right.shape, lambda: "right: expected the shape of left")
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


torch.library.register_autograd(
    "edgestereo_ops::correlation1d", _backward, setup_context=_setup_context
)
