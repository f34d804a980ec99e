"""Argument checks of every op, written once: the public functions, the references, the
fake kernels (so that ``torch.compile`` and ``torch.export`` reject what the op rejects)
and the modules' constructors call these. The C++ entry points repeat them, with the
same messages, as the last line of defence for direct calls of the dispatcher ops
(``tests/test_checks.py`` holds the two to the same words).

Each message names the argument and says what was expected and what was given.
"""
from __future__ import annotations

import torch
from torch.autograd import forward_ad

from ._precision import DTYPES, NATIVE_DTYPES, dtype_names

BACKENDS = ("native", "reference")
PADDING_MODES = ("zeros", "border")
REDUCTIONS = ("mean", "sum", "none")


def check_backend(ops) -> str:
    """One of :data:`BACKENDS`: "native" (our kernels) or "reference" (pure torch)."""
    if ops not in BACKENDS:
        raise ValueError(f"ops: expected one of {BACKENDS}, got {ops!r}")
    return ops


# --- building blocks ------------------------------------------------------------------


def check_tensor(name: str, t, ndim: int | tuple[int, ...], layout: str, dtypes=DTYPES) -> None:
    """A floating tensor of one of ``dtypes`` (the public functions and references take
    the four floating types; the dispatcher ops, :data:`NATIVE_DTYPES`) with `ndim`
    dimensions (`layout` names them)."""
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(t).__name__}")
    ndims = (ndim,) if isinstance(ndim, int) else ndim
    if t.dim() not in ndims:
        raise ValueError(
            f"{name}: expected a {' or '.join(f'{n}-D' for n in ndims)} tensor {layout}, "
            f"got shape {tuple(t.shape)}"
        )
    if t.dtype not in dtypes:
        raise TypeError(f"{name}: expected dtype {dtype_names(dtypes)}, got {t.dtype}")


def check_same(name_a: str, a: torch.Tensor, name_b: str, b: torch.Tensor, shape: bool = True) -> None:
    """Same dtype and device (and shape, unless `shape=False`)."""
    if a.dtype != b.dtype:
        raise TypeError(f"{name_b}: expected the dtype of {name_a} ({a.dtype}), got {b.dtype}")
    if a.device != b.device:
        raise ValueError(f"{name_b}: expected the device of {name_a} ({a.device}), got {b.device}")
    if shape and a.shape != b.shape:
        raise ValueError(
            f"{name_b}: expected the shape of {name_a} {tuple(a.shape)}, got {tuple(b.shape)}"
        )


def check_no_forward_ad(op: str, *tensors) -> None:
    """The native ops have no forward-mode formula, and a dispatcher op without one drops
    the tangent silently: an input carrying one is an error instead. (The references,
    plain torch, support forward mode.)"""
    if forward_ad._current_level < 0:  # no dual level entered: one global read
        return
    for t in tensors:
        if isinstance(t, torch.Tensor) and forward_ad.unpack_dual(t).tangent is not None:
            raise RuntimeError(
                f"{op}: forward AD (torch.func.jvp, jacfwd, hessian, dual tensors) is not "
                f"implemented by the native op; use reverse mode (backward, torch.func.vjp, "
                f"jacrev) or ops='reference'"
            )


def check_int(name: str, v, minimum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"{name}: expected an int, got {type(v).__name__}")
    if minimum is not None and v < minimum:
        raise ValueError(f"{name}: expected an int >= {minimum}, got {v}")
    return v


def check_bool(name: str, v) -> bool:
    if not isinstance(v, bool):
        raise TypeError(f"{name}: expected a bool, got {type(v).__name__}")
    return v


# --- correlation1d --------------------------------------------------------------------


def num_displacements(max_disp: int, min_disp: int, stride: int) -> int:
    return (max_disp - min_disp) // stride + 1


def check_correlation_params(max_disp, min_disp, stride, groups) -> None:
    """The non-tensor arguments (also those of the module)."""
    check_int("max_disp", max_disp)
    check_int("min_disp", min_disp)
    check_int("stride", stride, 1)
    check_int("groups", groups, 1)
    if max_disp < min_disp:
        raise ValueError(f"max_disp: expected max_disp >= min_disp ({min_disp}), got {max_disp}")


def check_correlation_args(left, right, max_disp, min_disp, stride, groups, op: bool = False) -> None:
    """``op=True``: the dispatcher op's form (its kernels' dtypes only)."""
    dtypes = NATIVE_DTYPES["correlation1d"] if op else DTYPES
    check_tensor("left", left, 4, "[B, C, H, W]", dtypes)
    check_tensor("right", right, 4, "[B, C, H, W]", dtypes)
    check_same("left", left, "right", right)
    check_correlation_params(max_disp, min_disp, stride, groups)
    channels = left.shape[1]
    if channels == 0:
        raise ValueError("left: expected at least one channel (C >= 1), got C = 0")
    if channels % groups != 0:
        raise ValueError(
            f"groups: expected a divisor of the channel count C = {channels}, got {groups}"
        )


def correlation_shape(left, max_disp, min_disp, stride, groups) -> tuple:
    """The dispatcher op's output shape ``(B, G, D, H, W)``."""
    b, _, h, w = left.shape
    return (b, groups, num_displacements(max_disp, min_disp, stride), h, w)


def check_correlation_backward_args(grad_output, left, right, max_disp, min_disp, stride, groups) -> None:
    check_correlation_args(left, right, max_disp, min_disp, stride, groups, op=True)
    check_tensor("grad_output", grad_output, 5, "[B, G, D, H, W]", NATIVE_DTYPES["correlation1d"])
    check_same("left", left, "grad_output", grad_output, shape=False)
    expected = correlation_shape(left, max_disp, min_disp, stride, groups)
    if tuple(grad_output.shape) != expected:
        raise ValueError(f"grad_output: expected shape {expected}, got {tuple(grad_output.shape)}")


# --- disparity_warp -------------------------------------------------------------------


def check_padding_mode(padding_mode) -> str:
    if padding_mode not in PADDING_MODES:
        raise ValueError(f"padding_mode: expected one of {PADDING_MODES}, got {padding_mode!r}")
    return padding_mode


def check_warp_args(features, disparity, padding_mode, op: bool = False) -> torch.Tensor:
    """Returns the disparity as [B, 1, H, W]. The public function also accepts a [B, H, W]
    disparity; the dispatcher op (``op=True``) takes [B, 1, H, W] only."""
    dtypes = NATIVE_DTYPES["disparity_warp"] if op else DTYPES
    check_tensor("features", features, 4, "[B, C, H, W]", dtypes)
    if op:
        check_tensor("disparity", disparity, 4, "[B, 1, H, W]", dtypes)
    else:
        check_tensor("disparity", disparity, (3, 4), "[B, 1, H, W] or [B, H, W]", dtypes)
    if disparity.dim() == 3:
        disparity = disparity.unsqueeze(1)
    check_same("features", features, "disparity", disparity, shape=False)
    if disparity.shape[1] != 1:
        raise ValueError(
            f"disparity: expected one channel [B, 1, H, W], got shape {tuple(disparity.shape)}"
        )
    b, _, h, w = features.shape
    if tuple(disparity.shape) != (b, 1, h, w):
        raise ValueError(
            f"disparity: expected shape {(b, 1, h, w)} to match features {tuple(features.shape)}, "
            f"got {tuple(disparity.shape)}"
        )
    check_padding_mode(padding_mode)
    return disparity


def check_warp_backward_args(grad_output, features, disparity, padding_mode) -> None:
    check_warp_args(features, disparity, padding_mode, op=True)
    check_tensor("grad_output", grad_output, 4, "[B, C, H, W]", NATIVE_DTYPES["disparity_warp"])
    check_same("features", features, "grad_output", grad_output)


# --- edge_aware_smoothness ------------------------------------------------------------


def check_beta(beta) -> float:
    if isinstance(beta, bool) or not isinstance(beta, (int, float)):
        raise TypeError(f"beta: expected a float, got {type(beta).__name__}")
    if not beta >= 0:  # also rejects NaN
        raise ValueError(f"beta: expected beta >= 0, got {beta:g}")
    return beta


def check_reduction(reduction) -> str:
    if reduction not in REDUCTIONS:
        raise ValueError(f"reduction: expected one of {REDUCTIONS}, got {reduction!r}")
    return reduction


def check_smoothness_args(disparity, edge, beta, mask, reduction, op: bool = False) -> None:
    """``op=True``: the dispatcher op's form (its kernels' dtypes only)."""
    dtypes = NATIVE_DTYPES["edge_aware_smoothness"] if op else DTYPES
    check_tensor("disparity", disparity, 4, "[B, 1, H, W]", dtypes)
    if disparity.shape[1] != 1:
        raise ValueError(
            f"disparity: expected one channel [B, 1, H, W], got shape {tuple(disparity.shape)}"
        )
    check_tensor("edge", edge, 4, "[B, 1, H, W]", dtypes)
    check_same("disparity", disparity, "edge", edge)
    check_beta(beta)
    check_reduction(reduction)
    if mask is not None:
        if not isinstance(mask, torch.Tensor):
            raise TypeError(f"mask: expected a torch.Tensor or None, got {type(mask).__name__}")
        if mask.shape != disparity.shape:
            raise ValueError(
                f"mask: expected the shape of disparity {tuple(disparity.shape)}, "
                f"got {tuple(mask.shape)}"
            )
        if mask.device != disparity.device:
            raise ValueError(
                f"mask: expected the device of disparity ({disparity.device}), got {mask.device}"
            )
        if mask.dtype != torch.bool and not mask.dtype.is_floating_point:
            raise TypeError(f"mask: expected a bool or floating tensor, got {mask.dtype}")


def check_smoothness_backward_args(grad_output, disparity, edge, beta, mask, reduction) -> None:
    check_smoothness_args(disparity, edge, beta, mask, reduction, op=True)
    if not isinstance(grad_output, torch.Tensor):
        raise TypeError(f"grad_output: expected a torch.Tensor, got {type(grad_output).__name__}")
    check_same("disparity", disparity, "grad_output", grad_output, shape=False)
    if reduction == "none":
        if grad_output.shape != disparity.shape:
            raise ValueError(
                f"grad_output: expected the shape of disparity {tuple(disparity.shape)} for "
                f"reduction 'none', got {tuple(grad_output.shape)}"
            )
    elif grad_output.dim() != 0:
        raise ValueError(
            f"grad_output: expected a 0-D tensor for reduction '{reduction}', "
            f"got shape {tuple(grad_output.shape)}"
        )
