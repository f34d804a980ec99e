"""pytest-benchmark: disparity_warp, native kernel, the pure-torch gather reference and
grid_sample side by side (inputs as in bench/report_warp.py).

    pytest bench/bench_warp.py --benchmark-columns=median,iqr,rounds
The thread count and SIMD path go into every record (extra_info); the baselines run
few rounds.
"""
from __future__ import annotations

import os
import sys

import pytest
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import edgestereo_ops  # noqa: E402
from report_warp import IMPLS, SIZES, make_inputs  # noqa: E402

IMPL_FNS = dict(IMPLS)


def _size(s):
    return "C=%d H=%d W=%d" % s


@pytest.fixture(scope="module", params=SIZES, ids=_size)
def inputs(request):
    c, h, w = request.param
    features, disparity = make_inputs(c, h, w)
    grad = torch.randn(features.shape, generator=torch.Generator().manual_seed(1))
    return _size(request.param), features.requires_grad_(), disparity.requires_grad_(), grad


def _run(benchmark, impl, fn):
    benchmark.extra_info["threads"] = torch.get_num_threads()
    benchmark.extra_info["simd"] = edgestereo_ops.cpu_capability()
    if impl == "native":
        benchmark.pedantic(fn, rounds=10, warmup_rounds=2)
    else:
        benchmark.pedantic(fn, rounds=3, warmup_rounds=1)


@pytest.mark.parametrize("impl", list(IMPL_FNS))
def test_forward(benchmark, inputs, impl):
    size, features, disparity, _ = inputs
    benchmark.group = f"disparity_warp fwd {size}"
    fn = IMPL_FNS[impl]

    def call():
        with torch.no_grad():
            fn(features, disparity)

    _run(benchmark, impl, call)


@pytest.mark.parametrize("impl", list(IMPL_FNS))
def test_forward_backward(benchmark, inputs, impl):
    size, features, disparity, grad = inputs
    benchmark.group = f"disparity_warp fwd+bwd {size}"
    fn = IMPL_FNS[impl]

    def call():
        out = fn(features, disparity)
        torch.autograd.grad(out, (features, disparity), grad)

    _run(benchmark, impl, call)
