"""correlation1d: the native kernel against the pure-torch reference."""
from __future__ import annotations

import pytest
import torch

import edgestereo_ops
from edgestereo_ops import reference

from conftest import assert_close, layouts, num_threads

# (B, C, H, W, max_disp, min_disp, stride, groups): shapes that break naive code.
SHAPES = {
    "odd_width": (1, 8, 3, 37, 12, 0, 1, 1),
    "width_below_range": (2, 4, 2, 5, 9, 0, 1, 1),
    "h1_residual_range": (1, 16, 1, 40, 10, -10, 1, 1),
    "c1_batch3": (3, 1, 4, 17, 6, -2, 1, 1),
    "negative_range": (1, 6, 5, 23, -2, -9, 1, 1),
    "stride2": (2, 8, 3, 29, 11, -3, 2, 1),
    "stride3_groups3": (1, 12, 2, 31, 7, 0, 3, 3),
    "rows_not_multiple_of_16_groups4": (2, 32, 17, 50, 20, 0, 1, 4),
    "channels_130": (1, 130, 2, 33, 9, -4, 1, 1),
    "w1": (1, 8, 2, 1, 3, -3, 1, 1),
    "single_displacement": (1, 5, 18, 64, 0, 0, 1, 1),
    "range_not_multiple_of_stride": (1, 4, 3, 26, 10, 1, 4, 2),
    # Rows a whole number of vectors, planes vector-aligned, a wide band: the forward's
    # mask-free path for the planes whose lanes all pair on the row.
    "aligned_rows_wide_band": (2, 24, 3, 64, 40, -3, 1, 1),
}
DTYPES = [torch.float32, torch.float64]


def make_inputs(shape, dtype, seed=0, requires_grad=False):
    b, c, h, w = shape[:4]
    g = torch.Generator().manual_seed(seed)
    left = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    right = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    return left.requires_grad_(requires_grad), right.requires_grad_(requires_grad)


def expected_shape(shape):
    b, c, h, w, max_disp, min_disp, stride, groups = shape
    d = (max_disp - min_disp) // stride + 1
    return (b, d, h, w) if groups == 1 else (b, groups, d, h, w)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", SHAPES)
def test_forward_matches_reference(name, dtype, isa):
    shape = SHAPES[name]
    left, right = make_inputs(shape, dtype)
    out = edgestereo_ops.correlation1d(left, right, *shape[4:])
    assert out.shape == expected_shape(shape)
    assert_close(out, reference.correlation1d(left, right, *shape[4:]))


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", SHAPES)
def test_gradients_match_reference(name, dtype, isa):
    shape = SHAPES[name]
    left, right = make_inputs(shape, dtype, requires_grad=True)
    out = edgestereo_ops.correlation1d(left, right, *shape[4:])
    grad = torch.randn_like(out)
    got = torch.autograd.grad(out, (left, right), grad)
    want = torch.autograd.grad(reference.correlation1d(left, right, *shape[4:]), (left, right), grad)
    for g_got, g_want in zip(got, want):
        assert_close(g_got, g_want)


def test_forward_by_hand():
    # Two channels, W = 3, displacements -1..1: every entry written out.
    left = torch.tensor([[1.0, 2.0, 3.0], [0.0, 1.0, 0.0]]).view(1, 2, 1, 3)
    right = torch.tensor([[4.0, 5.0, 6.0], [1.0, 1.0, 1.0]]).view(1, 2, 1, 3)
    out = edgestereo_ops.correlation1d(left, right, max_disp=1, min_disp=-1)
    # d = -1: x pairs with x + 1;  d = 0: x with x;  d = 1: x with x - 1 (left-view).
    want = torch.tensor(
        [
            [(1 * 5 + 0 * 1) / 2, (2 * 6 + 1 * 1) / 2, 0.0],
            [(1 * 4 + 0) / 2, (2 * 5 + 1) / 2, (3 * 6 + 0) / 2],
            [0.0, (2 * 4 + 1 * 1) / 2, (3 * 5 + 0) / 2],
        ]
    ).view(1, 3, 1, 3)
    torch.testing.assert_close(out, want)


@pytest.mark.parametrize("layout", ["channels_last", "noncontiguous"])
def test_memory_layouts(layout, isa):
    shape = SHAPES["rows_not_multiple_of_16_groups4"]
    left, right = make_inputs(shape, torch.float64)
    want = edgestereo_ops.correlation1d(left, right, *shape[4:])
    l2 = layouts(left, layout).requires_grad_()
    r2 = layouts(right, layout).requires_grad_()
    out = edgestereo_ops.correlation1d(l2, r2, *shape[4:])
    torch.testing.assert_close(out, want, rtol=0, atol=0)
    # A non-contiguous grad_output (a transposed copy viewed back) must work too.
    grad = torch.randn(out.shape[::-1], dtype=out.dtype).permute(*range(out.dim() - 1, -1, -1))
    assert not grad.is_contiguous()
    got = torch.autograd.grad(out, (l2, r2), grad)
    lc, rc = left.clone().requires_grad_(), right.clone().requires_grad_()
    ref = torch.autograd.grad(edgestereo_ops.correlation1d(lc, rc, *shape[4:]), (lc, rc), grad.contiguous())
    for a, b in zip(got, ref):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_only_requested_gradient():
    left, right = make_inputs(SHAPES["odd_width"], torch.float64)
    right.requires_grad_()
    out = edgestereo_ops.correlation1d(left, right, 12)
    (g,) = torch.autograd.grad(out.sum(), (right,))
    r2 = right.detach().clone().requires_grad_()
    (want,) = torch.autograd.grad(reference.correlation1d(left, r2, 12).sum(), (r2,))
    assert_close(g, want)


@pytest.mark.parametrize(
    "shape",
    [(1, 3, 2, 7, 3, -2, 1, 1), (2, 4, 1, 5, 6, 0, 2, 2), (1, 2, 3, 4, 1, -1, 1, 1)],
)
def test_gradcheck(shape, isa):
    left, right = make_inputs(shape, torch.float64, seed=3, requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda a, b: edgestereo_ops.correlation1d(a, b, *shape[4:]), (left, right)
    )


@pytest.mark.parametrize("requires_grad", [False, True])
def test_opcheck(requires_grad):
    for shape in (SHAPES["odd_width"], SHAPES["stride3_groups3"]):
        left, right = make_inputs(shape, torch.float32, requires_grad=requires_grad)
        torch.library.opcheck(torch.ops.edgestereo_ops.correlation1d, (left, right, *shape[4:]))
        if not requires_grad:
            out = torch.ops.edgestereo_ops.correlation1d(left, right, *shape[4:])
            args = (torch.randn_like(out), left, right, *shape[4:])
            for flags in ((True, True), (True, False), (False, True)):
                torch.library.opcheck(torch.ops.edgestereo_ops.correlation1d_backward, (*args, *flags))


@pytest.mark.slow
def test_torch_compile_fullgraph():
    torch._dynamo.reset()

    def f(a, b):
        return edgestereo_ops.correlation1d(a.relu(), b, max_disp=4, min_disp=-2).sum(1)

    left, right = make_inputs((1, 4, 3, 11, 0, 0, 1, 1), torch.float32, requires_grad=True)
    compiled = torch.compile(f, fullgraph=True, backend="inductor")
    out = compiled(left, right)
    assert_close(out, f(left, right))
    got = torch.autograd.grad(out.sum(), (left, right))
    want = torch.autograd.grad(f(left, right).sum(), (left, right))
    for a, b in zip(got, want):
        assert_close(a, b)


@pytest.mark.parametrize("empty", [(0, 4, 3, 9), (2, 4, 0, 9), (2, 4, 3, 0)])
@pytest.mark.parametrize("groups", [1, 2])
def test_empty_inputs(empty, groups):
    left = torch.randn(*empty, requires_grad=True)
    right = torch.randn(*empty, requires_grad=True)
    out = edgestereo_ops.correlation1d(left, right, 5, -1, 1, groups)
    b, _, h, w = empty
    assert out.shape == ((b, 7, h, w) if groups == 1 else (b, groups, 7, h, w))
    gl, gr = torch.autograd.grad(out.sum(), (left, right))
    assert gl.shape == left.shape and gr.shape == right.shape


def test_determinism_across_threads_and_calls():
    shape = (2, 32, 40, 70, 24, -8, 1, 2)
    left, right = make_inputs(shape, torch.float32, requires_grad=True)
    grad = torch.randn(expected_shape(shape))
    results = []
    for threads in (1, 2, 2):
        with num_threads(threads):
            out = edgestereo_ops.correlation1d(left, right, *shape[4:])
            grads = torch.autograd.grad(out, (left, right), grad)
        results.append((out, *grads))
    for other in results[1:]:
        for a, b in zip(results[0], other):
            assert torch.equal(a, b)


def test_simd_paths_agree_with_portable():
    shape = (1, 64, 20, 97, 40, -5, 1, 1)
    left, right = make_inputs(shape, torch.float32)
    with edgestereo_ops.force_cpu_capability("portable"):
        want = edgestereo_ops.correlation1d(left, right, *shape[4:])
    for isa_name in __import__("conftest").supported_isas()[1:]:
        with edgestereo_ops.force_cpu_capability(isa_name):
            assert_close(edgestereo_ops.correlation1d(left, right, *shape[4:]), want)


def test_module_and_repr():
    mod = edgestereo_ops.Correlation1d(max_disp=10, min_disp=-10, stride=1, groups=2)
    assert repr(mod) == "Correlation1d(max_disp=10, min_disp=-10, stride=1, groups=2)"
    assert mod.num_displacements == 21
    left, right = make_inputs((1, 4, 2, 25, 0, 0, 1, 1), torch.float64)
    torch.testing.assert_close(mod(left, right), reference.correlation1d(left, right, 10, -10, 1, 2))


X = torch.randn(1, 4, 2, 8)
BAD_CALLS = [
    (dict(left=X, right=X[:, :2]), ValueError, r"right: expected the shape of left"),
    (dict(left=X, right=X.double()), TypeError, r"right: expected the dtype of left"),
    (dict(left=X[0], right=X[0]), ValueError, r"left: expected a 4-D tensor \[B, C, H, W\]"),
    (dict(left=X.int(), right=X.int()), TypeError, r"left: expected dtype float32, float64, bfloat16 or float16"),
    (dict(left=X.bool(), right=X.bool()), TypeError, r"left: expected dtype float32, float64, bfloat16 or float16"),
    (dict(left=X, right=X, max_disp=-3, min_disp=0), ValueError, r"max_disp: expected max_disp >= min_disp"),
    (dict(left=X, right=X, stride=0), ValueError, r"stride: expected an int >= 1, got 0"),
    (dict(left=X, right=X, groups=3), ValueError, r"groups: expected a divisor of the channel count C = 4"),
    (dict(left=X, right=X, max_disp=2.5), TypeError, r"max_disp: expected an int"),
    (dict(left=X, right=X.to("meta")), ValueError, r"right: expected the device of left"),
    (dict(left="x", right=X), TypeError, r"left: expected a torch.Tensor"),
]


@pytest.mark.parametrize("kwargs,exc,match", BAD_CALLS)
def test_errors(kwargs, exc, match):
    kwargs = {"max_disp": 3, **kwargs}
    with pytest.raises(exc, match=match):
        edgestereo_ops.correlation1d(**kwargs)


def test_errors_of_the_raw_op():
    # The dispatcher op checks its arguments too, with the same wording.
    with pytest.raises(ValueError, match=r"groups: expected a divisor of the channel count C = 4"):
        torch.ops.edgestereo_ops.correlation1d(X, X, 3, 0, 1, 3)
    with pytest.raises(ValueError, match=r"grad_output: expected shape"):
        torch.ops.edgestereo_ops.correlation1d_backward(
            torch.randn(1, 1, 3, 2, 7), X, X, 3, 0, 1, 1, True, True
        )


@pytest.mark.parametrize("shape", [(1, 3, 2, 9, 4, -3, 1, 1), (2, 40, 3, 37, 24, 0, 1, 1),
                                   (1, 8, 2, 30, 10, -10, 2, 2), (2, 8, 2, 64, 40, 0, 1, 1)])
def test_non_finite_inputs_propagate_as_in_reference(shape, isa):
    # inf / nan at the row ends and inside: they reach exactly the outputs and
    # gradients the reference gives them (off-row pairs contribute nothing).
    left, right = make_inputs(shape, torch.float64)
    w = shape[3]
    left[0, 1, 0, 0] = float("inf")
    left[-1, 0, -1, w // 2] = -float("inf")
    right[0, -1, 1, w - 1] = float("nan")
    right[-1, 0, 0, 3] = float("inf")
    left.requires_grad_()
    right.requires_grad_()
    out = edgestereo_ops.correlation1d(left, right, *shape[4:])
    want = reference.correlation1d(left, right, *shape[4:])
    assert torch.equal(out.isnan(), want.isnan()) and torch.equal(out.isinf(), want.isinf())
    assert_close(out, want, equal_nan=True)
    grad = torch.randn_like(out)
    for got, ref in zip(torch.autograd.grad(out, (left, right), grad),
                        torch.autograd.grad(want, (left, right), grad)):
        assert torch.equal(got.isnan(), ref.isnan())
        assert_close(got, ref, equal_nan=True)
