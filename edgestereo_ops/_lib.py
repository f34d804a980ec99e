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


def output_cache_info() -> dict:
    """The cache of large output buffers the CPU kernels allocate from.

    Outputs of 4 MiB and more (cost volumes, warped features, their gradients) are
    taken from buffers freed by earlier calls of the exact same size, when there is one:
    a fresh buffer of tens of MB is faulted in page by page at its first write, which
    costs as much as the op itself at 544 x 960. Like torch.cuda's caching allocator,
    the memory stays with the process until :func:`empty_output_cache`. The limit on
    cached (freed) bytes is ``EDGESTEREO_OPS_CACHE_MB`` MiB (default 1024; 0 turns the
    cache off), or :func:`set_output_cache_limit`.

    Returns a dict with ``cached_bytes``, ``cached_buffers``, ``limit_bytes``, ``hits``
    and ``misses`` (allocations served from the cache and not).
    """
    keys = ("cached_bytes", "cached_buffers", "limit_bytes", "hits", "misses")
    return dict(zip(keys, _ops.output_cache_info()))


def empty_output_cache() -> None:
    """Returns every cached output buffer to the system (live tensors are unaffected)."""
    _ops.empty_output_cache()


def set_output_cache_limit(nbytes: int) -> int:
    """Sets the most freed bytes the output cache keeps (0 = no cache, freed buffers are
    returned at once); returns the previous limit."""
    if isinstance(nbytes, bool) or not isinstance(nbytes, int) or nbytes < 0:
        raise ValueError(f"nbytes: expected an int >= 0, got {nbytes!r}")
    return _ops.set_output_cache_limit(nbytes)
