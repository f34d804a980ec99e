"""pytest-benchmark: edge_aware_smoothness, the report's cases (edgestereo_ops.bench.smoothness)."""
from __future__ import annotations

import pytest

from edgestereo_ops.bench import smoothness as section


@pytest.fixture(scope="module", params=section.SIZES + [section.CALL_COST_SIZE],
                ids=lambda s: "B%d-%dx%d" % s)
def inputs(request):
    return "B=%d %dx%d" % request.param, section.make_inputs(*request.param)


@pytest.mark.parametrize("impl", list(section.IMPLS))
@pytest.mark.parametrize("direction", ["forward", "forward_backward"])
def test_edge_aware_smoothness(record, inputs, impl, direction):
    size, args = inputs
    make = getattr(section, direction)
    record(f"edge_aware_smoothness {direction} {size}", impl, make(section.IMPLS[impl], *args), rounds=50)
