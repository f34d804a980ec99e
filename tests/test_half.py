"""bfloat16 and float16 inputs of the three ops, and CPU autocast.

The rounding contract (edgestereo_ops._precision): a half input is converted exactly to
float32, the op runs and accumulates in float32, and each element of the output and of
each gradient is rounded once, to nearest, to the half type. So against the float32
reference on the same (converted) inputs:

- the reference in a half type is that float32 result rounded: bitwise equal;
- the native kernel in a half type is the float32 kernel's result on the same values,
  rounded once: equal values (the kernels load half into float32 registers and round
  on store; csrc/simd/convert.h), on every path;
- so the native op is within the half type's unit roundoff u of each element (bfloat16
  2^-8, float16 2^-11) of the reference, plus the float32 kernel's own distance from the
  reference (the "scaled" float32 tolerance of conftest) and, for float16, half its
  smallest subnormal (2^-25).
"""
from __future__ import annotations

import pytest
import torch

import edgestereo_ops
from conftest import TOLERANCES, layouts, num_threads
from edgestereo.losses import DisparityLoss
from edgestereo.model import EdgeStereo
from edgestereo_ops import _precision, reference, registry
from op_cases import CASES

HALF = [torch.bfloat16, torch.float16]
UNIT_ROUNDOFF = {torch.bfloat16: 2.0**-8, torch.float16: 2.0**-11}
SUBNORMAL = {torch.bfloat16: 0.0, torch.float16: 2.0**-25}
OPS = list(registry.OPS)


def assert_rounded_close(got, want, dtype):
    """``got`` (a half tensor) within one rounding of the float32 ``want``."""
    assert got.dtype == dtype
    scale = want.abs().max().item() if want.numel() else 0.0
    atol = (1 + UNIT_ROUNDOFF[dtype]) * TOLERANCES["scaled"][torch.float32] * scale + SUBNORMAL[dtype]
    torch.testing.assert_close(got.float(), want, rtol=UNIT_ROUNDOFF[dtype], atol=atol + 1e-30)


def _half_case(name, dtype, layout="contiguous", seed=0):
    """The op's case in ``dtype`` and the same values in float32, both requiring grad."""
    case = CASES[name](torch.float32, seed=seed)
    half = [layouts(a.to(dtype), layout) if isinstance(a, torch.Tensor) and a.is_floating_point() else a
            for a in case.args]
    full = [a.float() if isinstance(a, torch.Tensor) and a.is_floating_point() else a for a in half]
    for i in case.grad_inputs:
        half[i].requires_grad_()
        full[i] = full[i].detach().requires_grad_()
    return case, half, full


def _forward_backward(fn, args, grad_inputs, grad):
    out = fn(*args)
    out = out[0] if isinstance(out, tuple) else out
    grads = torch.autograd.grad(out, [args[i] for i in grad_inputs], grad.to(out.dtype))
    return out, grads


def _grad_for(name, case, dtype):
    out = registry.OPS[name].function(*case.args)
    out = out[0] if isinstance(out, tuple) else out
    g = torch.randn(out.shape, generator=torch.Generator().manual_seed(3))
    return g.to(dtype).float()  # representable in the half type: converted exactly


@pytest.mark.parametrize("dtype", HALF)
@pytest.mark.parametrize("name", OPS)
def test_reference_rounds_the_float32_reference_once(name, dtype):
    case, half, full = _half_case(name, dtype)
    grad = _grad_for(name, case, dtype)
    fn = getattr(reference, name)
    out, grads = _forward_backward(fn, half, case.grad_inputs, grad)
    want, want_grads = _forward_backward(fn, full, case.grad_inputs, grad)
    assert out.dtype == dtype
    torch.testing.assert_close(out, want.to(dtype), rtol=0, atol=0)
    for g, w in zip(grads, want_grads):
        assert g.dtype == dtype
        torch.testing.assert_close(g, w.to(dtype), rtol=0, atol=0)


@pytest.mark.parametrize("layout", ["contiguous", "channels_last", "noncontiguous"])
@pytest.mark.parametrize("dtype", HALF)
@pytest.mark.parametrize("name", OPS)
def test_native_against_the_float32_reference(name, dtype, layout, isa):
    case, half, full = _half_case(name, dtype, layout)
    grad = _grad_for(name, case, dtype)
    out, grads = _forward_backward(registry.OPS[name].function, half, case.grad_inputs, grad)
    want, want_grads = _forward_backward(getattr(reference, name), full, case.grad_inputs, grad)
    assert_rounded_close(out, want, dtype)
    for g, w in zip(grads, want_grads):
        assert_rounded_close(g, w, dtype)


@pytest.mark.parametrize("dtype", HALF)
def test_half_awkward_shapes(dtype):
    # Width below the displacement range, odd widths, batch > 1, empty.
    g = torch.Generator().manual_seed(1)
    left, right = (torch.randn(2, 4, 3, 5, generator=g).to(dtype) for _ in range(2))
    for args in [(9, -3, 1, 2), (4, 0, 3, 1)]:
        assert_rounded_close(edgestereo_ops.correlation1d(left, right, *args),
                             reference.correlation1d(left.float(), right.float(), *args), dtype)
    features = torch.randn(2, 3, 2, 7, generator=g).to(dtype)
    disparity = (torch.rand(2, 2, 7, generator=g) * 14 - 3).to(dtype)
    disparity[0, 0, :3] = torch.tensor([float("nan"), float("inf"), 1e4])
    for mode in ("zeros", "border"):
        got, mask = edgestereo_ops.disparity_warp(features, disparity, mode, return_mask=True)
        want, want_mask = reference.disparity_warp(features.float(), disparity.float(), mode, return_mask=True)
        assert_rounded_close(got, want, dtype)
        assert mask.dtype == dtype and torch.equal(mask.float(), want_mask)
    empty = torch.randn(0, 1, 3, 4).to(dtype)
    assert edgestereo_ops.edge_aware_smoothness(empty, empty, reduction="none").shape == empty.shape
    assert edgestereo_ops.correlation1d(empty, empty, 2).dtype == dtype


# --- the native kernels in the half types, every path --------------------------------
#
# The kernels load half values into float32 registers (exactly), compute as the float32
# kernel does and round each stored element once: a half result must be bitwise the
# float32 kernel's result on the converted inputs, rounded to the half type by torch
# (forward and gradients). Shapes that reach every code path of the kernels: the
# correlation's narrow and diagonal forwards, stride > 1, groups, one and two channel
# vectors per backward tile, width below the range; the warp's window and scalar
# blocks (smooth and rough disparities), channel groups of the disparity gradient
# (C = 5 > 4), non-finite disparities, both padding modes; the smoothness loss's
# reductions, mask and tile remainder (W > 512).


def _g(seed):
    return torch.Generator().manual_seed(seed)


def _bitwise_cases():
    g = _g(5)
    cases = []
    for shape, params in [((2, 6, 3, 11), (5, -2, 1, 3)), ((1, 16, 2, 37), (20, 0, 1, 1)),
                          ((2, 9, 2, 29), (7, -6, 2, 1)), ((1, 18, 3, 40), (12, -3, 1, 2)),
                          ((1, 3, 2, 5), (9, -3, 1, 1)), ((1, 1, 1, 64), (3, 0, 1, 1))]:
        left, right = torch.randn(*shape, generator=g), torch.randn(*shape, generator=g)
        cases.append((f"correlation{shape}{params}", edgestereo_ops.correlation1d, (left, right, *params), (0, 1)))
    for C, W, rough, mode in [(5, 70, False, "zeros"), (5, 70, True, "border"), (3, 13, True, "zeros"),
                              (8, 203, False, "border"), (1, 9, False, "zeros")]:
        features = torch.randn(2, C, 3, W, generator=g)
        if rough:
            disparity = torch.rand(2, 1, 3, W, generator=g) * 30 - 5
        else:
            disparity = torch.linspace(-2, 9, W).expand(2, 1, 3, W) + 0.3 * torch.rand(2, 1, 3, W, generator=g)
        disparity = disparity.contiguous()
        disparity[0, 0, 0, :3] = torch.tensor([float("nan"), float("inf"), -1e4])
        cases.append((f"warp(C{C},W{W},{'rough' if rough else 'smooth'},{mode})",
                      lambda f, d, m: edgestereo_ops.disparity_warp(f, d, m, return_mask=True),
                      (features, disparity, mode), (0, 1)))
    for W, red, masked in [(9, "sum", True), (37, "none", False), (600, "mean", True), (600, "mean", False),
                           (17, "none", True)]:
        d = 4 * torch.randn(2, 1, 5, W, generator=g)
        e = torch.rand(2, 1, 5, W, generator=g)
        mask = torch.rand(2, 1, 5, W, generator=g) > 0.2 if masked else None
        cases.append((f"smoothness(W{W},{red},{'mask' if masked else 'nomask'})",
                      edgestereo_ops.edge_aware_smoothness, (d, e, 1.5, mask, red), (0, 1)))
    return cases


BITWISE_CASES = _bitwise_cases()


def _run(fn, args, grad_inputs, dtype, half=None, seed=7):
    """Outputs and gradients of fn on args converted to dtype, for a fixed output
    gradient with values of the half type ``half`` (default: dtype)."""
    args = [a.to(dtype).requires_grad_(i in grad_inputs) if isinstance(a, torch.Tensor) and a.is_floating_point()
            else a for i, a in enumerate(args)]
    out = fn(*args)
    outs = out if isinstance(out, tuple) else (out,)
    grad = torch.randn(outs[0].shape, generator=_g(seed)).to(half or dtype)
    grads = torch.autograd.grad(outs[0], [args[i] for i in grad_inputs], grad.to(dtype))
    return outs, grads


def _floating(args, dtype):
    return [a.to(dtype) if isinstance(a, torch.Tensor) and a.is_floating_point() else a for a in args]


def _half_and_float32(fn_half, fn32, args, grad_inputs, dtype):
    """_run of fn_half on args in dtype, and of fn32 on the same values in float32."""
    half = _floating(args, dtype)
    return _run(fn_half, half, grad_inputs, dtype), _run(fn32, _floating(half, torch.float32), grad_inputs,
                                                         torch.float32, dtype)


def _assert_bits(got, want):
    """Equal values, NaN where want is NaN (the sign of a zero aside: the kernels' sums
    start from +0, so -0 * 1 comes out as +0)."""
    assert got.dtype == want.dtype and got.shape == want.shape
    torch.testing.assert_close(got, want, rtol=0, atol=0, equal_nan=True)


@pytest.mark.parametrize("dtype", HALF)
@pytest.mark.parametrize("case", BITWISE_CASES, ids=[c[0] for c in BITWISE_CASES])
def test_native_half_is_the_float32_kernel_rounded_once(case, dtype, isa):
    _, fn, args, grad_inputs = case
    (outs, grads), (outs32, grads32) = _half_and_float32(fn, fn, args, grad_inputs, dtype)
    for got, want in zip(outs + grads, outs32 + grads32):
        _assert_bits(got, want.to(dtype))


@pytest.mark.parametrize("dtype", HALF)
@pytest.mark.parametrize("case", BITWISE_CASES, ids=[c[0] for c in BITWISE_CASES])
def test_native_half_against_the_float32_reference(case, dtype, isa):
    # The same cases against the reference (which rounds its float32 result once):
    # within one rounding of the half type plus the float32 kernel's own tolerance.
    name, fn, args, grad_inputs = case
    ref = {"correlation": reference.correlation1d, "smoothness": reference.edge_aware_smoothness,
           "warp": lambda f, d, m: reference.disparity_warp(f, d, m, return_mask=True)}[name.split("(")[0]]
    (outs, grads), (want, want_grads) = _half_and_float32(fn, ref, args, grad_inputs, dtype)
    for got, w in zip(outs + grads, want + want_grads):
        finite = torch.isfinite(w)
        assert torch.equal(torch.isfinite(got.float()), finite)
        assert_rounded_close(got.float()[finite].to(dtype), w[finite], dtype)


@pytest.mark.parametrize("dtype", HALF)
def test_kernel_conversions_round_as_torch(dtype, isa):
    # Every bit pattern of the half type through a kernel's load and store: the
    # one-displacement correlation of one channel is left * right (exact in float32
    # for two half values), rounded once; its gradient to left is grad * right. With
    # right = 1 each value must come back bitwise; with right a shuffle of all
    # patterns the products hit ties, subnormals, overflow and NaN, and must round
    # exactly as torch's conversion does.
    patterns = torch.arange(-32768, 32768, dtype=torch.int32).to(torch.int16).view(dtype)
    left = patterns.reshape(1, 1, 256, 256)
    shuffled = patterns[torch.randperm(65536, generator=_g(11))].reshape(1, 1, 256, 256)
    for right in (torch.ones_like(left), shuffled):
        _assert_bits(edgestereo_ops.correlation1d(left, right, 0), (left.float() * right.float()).to(dtype))
        # Odd width: the partial vectors at the row ends.
        l5, r5 = left[..., :251], right[..., :251]
        _assert_bits(edgestereo_ops.correlation1d(l5, r5, 0), (l5.float() * r5.float()).to(dtype))
        grad_out = shuffled.flip(-1).reshape(1, 1, 1, 256, 256)
        grad_left, _ = torch.ops.edgestereo_ops.correlation1d_backward(
            grad_out, left, right, 0, 0, 1, 1, True, False)
        _assert_bits(grad_left, (grad_out[:, 0].float() * right.float()).to(dtype))


@pytest.mark.parametrize("dtype", HALF)
def test_half_awkward_shapes_every_path(dtype, isa):
    # Batch > 1, odd widths, width below the range, channels-last and non-contiguous
    # inputs, empty tensors: the half kernel against the float32 kernel, rounded.
    g = _g(2)
    left, right = torch.randn(2, 4, 3, 5, generator=g), torch.randn(2, 4, 3, 5, generator=g)
    features, disparity = torch.randn(2, 3, 2, 7, generator=g), torch.rand(2, 1, 2, 7, generator=g) * 14 - 3
    d, e = torch.randn(3, 1, 4, 3, generator=g), torch.rand(3, 1, 4, 3, generator=g)
    calls = [(edgestereo_ops.correlation1d, (left, right, 9, -3, 1, 2)),
             (edgestereo_ops.correlation1d, (left, right, 4, 0, 3, 1)),
             (lambda f, x, m: edgestereo_ops.disparity_warp(f, x, m, return_mask=True), (features, disparity, "zeros")),
             (lambda f, x, m: edgestereo_ops.disparity_warp(f, x, m, return_mask=True), (features, disparity, "border")),
             (edgestereo_ops.edge_aware_smoothness, (d, e, 2.0, None, "mean"))]
    for layout in ("contiguous", "channels_last", "noncontiguous"):
        for fn, args in calls:
            laid = [layouts(a, layout) if isinstance(a, torch.Tensor) else a for a in args]
            (outs, grads), (outs32, grads32) = _half_and_float32(fn, fn, laid, (0, 1), dtype)
            for got, want in zip(outs + grads, outs32 + grads32):
                _assert_bits(got, want.to(dtype))
    empty = torch.randn(0, 2, 3, 4).to(dtype)
    assert edgestereo_ops.correlation1d(empty, empty, 2).shape == (0, 3, 3, 4)
    assert edgestereo_ops.disparity_warp(empty, empty[:, :1]).dtype == dtype
    assert edgestereo_ops.edge_aware_smoothness(empty[:, :1], empty[:, :1], reduction="sum").item() == 0
    zero_width = torch.randn(1, 2, 3, 0).to(dtype)
    assert edgestereo_ops.correlation1d(zero_width, zero_width, 2).shape == (1, 3, 3, 0)


@pytest.mark.parametrize("dtype", HALF)
def test_half_kernels_are_deterministic_across_thread_counts(dtype, isa):
    g = _g(4)
    cases = [(edgestereo_ops.correlation1d, (torch.randn(2, 16, 9, 40, generator=g),
                                             torch.randn(2, 16, 9, 40, generator=g), 12, -4, 1, 1)),
             (lambda f, x: edgestereo_ops.disparity_warp(f, x, "zeros", return_mask=True),
              (torch.randn(2, 6, 9, 45, generator=g), torch.rand(2, 1, 9, 45, generator=g) * 12)),
             (edgestereo_ops.edge_aware_smoothness, (torch.randn(2, 1, 40, 70, generator=g),
                                                     torch.rand(2, 1, 40, 70, generator=g), 2.0, None, "mean"))]
    for fn, args in cases:
        half = [a.to(dtype) if isinstance(a, torch.Tensor) else a for a in args]
        runs = []
        for threads in (1, 2, 3):
            with num_threads(threads):
                runs.append(_run(fn, half, (0, 1), dtype))
        for outs, grads in runs[1:]:
            for got, want in zip(outs + grads, runs[0][0] + runs[0][1]):
                assert torch.equal(got.view(torch.int16), want.view(torch.int16))


def test_streamed_half_stores():
    # An output volume large enough for the avx2 / avx512 streaming stores (16 MB of
    # bfloat16, 64 planes: correlation1d/tuning.h) on every path this CPU runs.
    g = _g(6)
    left, right = (torch.randn(1, 1, 2, 65536, generator=g).bfloat16() for _ in range(2))
    want = reference.correlation1d(left.float(), right.float(), 63).bfloat16()
    for path in edgestereo_ops.supported_cpu_capabilities():
        with edgestereo_ops.force_cpu_capability(path):
            _assert_bits(edgestereo_ops.correlation1d(left, right, 63), want)


def test_dispatcher_ops_and_fake_kernels_take_half():
    # The kernels take the half types themselves (no conversion around them): the
    # dispatcher ops, their backwards and the fake kernels return the inputs' dtype.
    ops = torch.ops.edgestereo_ops
    for dtype in HALF:
        x = torch.randn(1, 2, 3, 4).to(dtype)
        d = x[:, :1]
        calls = [
            lambda: ops.correlation1d(x, x, 2, 0, 1, 1),
            lambda: ops.correlation1d_backward(torch.ones(1, 1, 3, 3, 4, dtype=dtype), x, x, 2, 0, 1, 1, True, True),
            lambda: ops.disparity_warp(x, d, "zeros", True),
            lambda: ops.disparity_warp_backward(x, x, d, "zeros", True, True),
            lambda: (ops.edge_aware_smoothness(d, d, 2.0, None, "mean"),),
            lambda: ops.edge_aware_smoothness_backward(torch.ones((), dtype=dtype), d, d, 2.0, None, "mean", True, True),
        ]
        for call in calls:
            out = call()
            assert all(t.dtype == dtype for t in (out if isinstance(out, tuple) else (out,)))
        with torch._subclasses.fake_tensor.FakeTensorMode():
            fx = torch.empty(1, 2, 3, 4, dtype=dtype)
            assert ops.correlation1d(fx, fx, 2, 0, 1, 1).dtype == dtype
            assert ops.disparity_warp(fx, fx[:, :1], "zeros", False)[0].dtype == dtype
    for name in OPS:
        assert set(_precision.NATIVE_DTYPES[name]) == set(_precision.DTYPES)


def test_public_functions_name_the_four_dtypes():
    x = torch.ones(1, 2, 3, 4, dtype=torch.int32)
    with pytest.raises(TypeError, match=r"left: expected dtype float32, float64, bfloat16 or float16, got torch.int32"):
        edgestereo_ops.correlation1d(x, x, 2)


# --- autocast -----------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["native", "reference"])
@pytest.mark.parametrize("name", OPS)
def test_ops_under_autocast_run_in_their_autocast_dtype(name, backend):
    # Correlation and warping in bfloat16, the smoothness loss in float32
    # (_precision.autocast_dtype): the op on inputs cast to that dtype, bitwise.
    dtype = _precision.autocast_dtype(name)
    assert dtype == (torch.float32 if name == "edge_aware_smoothness" else torch.bfloat16)
    case, half, full = _half_case(name, torch.bfloat16)
    fn = registry.implementation(name, backend)
    grad = _grad_for(name, case, torch.bfloat16)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out, grads = _forward_backward(fn, half, case.grad_inputs, grad)
        # float32 inputs are cast as well; float64 ones stay as they are.
        out32 = fn(*full)
        out32 = out32[0] if isinstance(out32, tuple) else out32
        assert out32.dtype == dtype
        f64 = [a.detach().double() if isinstance(a, torch.Tensor) and a.is_floating_point() else a for a in full]
        out64 = fn(*f64)
        assert (out64[0] if isinstance(out64, tuple) else out64).dtype == torch.float64
    cast = [a.detach().to(dtype).requires_grad_(i in case.grad_inputs)
            if isinstance(a, torch.Tensor) and a.is_floating_point() else a for i, a in enumerate(full)]
    want, want_grads = _forward_backward(fn, cast, case.grad_inputs, grad)
    assert out.dtype == dtype
    torch.testing.assert_close(out, want, rtol=0, atol=0)
    for g, w in zip(grads, want_grads):
        assert g.dtype == torch.bfloat16  # the gradient of a bfloat16 leaf
        torch.testing.assert_close(g, w.to(torch.bfloat16), rtol=0, atol=0)


def test_dispatcher_op_under_autocast_casts_its_inputs():
    x = torch.randn(1, 2, 3, 5)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = torch.ops.edgestereo_ops.correlation1d(x, x, 2, 0, 1, 1)
        loss = torch.ops.edgestereo_ops.edge_aware_smoothness(x[:, :1].bfloat16(), x[:, :1], 2.0, None, "mean")
    assert out.dtype == torch.bfloat16 and loss.dtype == torch.float32
    xb = x.bfloat16()
    torch.testing.assert_close(out, torch.ops.edgestereo_ops.correlation1d(xb, xb, 2, 0, 1, 1), rtol=0, atol=0)
    d = torch.randn(1, 1, 3, 5, dtype=torch.float64)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert torch.ops.edgestereo_ops.disparity_warp(d, d, "zeros", False)[0].dtype == torch.float64


# The network under autocast against float32. The tiny preset in eval mode (BatchNorm on
# its running statistics, as in inference and fine-tuning with frozen statistics) on a
# 64 x 128 layered scene: bfloat16 convolutions (8 significant bits) through ~60 layers.
# Measured here (AMD EPYC, torch 2.13), with the ops in float32 under autocast: disparity
# max |difference| 2.6 % of max |d|, mean 1.9 % of mean |d|, loss 1.9e-3 relative,
# parameter gradients' cosine 0.999; with correlation and warping in bfloat16 (now):
# 1.8 %, 1.8 %, 1.5e-3, 0.999. The tolerances are about twice the first. (In
# train mode an untrained network is chaotic: float32 with its input perturbed by
# bfloat16's rounding, 2^-9, differs from float32 as much as autocast does.) Native
# against reference ops, both under autocast, differ only by the ops' float32 rounding
# before their (same) rounding to bfloat16.
MODEL_AUTOCAST_TOL = {"disparity_max": 0.05, "disparity_mean": 0.04, "loss": 4e-3, "grad_cosine": 0.995}


def _run_model(ops, autocast):
    from edgestereo.data.layered import make_layered_scene

    torch.manual_seed(0)
    model = EdgeStereo.tiny(ops=ops).eval()
    loss_fn = DisparityLoss(weights_r=(1.0,) * len(model.scales), weights_sm=(0.1,) * len(model.scales), ops=ops)
    scene = make_layered_scene(64, 128, seed=3, textures="procedural")
    left, right = (torch.from_numpy(scene[k]).float().permute(2, 0, 1)[None].contiguous() for k in ("left", "right"))
    gt = torch.from_numpy(scene["disparity"]).float()[None, None]
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
        outputs = model(left, right)
        total, _ = loss_fn(outputs, gt)
    total.backward()
    grads = torch.cat([p.grad.flatten().float() for p in model.parameters() if p.grad is not None])
    return outputs["disparity"].float().detach(), total.detach(), grads


def test_edgestereo_forward_backward_under_autocast():
    d32, l32, g32 = _run_model("native", False)
    d16, l16, g16 = _run_model("native", True)
    assert l16.dtype == torch.float32  # the loss stays float32 under autocast
    errors = {
        "disparity_max": ((d16 - d32).abs().max() / d32.abs().max()).item(),
        "disparity_mean": ((d16 - d32).abs().mean() / d32.abs().mean()).item(),
        "loss": ((l16 - l32).abs() / l32.abs()).item(),
        "grad_cosine": torch.nn.functional.cosine_similarity(g16, g32, dim=0).item(),
    }
    print("autocast vs float32:", {k: f"{v:.3g}" for k, v in errors.items()})
    for key, value in errors.items():
        if key == "grad_cosine":
            assert value >= MODEL_AUTOCAST_TOL[key], (key, value)
        else:
            assert value <= MODEL_AUTOCAST_TOL[key], (key, value)
    # The ops' share: the reference ops under autocast give the same outputs within the
    # float32 model tolerance, and the same parameter gradients but for bfloat16 rounding
    # flips (a float32 difference of the ops moves a value across a rounding boundary of a
    # later bfloat16 convolution: measured, one element in 358,840 by one bfloat16 step).
    dr, lr, gr = _run_model("reference", True)
    rtol = TOLERANCES["model"][torch.float32]
    torch.testing.assert_close(d16, dr, rtol=rtol, atol=rtol * dr.abs().max().item())
    torch.testing.assert_close(l16, lr, rtol=rtol, atol=0.0)
    assert (g16 - gr).abs().max() <= 2.0**-7 * gr.abs().max()
    assert torch.nn.functional.cosine_similarity(g16, gr, dim=0) >= 1 - 1e-6
