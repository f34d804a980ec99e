"""Second- and higher-order gradients of the three ops: the native path against autograd
through the references (the same functions), on every SIMD path; gradgradcheck in
float64 over awkward shapes and layouts; third order; and what is not supported (forward
mode) raising instead of answering wrongly. torch's warning that a backward op has no
autograd kernel (it then treats the gradient as a constant: a silently wrong second
order) is an error here."""
from __future__ import annotations

import pytest
import torch

import edgestereo_ops
from conftest import assert_scaled_close, layouts
from edgestereo_ops import reference, registry
from op_cases import CASES

pytestmark = pytest.mark.filterwarnings("error:.*autograd kernel was not registered")

OPS = list(registry.OPS)
DTYPES = [torch.float32, torch.float64]


def _leaves(case):
    """Fresh copies of the case's arguments, the differentiable ones requiring grad."""
    return [a.detach().clone().requires_grad_(i in case.grad_inputs)
            if isinstance(a, torch.Tensor) and a.is_floating_point() else a
            for i, a in enumerate(case.args)]


def second_order(fn, args, grad_inputs, seed=7):
    """d/d(G, inputs) of <v, d<G, fn(inputs)>/d inputs> for random G and v: every
    second-order term (input-input and input-G) in one vector-Hessian product."""
    gen = torch.Generator().manual_seed(seed)
    inputs = [args[i] for i in grad_inputs]
    out = fn(*args)
    out = out[0] if isinstance(out, tuple) else out
    g = torch.randn(out.shape, generator=gen, dtype=out.dtype).requires_grad_()
    first = torch.autograd.grad(out, inputs, g, create_graph=True)
    v = [torch.randn(f.shape, generator=gen, dtype=f.dtype) for f in first]
    second = torch.autograd.grad(first, [g, *inputs], v, allow_unused=True)
    return [torch.zeros_like(t) if s is None else s for s, t in zip(second, [g, *inputs])]


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", OPS)
def test_second_order_matches_the_reference(name, dtype, isa):
    case = CASES[name](dtype, seed=5)
    got = second_order(registry.OPS[name].function, _leaves(case), case.grad_inputs)
    want = second_order(getattr(reference, name), _leaves(case), case.grad_inputs)
    for what, a, b in zip(("grad_output", *map(str, case.grad_inputs)), got, want):
        assert b.abs().max() > 0, f"{name}: the reference's second order to {what} is 0"
        assert_scaled_close(a, b, dtype)


def _check(fn, *inputs):
    assert torch.autograd.gradcheck(fn, inputs)
    assert torch.autograd.gradgradcheck(fn, inputs)


def _gen(seed):
    return torch.Generator().manual_seed(seed)


# --- correlation1d ------------------------------------------------------------------

# (B, C, H, W, max_disp, min_disp, stride, groups)
CORRELATION_SHAPES = {
    "odd_width": (1, 3, 2, 7, 3, -2, 1, 1),
    "width_below_range": (1, 2, 1, 3, 5, -1, 1, 1),
    "batch2_groups2_stride2": (2, 4, 1, 5, 6, 0, 2, 2),
    "w1": (1, 2, 2, 1, 1, -1, 1, 1),
}


def _correlation_inputs(shape, layout="contiguous", seed=0):
    b, c, h, w = shape[:4]
    g = _gen(seed)
    return [layouts(torch.randn(b, c, h, w, generator=g, dtype=torch.float64), layout).requires_grad_()
            for _ in range(2)]


@pytest.mark.parametrize("name", CORRELATION_SHAPES)
def test_correlation_gradgradcheck(name, isa):
    shape = CORRELATION_SHAPES[name]
    _check(lambda a, b: edgestereo_ops.correlation1d(a, b, *shape[4:]), *_correlation_inputs(shape))


@pytest.mark.parametrize("layout", ["channels_last", "noncontiguous"])
def test_correlation_gradgradcheck_layouts(layout):
    shape = (2, 4, 2, 6, 3, -1, 1, 2)
    _check(lambda a, b: edgestereo_ops.correlation1d(a, b, *shape[4:]), *_correlation_inputs(shape, layout))


def test_correlation_one_input_differentiable():
    # Only `right` requires grad: the backward stands in for the unsaved `left`, and no
    # second-order gradient may leak into the stand-in.
    left, right = _correlation_inputs(CORRELATION_SHAPES["odd_width"])
    left = left.detach()
    shape = CORRELATION_SHAPES["odd_width"]
    _check(lambda b: edgestereo_ops.correlation1d(left, b, *shape[4:]), right)
    _check(lambda a: edgestereo_ops.correlation1d(a, right.detach(), *shape[4:]), left.requires_grad_())


# --- disparity_warp -------------------------------------------------------------------


def _warp_inputs(shape, layout="contiguous", seed=5):
    """Sample positions 0.2 px from every integer: the slope jumps there (and "border"
    clamps at 0 and W - 1), where no finite difference agrees with a derivative."""
    b, c, h, w = shape
    g = _gen(seed)
    features = torch.randn(b, c, h, w, generator=g, dtype=torch.float64)
    whole = torch.randint(-4, w // 2 + 4, (b, 1, h, w), generator=g).double()
    disparity = whole + 0.2 + 0.6 * torch.rand(b, 1, h, w, generator=g, dtype=torch.float64)
    return layouts(features, layout).requires_grad_(), layouts(disparity, layout).requires_grad_()


# (B, C, H, W); disparities reach past the row (W below the range of |d|) in all of them.
WARP_SHAPES = {"odd_width": (1, 2, 3, 7), "batch2": (2, 3, 2, 9), "w3": (1, 1, 1, 3), "w1": (2, 2, 2, 1)}


@pytest.mark.parametrize("mode", ["zeros", "border"])
@pytest.mark.parametrize("name", WARP_SHAPES)
def test_warp_gradgradcheck(name, mode, isa):
    _check(lambda f, d: edgestereo_ops.disparity_warp(f, d, mode), *_warp_inputs(WARP_SHAPES[name]))


@pytest.mark.parametrize("mode", ["zeros", "border"])
@pytest.mark.parametrize("layout", ["channels_last", "noncontiguous"])
def test_warp_gradgradcheck_layouts(layout, mode):
    _check(lambda f, d: edgestereo_ops.disparity_warp(f, d, mode), *_warp_inputs((2, 3, 2, 7), layout))


@pytest.mark.parametrize("mode", ["zeros", "border"])
def test_warp_one_input_differentiable(mode):
    features, disparity = _warp_inputs(WARP_SHAPES["batch2"])
    _check(lambda d: edgestereo_ops.disparity_warp(features.detach(), d, mode), disparity)
    _check(lambda f: edgestereo_ops.disparity_warp(f, disparity.detach(), mode), features)


def test_warp_second_order_with_non_finite_and_far_disparities(isa):
    # NaN, inf and 1e30 sample nothing: their second-order terms are 0, as in the reference.
    features, disparity = _warp_inputs((2, 3, 2, 9))
    d = disparity.detach().clone()
    d[0, 0, 0, :4] = torch.tensor([float("nan"), float("inf"), -float("inf"), 1e30])
    for mode in ("zeros", "border"):
        args = [features.detach().clone().requires_grad_(), d.clone().requires_grad_(), mode]
        got = second_order(edgestereo_ops.disparity_warp, args, (0, 1))
        args = [features.detach().clone().requires_grad_(), d.clone().requires_grad_(), mode]
        want = second_order(reference.disparity_warp, args, (0, 1))
        for a, b in zip(got, want):
            assert torch.isfinite(a).all()
            assert_scaled_close(a, b, torch.float64)


# --- edge_aware_smoothness --------------------------------------------------------------


def _smoothness_inputs(shape, layout="contiguous", seed=0):
    # Random float64 maps: no difference is within gradcheck's eps of |t| = 0.
    b, h, w = shape
    g = _gen(seed)
    d = 4 * torch.randn(b, 1, h, w, generator=g, dtype=torch.float64)
    e = torch.rand(b, 1, h, w, generator=g, dtype=torch.float64)
    return layouts(d, layout).requires_grad_(), layouts(e, layout).requires_grad_()


def _mask(shape, kind, seed=1):
    if kind is None:
        return None
    b, h, w = shape
    valid = torch.rand(b, 1, h, w, generator=_gen(seed)) > 0.3
    if kind == "bool":
        return valid
    # A float mask is valid where nonzero, NaN included (mask.bool()).
    m = valid.double() * 0.7
    m[valid & (torch.rand(b, 1, h, w, generator=_gen(seed + 1)) > 0.8)] = float("nan")
    return m


SMOOTHNESS_SHAPES = {"odd_batch2": (2, 3, 5), "h1": (1, 1, 7), "w1_batch3": (3, 4, 1)}


@pytest.mark.parametrize("reduction", ["mean", "sum", "none"])
@pytest.mark.parametrize("mask_kind", [None, "bool", "float"])
@pytest.mark.parametrize("name", SMOOTHNESS_SHAPES)
def test_smoothness_gradgradcheck(name, mask_kind, reduction):
    shape = SMOOTHNESS_SHAPES[name]
    mask = _mask(shape, mask_kind)
    _check(lambda d, e: edgestereo_ops.edge_aware_smoothness(d, e, 1.5, mask, reduction),
           *_smoothness_inputs(shape))


@pytest.mark.parametrize("layout", ["channels_last", "noncontiguous"])
def test_smoothness_gradgradcheck_layouts(layout):
    _check(lambda d, e: edgestereo_ops.edge_aware_smoothness(d, e, 2.0, None, "mean"),
           *_smoothness_inputs((2, 3, 4), layout))


def test_smoothness_one_input_differentiable():
    d, e = _smoothness_inputs((2, 3, 5))
    _check(lambda x: edgestereo_ops.edge_aware_smoothness(x, e.detach(), 1.5, None, "sum"), d)
    _check(lambda x: edgestereo_ops.edge_aware_smoothness(d.detach(), x, 1.5, None, "sum"), e)


def test_smoothness_nan_in_invalid_pixels_stays_out_of_the_second_order():
    d, e = _smoothness_inputs((2, 4, 5))
    mask = _mask((2, 4, 5), "bool")
    d, e = d.detach().clone(), e.detach().clone()
    d[~mask], e[~mask] = float("nan"), float("nan")
    got = second_order(edgestereo_ops.edge_aware_smoothness,
                       [d.clone().requires_grad_(), e.clone().requires_grad_(), 1.5, mask, "mean"], (0, 1))
    want = second_order(reference.edge_aware_smoothness,
                        [d.clone().requires_grad_(), e.clone().requires_grad_(), 1.5, mask, "mean"], (0, 1))
    for a, b in zip(got, want):
        assert torch.isfinite(a).all()
        assert_scaled_close(a, b, torch.float64)


# --- every op: empty tensors, third order, forward mode --------------------------------

EMPTY = {
    "correlation1d": lambda: ((torch.randn(0, 2, 3, 4), torch.randn(0, 2, 3, 4)), (3, -1, 1, 1)),
    "disparity_warp": lambda: ((torch.randn(2, 3, 0, 4), torch.rand(2, 1, 0, 4)), ("zeros",)),
    "edge_aware_smoothness": lambda: ((torch.randn(2, 1, 3, 0), torch.rand(2, 1, 3, 0)), (2.0, None, "sum")),
}


@pytest.mark.parametrize("name", OPS)
def test_empty_tensors(name):
    tensors, rest = EMPTY[name]()
    tensors = [t.double().requires_grad_() for t in tensors]
    fn = registry.OPS[name].function
    got = second_order(fn, [*tensors, *rest], (0, 1))
    for t, s in zip(tensors, got[1:]):
        assert s.shape == t.shape
    _check(lambda *x: fn(*x, *rest), *tensors)


@pytest.mark.parametrize("name", OPS)
def test_third_order(name):
    # gradgradcheck of the first-order gradients (built with create_graph) is a check of
    # the op's third derivatives.
    case = CASES[name](torch.float64, seed=2)
    fn = registry.OPS[name].function
    args = _leaves(case)
    shrink = {"correlation1d": lambda t: t[:1, :3, :1, :5], "disparity_warp": lambda t: t[:1, :2, :1, :6],
              "edge_aware_smoothness": lambda t: t[:1, :, :3, :4]}[name]
    inputs = [shrink(args[i]).detach().clone().requires_grad_() for i in case.grad_inputs]
    rest = {"correlation1d": (2, -1, 1, 1), "disparity_warp": ("border",),
            "edge_aware_smoothness": (1.5, None, "sum")}[name]

    def first_order(*x):
        out = fn(*x, *rest)
        out = out[0] if isinstance(out, tuple) else out
        return torch.autograd.grad(out, x, torch.ones_like(out), create_graph=True)

    assert torch.autograd.gradgradcheck(first_order, inputs)


@pytest.mark.parametrize("name", OPS)
def test_forward_mode_raises(name):
    # Forward-mode AD (torch.func.jvp, jacfwd, hessian) has no formula: an error, not a
    # wrong tangent.
    case = CASES[name](torch.float64)
    fn = registry.OPS[name].function
    args = list(case.args)
    i = case.grad_inputs[0]

    def f(x):
        out = fn(*args[:i], x, *args[i + 1:])
        return out[0] if isinstance(out, tuple) else out

    with pytest.raises(RuntimeError, match="forward AD|jvp"):
        torch.func.jvp(f, (args[i],), (torch.ones_like(args[i]),))
