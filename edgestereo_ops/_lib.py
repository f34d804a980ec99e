"""Loads the compiled library (which registers the dispatcher ops) and exposes the
choice of SIMD path."""
from __future__ import annotations

import contextlib

import torch

try:
    from . import _C  # noqa: F401  (importing runs the TORCH_LIBRARY registrations)
except ImportError as exc:  # pragma: no cover - only without a build
    raise ImportError(
        "edgestereo_ops._C is not built: install with "
        "`pip install --no-build-isolation .` (or `-e .`) from the repository root"
    ) from exc

_ops = torch.ops.edgestereo_ops


def cpu_capability() -> str:
    """The SIMD path the CPU kernels run now: 'avx512', 'avx2' or 'portable'."""
    return _ops.cpu_capability()


def best_cpu_capability() -> str:
    """The best SIMD path this CPU supports."""
    return _ops.best_cpu_capability()


def set_cpu_capability(isa: str) -> str:
    """Selects the SIMD path ('portable', 'avx2', 'avx512'; at most the best one this
    CPU supports) for every op; returns the previous one. The environment variable
    EDGESTEREO_OPS_ISA does the same at import time."""
    return _ops.set_cpu_capability(isa)


@contextlib.contextmanager
def force_cpu_capability(isa: str):
    """Runs a block on the given SIMD path, then restores the previous one."""
    previous = set_cpu_capability(isa)
    try:
        yield
    finally:
        set_cpu_capability(previous)
