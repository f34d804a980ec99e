"""The floating dtypes of the ops, in one place: which ones the native kernels take and
what the ops do under ``torch.autocast("cpu")``.

Every op takes float32, float64, bfloat16 and float16. The rounding contract of the half
types (the references, :mod:`edgestereo_ops.reference`, implement it; the native path
keeps it): the inputs are converted (exactly) to float32, everything is computed and
accumulated in float32, and each element of the output, and of each gradient, is
rounded once, to nearest even, to the inputs' dtype (float16 overflows to inf beyond
65504, as any float16 result does).

:data:`NATIVE_DTYPES` lists, per op, the dtypes its C++ entry points accept (its fake
kernels accept exactly these too): all four for every op. The kernels keep the contract
in the half types themselves (csrc/simd/convert.h): they load half values into float32
registers (exactly), compute as the float32 kernel does, and round each stored element
once to nearest even, so a half result is bitwise the float32 kernel's result on the
converted inputs, rounded (tests/test_half.py holds them to that on every path).

Autocast: ``torch.autocast("cpu")`` casts the op's float32/bfloat16/float16 inputs
(never float64) to :func:`autocast_dtype`, the op then runs outside autocast, and its
outputs have that dtype. Correlation and warping run in bfloat16 (CPU autocast's default
dtype; a float16 autocast region also gets bfloat16): the memory-bound feature ops, where
half the bytes is up to half the time. The smoothness loss stays float32 under autocast,
as torch's own losses (l1_loss, mse_loss) do.
"""
from __future__ import annotations

import torch

FLOAT_DTYPES = (torch.float32, torch.float64)
HALF_DTYPES = (torch.bfloat16, torch.float16)
DTYPES = FLOAT_DTYPES + HALF_DTYPES  # what the public functions and the references take

# The dtypes each op's native kernels take. Held to the C++ checks by tests/test_checks.py.
NATIVE_DTYPES: dict[str, tuple[torch.dtype, ...]] = {
    "correlation1d": DTYPES,
    "disparity_warp": DTYPES,
    "edge_aware_smoothness": DTYPES,
}

# The ops that run in bfloat16 under autocast (the others, in
# float32): the memory-bound feature ops, where half the bytes is up to half the time.
LOWER_PRECISION_UNDER_AUTOCAST = frozenset({"correlation1d", "disparity_warp"})


def autocast_dtype(op: str) -> torch.dtype:
    """The dtype ``op`` runs in under ``torch.autocast("cpu")``."""
    if op in LOWER_PRECISION_UNDER_AUTOCAST and torch.bfloat16 in NATIVE_DTYPES[op]:
        return torch.bfloat16
    return torch.float32


def autocast_inputs(op: str, tensors: tuple) -> tuple:
    """The public functions' half of the autocast rule: inside a CPU autocast region, the
    CPU float32/bfloat16/float16 tensors among ``tensors`` cast to :func:`autocast_dtype`
    (what the dispatcher op's rule, registered with ``torch.library.register_autocast``,
    does; the reference fallback never reaches the dispatcher). Anything else unchanged."""
    if not torch.is_autocast_enabled("cpu"):
        return tensors
    dtype = autocast_dtype(op)
    return tuple(
        t.to(dtype)
        if isinstance(t, torch.Tensor) and t.is_floating_point() and t.dtype is not torch.float64
        and t.device.type == "cpu" else t
        for t in tensors
    )


def dtype_names(dtypes) -> str:
    """``float32 or float64``: the dtypes as the check messages name them."""
    names = [str(d).removeprefix("torch.") for d in dtypes]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]
