"""edge_aware_smoothness: the native kernel against the pure-torch reference.

The SIMD-path fixture and the thread helper come from tests/conftest.py.
"""
from __future__ import annotations

import math

import pytest
import torch

import edgestereo_ops
from conftest import assert_close as conftest_close
from conftest import assert_scaled_close, num_threads
from edgestereo_ops import EdgeAwareSmoothnessLoss, edge_aware_smoothness, reference

OPS = torch.ops.edgestereo_ops
DTYPES = [torch.float32, torch.float64]
REDUCTIONS = ["mean", "sum", "none"]


# (B, H, W): shapes that break naive code. 16 / 8 / 4 lanes per vector, 512-column
# tiles, 8K-pixel forward blocks and 16K-pixel backward blocks.
SHAPES = {
    "odd": (1, 5, 7),
    "batch2_odd": (2, 17, 33),
    "h1": (1, 1, 40),
    "w1_batch3": (3, 30, 1),
    "w_is_16": (2, 9, 16),
    "w_17": (1, 4, 17),
    "w_beyond_tile": (1, 3, 1030),
    "many_blocks": (2, 70, 250),
    "one_pixel": (2, 1, 1),
}


def assert_close(actual, expected):
    assert actual.shape == expected.shape and actual.dtype == expected.dtype
    assert_scaled_close(actual, expected)


def make_inputs(shape, dtype, seed=0, requires_grad=False):
    b, h, w = shape
    g = torch.Generator().manual_seed(seed)
    d = (4 * torch.randn(b, 1, h, w, generator=g, dtype=torch.float64)).to(dtype)
    e = torch.rand(b, 1, h, w, generator=g, dtype=torch.float64).to(dtype)
    return d.requires_grad_(requires_grad), e.requires_grad_(requires_grad)


def make_mask(shape, kind, seed=1):
    if kind is None:
        return None
    b, h, w = shape
    g = torch.Generator().manual_seed(seed)
    valid = torch.rand(b, 1, h, w, generator=g) > 0.3
    if kind == "bool":
        return valid
    # A float mask is valid where nonzero, NaN included (mask.bool()).
    m = valid.to(torch.float32) * torch.rand(b, 1, h, w, generator=g).add(0.5)
    m[valid & (torch.rand(b, 1, h, w, generator=g) > 0.9)] = float("nan")
    return m


def both_grads(fn, d, e, grad):
    out = fn(d, e)
    return out, torch.autograd.grad(out, (d, e), grad)


# ---- values and gradients against the reference ----------------------------------


@pytest.mark.parametrize("reduction", REDUCTIONS)
@pytest.mark.parametrize("mask_kind", [None, "bool", "float"])
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", SHAPES)
def test_matches_reference(name, dtype, mask_kind, reduction, isa):
    shape = SHAPES[name]
    d, e = make_inputs(shape, dtype, requires_grad=True)
    mask = make_mask(shape, mask_kind)
    out = edge_aware_smoothness(d, e, 2.0, mask, reduction)
    want = reference.edge_aware_smoothness(d, e, 2.0, mask, reduction)
    assert_close(out, want)
    grad = torch.randn_like(want)
    got = torch.autograd.grad(out, (d, e), grad)
    exp = torch.autograd.grad(want, (d, e), grad)
    for g_got, g_want in zip(got, exp):
        assert_close(g_got, g_want)


@pytest.mark.parametrize("reduction", REDUCTIONS)
@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0, 8.0])
@pytest.mark.parametrize("dtype", DTYPES)
def test_beta_values(beta, dtype, reduction, isa):
    d, e = make_inputs((2, 13, 37), dtype, requires_grad=True)
    e = (3 * e).detach().requires_grad_()  # beta * |dE| up to ~24: weights from 1 to 1e-10
    for mask in (None, make_mask((2, 13, 37), "bool")):
        out = edge_aware_smoothness(d, e, beta, mask, reduction)
        want = reference.edge_aware_smoothness(d, e, beta, mask, reduction)
        assert_close(out, want)
        grad = torch.randn_like(want)
        for g_got, g_want in zip(
            torch.autograd.grad(out, (d, e), grad), torch.autograd.grad(want, (d, e), grad)
        ):
            assert_close(g_got, g_want)


def test_beta_zero_is_plain_l1():
    d, e = make_inputs((1, 6, 9), torch.float64)
    want = (d[..., 1:] - d[..., :-1]).abs().sum() + (d[..., 1:, :] - d[..., :-1, :]).abs().sum()
    torch.testing.assert_close(edge_aware_smoothness(d, e, 0.0, reduction="sum"), want)
    torch.testing.assert_close(edge_aware_smoothness(d, e, 0.0), want / d.numel())


def test_by_hand():
    # 2 x 3 image: every term written out.
    d = torch.tensor([[0.0, 1.0, 3.0], [2.0, 2.0, 0.0]], dtype=torch.float64).view(1, 1, 2, 3)
    e = torch.tensor([[0.0, 0.5, 0.5], [1.0, 0.0, 0.0]], dtype=torch.float64).view(1, 1, 2, 3)
    w = lambda t: math.exp(-2.0 * abs(t))  # noqa: E731
    per_pixel = torch.tensor(
        [
            [1 * w(0.5) + 2 * w(1.0), 2 * w(0.0) + 1 * w(-0.5), 3 * w(-0.5)],
            [0 * w(-1.0), 2 * w(0.0), 0.0],
        ],
        dtype=torch.float64,
    ).view(1, 1, 2, 3)
    torch.testing.assert_close(edge_aware_smoothness(d, e, reduction="none"), per_pixel)
    torch.testing.assert_close(edge_aware_smoothness(d, e, reduction="sum"), per_pixel.sum())
    torch.testing.assert_close(edge_aware_smoothness(d, e), per_pixel.sum() / 6)


def test_abs_derivative_at_zero_is_zero(isa):
    # Constant disparity and edge: every difference is 0, every gradient too (torch.sign).
    d = torch.ones(1, 1, 5, 21, requires_grad=True)
    e = torch.full((1, 1, 5, 21), 0.25, requires_grad=True)
    gd, ge = torch.autograd.grad(edge_aware_smoothness(d, e, reduction="sum"), (d, e))
    assert torch.equal(gd, torch.zeros_like(gd)) and torch.equal(ge, torch.zeros_like(ge))


@pytest.mark.parametrize("need", ["disparity", "edge"])
def test_only_the_needed_gradient(need, isa):
    d, e = make_inputs((2, 7, 19), torch.float64)
    d.requires_grad_(need == "disparity")
    e.requires_grad_(need == "edge")
    x = d if need == "disparity" else e
    (got,) = torch.autograd.grad(edge_aware_smoothness(d, e, 1.5), (x,))
    dr, er = d.detach().requires_grad_(), e.detach().requires_grad_()
    want = torch.autograd.grad(reference.edge_aware_smoothness(dr, er, 1.5), (dr, er))
    assert_close(got, want[0] if need == "disparity" else want[1])
    # The backward op returns an empty tensor for a gradient it was not asked for.
    g = torch.tensor(1.0, dtype=torch.float64)
    gd, ge = OPS.edge_aware_smoothness_backward(
        g, d.detach(), e.detach(), 1.5, None, "mean", need == "disparity", need == "edge"
    )
    assert (gd.numel() == 0) == (need != "disparity") and (ge.numel() == 0) == (need != "edge")


@pytest.mark.parametrize("reduction", REDUCTIONS)
@pytest.mark.parametrize("mask_kind", [None, "bool"])
def test_gradcheck(mask_kind, reduction):
    # Random float64 maps: no difference is within gradcheck's eps of |t| = 0.
    d, e = make_inputs((2, 4, 6), torch.float64, requires_grad=True)
    mask = make_mask((2, 4, 6), mask_kind)
    assert torch.autograd.gradcheck(
        lambda a, b: edge_aware_smoothness(a, b, 1.5, mask, reduction), (d, e)
    )


# ---- layouts, empty tensors, masks, non-finite values ----------------------------


def strided(t: torch.Tensor) -> torch.Tensor:
    """The same values as every other column of a twice-as-wide tensor."""
    wide = torch.zeros(*t.shape[:-1], 2 * t.shape[-1], dtype=t.dtype)
    wide[..., ::2] = t
    view = wide[..., ::2]
    assert not view.is_contiguous()
    return view


@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_non_contiguous_inputs(reduction, isa):
    d, e = make_inputs((2, 9, 23), torch.float32)
    mask = make_mask((2, 9, 23), "bool")
    # Transposed storage (a [B, 1, W, H] tensor seen as [B, 1, H, W]), and strided views.
    dt = d.transpose(2, 3).contiguous().transpose(2, 3)
    assert not dt.is_contiguous()
    ds, es, ms = strided(d), strided(e), strided(mask)
    want = edge_aware_smoothness(d, e, 2.0, mask, reduction)
    torch.testing.assert_close(edge_aware_smoothness(dt, es, 2.0, ms, reduction), want, rtol=0, atol=0)
    torch.testing.assert_close(edge_aware_smoothness(ds, e, 2.0, mask, reduction), want, rtol=0, atol=0)
    # Gradients with a non-contiguous grad_output ('none') and non-contiguous inputs.
    grad = strided(torch.randn_like(want)) if reduction == "none" else torch.tensor(0.7)
    leaves = [t.detach().requires_grad_() for t in (ds, es)]
    got = torch.autograd.grad(edge_aware_smoothness(*leaves, 2.0, ms, reduction), leaves, grad)
    dc, ec = d.detach().requires_grad_(), e.detach().requires_grad_()
    exp = torch.autograd.grad(edge_aware_smoothness(dc, ec, 2.0, mask, reduction), (dc, ec), grad.contiguous())
    for a, b in zip(got, exp):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize("reduction", REDUCTIONS)
@pytest.mark.parametrize("shape", [(0, 4, 5), (2, 0, 5), (2, 3, 0)])
def test_empty(shape, reduction):
    d, e = make_inputs(shape, torch.float32, requires_grad=True)
    for mask in (None, torch.ones(shape[0], 1, *shape[1:], dtype=torch.bool)):
        out = edge_aware_smoothness(d, e, 2.0, mask, reduction)
        want = reference.edge_aware_smoothness(d, e, 2.0, mask, reduction)
        assert out.shape == want.shape
        torch.testing.assert_close(out, want)
        gd, ge = torch.autograd.grad(out, (d, e), torch.ones_like(out))
        assert gd.shape == d.shape and ge.shape == e.shape


@pytest.mark.parametrize("mask_kind", ["bool", "float"])
def test_all_invalid_mask_gives_zero(mask_kind, isa):
    d, e = make_inputs((2, 5, 19), torch.float32, requires_grad=True)
    mask = torch.zeros(2, 1, 5, 19, dtype=torch.bool if mask_kind == "bool" else torch.float32)
    for reduction in REDUCTIONS:
        out = edge_aware_smoothness(d, e, 2.0, mask, reduction)
        assert torch.equal(out, torch.zeros_like(out))
        gd, ge = torch.autograd.grad(out, (d, e), torch.ones_like(out))
        assert torch.equal(gd, torch.zeros_like(gd)) and torch.equal(ge, torch.zeros_like(ge))


def test_isolated_valid_pixels_give_zero_not_nan():
    # Valid pixels exist (N > 0) but no term spans two of them.
    d, e = make_inputs((1, 4, 6), torch.float64)
    mask = torch.zeros(1, 1, 4, 6, dtype=torch.bool)
    mask[..., ::2, ::2] = True
    assert edge_aware_smoothness(d, e, 2.0, mask).item() == 0.0


def test_masked_out_nan_does_not_leak(isa):
    d, e = make_inputs((1, 6, 20), torch.float32)
    mask = torch.ones(1, 1, 6, 20, dtype=torch.bool)
    mask[0, 0, 2, 3] = mask[0, 0, 4, 19] = False
    d_nan, e_nan = d.clone(), e.clone()
    d_nan[0, 0, 2, 3] = float("nan")
    e_nan[0, 0, 4, 19] = float("inf")
    for reduction in REDUCTIONS:
        leaves = [t.requires_grad_() for t in (d_nan.clone(), e_nan.clone())]
        out = edge_aware_smoothness(*leaves, 2.0, mask, reduction)
        torch.testing.assert_close(out, edge_aware_smoothness(d, e, 2.0, mask, reduction))
        grads = torch.autograd.grad(out, leaves, torch.ones_like(out))
        assert all(torch.isfinite(g).all() for g in grads)
        want = reference.edge_aware_smoothness(*leaves, 2.0, mask, reduction)
        for a, b in zip(grads, torch.autograd.grad(want, leaves, torch.ones_like(want))):
            assert_close(a, b)


@pytest.mark.parametrize("bad", ["nan_disparity", "inf_disparity", "nan_edge", "inf_edge_beta0"])
def test_non_finite_values_propagate(bad, isa):
    d, e = make_inputs((2, 5, 21), torch.float32)
    beta = 0.0 if bad == "inf_edge_beta0" else 2.0
    target = d if "disparity" in bad else e
    target[1, 0, 3, 7] = float("nan") if "nan" in bad else float("inf")
    for reduction in REDUCTIONS:
        out = edge_aware_smoothness(d, e, beta, None, reduction)
        want = reference.edge_aware_smoothness(d, e, beta, None, reduction)
        assert not torch.isfinite(out).all()  # not hidden
        conftest_close(out, want, equal_nan=True)
        leaves = [t.clone().requires_grad_() for t in (d, e)]
        got = torch.autograd.grad(edge_aware_smoothness(*leaves, beta, None, reduction), leaves, torch.ones_like(out))
        exp = torch.autograd.grad(reference.edge_aware_smoothness(*leaves, beta, None, reduction), leaves, torch.ones_like(out))
        for a, b in zip(got, exp):
            conftest_close(a, b, equal_nan=True)


# ---- the exp ---------------------------------------------------------------------


def exp_through_the_op(c: torch.Tensor) -> torch.Tensor:
    """exp(-|c|) for each c, as the kernel computes it: one row with |dx d| = 1 and
    |dx E| = |c| (E alternates 0, c), beta = 1, reduction 'none'."""
    n = c.numel()
    d = torch.zeros(1, 1, 1, 2 * n + 1, dtype=c.dtype)
    d[..., 1::2] = 1.0
    e = torch.zeros_like(d)
    e[0, 0, 0, 1::2] = c
    out = edge_aware_smoothness(d, e, 1.0, reduction="none")[0, 0, 0, :-1]
    return out.view(n, 2)


def ulp_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """|a - b| in units in the last place, for non-negative finite values."""
    itype = torch.int32 if a.dtype == torch.float32 else torch.int64
    return (a.view(itype).long() - b.view(itype).long()).abs()


@pytest.mark.parametrize("dtype", DTYPES)
def test_exp_accuracy_and_range(dtype, isa):
    # Arguments from 0 down through the denormal range to exact underflow.
    limit = 110.0 if dtype == torch.float32 else 760.0
    c = torch.cat([
        torch.linspace(0, 1, 5001, dtype=torch.float64),
        torch.linspace(0, limit, 40001, dtype=torch.float64),
        torch.tensor([1e-30, 1e-8, 0.5 * math.log(2), math.log(2), 87.0, 88.0, 103.0, 104.0,
                      708.0, 709.0, 744.0, 745.0, 746.0, 1e4, 1e30], dtype=torch.float64),
    ]).to(dtype)
    got = exp_through_the_op(c)
    assert torch.equal(got[:, 0], got[:, 1])  # E: 0 -> c and c -> 0
    exact = torch.exp(-c.double().abs()).to(dtype)  # correctly rounded but for rare ties
    assert ulp_distance(got[:, 0], exact).max().item() <= 2
    assert (got[c.abs() > limit - 1, 0] == 0).all()
    # Infinity (exp(-inf) = 0) and NaN (propagates).
    special = exp_through_the_op(torch.tensor([float("inf"), float("nan")], dtype=dtype))
    assert special[0, 0].item() == 0.0 and math.isnan(special[1, 0].item())


# ---- determinism -----------------------------------------------------------------


@pytest.mark.parametrize("mask_kind", [None, "bool"])
@pytest.mark.parametrize("dtype", DTYPES)
def test_bitwise_identical_for_1_and_2_threads(dtype, mask_kind, isa):
    # Large enough for both threads to get work in the forward and the backward.
    shape = (3, 150, 301)
    d, e = make_inputs(shape, dtype)
    mask = make_mask(shape, mask_kind)
    results = []
    for threads in (1, 2, 1, 2):
        with num_threads(threads):
            per_reduction = []
            for reduction in REDUCTIONS:
                leaves = [t.clone().requires_grad_() for t in (d, e)]
                out = edge_aware_smoothness(*leaves, 2.0, mask, reduction)
                grads = torch.autograd.grad(out, leaves, torch.full_like(out, 0.3))
                per_reduction.append((out, *grads))
            results.append(per_reduction)
    for other in results[1:]:
        for a_set, b_set in zip(results[0], other):
            for a, b in zip(a_set, b_set):
                assert torch.equal(a, b) or (a.isnan() == b.isnan()).all() and torch.equal(
                    a.nan_to_num(), b.nan_to_num()
                )


def test_paths_agree(isa):
    shape = (2, 33, 77)
    d, e = make_inputs(shape, torch.float32)
    mask = make_mask(shape, "bool")
    with edgestereo_ops.force_cpu_capability("portable"):
        want = [edge_aware_smoothness(d, e, 2.0, mask, r) for r in REDUCTIONS]
    for r, w in zip(REDUCTIONS, want):
        assert_close(edge_aware_smoothness(d, e, 2.0, mask, r), w)


# ---- dispatcher: opcheck, torch.compile, fallback --------------------------------


def opcheck_samples():
    d, e = make_inputs((2, 5, 11), torch.float64)
    mask = make_mask((2, 5, 11), "bool")
    for reduction in REDUCTIONS:
        for m in (None, mask):
            for rg in (False, True):
                yield (d.clone().requires_grad_(rg), e.clone().requires_grad_(rg), 1.5, m, reduction)


@pytest.mark.parametrize("args", list(opcheck_samples()))
def test_opcheck_forward(args):
    torch.library.opcheck(OPS.edge_aware_smoothness.default, args)


@pytest.mark.parametrize("reduction", REDUCTIONS)
def test_opcheck_backward(reduction):
    d, e = make_inputs((2, 5, 11), torch.float64)
    grad = torch.randn(2, 1, 5, 11, dtype=torch.float64) if reduction == "none" else torch.tensor(0.5, dtype=torch.float64)
    for need in ((True, True), (True, False), (False, True)):
        torch.library.opcheck(
            OPS.edge_aware_smoothness_backward.default,
            (grad, d, e, 2.0, make_mask((2, 5, 11), "bool"), reduction, *need),
        )


@pytest.mark.slow
def test_torch_compile_fullgraph():
    def loss_fn(d, e, mask):
        return edge_aware_smoothness(d, e, 2.0, mask) + 0.5 * edge_aware_smoothness(d, e, 1.0, None, "sum")

    compiled = torch.compile(loss_fn, fullgraph=True)
    d, e = make_inputs((2, 9, 14), torch.float32, requires_grad=True)
    mask = make_mask((2, 9, 14), "bool")
    got = compiled(d, e, mask)
    want = loss_fn(d, e, mask)
    torch.testing.assert_close(got, want)
    for a, b in zip(torch.autograd.grad(got, (d, e)), torch.autograd.grad(want, (d, e))):
        torch.testing.assert_close(a, b)


def bad_calls():
    d, e = make_inputs((2, 4, 5), torch.float32)
    return {
        "shape_mismatch": ((d, e[..., :4]), ValueError, r"edge: expected the shape of disparity"),
        "channels": ((d.expand(2, 3, 4, 5), e.expand(2, 3, 4, 5)), ValueError, r"disparity: expected one channel"),
        "not_4d": ((d[0], e[0]), ValueError, r"disparity: expected a 4-D tensor"),
        # The public function names the four dtypes it takes, the dispatcher op its kernels' two.
        "int_dtype": ((d.long(), e.long()), TypeError,
                      r"disparity: expected dtype float32(, float64, bfloat16 or float16| or float64), got"),
        "dtype_mismatch": ((d, e.double()), TypeError, r"edge: expected the dtype of disparity"),
        "negative_beta": ((d, e, -1.0), ValueError, r"beta: expected beta >= 0, got -1"),
        "nan_beta": ((d, e, float("nan")), ValueError, r"beta: expected beta >= 0"),
        "reduction": ((d, e, 2.0, None, "max"), ValueError, r"reduction: expected one of .*'max'"),
        "mask_shape": ((d, e, 2.0, torch.ones(2, 1, 4, 4, dtype=torch.bool)), ValueError, r"mask: expected the shape of disparity"),
        "mask_dtype": ((d, e, 2.0, torch.ones(2, 1, 4, 5, dtype=torch.int32)), TypeError, r"mask: expected a bool or floating tensor"),
    }


@pytest.mark.parametrize("case", list(bad_calls()))
def test_errors(case):
    args, exc, msg = bad_calls()[case]
    with pytest.raises(exc, match=msg):
        edge_aware_smoothness(*args)
    # The dispatcher op itself checks the same things, with the same words.
    full = list(args) + [2.0, None, "mean"][len(args) - 2 :]
    with pytest.raises((exc, RuntimeError), match=msg):
        OPS.edge_aware_smoothness(*full)
    with pytest.raises((exc, RuntimeError), match=msg):
        OPS.edge_aware_smoothness_backward(torch.tensor(1.0), *full, True, True)


def test_backward_op_checks_grad_output():
    d, e = make_inputs((2, 4, 5), torch.float32)
    with pytest.raises(ValueError, match=r"grad_output: expected the shape of disparity"):
        OPS.edge_aware_smoothness_backward(torch.ones(2, 1, 4, 4), d, e, 2.0, None, "none", True, True)
    with pytest.raises(ValueError, match=r"grad_output: expected a 0-D tensor"):
        OPS.edge_aware_smoothness_backward(torch.ones(2), d, e, 2.0, None, "mean", True, True)
    with pytest.raises(TypeError, match=r"grad_output: expected the dtype of disparity"):
        OPS.edge_aware_smoothness_backward(torch.tensor(1.0, dtype=torch.float64), d, e, 2.0, None, "sum", True, True)


# ---- module ----------------------------------------------------------------------


def test_module():
    loss = EdgeAwareSmoothnessLoss(beta=1.5, reduction="sum")
    assert repr(loss) == "EdgeAwareSmoothnessLoss(beta=1.5, reduction='sum')"
    d, e = make_inputs((1, 4, 9), torch.float64)
    mask = make_mask((1, 4, 9), "bool")
    torch.testing.assert_close(loss(d, e, mask), edge_aware_smoothness(d, e, 1.5, mask, "sum"))
    with pytest.raises(ValueError, match=r"beta: expected beta >= 0"):
        EdgeAwareSmoothnessLoss(beta=-0.5)
    with pytest.raises(ValueError, match=r"reduction: expected one of"):
        EdgeAwareSmoothnessLoss(reduction="avg")
    with pytest.raises(TypeError, match=r"beta: expected a float"):
        EdgeAwareSmoothnessLoss(beta="2")
