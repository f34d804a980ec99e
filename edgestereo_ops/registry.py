"""The one table of the ops: what the model backend, training, the benchmark report and
the tests read. Nothing else lists the ops.

Adding an op ``foo``: its kernel folder ``csrc/foo/`` and schema lines in
``csrc/registration.cpp``; ``edgestereo_ops/foo.py`` (public function, module, fake
kernels, autograd); its reference function in ``reference.py``; its benchmark section
``edgestereo_ops/bench/foo.py``; its ONNX translation in ``edgestereo_ops/onnx.py``;
``tests/test_foo.py``, its float64 oracle in ``tests/oracles.py`` and its cases in
``tests/op_cases.py``; and one entry in :data:`OPS` below.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from torch import nn

from . import correlation, reference, smoothness, warp
from ._checks import BACKENDS, check_backend


@dataclass(frozen=True)
class Op:
    name: str  # the public function, and the dispatcher op edgestereo_ops::<name>
    function: Callable  # the native kernel where it runs, the reference elsewhere
    module: type[nn.Module]  # the function as a module
    backward: str  # the dispatcher op of its backward (edgestereo_ops::<backward>)
    bench: str  # its benchmark section (edgestereo_ops.bench.<bench>)

    @property
    def reference(self) -> Callable:
        """The pure-torch version: ``edgestereo_ops.reference.<name>``, looked up at each
        use, as the public functions' fallback does (one definition for both)."""
        return getattr(reference, self.name)

    def implementation(self, backend: str) -> Callable:
        """The function of ``backend``: "native" (our kernels; the reference where they
        do not run) or "reference"."""
        return self.function if check_backend(backend) == "native" else self.reference


OPS: dict[str, Op] = {
    op.name: op
    for op in (
        Op("correlation1d", correlation.correlation1d, correlation.Correlation1d,
           "correlation1d_backward", "correlation"),
        Op("disparity_warp", warp.disparity_warp, warp.DisparityWarp, "disparity_warp_backward", "warp"),
        Op("edge_aware_smoothness", smoothness.edge_aware_smoothness, smoothness.EdgeAwareSmoothnessLoss,
           "edge_aware_smoothness_backward", "smoothness"),
    )
}


def get(name: str) -> Op:
    """The entry of op ``name``."""
    if name not in OPS:
        raise ValueError(f"op: expected one of {tuple(OPS)}, got {name!r}")
    return OPS[name]


def implementation(name: str, backend: str = "native") -> Callable:
    """The function of op ``name`` in ``backend`` ("native" or "reference")."""
    return get(name).implementation(backend)


__all__ = ["BACKENDS", "OPS", "Op", "check_backend", "get", "implementation"]
