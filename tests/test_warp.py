"""disparity_warp: the native kernel against the pure-torch reference and grid_sample."""
from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

import edgestereo_ops
from edgestereo_ops import reference

from conftest import assert_close, layouts, num_threads, supported_isas

MODES = ["zeros", "border"]
DTYPES = [torch.float32, torch.float64]

# (B, C, H, W, disparity range): shapes and ranges that break naive code. Widths not a
# multiple of any SIMD width, widths below the displacement range, negative
# disparities (samples to the right, windows past the row end), rows of one pixel.
SHAPES = {
    "odd_width": (1, 8, 3, 37, (-3.0, 12.0)),
    "width_below_range": (2, 4, 2, 5, (-9.0, 9.0)),
    "h1_residual_range": (1, 16, 1, 40, (-10.0, 10.0)),
    "c1_batch3": (3, 1, 4, 17, (-2.0, 6.0)),
    "negative_only": (1, 6, 5, 45, (-20.0, -1.0)),
    "w1": (2, 3, 2, 1, (-1.5, 1.5)),
    "w2": (1, 3, 3, 2, (-2.5, 2.5)),
    "w16_exact": (1, 5, 4, 16, (0.0, 4.0)),
    "w64_smooth_range": (2, 7, 6, 64, (0.0, 30.0)),
    "channels_130": (1, 130, 2, 33, (-4.0, 9.0)),
    "rows_97": (2, 9, 3, 97, (-40.0, 60.0)),
}


def make_inputs(shape, dtype, seed=0, smooth=False):
    """Features ~ N(0, 1); disparities uniform in the shape's range (i.i.d. per pixel,
    or with smooth=True a ramp across the row plus small noise, so that SIMD blocks
    with all taps in one window and blocks without both occur)."""
    b, c, h, w, (lo, hi) = shape
    g = torch.Generator().manual_seed(seed)
    features = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    if smooth:
        ramp = torch.linspace(lo, hi, w, dtype=dtype).view(1, 1, 1, w)
        disparity = ramp + 0.3 * torch.rand(b, 1, h, w, generator=g, dtype=dtype)
    else:
        disparity = lo + (hi - lo) * torch.rand(b, 1, h, w, generator=g, dtype=dtype)
    return features, disparity


def grid_sample_warp(features, disparity, padding_mode):
    """The same warp as grid_sample sees it: x - disparity and the exact row."""
    b, _, h, w = features.shape
    x = torch.arange(w, dtype=features.dtype).view(1, 1, w)
    y = torch.arange(h, dtype=features.dtype).view(1, h, 1)
    gx = 2 * (x - disparity[:, 0]) / (w - 1) - 1
    gy = (2 * y / max(h - 1, 1) - 1).expand(b, h, w)
    grid = torch.stack([gx, gy], dim=-1)
    return F.grid_sample(features, grid, mode="bilinear", padding_mode=padding_mode,
                         align_corners=True)


def grads(fn, features, disparity, grad, *args):
    f = features.detach().clone().requires_grad_()
    d = disparity.detach().clone().requires_grad_()
    out = fn(f, d, *args)
    return (out, *torch.autograd.grad(out, (f, d), grad))


def assert_matches_reference(features, disparity, grad, mode):
    """The op's output and both gradients against the reference's; returns the op's."""
    got = grads(edgestereo_ops.disparity_warp, features, disparity, grad, mode)
    want = grads(reference.disparity_warp, features, disparity, grad, mode)
    for a, b in zip(got, want):
        assert_close(a, b)
    return got


# --- values and gradients against the reference --------------------------------


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", SHAPES)
def test_matches_reference(name, dtype, mode, isa):
    shape = SHAPES[name]
    for smooth in (False, True):
        features, disparity = make_inputs(shape, dtype, smooth=smooth)
        grad = torch.randn(features.shape, dtype=dtype)
        got = grads(edgestereo_ops.disparity_warp, features, disparity, grad, mode)
        want = grads(reference.disparity_warp, features, disparity, grad, mode)
        for a, b in zip(got, want):
            assert_close(a, b)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_mixed_rows_and_channel_groups(dtype, mode, isa):
    # Rows of one tensor take different designs on the block paths (channel-vector rows
    # for rough rows, window blocks for smooth ones, chosen per row) and channels split
    # into full vector groups and a remainder: rough and smooth rows interleaved, a
    # channel count one past two float32 vectors (and past four float64 ones).
    b, c, h, w = 2, 17, 6, 83
    g = torch.Generator().manual_seed(3)
    features = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    ramp = torch.linspace(-5.0, 30.0, w, dtype=dtype).expand(b, 1, h, w).clone()
    rough = -5.0 + 35.0 * torch.rand(b, 1, h, w, generator=g, dtype=dtype)
    disparity = torch.where((torch.arange(h) % 2 == 0).view(1, 1, h, 1), rough, ramp + 0.2)
    grad = torch.randn(features.shape, generator=g, dtype=dtype)
    assert_matches_reference(features, disparity, grad, mode)


@pytest.mark.parametrize("mode", MODES)
def test_mask_matches_reference(mode, isa):
    features, disparity = make_inputs(SHAPES["rows_97"], torch.float32)
    out, mask = edgestereo_ops.disparity_warp(features, disparity, mode, return_mask=True)
    want_out, want_mask = reference.disparity_warp(features, disparity, mode, return_mask=True)
    assert mask.shape == (2, 1, 3, 97) and mask.dtype == torch.float32
    assert torch.equal(mask, want_mask)
    assert_close(out, want_out)
    if mode == "zeros":
        # The mask is what grid_sample users get by warping ones: 1 exactly where both
        # taps with weight are inside.
        ones = edgestereo_ops.disparity_warp(torch.ones_like(features[:, :1]), disparity)
        assert torch.equal(mask, (ones > 1 - 1e-6).to(mask.dtype))
        assert 0 < mask.mean() < 1
    else:
        assert torch.all(mask == 1)


def test_by_hand():
    feats = torch.tensor([10.0, 20.0, 30.0, 40.0, 50.0]).view(1, 1, 1, 5)
    disp = torch.tensor([0.0, 1.5, -0.25, 3.5, -0.5]).view(1, 1, 1, 5)
    # xs = x - d = [0, -0.5, 2.25, -0.5, 4.5]
    out, mask = edgestereo_ops.disparity_warp(feats, disp, return_mask=True)
    # zeros: x=1 and x=3 sample half outside (only F[0] with weight 0.5); x=4 samples
    # F[4] with weight 0.5 (its right tap is outside).
    want = torch.tensor([10.0, 5.0, 32.5, 5.0, 25.0]).view(1, 1, 1, 5)
    torch.testing.assert_close(out, want)
    torch.testing.assert_close(mask.flatten(), torch.tensor([1.0, 0.0, 1.0, 0.0, 0.0]))
    out = edgestereo_ops.disparity_warp(feats, disp, "border")
    torch.testing.assert_close(out.flatten(), torch.tensor([10.0, 10.0, 32.5, 10.0, 50.0]))
    # Gradients: d out / d disparity = -(F'[x0 + 1] - F'[x0]).
    d = disp.clone().requires_grad_()
    (g,) = torch.autograd.grad(edgestereo_ops.disparity_warp(feats, d).sum(), (d,))
    # x=0: xs=0 -> -(20 - 10); x=1: x0=-1 -> -(10 - 0); x=2: -(40 - 30);
    # x=3 as x=1; x=4: x0=4 -> -(0 - 50).
    torch.testing.assert_close(g.flatten(), torch.tensor([-10.0, -10.0, -10.0, -10.0, 50.0]))
    (g,) = torch.autograd.grad(edgestereo_ops.disparity_warp(feats, d, "border").sum(), (d,))
    # border: clamped (x=1, 3, 4) and exactly-at-border (x=0) positions pass nothing.
    torch.testing.assert_close(g.flatten(), torch.tensor([0.0, 0.0, -10.0, 0.0, 0.0]))


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_integer_positions_match_reference(dtype, mode, isa):
    # Integer xs, the borders -1, 0, W - 1, W included: the value is one tap, and the
    # disparity gradient is the one-sided slope of x0 = xs (0 at clamped borders).
    b, c, h, w = 2, 3, 4, 21
    g = torch.Generator().manual_seed(3)
    features = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    x = torch.arange(w, dtype=dtype).view(1, 1, 1, w)
    xs = torch.randint(-3, w + 3, (b, 1, h, w), generator=g).to(dtype)
    xs[0, 0, 0, :6] = torch.tensor([-1.0, 0.0, w - 1.0, w, -2.0, w + 1.0], dtype=dtype)
    disparity = x - xs
    grad = torch.randn(features.shape, generator=g, dtype=dtype)
    got = assert_matches_reference(features, disparity, grad, mode)
    # xs = -1 in zeros mode samples F[0] with weight 0 but moves with its slope.
    if mode == "zeros":
        assert torch.all(got[0][0, :, 0, 0] == 0)
        assert_close(got[2][0, 0, 0, 0], -(grad[0, :, 0, 0] * features[0, :, 0, 0]).sum())


# --- the same numbers as grid_sample ---------------------------------------------


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_matches_grid_sample(dtype, mode, isa):
    b, c, h, w = 2, 5, 4, 23
    g = torch.Generator().manual_seed(1)
    features = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    disparity = -6 + 18 * torch.rand(b, 1, h, w, generator=g, dtype=dtype)
    # Near both borders on purpose: xs within 1.5 px of -1, 0, W - 1 and W.
    xs_edges = torch.tensor([-1.4, -0.9, -0.6, -0.3, 0.2, 0.7, w - 1.7, w - 1.3, w - 0.8, w - 0.4,
                             w - 0.1, w + 0.3], dtype=dtype)
    cols = torch.arange(len(xs_edges)) * 2 % w
    disparity[:, 0, 1, cols] = cols.to(dtype) - xs_edges
    # Exactly at the borders (grid_sample's normalisation maps 0 and W - 1 exactly).
    disparity[:, 0, 2, 3] = 3.0
    disparity[:, 0, 2, 5] = 5.0 - (w - 1)
    grad = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    got = grads(edgestereo_ops.disparity_warp, features, disparity, grad, mode)
    want = grads(grid_sample_warp, features, disparity, grad, mode)
    # grid_sample recomputes the position through its [-1, 1] normalisation, which
    # rounds: float32 agrees to a few ulps of W.
    tol = dict(rtol=1e-4, atol=1e-4) if dtype == torch.float32 else {}
    for a, b_ in zip(got, want):
        assert_close(a, b_, **tol)


# --- memory safety: non-finite and huge disparities ------------------------------

BAD_VALUES = [math.nan, math.inf, -math.inf, 1e30, -1e30]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_non_finite_and_huge_disparities(dtype, mode, isa):
    huge = float(torch.finfo(dtype).max)
    bad = BAD_VALUES + [huge, -huge]
    b, c, h, w = 1, 3, len(bad) + 1, 41  # one row per value, and one mixing them all
    g = torch.Generator().manual_seed(2)
    features = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    disparity = 4 * torch.rand(b, 1, h, w, generator=g, dtype=dtype)
    cols = [0, 1, 17, 18, 19, w - 2, w - 1]  # at both borders and in the middle
    for r, v in enumerate(bad):
        disparity[0, 0, r, cols] = v
    disparity[0, 0, -1, : 3 * len(bad)] = torch.tensor(bad * 3, dtype=dtype)
    grad = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    out, gf, gd = grads(edgestereo_ops.disparity_warp, features, disparity, grad, mode)
    want = grads(reference.disparity_warp, features, disparity, grad, mode)
    for a, b_ in zip((out, gf, gd), want):
        assert torch.isfinite(a).all()
        assert_close(a, b_)
    _, mask = edgestereo_ops.disparity_warp(features, disparity, mode, return_mask=True)
    d = disparity[0, 0]
    nonfinite = ~torch.isfinite(d)
    assert torch.all(out[0][:, nonfinite] == 0) and torch.all(mask[0, 0][nonfinite] == 0)
    assert torch.all(gd[0, 0][~torch.isfinite(d) | (d.abs() >= 1e30)] == 0)
    huge_pos, huge_neg = torch.isfinite(d) & (d >= 1e30), torch.isfinite(d) & (d <= -1e30)
    if mode == "zeros":
        assert torch.all(out[0][:, huge_pos | huge_neg] == 0)
        assert torch.all(mask[0, 0][huge_pos | huge_neg] == 0)
    else:
        # Clamped to the border: x - 1e30 reads F[0], x + 1e30 reads F[W - 1].
        left = features[0, :, :, :1].expand(c, h, w)
        right = features[0, :, :, -1:].expand(c, h, w)
        assert torch.equal(out[0][:, huge_pos], left[:, huge_pos])
        assert torch.equal(out[0][:, huge_neg], right[:, huge_neg])
        assert torch.all(mask[0, 0][torch.isfinite(d)] == 1)


def test_all_nan_disparity_samples_nothing(isa):
    features = torch.randn(2, 4, 3, 50)
    for mode in MODES:
        disparity = torch.full((2, 1, 3, 50), math.nan)
        out, gf, gd = grads(edgestereo_ops.disparity_warp, features, disparity,
                            torch.randn(2, 4, 3, 50), mode)
        assert torch.all(out == 0) and torch.all(gf == 0) and torch.all(gd == 0)


# --- gradcheck, opcheck, torch.compile ---------------------------------------------


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("shape", [(1, 2, 3, 7), (2, 3, 2, 19), (1, 1, 1, 35)])
def test_gradcheck(shape, mode, isa):
    # Away from integer sample positions: the slope F[x0 + 1] - F[x0] jumps where xs
    # crosses an integer (and border mode clamps at 0 and W - 1), so a finite
    # difference straddling one disagrees with any one-sided derivative. xs = x - d
    # keeps a fractional part in [0.2, 0.8] here, 0.2 px from every such point.
    b, c, h, w = shape
    g = torch.Generator().manual_seed(5)
    features = torch.randn(b, c, h, w, generator=g, dtype=torch.float64, requires_grad=True)
    whole = torch.randint(-4, w // 2 + 4, (b, 1, h, w), generator=g).double()
    frac = 0.2 + 0.6 * torch.rand(b, 1, h, w, generator=g, dtype=torch.float64)
    disparity = (whole + frac).requires_grad_()
    assert torch.autograd.gradcheck(
        lambda f, d: edgestereo_ops.disparity_warp(f, d, mode), (features, disparity)
    )


@pytest.mark.parametrize("requires_grad", [False, True])
def test_opcheck(requires_grad):
    for name in ("odd_width", "w1"):
        features, disparity = make_inputs(SHAPES[name], torch.float32)
        features.requires_grad_(requires_grad)
        disparity.requires_grad_(requires_grad)
        for mode in MODES:
            for return_mask in (False, True):
                torch.library.opcheck(torch.ops.edgestereo_ops.disparity_warp,
                                      (features, disparity, mode, return_mask))
            if not requires_grad:
                grad = torch.randn_like(features)
                for flags in ((True, True), (True, False), (False, True)):
                    torch.library.opcheck(torch.ops.edgestereo_ops.disparity_warp_backward,
                                          (grad, features, disparity, mode, *flags))


@pytest.mark.slow
def test_torch_compile_fullgraph():
    torch._dynamo.reset()

    def f(feats, disp):
        out, mask = edgestereo_ops.disparity_warp(feats.tanh(), disp * 2, "zeros", return_mask=True)
        return (out * mask).sum(1)

    features, disparity = make_inputs((1, 4, 3, 21, (-2.0, 6.0)), torch.float32)
    features.requires_grad_()
    disparity.requires_grad_()
    compiled = torch.compile(f, fullgraph=True, backend="inductor")
    out = compiled(features, disparity)
    assert_close(out, f(features, disparity))
    got = torch.autograd.grad(out.sum(), (features, disparity))
    want = torch.autograd.grad(f(features, disparity).sum(), (features, disparity))
    for a, b in zip(got, want):
        assert_close(a, b)


# --- layouts, shapes, empty tensors --------------------------------------------------


@pytest.mark.parametrize("layout", ["channels_last", "noncontiguous"])
def test_memory_layouts(layout, isa):
    features, disparity = make_inputs(SHAPES["w64_smooth_range"], torch.float64, smooth=True)
    grad = torch.randn(features.shape[::-1], dtype=torch.float64).permute(3, 2, 1, 0)
    assert not grad.is_contiguous()
    want = grads(edgestereo_ops.disparity_warp, features, disparity, grad.contiguous(), "border")
    f2 = layouts(features, layout)
    d2 = layouts(disparity, "noncontiguous")
    assert not d2.is_contiguous()
    got = grads(edgestereo_ops.disparity_warp, f2, d2, grad, "border")
    for a, b in zip(got, want):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_disparity_without_channel_dim():
    features, disparity = make_inputs(SHAPES["odd_width"], torch.float64)
    d3 = disparity[:, 0].clone().requires_grad_()
    out = edgestereo_ops.disparity_warp(features, d3)
    assert_close(out, reference.disparity_warp(features, disparity))
    (g,) = torch.autograd.grad(out.sum(), (d3,))
    d4 = disparity.clone().requires_grad_()
    (g4,) = torch.autograd.grad(edgestereo_ops.disparity_warp(features, d4).sum(), (d4,))
    assert g.shape == d3.shape
    torch.testing.assert_close(g, g4[:, 0], rtol=0, atol=0)


def test_only_requested_gradient():
    features, disparity = make_inputs(SHAPES["rows_97"], torch.float64)
    for need in ("features", "disparity"):
        f = features.clone().requires_grad_(need == "features")
        d = disparity.clone().requires_grad_(need == "disparity")
        target = f if need == "features" else d
        (g,) = torch.autograd.grad(edgestereo_ops.disparity_warp(f, d).sum(), (target,))
        f2 = features.clone().requires_grad_(need == "features")
        d2 = disparity.clone().requires_grad_(need == "disparity")
        (want,) = torch.autograd.grad(reference.disparity_warp(f2, d2).sum(),
                                      (f2 if need == "features" else d2,))
        assert_close(g, want)


@pytest.mark.parametrize("empty", [(0, 4, 3, 9), (2, 4, 0, 9), (2, 4, 3, 0), (2, 0, 3, 9)])
def test_empty_inputs(empty):
    b, c, h, w = empty
    features = torch.randn(*empty, requires_grad=True)
    disparity = torch.rand(b, 1, h, w, requires_grad=True)
    out, mask = edgestereo_ops.disparity_warp(features, disparity, return_mask=True)
    assert out.shape == empty and mask.shape == (b, 1, h, w)
    if c == 0 and h * w > 0:  # no channels: the mask still says where samples fall
        assert_close(mask, reference.disparity_warp(features, disparity, return_mask=True)[1])
    gf, gd = torch.autograd.grad(out.sum(), (features, disparity), allow_unused=False)
    assert gf.shape == features.shape and gd.shape == disparity.shape
    assert torch.all(gd == 0)


# --- determinism and SIMD paths ------------------------------------------------------


def test_determinism_across_threads_and_calls():
    shape = (2, 24, 30, 201, (-30.0, 50.0))
    results = []
    for smooth in (False, True):
        features, disparity = make_inputs(shape, torch.float32, smooth=smooth)
        grad = torch.randn(features.shape)
        for threads in (1, 2, 2):
            with num_threads(threads):
                out, mask = edgestereo_ops.disparity_warp(features, disparity, return_mask=True)
                got = grads(edgestereo_ops.disparity_warp, features, disparity, grad)
            results.append((smooth, out, mask, *got))
    for smooth in (False, True):
        runs = [r[1:] for r in results if r[0] == smooth]
        for other in runs[1:]:
            for a, b in zip(runs[0], other):
                assert torch.equal(a, b)


@pytest.mark.parametrize("w", [1024, 1001])
def test_large_outputs(w, isa):
    # Outputs of >= 16 MB are written with streaming stores where rows are aligned
    # (W = 1024), with plain stores otherwise: both must give the reference's numbers.
    shape = (1, 16, 264, w, (-8.0, 40.0))
    features, disparity = make_inputs(shape, torch.float32, smooth=True)
    assert features.numel() * 4 >= 16 << 20
    grad = torch.randn(features.shape)
    got = grads(edgestereo_ops.disparity_warp, features, disparity, grad)
    want = grads(reference.disparity_warp, features, disparity, grad)
    for a, b in zip(got, want):
        assert_close(a, b)


def test_simd_paths_agree_with_portable():
    shape = (1, 40, 12, 300, (-20.0, 60.0))
    for smooth in (False, True):
        features, disparity = make_inputs(shape, torch.float32, smooth=smooth)
        grad = torch.randn(features.shape)
        for mode in MODES:
            with edgestereo_ops.force_cpu_capability("portable"):
                want = grads(edgestereo_ops.disparity_warp, features, disparity, grad, mode)
            for isa_name in supported_isas()[1:]:
                with edgestereo_ops.force_cpu_capability(isa_name):
                    got = grads(edgestereo_ops.disparity_warp, features, disparity, grad, mode)
                for a, b in zip(got, want):
                    assert_close(a, b)


def test_module_and_repr():
    mod = edgestereo_ops.DisparityWarp("border")
    assert repr(mod) == "DisparityWarp(padding_mode='border')"
    features, disparity = make_inputs(SHAPES["odd_width"], torch.float32)
    assert_close(mod(features, disparity), reference.disparity_warp(features, disparity, "border"))
    out, mask = mod(features, disparity, return_mask=True)
    assert mask.shape == disparity.shape
    with pytest.raises(ValueError, match=r"padding_mode: expected one of \('zeros', 'border'\)"):
        edgestereo_ops.DisparityWarp("reflection")


# --- errors ---------------------------------------------------------------------------

ERRORS = [
    # (features shape/dtype, disparity shape/dtype, kwargs, exception, message)
    ((2, 3, 4, 5), (2, 1, 4, 5), dict(padding_mode="reflection"), ValueError,
     r"padding_mode: expected one of \('zeros', 'border'\), got 'reflection'"),
    ((2, 3, 4, 5), (2, 2, 4, 5), {}, ValueError,
     r"disparity: expected one channel \[B, 1, H, W\], got shape \(2, 2, 4, 5\)"),
    ((2, 3, 4, 5), (2, 1, 4, 6), {}, ValueError,
     r"disparity: expected shape \(2, 1, 4, 5\) to match features \(2, 3, 4, 5\), got \(2, 1, 4, 6\)"),
    ((2, 3, 4, 5), (1, 4, 5), {}, ValueError,
     r"disparity: expected shape \(2, 1, 4, 5\) to match features"),
    ((3, 4, 5), (3, 1, 4, 5), {}, ValueError,
     r"features: expected a 4-D tensor \[B, C, H, W\], got shape \(3, 4, 5\)"),
    ((2, 3, 4, 5), (2, 1, 1, 4, 5), {}, ValueError,
     r"disparity: expected a 3-D or 4-D tensor \[B, 1, H, W\] or \[B, H, W\], got shape"),
    ((2, 3, 4, 5), (2, 1, 4, 5), dict(return_mask=1), TypeError,
     r"return_mask: expected a bool, got int"),
]


@pytest.mark.parametrize("fshape, dshape, kwargs, exc, msg", ERRORS)
def test_errors(fshape, dshape, kwargs, exc, msg):
    with pytest.raises(exc, match=msg):
        edgestereo_ops.disparity_warp(torch.randn(fshape), torch.randn(dshape), **kwargs)


def test_dtype_and_device_errors():
    f = torch.randn(1, 2, 3, 4)
    d = torch.rand(1, 1, 3, 4)
    with pytest.raises(TypeError, match=r"disparity: expected the dtype of features \(torch.float32\), got torch.float64"):
        edgestereo_ops.disparity_warp(f, d.double())
    with pytest.raises(TypeError, match=r"features: expected dtype float32, float64, bfloat16 or float16, got torch.int64"):
        edgestereo_ops.disparity_warp(f.long(), d)
    with pytest.raises(TypeError, match=r"disparity: expected dtype float32, float64, bfloat16 or float16, got torch.bool"):
        edgestereo_ops.disparity_warp(f, d > 0)
    with pytest.raises(ValueError, match=r"disparity: expected the device of features \(cpu\), got meta"):
        edgestereo_ops.disparity_warp(f, d.to("meta"))
    with pytest.raises(TypeError, match=r"features: expected a torch.Tensor, got list"):
        edgestereo_ops.disparity_warp([[1.0]], d)


def test_native_op_errors():
    # Direct calls of the dispatcher ops are checked in C++ with the same wording.
    ops = torch.ops.edgestereo_ops
    f = torch.randn(1, 2, 3, 4)
    d = torch.rand(1, 1, 3, 4)
    with pytest.raises(ValueError, match=r"padding_mode: expected one of \('zeros', 'border'\), got 'wrap'"):
        ops.disparity_warp(f, d, "wrap", False)
    with pytest.raises(ValueError, match=r"disparity: expected one channel"):
        ops.disparity_warp(f, torch.rand(1, 2, 3, 4), "zeros", False)
    with pytest.raises(ValueError, match=r"disparity: expected a 4-D tensor \[B, 1, H, W\]"):
        ops.disparity_warp(f, torch.rand(1, 3, 4), "zeros", False)
    with pytest.raises(ValueError, match=r"disparity: expected shape \[1, 1, 3, 4\] to match features"):
        ops.disparity_warp(f, torch.rand(1, 1, 3, 5), "zeros", False)
    with pytest.raises(TypeError, match=r"disparity: expected the dtype of features"):
        ops.disparity_warp(f, d.double(), "zeros", False)
    with pytest.raises(TypeError, match=r"features: expected dtype float32, float64, bfloat16 or float16, got Int"):
        ops.disparity_warp(f.int(), d.int(), "zeros", False)
    with pytest.raises(ValueError, match=r"grad_output: expected the shape of features"):
        ops.disparity_warp_backward(torch.randn(1, 2, 3, 5), f, d, "zeros", True, True)
    with pytest.raises(TypeError, match=r"grad_output: expected the dtype of features"):
        ops.disparity_warp_backward(torch.randn(1, 2, 3, 4).double(), f, d, "zeros", True, True)
