"""Fast CPU stereo-matching ops for PyTorch.

Each op is a dispatcher op (``torch.ops.edgestereo_ops.*``) with a hand-written CPU
kernel, a fake kernel for ``torch.compile``/``torch.export`` and an autograd formula;
on other devices, and where the compiled library does not load (see
:func:`native_error`), the public functions fall back to the pure-torch references in
:mod:`edgestereo_ops.reference`.
"""
from . import reference, registry
from ._lib import (
    NativeUnavailableWarning,
    best_cpu_capability,
    cpu_capability,
    empty_output_cache,
    force_cpu_capability,
    native_available,
    native_error,
    output_cache_info,
    set_cpu_capability,
    set_output_cache_limit,
)
from ._module import OpModule
from .correlation import Correlation1d, correlation1d
from .smoothness import EdgeAwareSmoothnessLoss, edge_aware_smoothness
from .warp import DisparityWarp, disparity_warp

__version__ = "0.1.0"

__all__ = [
    "correlation1d",
    "Correlation1d",
    "disparity_warp",
    "DisparityWarp",
    "edge_aware_smoothness",
    "EdgeAwareSmoothnessLoss",
    "cpu_capability",
    "best_cpu_capability",
    "set_cpu_capability",
    "force_cpu_capability",
    "output_cache_info",
    "empty_output_cache",
    "set_output_cache_limit",
    "native_available",
    "native_error",
    "NativeUnavailableWarning",
    "OpModule",
    "reference",
    "registry",
]
