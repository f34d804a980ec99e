"""pytest-benchmark: correlation1d, the report's cases (edgestereo_ops.bench.correlation)."""
from __future__ import annotations

import pytest

from edgestereo_ops.bench import correlation as section


@pytest.fixture(scope="module", params=list(section.SIZES))
def inputs(request):
    c, h, w, max_disp, min_disp = section.SIZES[request.param]
    left, right, grad = section.make_inputs(c, h, w, max_disp, min_disp)
    return request.param, (left, right, max_disp, min_disp, grad)


@pytest.mark.parametrize("impl", list(section.IMPLS))
@pytest.mark.parametrize("direction", ["forward", "forward_backward"])
def test_correlation1d(record, inputs, impl, direction):
    size, args = inputs
    make = getattr(section, direction)
    record(f"correlation1d {direction} {size}", impl, make(section.IMPLS[impl], *args))
