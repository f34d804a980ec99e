"""pytest-benchmark: edge_aware_smoothness, native kernel and reference side by side.

    pytest bench/bench_smoothness.py --benchmark-columns=median,iqr,rounds
Sizes are the pyramid's three scales, float32, batch 1 and 4; fwd+bwd computes both
gradients. The thread count and SIMD path go into every record (extra_info).
"""
from __future__ import annotations

import pytest
import torch

import edgestereo_ops
from edgestereo_ops import reference

SIZES = [(b, h, w) for h, w in ((544, 960), (272, 480), (136, 240)) for b in (1, 4)]
IMPLS = {
    "native": edgestereo_ops.edge_aware_smoothness,
    "reference": reference.edge_aware_smoothness,
}


@pytest.fixture(scope="module", params=SIZES, ids=lambda s: f"B{s[0]}-{s[1]}x{s[2]}")
def inputs(request):
    b, h, w = request.param
    g = torch.Generator().manual_seed(0)
    disparity = (4 * torch.randn(b, 1, h, w, generator=g)).requires_grad_()
    edge = torch.rand(b, 1, h, w, generator=g).requires_grad_()
    return f"B={b} {h}x{w}", disparity, edge


def _run(benchmark, impl, fn, nbytes):
    benchmark.extra_info["threads"] = torch.get_num_threads()
    benchmark.extra_info["simd"] = edgestereo_ops.cpu_capability()
    benchmark.extra_info["bytes"] = nbytes
    if impl == "native":
        benchmark.pedantic(fn, rounds=50, iterations=5, warmup_rounds=5)
    else:
        benchmark.pedantic(fn, rounds=10, warmup_rounds=1)


@pytest.mark.parametrize("impl", list(IMPLS))
def test_forward(benchmark, inputs, impl):
    size, disparity, edge = inputs
    benchmark.group = f"edge_aware_smoothness fwd {size}"
    fn = IMPLS[impl]

    def call():
        with torch.no_grad():
            fn(disparity, edge)

    _run(benchmark, impl, call, 2 * disparity.numel() * 4)  # reads d and E


@pytest.mark.parametrize("impl", list(IMPLS))
def test_forward_backward(benchmark, inputs, impl):
    size, disparity, edge = inputs
    benchmark.group = f"edge_aware_smoothness fwd+bwd {size}"
    fn = IMPLS[impl]

    def call():
        torch.autograd.grad(fn(disparity, edge), (disparity, edge))

    _run(benchmark, impl, call, 4 * disparity.numel() * 4)  # + writes both gradients
