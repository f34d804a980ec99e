"""Loads the compiled library ``edgestereo_ops._C`` (importing it registers the dispatcher
ops) and exposes the choice of SIMD path and the output cache.

Without a loadable ``_C`` (an sdist unpacked without compiling, a failed build, a ``_C``
built for another torch) the package still imports: the public functions run the
pure-torch reference, and one :class:`NativeUnavailableWarning` says why the library did
not load (the loader's own error, and the torch the library was built for against the one
running, from the generated ``_build_info.py``). With ``EDGESTEREO_OPS_REQUIRE_NATIVE=1``
that is an :class:`ImportError` instead (CI and the test suite set it, so that a broken
build cannot pass them on the reference).
"""
from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import warnings

import torch

REQUIRE_NATIVE_ENV = "EDGESTEREO_OPS_REQUIRE_NATIVE"

__all__ = [
    "NativeUnavailableWarning",
    "native_available",
    "native_error",
    "cpu_capability",
    "best_cpu_capability",
    "supported_cpu_capabilities",
    "set_cpu_capability",
    "force_cpu_capability",
    "output_cache_info",
    "empty_output_cache",
    "set_output_cache_limit",
]


class NativeUnavailableWarning(RuntimeWarning):
    """The compiled kernels did not load; the ops run the pure-torch reference."""


def _build_info() -> str:
    """What the generated ``_build_info.py`` says the library was built for, or why not known."""
    try:
        info = importlib.import_module(f"{__package__}._build_info")
    except ImportError:
        return "no build information (edgestereo_ops/_build_info.py, written by the build, is missing)"
    built = getattr(info, "TORCH_VERSION", "?")
    target = getattr(info, "TORCH_TARGET_VERSION", None)
    plat = getattr(info, "PLATFORM", None)
    text = f"built against torch {built}"
    if target:
        text += f" (for torch >= {target})"
    if plat:
        text += f" on {plat}"
    return text


def _load() -> str | None:
    """Imports ``_C``; returns None, or the reason it could not be loaded."""
    if importlib.util.find_spec(f"{__package__}._C") is None:
        return (
            "edgestereo_ops._C is not built (no compiled library in the package): "
            "install with `pip install --no-build-isolation .` (or `-e .`) from the repository root"
        )
    try:
        importlib.import_module(f"{__package__}._C")
    except (ImportError, OSError, RuntimeError) as exc:
        return (
            f"edgestereo_ops._C failed to load: {type(exc).__name__}: {exc} "
            f"[{_build_info()}; running torch {torch.__version__}]; rebuild it against this torch "
            f"with `pip install --no-build-isolation .`"
        )
    return None


_ERROR = _load()
if _ERROR is not None:
    if os.environ.get(REQUIRE_NATIVE_ENV, "") not in ("", "0"):
        raise ImportError(f"{_ERROR} ({REQUIRE_NATIVE_ENV} is set: the native ops are required)")
    warnings.warn(
        f"{_ERROR}. The edgestereo_ops functions run the pure-torch reference instead "
        f"(edgestereo_ops.reference; correct, but much slower).",
        NativeUnavailableWarning,
        stacklevel=2,
    )

_ops = torch.ops.edgestereo_ops


def native_available() -> bool:
    """Whether the compiled kernels loaded (else every op runs the reference)."""
    return _ERROR is None


def native_error() -> str | None:
    """Why the compiled kernels did not load (None when they did)."""
    return _ERROR


def native_runs(t: torch.Tensor) -> bool:
    """Whether an op on ``t`` runs the native kernel: a CPU tensor and a loaded library.
    Everything else (other devices, no library) runs the reference."""
    return _ERROR is None and t.device.type == "cpu"


def register_fake(op: str):
    """``torch.library.register_fake`` for ``edgestereo_ops::op`` (nothing without the library)."""
    if _ERROR is not None:
        return lambda fn: fn
    return torch.library.register_fake(f"edgestereo_ops::{op}")


def register_autograd(op: str, backward, setup_context) -> None:
    """``torch.library.register_autograd`` for ``edgestereo_ops::op`` (nothing without the library)."""
    if _ERROR is None:
        torch.library.register_autograd(f"edgestereo_ops::{op}", backward, setup_context=setup_context)


def register_autocast(op: str) -> None:
    """The CPU autocast rule of ``edgestereo_ops::op``: its float32/half inputs cast to
    the op's autocast dtype (:func:`edgestereo_ops._precision.autocast_dtype`), then the
    op runs outside autocast (nothing without the library)."""
    if _ERROR is None:
        from ._precision import autocast_dtype

        torch.library.register_autocast(f"edgestereo_ops::{op}", "cpu", autocast_dtype(op))


def _native():
    if _ERROR is not None:
        raise RuntimeError(_ERROR)
    return _ops


# Every SIMD path of any build, and the paths a CPU whose best path is the key runs,
# portable first (x86-64 builds have portable, avx2, avx512; AArch64 builds portable
# and neon, NEON being part of every AArch64 CPU).
CPU_CAPABILITIES = ("portable", "avx2", "avx512", "neon")
_RUNS = {
    "portable": ("portable",),
    "avx2": ("portable", "avx2"),
    "avx512": ("portable", "avx2", "avx512"),
    "neon": ("portable", "neon"),
}


def cpu_capability() -> str:
    """The SIMD path the CPU kernels run now: 'avx512', 'avx2', 'neon' or 'portable'."""
    return _native().cpu_capability()


def best_cpu_capability() -> str:
    """The best SIMD path this CPU supports."""
    return _native().best_cpu_capability()


def supported_cpu_capabilities() -> list[str]:
    """The SIMD paths this build and CPU can run, portable first, the best one last."""
    return list(_RUNS[best_cpu_capability()])


def set_cpu_capability(isa: str) -> str:
    """Selects the SIMD path ('portable', 'avx2', 'avx512' or 'neon'; one of
    :func:`supported_cpu_capabilities`) for every op; returns the previous one. The
    environment variable EDGESTEREO_OPS_ISA does the same at import time."""
    return _native().set_cpu_capability(isa)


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
    return dict(zip(keys, _native().output_cache_info()))


def empty_output_cache() -> None:
    """Returns every cached output buffer to the system (live tensors are unaffected)."""
    _native().empty_output_cache()


def set_output_cache_limit(nbytes: int) -> int:
    """Sets the most freed bytes the output cache keeps (0 = no cache, freed buffers are
    returned at once); returns the previous limit."""
    if isinstance(nbytes, bool) or not isinstance(nbytes, int) or nbytes < 0:
        raise ValueError(f"nbytes: expected an int >= 0, got {nbytes!r}")
    return _native().set_output_cache_limit(nbytes)
