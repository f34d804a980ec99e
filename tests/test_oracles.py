"""Every op against its independent float64 loop oracle (tests/oracles.py): the native
kernel on every SIMD path and dtype, and the vectorised reference (the fallback), with
gradients. A wrong oracle, reference or kernel fails here."""
from __future__ import annotations

import pytest
import torch

from conftest import assert_scaled_close
from edgestereo_ops import reference, registry
from op_cases import CASES

DTYPES = [torch.float32, torch.float64]


def _run(fn, case, grad_seed=1):
    """Outputs and gradients of ``fn`` on the case's arguments, with a random incoming gradient."""
    args = [a.detach().clone().requires_grad_(i in case.grad_inputs) if isinstance(a, torch.Tensor)
            and a.is_floating_point() else a for i, a in enumerate(case.args)]
    out = fn(*args)
    first = out[0] if isinstance(out, tuple) else out
    grad = torch.randn(first.shape, generator=torch.Generator().manual_seed(grad_seed), dtype=first.dtype)
    grads = torch.autograd.grad(first, [args[i] for i in case.grad_inputs], grad)
    return out, grads, grad


def _oracle(case, grad):
    args = [a.double() if isinstance(a, torch.Tensor) and a.is_floating_point() else a for a in case.args]
    return case.oracle(*args, grad=grad.double())


def _compare(got, want, dtype):
    got_out, got_grads = got
    want_out, want_grads = want
    for a, b in zip(got_out if isinstance(got_out, tuple) else (got_out,),
                    want_out if isinstance(want_out, tuple) else (want_out,)):
        assert_scaled_close(a.detach(), b, dtype)
    for a, b in zip(got_grads, want_grads):
        assert_scaled_close(a, b, dtype)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", list(registry.OPS))
def test_native_matches_the_oracle(name, dtype, isa):
    case = CASES[name](dtype, seed=3)
    out, grads, grad = _run(registry.OPS[name].function, case)
    _compare((out, grads), _oracle(case, grad), dtype)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", list(registry.OPS))
def test_reference_matches_the_oracle(name, dtype):
    case = CASES[name](dtype, seed=4)
    out, grads, grad = _run(getattr(reference, name), case)
    _compare((out, grads), _oracle(case, grad), dtype)
