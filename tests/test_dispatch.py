"""Registry-driven tests of every op: the reference fallback (spied on, so that it must
really be called), the native path (which must not call it), and opcheck of the
dispatcher op and its backward on every SIMD path, in both dtypes, with gradients."""
from __future__ import annotations

import pytest
import torch

from edgestereo_ops import _lib, reference, registry
from op_cases import CASES

OPS = list(registry.OPS)
DTYPES = [torch.float32, torch.float64]


def test_every_op_has_test_cases():
    assert set(CASES) == set(registry.OPS)


@pytest.fixture
def spy(monkeypatch):
    """Wraps edgestereo_ops.reference.<op> and counts its calls."""

    def install(name):
        real = getattr(reference, name)
        calls = []

        def wrapper(*args, **kwargs):
            calls.append(args)
            return real(*args, **kwargs)

        monkeypatch.setattr(reference, name, wrapper)
        return calls

    return install


@pytest.mark.parametrize("name", OPS)
def test_other_devices_run_the_reference(name, spy):
    # The meta device stands in for CUDA/MPS. The fake kernels would answer there too,
    # so the spy is what shows that the reference ran.
    calls = spy(name)
    out = registry.OPS[name].function(*CASES[name](torch.float32, device="meta").args)
    assert len(calls) == 1
    assert all(t.device.type == "meta" for t in (out if isinstance(out, tuple) else (out,)))


@pytest.mark.parametrize("name", OPS)
def test_without_the_library_cpu_runs_the_reference(name, spy, monkeypatch):
    case = CASES[name](torch.float64, requires_grad=True)
    want = getattr(reference, name)(*case.args)
    monkeypatch.setattr(_lib, "_ERROR", "simulated: edgestereo_ops._C did not load")
    calls = spy(name)
    out = registry.OPS[name].function(*case.args)
    assert len(calls) == 1
    assert torch.equal(out, want)


@pytest.mark.parametrize("name", OPS)
def test_cpu_runs_the_native_kernel(name, spy):
    calls = spy(name)
    out = registry.OPS[name].function(*CASES[name](torch.float64).args)
    assert calls == [] and out.device.type == "cpu"


def _outputs(out):
    return out if isinstance(out, tuple) else (out,)


@pytest.mark.parametrize("requires_grad", [False, True])
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", OPS)
def test_opcheck(name, dtype, requires_grad, isa):
    op = registry.OPS[name]
    case = CASES[name](dtype, requires_grad=requires_grad)
    forward = getattr(torch.ops.edgestereo_ops, name).default
    torch.library.opcheck(forward, case.op_args)
    with torch.no_grad():
        grad = torch.randn_like(_outputs(forward(*case.op_args))[0])
    backward = getattr(torch.ops.edgestereo_ops, op.backward).default
    # With inputs that require grad, the backward ops get the schema and fake-tensor checks
    # only: their own autograd (double backward) is checked by gradgradcheck against the
    # reference in tests/test_double_backward.py.
    kwargs = {} if not requires_grad else {"test_utils": ("test_schema", "test_faketensor")}
    for need in ((True, True), (True, False), (False, True)):
        torch.library.opcheck(backward, case.backward_args(grad, *need), **kwargs)


@pytest.mark.parametrize("name", OPS)
def test_module_runs_the_registry_implementation(name, spy):
    op = registry.OPS[name]
    case = CASES[name](torch.float64)
    params = {"correlation1d": dict(max_disp=5, min_disp=-2, stride=1, groups=3),
              "disparity_warp": dict(padding_mode="border"),
              "edge_aware_smoothness": dict(beta=1.5, reduction="sum")}[name]
    calls = spy(name)
    native = op.module(**params)(*case.args[:2])
    assert calls == []
    module = op.module(**params, ops="reference")
    assert module.ops == "reference" and "ops='reference'" in repr(module)
    torch.testing.assert_close(module(*case.args[:2]), native, rtol=1e-12, atol=1e-12)
    assert len(calls) == 1
    with pytest.raises(ValueError, match=r"ops: expected one of \('native', 'reference'\)"):
        op.module(**params, ops="cuda")
