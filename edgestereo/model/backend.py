"""Op-backend selector: our compiled kernels (``"native"``) or the pure-torch references.

The model never imports ``edgestereo_ops`` at import time: the native functions are
looked up when an op is called, so the model (and ``ops="reference"``) works on a
checkout whose extension is not built yet, and the error, if any, comes at the first
call with a message that says what to do.

Every call is wrapped in a ``torch.profiler.record_function`` range named
``edgestereo::<op>`` (the same name for both backends), so a profile attributes the
time spent in our three ops identically whichever backend runs them.
"""
from __future__ import annotations

import importlib

from torch.profiler import record_function

BACKENDS = ("native", "reference")
OPS = ("correlation1d", "disparity_warp", "edge_aware_smoothness")
RANGE_PREFIX = "edgestereo::"


class OpsBackend:
    """The three ops of one backend. ``OpsBackend("native")`` or ``OpsBackend("reference")``.

    Signatures are those of :mod:`edgestereo_ops` (identical for both backends):

    - ``correlation1d(left, right, max_disp, min_disp=0, stride=1, groups=1)``:
      ``Tensor[B, C, H, W] x 2 -> Tensor[B, D, H, W]``;
    - ``disparity_warp(features, disparity, padding_mode="zeros", return_mask=False)``:
      ``Tensor[B, C, H, W], Tensor[B, 1, H, W] -> Tensor[B, C, H, W]``;
    - ``edge_aware_smoothness(disparity, edge, beta=2.0, mask=None, reduction="mean")``.
    """

    def __init__(self, name: str = "native"):
        if name not in BACKENDS:
            raise ValueError(f"ops: expected one of {BACKENDS}, got {name!r}")
        self.name = name

    def __repr__(self) -> str:
        return f"OpsBackend({self.name!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, OpsBackend) and other.name == self.name

    def __hash__(self) -> int:
        return hash(self.name)

    def module(self):
        """The module holding this backend's functions (imported now, on first use)."""
        if self.name == "reference":
            return importlib.import_module("edgestereo_ops.reference")
        try:
            return importlib.import_module("edgestereo_ops")
        except ImportError as e:  # the compiled extension is missing or broken
            raise ImportError(
                "ops='native' needs the compiled edgestereo_ops extension, which failed to "
                f"import ({e}); build it with `pip install --no-build-isolation -e .`, "
                "or construct the model with ops='reference'"
            ) from e

    def function(self, op: str):
        if op not in OPS:
            raise ValueError(f"op: expected one of {OPS}, got {op!r}")
        fn = getattr(self.module(), op, None)
        if fn is None:
            raise ImportError(f"edgestereo_ops ({self.name} backend) does not provide {op}")
        return fn

    def correlation1d(self, left, right, max_disp, min_disp=0, stride=1, groups=1):
        with record_function(RANGE_PREFIX + "correlation1d"):
            return self.function("correlation1d")(left, right, max_disp, min_disp, stride, groups)

    def disparity_warp(self, features, disparity, padding_mode="zeros", return_mask=False):
        with record_function(RANGE_PREFIX + "disparity_warp"):
            return self.function("disparity_warp")(features, disparity, padding_mode, return_mask)

    def edge_aware_smoothness(self, disparity, edge, beta=2.0, mask=None, reduction="mean"):
        with record_function(RANGE_PREFIX + "edge_aware_smoothness"):
            return self.function("edge_aware_smoothness")(disparity, edge, beta, mask, reduction)


def get_backend(ops: "str | OpsBackend") -> OpsBackend:
    """``"native"``, ``"reference"`` or an :class:`OpsBackend` -> an :class:`OpsBackend`."""
    return ops if isinstance(ops, OpsBackend) else OpsBackend(ops)


def native_available(ops=OPS) -> tuple[bool, str]:
    """(True, "") when the native versions of ``ops`` (default: all three) import, else
    (False, the reason). The model itself needs correlation1d and disparity_warp."""
    try:
        backend = OpsBackend("native")
        for op in ops:
            backend.function(op)
    except ImportError as e:
        return False, str(e)
    return True, ""


__all__ = ["BACKENDS", "OPS", "OpsBackend", "get_backend", "native_available"]
