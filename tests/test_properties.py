"""Property-based tests (hypothesis): the native ops, on every SIMD path this CPU has,
against the float64 loop oracle over drawn shapes, displacement ranges, strides, groups,
memory layouts, value ranges and disparity fields, forward and gradients.

Derandomized (the same examples on every run, as CI needs) and kept small: the oracle
is a Python loop."""
from __future__ import annotations

import math

import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import edgestereo_ops
import oracles
from conftest import assert_scaled_close, layouts, supported_isas

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
LAYOUTS = st.sampled_from(["contiguous", "channels_last", "noncontiguous"])
ISAS = st.sampled_from(supported_isas())


def _tensor(shape, seed, scale, layout="contiguous"):
    t = scale * torch.randn(tuple(shape), generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
    return layouts(t, layout)


def _grads(fn, inputs, grad):
    leaves = [t.detach().clone().requires_grad_() for t in inputs]
    out = fn(*leaves)
    first = out[0] if isinstance(out, tuple) else out
    return out, torch.autograd.grad(first, leaves, grad)


@st.composite
def correlation_cases(draw):
    groups = draw(st.integers(1, 3))
    c = groups * draw(st.integers(1, 3))
    b, h, w = draw(st.integers(1, 2)), draw(st.integers(1, 3)), draw(st.integers(1, 14))
    min_disp = draw(st.integers(-w - 2, w + 2))
    max_disp = min_disp + draw(st.integers(0, 12))
    stride = draw(st.integers(1, 3))
    return dict(shape=(b, c, h, w), params=(max_disp, min_disp, stride, groups),
                scale=10.0 ** draw(st.integers(-3, 3)), layout=draw(LAYOUTS), isa=draw(ISAS),
                seed=draw(st.integers(0, 2**16)))


@SETTINGS
@given(correlation_cases())
def test_correlation1d(case):
    left = _tensor(case["shape"], case["seed"], case["scale"], case["layout"])
    right = _tensor(case["shape"], case["seed"] + 1, case["scale"], case["layout"])
    max_disp, min_disp, stride, groups = case["params"]
    d = (max_disp - min_disp) // stride + 1
    b, _, h, w = case["shape"]
    grad = _tensor((b, d, h, w) if groups == 1 else (b, groups, d, h, w), case["seed"] + 2, 1.0)
    want, want_grads = oracles.correlation1d(left, right, *case["params"], grad=grad)
    with edgestereo_ops.force_cpu_capability(case["isa"]):
        out, grads = _grads(lambda a, b: edgestereo_ops.correlation1d(a, b, *case["params"]), (left, right), grad)
    assert_scaled_close(out.detach(), want)
    for got, exp in zip(grads, want_grads):
        assert_scaled_close(got, exp)


@st.composite
def disparity_fields(draw, b, h, w, seed):
    """A disparity [B, 1, H, W]: uniform in a drawn range (past the row ends too), a ramp
    (rows that stretch or squeeze), whole pixels (taps exactly on samples), or any of
    these with some non-finite or huge values."""
    kind = draw(st.sampled_from(["uniform", "ramp", "integer"]))
    lo = draw(st.floats(-w - 3.0, w + 3.0))
    hi = lo + draw(st.floats(0.0, 2.0 * w + 6.0))
    g = torch.Generator().manual_seed(seed)
    if kind == "uniform":
        d = lo + (hi - lo) * torch.rand(b, 1, h, w, generator=g, dtype=torch.float64)
    elif kind == "ramp":
        d = torch.linspace(lo, hi, w, dtype=torch.float64).view(1, 1, 1, w).expand(b, 1, h, w).clone()
    else:
        d = torch.randint(math.floor(lo), math.floor(hi) + 1, (b, 1, h, w), generator=g).double()
    bad = draw(st.lists(st.tuples(st.integers(0, b * h * w - 1),
                                  st.sampled_from([math.nan, math.inf, -math.inf, 1e30, -1e30])), max_size=3))
    flat = d.view(-1)
    for index, value in bad:
        flat[index] = value
    return d


@st.composite
def warp_cases(draw):
    b, c, h, w = draw(st.integers(1, 2)), draw(st.integers(1, 4)), draw(st.integers(1, 3)), draw(st.integers(1, 14))
    seed = draw(st.integers(0, 2**16))
    return dict(shape=(b, c, h, w), disparity=draw(disparity_fields(b, h, w, seed)), seed=seed,
                mode=draw(st.sampled_from(["zeros", "border"])), layout=draw(LAYOUTS), isa=draw(ISAS),
                scale=10.0 ** draw(st.integers(-3, 3)))


@SETTINGS
@given(warp_cases())
def test_disparity_warp(case):
    features = _tensor(case["shape"], case["seed"], case["scale"], case["layout"])
    disparity = layouts(case["disparity"], "noncontiguous" if case["layout"] != "contiguous" else "contiguous")
    grad = _tensor(case["shape"], case["seed"] + 1, 1.0)
    (want, want_mask), want_grads = oracles.disparity_warp(features, disparity, case["mode"], grad=grad)
    with edgestereo_ops.force_cpu_capability(case["isa"]):
        (out, mask), grads = _grads(
            lambda f, d: edgestereo_ops.disparity_warp(f, d, case["mode"], return_mask=True),
            (features, disparity), grad)
    assert_scaled_close(out.detach(), want)
    assert torch.equal(mask, want_mask)
    for got, exp in zip(grads, want_grads):
        assert_scaled_close(got, exp)


@st.composite
def smoothness_cases(draw):
    b, h, w = draw(st.integers(1, 2)), draw(st.integers(1, 6)), draw(st.integers(1, 14))
    return dict(shape=(b, 1, h, w), beta=draw(st.sampled_from([0.0, 0.5, 2.0, 8.0]) | st.floats(0.0, 10.0)),
                mask=draw(st.sampled_from([None, "bool", "float"])),
                reduction=draw(st.sampled_from(["mean", "sum", "none"])),
                integer=draw(st.booleans()),  # whole-pixel disparities: differences of exactly 0
                layout=draw(st.sampled_from(["contiguous", "noncontiguous"])), isa=draw(ISAS),
                scale=10.0 ** draw(st.integers(-2, 2)), seed=draw(st.integers(0, 2**16)))


@SETTINGS
@given(smoothness_cases())
def test_edge_aware_smoothness(case):
    shape, seed = case["shape"], case["seed"]
    disparity = _tensor(shape, seed, case["scale"])
    if case["integer"]:
        disparity = disparity.round()
    disparity = layouts(disparity, case["layout"])
    edge = layouts(torch.rand(*shape, generator=torch.Generator().manual_seed(seed + 1), dtype=torch.float64),
                   case["layout"])
    mask = None
    if case["mask"] is not None:
        valid = torch.rand(*shape, generator=torch.Generator().manual_seed(seed + 2)) > 0.3
        mask = valid if case["mask"] == "bool" else valid.double() * 0.5
    want_shape = shape if case["reduction"] == "none" else ()
    grad = _tensor(want_shape, seed + 3, 1.0)
    args = (case["beta"], mask, case["reduction"])
    want, want_grads = oracles.edge_aware_smoothness(disparity, edge, *args, grad=grad)
    with edgestereo_ops.force_cpu_capability(case["isa"]):
        out, grads = _grads(lambda d, e: edgestereo_ops.edge_aware_smoothness(d, e, *args), (disparity, edge), grad)
    assert_scaled_close(out.detach(), want)
    for got, exp in zip(grads, want_grads):
        assert_scaled_close(got, exp)
