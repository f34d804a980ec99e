"""bfloat16 and float16 inputs of the three ops, and CPU autocast.

The rounding contract (edgestereo_ops._precision): a half input is converted exactly to
float32, the op runs and accumulates in float32, and each element of the output and of
each gradient is rounded once, to nearest, to the half type. So against the float32
reference on the same (converted) inputs:

- the reference in a half type is that float32 result rounded: bitwise equal;
- the native op (for now the float32 kernel between conversions) is within the half
  type's unit roundoff u of each element (bfloat16 2^-8, float16 2^-11), plus the
  float32 kernel's own distance from the reference (the "scaled" float32 tolerance of
  conftest) and, for float16, half its smallest subnormal (2^-25).
"""
from __future__ import annotations

import pytest
import torch

import edgestereo_ops
from conftest import TOLERANCES, layouts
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


def test_dispatcher_ops_refuse_half_until_the_kernels_take_it():
    # The interim: the public functions convert around the float32 kernels; the
    # dispatcher ops themselves (and their fake kernels) take only the kernels' dtypes.
    x = torch.randn(1, 2, 3, 4, dtype=torch.bfloat16)
    for name, native in _precision.NATIVE_DTYPES.items():
        if torch.bfloat16 in native:
            continue
        call = {"correlation1d": lambda: torch.ops.edgestereo_ops.correlation1d(x, x, 2, 0, 1, 1),
                "disparity_warp": lambda: torch.ops.edgestereo_ops.disparity_warp(x, x[:, :1], "zeros", False),
                "edge_aware_smoothness": lambda: torch.ops.edgestereo_ops.edge_aware_smoothness(
                    x[:, :1], x[:, :1], 2.0, None, "mean")}[name]
        with pytest.raises((TypeError, RuntimeError), match="expected dtype float32 or float64, got"):
            call()


def test_public_functions_name_the_four_dtypes():
    x = torch.ones(1, 2, 3, 4, dtype=torch.int32)
    with pytest.raises(TypeError, match=r"left: expected dtype float32, float64, bfloat16 or float16, got torch.int32"):
        edgestereo_ops.correlation1d(x, x, 2)


# --- autocast -----------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["native", "reference"])
@pytest.mark.parametrize("name", OPS)
def test_ops_under_autocast_run_in_float32(name, backend):
    case, half, full = _half_case(name, torch.bfloat16)
    fn = registry.implementation(name, backend)
    grad = _grad_for(name, case, torch.bfloat16)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out, grads = _forward_backward(fn, half, case.grad_inputs, grad)
        # float32 and float64 inputs stay as they are.
        assert (out32 := fn(*full)) is not None
        out32 = out32[0] if isinstance(out32, tuple) else out32
        assert out32.dtype == torch.float32
    want, want_grads = _forward_backward(fn, full, case.grad_inputs, grad)
    assert out.dtype == torch.float32  # _precision.autocast_dtype
    torch.testing.assert_close(out, want, rtol=0, atol=0)
    for g, w in zip(grads, want_grads):
        assert g.dtype == torch.bfloat16  # the gradient of a bfloat16 leaf
        torch.testing.assert_close(g, w.to(torch.bfloat16), rtol=0, atol=0)


def test_dispatcher_op_under_autocast_casts_its_inputs():
    x = torch.randn(1, 2, 3, 5, dtype=torch.bfloat16)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = torch.ops.edgestereo_ops.correlation1d(x, x, 2, 0, 1, 1)
    assert out.dtype == torch.float32
    torch.testing.assert_close(out, torch.ops.edgestereo_ops.correlation1d(x.float(), x.float(), 2, 0, 1, 1))
    d = torch.randn(1, 1, 3, 5, dtype=torch.float64)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert torch.ops.edgestereo_ops.disparity_warp(d, d, "zeros", False)[0].dtype == torch.float64


# The network under autocast against float32. The tiny preset in eval mode (BatchNorm on
# its running statistics, as in inference and fine-tuning with frozen statistics) on a
# 64 x 128 layered scene: bfloat16 convolutions (8 significant bits) through ~60 layers.
# Measured here (AMD EPYC, torch 2.13): disparity max |difference| 2.6 % of max |d|,
# mean 1.9 % of mean |d|, loss 1.9e-3 relative, parameter gradients' cosine 0.999. The
# tolerances are about twice that. (In
# train mode an untrained network is chaotic: float32 with its input perturbed by
# bfloat16's rounding, 2^-9, differs from float32 as much as autocast does.) Native
# against reference ops, both under autocast, differ only by the ops' float32 rounding.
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
