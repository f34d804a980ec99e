"""The base of the ops' modules: an ``ops`` attribute chooses the implementation, and
each call is a profiler range with the op's name."""
from __future__ import annotations

import torch
from torch import nn

from ._checks import check_backend

# Profiler ranges around each module call: "edgestereo_ops.<op>", the same for both
# implementations, so a profile attributes the time of an op the same way for either
# (the dispatcher's own events are named "edgestereo_ops::<op>").
RANGE_PREFIX = "edgestereo_ops."


class OpModule(nn.Module):
    """``ops="native"``: our kernels (the reference where they do not run);
    ``ops="reference"``: the pure-torch reference. Settable: ``module.ops = "reference"``."""

    op: str  # the op's name in edgestereo_ops.registry

    def __init__(self, ops: str = "native"):
        super().__init__()
        self.ops = check_backend(ops)

    def __setattr__(self, name, value):
        if name == "ops":
            check_backend(value)
        super().__setattr__(name, value)

    def call(self, *args):
        from .registry import implementation

        fn = implementation(self.op, self.ops)
        if not torch.autograd.profiler._is_profiler_enabled:
            return fn(*args)
        with torch.profiler.record_function(RANGE_PREFIX + self.op):
            return fn(*args)

    def _ops_repr(self) -> str:
        return "" if self.ops == "native" else f", ops={self.ops!r}"
