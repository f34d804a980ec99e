"""pytest-benchmark: correlation1d, native kernel and references side by side.

    pytest bench/bench_correlation.py --benchmark-columns=median,iqr,rounds
The thread count goes into every record (extra_info); the references run few rounds.
"""
from __future__ import annotations

import pytest
import torch

import edgestereo_ops
from edgestereo_ops import reference

from baselines import correlation1d_bmm

SIZES = {
    "main": (128, 272, 480, 96, 0),
    "residual": (32, 544, 960, 10, -10),
}
IMPLS = {
    "native": edgestereo_ops.correlation1d,
    "reference": reference.correlation1d,
    "bmm": correlation1d_bmm,
}


@pytest.fixture(scope="module", params=list(SIZES))
def inputs(request):
    c, h, w, max_disp, min_disp = SIZES[request.param]
    g = torch.Generator().manual_seed(0)
    left = torch.randn(1, c, h, w, generator=g, requires_grad=True)
    right = torch.randn(1, c, h, w, generator=g, requires_grad=True)
    # The incoming gradient exists before the backward (made once, as in bench_warp.py):
    # creating a fresh 50 MB tensor inside the timed call would time torch's allocation.
    grad = torch.randn(1, max_disp - min_disp + 1, h, w, generator=g)
    return request.param, left, right, max_disp, min_disp, grad


def _run(benchmark, impl, fn):
    benchmark.extra_info["threads"] = torch.get_num_threads()
    benchmark.extra_info["simd"] = edgestereo_ops.cpu_capability()
    if impl == "native":
        benchmark.pedantic(fn, rounds=10, warmup_rounds=2)
    else:
        benchmark.pedantic(fn, rounds=2, warmup_rounds=1)


@pytest.mark.parametrize("impl", list(IMPLS))
def test_forward(benchmark, inputs, impl):
    size, left, right, max_disp, min_disp, _ = inputs
    benchmark.group = f"correlation1d fwd {size}"
    fn = IMPLS[impl]

    def call():
        with torch.no_grad():
            fn(left, right, max_disp, min_disp)

    _run(benchmark, impl, call)


@pytest.mark.parametrize("impl", list(IMPLS))
def test_forward_backward(benchmark, inputs, impl):
    size, left, right, max_disp, min_disp, grad = inputs
    benchmark.group = f"correlation1d fwd+bwd {size}"
    fn = IMPLS[impl]

    def call():
        out = fn(left, right, max_disp, min_disp)
        torch.autograd.grad(out, (left, right), grad)

    _run(benchmark, impl, call)
