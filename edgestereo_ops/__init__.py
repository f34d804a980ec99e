"""Fast CPU stereo-matching ops for PyTorch.

Each op is a dispatcher op (``torch.ops.edgestereo_ops.*``) with a hand-written CPU
kernel, a fake kernel for ``torch.compile``/``torch.export`` and an autograd formula;
on other devices, and where the compiled library does not load (see
:func:`native_error`), the public functions fall back to the pure-torch references in
:mod:`edgestereo_ops.reference`.
"""
from . import reference, registry
from . import _lib
from ._lib import *  # noqa: F401,F403  (its __all__: loading, SIMD path, output cache)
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
    "OpModule",
    "reference",
    "registry",
] + _lib.__all__
