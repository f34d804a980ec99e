"""Shared fixtures: tolerances per dtype, the SIMD paths this CPU can run, threads."""
from __future__ import annotations

import os

# A missing or broken compiled library must fail the suite, not pass it on the
# reference fallback: set before anything imports edgestereo_ops.
os.environ["EDGESTEREO_OPS_REQUIRE_NATIVE"] = "1"

import pytest
import torch

# The one tolerance table of the suite. "op": a kernel against the vectorised reference
# in the same dtype (float32 kernels sum in another order; float64 ones agree to
# rounding). "scaled": relative to the largest |expected| (atol = rtol * that scale):
# the smoothness loss (its float32 exp differs by a few ulp and it sums in double; a
# 'mean' gradient is ~1/N) and any op against the float64 oracle, float32 inputs
# included. "model": the network on both backends, relative to each tensor's largest
# magnitude (float64: rounding differences ~1e-16 grown through ~60 layers and
# BatchNorm; float32: the same at ~1e-7).
TOLERANCES = {
    "op": {torch.float32: dict(rtol=1e-4, atol=1e-5), torch.float64: dict(rtol=1e-10, atol=1e-12)},
    "scaled": {torch.float32: 2e-5, torch.float64: 1e-12},
    "model": {torch.float32: 2e-4, torch.float64: 1e-9},
}

from edgestereo_ops.bench.timing import threads as num_threads  # noqa: E402,F401  (for the tests)

from edgestereo_ops._lib import CPU_CAPABILITIES  # noqa: E402  (every path of any build)


def supported_isas() -> list[str]:
    """The paths this build and CPU run, portable first."""
    import edgestereo_ops

    return edgestereo_ops.supported_cpu_capabilities()


@pytest.fixture(params=CPU_CAPABILITIES)
def isa(request):
    """Runs the test once per SIMD path (skipping paths this CPU lacks)."""
    import edgestereo_ops

    if request.param not in supported_isas():
        pytest.skip(f"this CPU does not support the {request.param} path")
    with edgestereo_ops.force_cpu_capability(request.param):
        assert edgestereo_ops.cpu_capability() == request.param
        yield request.param


def assert_close(actual, expected, dtype=None, **overrides):
    """Kernel output against the reference (the "op" tolerance of ``dtype``)."""
    tol = dict(TOLERANCES["op"][dtype or expected.dtype])
    tol.update(overrides)
    torch.testing.assert_close(actual, expected, **tol)


def assert_scaled_close(actual, expected, dtype=None, kind="scaled"):
    """``|actual - expected| <= rtol * (|expected| + max |expected|)``, rtol from the table
    (``dtype``: the dtype the result was computed in, default ``actual``'s)."""
    rtol = TOLERANCES[kind][dtype or actual.dtype]
    expected = expected.to(actual.dtype)
    scale = expected.abs().max().item() if expected.numel() else 0.0
    torch.testing.assert_close(actual, expected, rtol=rtol, atol=rtol * scale + 1e-30)


def layouts(t: torch.Tensor, layout: str) -> torch.Tensor:
    """The same values in another memory layout."""
    if layout == "contiguous":
        return t.contiguous()
    if layout == "channels_last":
        return t.contiguous(memory_format=torch.channels_last)
    if layout == "noncontiguous":
        # Every other column of a twice-as-wide tensor: a real stride, not a copy.
        wide = torch.zeros(*t.shape[:-1], 2 * t.shape[-1], dtype=t.dtype)
        wide[..., ::2] = t
        view = wide[..., ::2]
        assert not view.is_contiguous() or t.shape[-1] <= 1
        return view
    raise ValueError(layout)


@pytest.fixture(scope="module")
def one_thread():
    """One torch thread for a module (``pytestmark = pytest.mark.usefixtures("one_thread")``):
    tests that check numbers, not speed, stay fast on a busy machine (two OpenMP threads on
    cores other jobs are using spend most of their time waiting)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    """An untrained tiny-preset checkpoint (max_disp 8, seed 0): for the API, predict and
    evaluate tests, whose checks do not depend on the weights being trained."""
    from edgestereo.checkpoint import save_checkpoint
    from edgestereo.model import EdgeStereo, tiny_config

    torch.manual_seed(0)
    config = tiny_config(max_disp=8)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, {"config": {**config, "blocks": list(config["blocks"])},
                           "model": EdgeStereo(**config).state_dict()})
    return path
