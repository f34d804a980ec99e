"""Backend parity: the same weights and inputs on ops="native" and ops="reference" give the
same outputs and the same gradients of every parameter (and of the inputs)."""
from __future__ import annotations

import copy

import pytest
import torch

import edgestereo_ops
from conftest import TOLERANCES
from edgestereo.model import EdgeStereo


@pytest.fixture(autouse=True)
def native_loaded():
    # Without the compiled kernels ops="native" would run the reference too, and the
    # comparison would pass comparing the reference with itself: fail instead.
    assert edgestereo_ops.native_available(), edgestereo_ops.native_error()


TOL = TOLERANCES["model"]  # relative to the largest magnitude of each compared tensor


pytestmark = pytest.mark.usefixtures("one_thread")


def _close(name, got, want, tol):
    scale = want.abs().max().item() if want.numel() else 0.0
    err = (got - want).abs().max().item() if want.numel() else 0.0
    assert err <= tol * max(scale, 1e-12), f"{name}: max |diff| {err:.3g} vs max |ref| {scale:.3g}"


def _run(model, left, right, weights):
    left = left.clone().requires_grad_(True)
    right = right.clone().requires_grad_(True)
    out = model(left, right)
    tensors = {f"disp_{s}": d for s, d in zip(out["scales"], out["disparities"])}
    tensors["edge"] = out["edge"]
    tensors["edge_logits"] = out["edge_logits"]
    tensors.update({f"side{k}": t for k, t in enumerate(out["edge_side_logits"], start=1)})
    # Random weights per output: every element's gradient path is exercised, none cancels.
    loss = sum((t * weights[k]).sum() for k, t in tensors.items())
    loss.backward()
    grads = {n: p.grad for n, p in model.named_parameters()}
    grads["input.left"], grads["input.right"] = left.grad, right.grad
    return tensors, grads


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("pyramid", ["RP_4", "RP_8"])
def test_native_and_reference_backends_agree(dtype, pyramid):
    torch.manual_seed(0)
    ref = EdgeStereo.tiny(pyramid=pyramid, ops="reference").to(dtype)
    nat = copy.deepcopy(ref).set_ops("native")
    b, h, w = 2, 37, 70  # odd: the model pads inside and crops back
    left, right = torch.randn(b, 3, h, w, dtype=dtype), torch.randn(b, 3, h, w, dtype=dtype)
    weights = {k: torch.randn(s, dtype=dtype) for k, s in _output_shapes(ref, b, h, w).items()}

    out_ref, grad_ref = _run(ref, left, right, weights)
    out_nat, grad_nat = _run(nat, left, right, weights)
    tol = TOL[dtype]
    for k in out_ref:
        _close(k, out_nat[k].detach(), out_ref[k].detach(), tol)
    assert grad_ref.keys() == grad_nat.keys()
    for k in grad_ref:
        assert grad_ref[k] is not None and grad_nat[k] is not None, k
        _close(f"grad {k}", grad_nat[k], grad_ref[k], tol)
    # BatchNorm running statistics were updated identically too.
    for (k, a), (_, r) in zip(nat.named_buffers(), ref.named_buffers()):
        if a.is_floating_point():
            _close(k, a, r, tol)


def _output_shapes(model, b, h, w):
    """The documented output shapes, keyed as in _run."""
    shapes = {f"disp_{s}": (b, 1, -(-h // s), -(-w // s)) for s in model.scales}
    half = (b, 1, -(-h // 2), -(-w // 2))
    shapes.update(edge=half, edge_logits=half, **{f"side{k}": half for k in range(1, 5)})
    return shapes


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_smoothness_through_both_backends(dtype):
    torch.manual_seed(1)
    disp = torch.randn(2, 1, 19, 35, dtype=dtype)
    edge = torch.rand(2, 1, 19, 35, dtype=dtype)
    results = []
    for name in ("reference", "native"):
        d, e = disp.clone().requires_grad_(True), edge.clone().requires_grad_(True)
        loss = edgestereo_ops.EdgeAwareSmoothnessLoss(beta=2.0, ops=name)(d, e)
        loss.backward()
        results.append((loss.detach(), d.grad, e.grad))
    for what, r, n in zip(("loss", "grad disparity", "grad edge"), *results):
        _close(what, n, r, TOL[dtype])
