"""Shared fixtures: tolerances per dtype, the SIMD paths this CPU can run, threads."""
from __future__ import annotations

import contextlib

import pytest
import torch

# One table for every kernel test: float32 kernels sum in another order than the
# references, float64 ones agree to rounding.
TOLERANCES = {
    torch.float32: dict(rtol=1e-4, atol=1e-5),
    torch.float64: dict(rtol=1e-10, atol=1e-12),
}

_ISA_ORDER = ("portable", "avx2", "avx512")


def supported_isas() -> list[str]:
    import edgestereo_ops

    best = edgestereo_ops.best_cpu_capability()
    return list(_ISA_ORDER[: _ISA_ORDER.index(best) + 1])


@pytest.fixture(params=_ISA_ORDER)
def isa(request):
    """Runs the test once per SIMD path (skipping paths this CPU lacks)."""
    import edgestereo_ops

    if request.param not in supported_isas():
        pytest.skip(f"this CPU does not support the {request.param} path")
    with edgestereo_ops.force_cpu_capability(request.param):
        assert edgestereo_ops.cpu_capability() == request.param
        yield request.param


@contextlib.contextmanager
def num_threads(n: int):
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def assert_close(actual, expected, dtype=None, **overrides):
    tol = dict(TOLERANCES[dtype or expected.dtype])
    tol.update(overrides)
    torch.testing.assert_close(actual, expected, **tol)


def layouts(t: torch.Tensor, layout: str) -> torch.Tensor:
    """The same values in another memory layout."""
    if layout == "contiguous":
        return t.contiguous()
    if layout == "channels_last":
        return t.contiguous(memory_format=torch.channels_last)
    if layout == "noncontiguous":
        # Every other column of a twice-as-wide tensor: a real stride, not a copy.
        wide = torch.zeros(*t.shape[:-1], 2 * t.shape[-1], dtype=t.dtype)
        wide[..., ::2] = t
        view = wide[..., ::2]
        assert not view.is_contiguous() or t.shape[-1] <= 1
        return view
    raise ValueError(layout)
