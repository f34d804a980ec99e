"""pytest-benchmark: disparity_warp, the report's cases (edgestereo_ops.bench.warp)."""
from __future__ import annotations

import pytest

from edgestereo_ops.bench import warp as section


@pytest.fixture(scope="module", params=section.SIZES, ids=lambda s: "C=%d H=%d W=%d" % s)
def inputs(request):
    return "C=%d H=%d W=%d" % request.param, section.make_inputs(*request.param)


@pytest.mark.parametrize("impl", [i for i in section.IMPLS if i != section.NO_CACHE])
@pytest.mark.parametrize("direction", ["forward", "forward_backward"])
def test_disparity_warp(record, inputs, impl, direction):
    size, args = inputs
    make = getattr(section, direction)
    record(f"disparity_warp {direction} {size}", impl, make(section.IMPLS[impl], *args))
