"""The argument checks: written once in Python (edgestereo_ops/_checks.py) for the public
functions, the fake kernels and the modules, and repeated in C++ for direct calls of the
dispatcher ops. Here the C++ messages are held to the Python ones (after writing shapes
and dtypes the way each language prints them), and the fake kernels (the meta device,
as torch.compile sees the op) are shown to reject what the op rejects."""
from __future__ import annotations

import re

import pytest
import torch

from edgestereo_ops import _checks

OPS = torch.ops.edgestereo_ops
X = torch.randn(1, 4, 2, 8)
D = torch.rand(1, 1, 2, 8)
S = torch.randn(2, 1, 4, 5)
G5 = torch.randn(1, 1, 4, 2, 8)  # correlation grad_output, d = 0..3

# (name, dispatcher op, its arguments, the Python check the fake kernel runs)
CASES = [
    ("corr right shape", OPS.correlation1d, (X, X[:, :2], 3, 0, 1, 1), _checks.check_correlation_args),
    ("corr right dtype", OPS.correlation1d, (X, X.double(), 3, 0, 1, 1), _checks.check_correlation_args),
    ("corr left 3-D", OPS.correlation1d, (X[0], X[0], 3, 0, 1, 1), _checks.check_correlation_args),
    ("corr int dtype", OPS.correlation1d, (X.int(), X.int(), 3, 0, 1, 1), _checks.check_correlation_args),
    ("corr max < min", OPS.correlation1d, (X, X, -3, 0, 1, 1), _checks.check_correlation_args),
    ("corr stride 0", OPS.correlation1d, (X, X, 3, 0, 0, 1), _checks.check_correlation_args),
    ("corr groups 0", OPS.correlation1d, (X, X, 3, 0, 1, 0), _checks.check_correlation_args),
    ("corr groups 3", OPS.correlation1d, (X, X, 3, 0, 1, 3), _checks.check_correlation_args),
    ("corr no channels", OPS.correlation1d, (X[:, :0], X[:, :0], 3, 0, 1, 1), _checks.check_correlation_args),
    ("corr grad shape", OPS.correlation1d_backward, (G5[..., :7], X, X, 3, 0, 1, 1, True, True),
     _checks.check_correlation_backward_args),
    ("corr grad dtype", OPS.correlation1d_backward, (G5.double(), X, X, 3, 0, 1, 1, True, True),
     _checks.check_correlation_backward_args),
    ("warp padding", OPS.disparity_warp, (X, D, "wrap", False), _checks.check_warp_args),
    ("warp 2 channels", OPS.disparity_warp, (X, X[:, :2], "zeros", False), _checks.check_warp_args),
    ("warp 3-D disparity", OPS.disparity_warp, (X, D[:, 0], "zeros", False), _checks.check_warp_args),
    ("warp disparity size", OPS.disparity_warp, (X, D[..., :7], "zeros", False), _checks.check_warp_args),
    ("warp dtype", OPS.disparity_warp, (X, D.double(), "zeros", False), _checks.check_warp_args),
    ("warp grad shape", OPS.disparity_warp_backward, (X[..., :7], X, D, "zeros", True, True),
     _checks.check_warp_backward_args),
    ("warp grad dtype", OPS.disparity_warp_backward, (X.double(), X, D, "zeros", True, True),
     _checks.check_warp_backward_args),
    ("smooth edge shape", OPS.edge_aware_smoothness, (S, S[..., :4], 2.0, None, "mean"),
     _checks.check_smoothness_args),
    ("smooth channels", OPS.edge_aware_smoothness, (X, X, 2.0, None, "mean"), _checks.check_smoothness_args),
    ("smooth beta", OPS.edge_aware_smoothness, (S, S, -1.0, None, "mean"), _checks.check_smoothness_args),
    ("smooth reduction", OPS.edge_aware_smoothness, (S, S, 2.0, None, "max"), _checks.check_smoothness_args),
    ("smooth mask shape", OPS.edge_aware_smoothness, (S, S, 2.0, S[..., :4] > 0, "mean"),
     _checks.check_smoothness_args),
    ("smooth mask dtype", OPS.edge_aware_smoothness, (S, S, 2.0, S.int(), "mean"), _checks.check_smoothness_args),
    ("smooth grad none", OPS.edge_aware_smoothness_backward, (S[..., :4], S, S, 2.0, None, "none", True, True),
     _checks.check_smoothness_backward_args),
    ("smooth grad mean", OPS.edge_aware_smoothness_backward, (S[0, 0, 0], S, S, 2.0, None, "mean", True, True),
     _checks.check_smoothness_backward_args),
    ("smooth grad dtype", OPS.edge_aware_smoothness_backward, (torch.ones((), dtype=torch.float64), S, S, 2.0,
                                                               None, "sum", True, True),
     _checks.check_smoothness_backward_args),
]

_DTYPES = {"torch.float32": "Float", "torch.float64": "Double", "torch.int32": "Int", "torch.int64": "Long",
           "torch.bool": "Bool"}


def as_cpp(message: str) -> str:
    """A Python check's message as the C++ check prints it: shapes as [a, b], dtypes by
    their C++ names, strings quoted with '."""
    message = re.sub(r"\(([0-9, ]*)\)", lambda m: "[" + m.group(1).rstrip(",") + "]", message)
    for py, cpp in _DTYPES.items():
        message = message.replace(py, cpp)
    return message


def _python_error(check, args):
    """The error of the check the fake kernel runs (the dispatcher op's form: ``op=True``)."""
    names = check.__code__.co_varnames[:check.__code__.co_argcount]
    kwargs = {"op": True} if "op" in names else {}
    with pytest.raises((TypeError, ValueError)) as info:
        check(*args[:len(names) - len(kwargs)], **kwargs)
    return info


@pytest.mark.parametrize("name, op, args, check", CASES, ids=[c[0] for c in CASES])
def test_cpp_checks_say_what_the_python_checks_say(name, op, args, check):
    want = _python_error(check, args)
    with pytest.raises((TypeError, ValueError, RuntimeError)) as got:
        op(*args)
    assert as_cpp(str(got.value)) == as_cpp(str(want.value)), name
    # The same kind of error (the stable ABI may report every check as a RuntimeError).
    assert isinstance(got.value, (want.type, RuntimeError))


@pytest.mark.parametrize("name, op, args, check", CASES, ids=[c[0] for c in CASES])
def test_fake_kernels_reject_what_the_op_rejects(name, op, args, check):
    want = _python_error(check, args)
    meta = tuple(a.to("meta") if isinstance(a, torch.Tensor) else a for a in args)
    with pytest.raises(want.type) as got:
        op(*meta)
    assert str(got.value) == str(want.value).replace("cpu", "meta")
