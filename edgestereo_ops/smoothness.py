"""Edge-aware smoothness loss (EdgeStereo, Eq. 2): function, nn.Module, and the fake
and autograd registrations of the dispatcher op ``edgestereo_ops::edge_aware_smoothness``."""
from __future__ import annotations

import torch

from . import reference
from ._checks import (
    check_no_forward_ad,
    check_beta,
    check_reduction,
    check_smoothness_args,
    check_smoothness_backward_args,
)
from ._module import OpModule
from ._precision import autocast_inputs
from ._lib import (
    _ops,
    native_available,
    native_runs,
    register_autocast,
    register_autograd,
    register_fake,
)

__all__ = ["edge_aware_smoothness", "EdgeAwareSmoothnessLoss"]

# The overload, looked up once rather than at every call.
_forward_op = _ops.edge_aware_smoothness.default if native_available() else None


def edge_aware_smoothness(
    disparity: torch.Tensor,
    edge: torch.Tensor,
    beta: float = 2.0,
    mask: torch.Tensor | None = None,
    reduction: str = "mean",
) -> torch.Tensor:
    r"""Edge-aware smoothness of a disparity map: it may jump where ``edge`` is strong.

    With forward differences :math:`\partial_x f(y, x) = f(y, x + 1) - f(y, x)` and
    :math:`\partial_y f(y, x) = f(y + 1, x) - f(y, x)`:

    .. math::
        L = \frac{1}{N} \sum_{b, y, x}
            |\partial_x d| \, e^{-\beta |\partial_x E|} + |\partial_y d| \, e^{-\beta |\partial_y E|}

    A term exists only where both pixels it spans are inside the image (and valid,
    with a mask); :math:`N = B H W`, or the number of valid pixels with a mask (a mask
    with no valid pixel gives 0). ``beta = 0`` is plain L1 smoothness. The derivative
    of :math:`|t|` at :math:`t = 0` is 0, as in torch. Differentiable in ``disparity``
    and ``edge`` (only the gradients that are required are computed).

    The native CPU kernel sums in double, in a fixed order: the loss is bitwise the
    same for any thread count. Other devices (and a build
    whose compiled library did not load) run the pure-torch reference.

    Args:
        disparity: ``Tensor[B, 1, H, W]``, float32, float64, bfloat16 or float16. Half
            types: computed in float32 (the inputs converted exactly), the loss and
            each gradient element rounded once to nearest even to the inputs' dtype (the
            native kernels load half values into float32 registers and round each
            result once on store: bitwise the float32 kernel's result on the converted
            inputs, rounded). Under ``torch.autocast("cpu")`` float32/half inputs run
            in float32 and the loss is float32 (:mod:`edgestereo_ops._precision`).
        edge: ``Tensor[B, 1, H, W]`` (the edge map E), same shape, dtype and device.
        beta: edge sensitivity, >= 0.
        mask: optional bool or floating ``Tensor[B, 1, H, W]``; a pixel is valid
            where it is nonzero (``mask.bool()``). Whatever an invalid pixel holds,
            NaN included, does not reach the loss or the gradients.
        reduction: ``'mean'`` (divide by N), ``'sum'``, or ``'none'``: a
            ``Tensor[B, 1, H, W]`` whose pixel (y, x) holds its x-term plus its
            y-term (its sum divided by N is the mean).

    Returns:
        A 0-D tensor (``'mean'``, ``'sum'``) or ``Tensor[B, 1, H, W]`` (``'none'``).

    Example:
        >>> d = torch.zeros(1, 1, 4, 4); d[..., 2:] = 1.0   # a vertical step
        >>> e = torch.zeros(1, 1, 4, 4); e[..., 2:] = 10.0  # an edge where it steps
        >>> float(edge_aware_smoothness(d, torch.zeros_like(e), reduction="sum"))
        4.0
        >>> float(edge_aware_smoothness(d, e, reduction="sum")) < 1e-8
        True
    """
    # Autocast first: it also reconciles a float32/half mix, as autocast ops do.
    disparity, edge = autocast_inputs("edge_aware_smoothness", (disparity, edge))
    check_smoothness_args(disparity, edge, beta, mask, reduction)
    if not native_runs(disparity):
        return reference.edge_aware_smoothness(disparity, edge, beta, mask, reduction)
    check_no_forward_ad("edge_aware_smoothness", disparity, edge)
    return _forward_op(disparity, edge, float(beta), mask, reduction)


class EdgeAwareSmoothnessLoss(OpModule):
    """:func:`edge_aware_smoothness` as a module: ``loss(disparity, edge, mask=None)``;
    ``ops="reference"`` runs the pure-torch reference."""

    op = "edge_aware_smoothness"

    def __init__(self, beta: float = 2.0, reduction: str = "mean", ops: str = "native"):
        super().__init__(ops)
        self.beta = float(check_beta(beta))
        self.reduction = check_reduction(reduction)

    def forward(
        self, disparity: torch.Tensor, edge: torch.Tensor, mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        return self.call(disparity, edge, self.beta, mask, self.reduction)

    def extra_repr(self) -> str:
        return f"beta={self.beta}, reduction={self.reduction!r}" + self._ops_repr()


# --- dispatcher registrations: fake (meta) kernels and autograd -------------------


@register_fake("edge_aware_smoothness")
def _smoothness_fake(disparity, edge, beta, mask, reduction):
    check_smoothness_args(disparity, edge, beta, mask, reduction, op=True)
    if reduction == "none":
        return disparity.new_empty(disparity.shape)
    return disparity.new_empty(())


@register_fake("edge_aware_smoothness_backward")
def _smoothness_backward_fake(
    grad_output, disparity, edge, beta, mask, reduction, need_disparity, need_edge
):
    check_smoothness_backward_args(grad_output, disparity, edge, beta, mask, reduction)
    grad_d = disparity.new_empty(disparity.shape if need_disparity else (0,))
    grad_e = disparity.new_empty(disparity.shape if need_edge else (0,))
    return grad_d, grad_e


def _setup_context(ctx, inputs, output):
    disparity, edge, beta, mask, reduction = inputs
    ctx.beta, ctx.reduction = beta, reduction
    # Either gradient needs both maps (the differences of one, the weights or signs
    # of the other) and the mask: nothing less can be kept.
    ctx.save_for_backward(disparity, edge, mask)


def _backward(ctx, grad_output):
    disparity, edge, mask = ctx.saved_tensors
    need_disparity, need_edge = ctx.needs_input_grad[0], ctx.needs_input_grad[1]
    grad_disparity, grad_edge = _ops.edge_aware_smoothness_backward(
        grad_output, disparity, edge, ctx.beta, mask, ctx.reduction, need_disparity, need_edge
    )
    return (
        grad_disparity if need_disparity else None,
        grad_edge if need_edge else None,
        None,
        None,
        None,
    )


register_autograd("edge_aware_smoothness", _backward, _setup_context)
register_autocast("edge_aware_smoothness")


# --- double backward: through the reference -----------------------------------------
#
# As for the warp: the backward op is differentiated through the reference's autograd
# (torch.func.vjp of its vjp), exact and differentiable again; the first order stays the
# kernel's. The loss is small and memory-bound: the reference costs little here.


def _backward_setup_context(ctx, inputs, output):
    grad_output, disparity, edge, beta, mask, reduction, need_disparity, need_edge = inputs
    ctx.beta, ctx.reduction = beta, reduction
    ctx.need = (need_disparity, need_edge)
    ctx.save_for_backward(grad_output, disparity, edge, mask)


def _backward_backward(ctx, gg_disparity, gg_edge):
    grad_output, disparity, edge, mask = ctx.saved_tensors
    need_disparity, need_edge = ctx.need

    def loss(d, e):
        return reference.edge_aware_smoothness(d, e, ctx.beta, mask, ctx.reduction)

    def first_order(grad, d, e):
        _, pull = torch.func.vjp(loss, d, e)
        return pull(grad)

    gg = (gg_disparity if need_disparity else torch.zeros_like(disparity),
          gg_edge if need_edge else torch.zeros_like(edge))
    _, pull = torch.func.vjp(first_order, grad_output, disparity, edge)
    grad_grad, grad_disparity, grad_edge = pull(gg)
    return (grad_grad, grad_disparity, grad_edge, None, None, None, None, None)


register_autograd("edge_aware_smoothness_backward", _backward_backward, _backward_setup_context)
