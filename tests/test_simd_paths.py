"""The run-time choice of the SIMD path: each call runs wholly on one path, even while
another thread changes the path (each op looks its kernel table up once per call and
takes everything, scratch sizes included, from that one table)."""
from __future__ import annotations

import threading

import pytest
import torch

import edgestereo_ops as eo

from conftest import num_threads, supported_isas


def _calls():
    """(name, fn() -> tuple of tensors) for every op, forward and backward."""
    g = torch.Generator().manual_seed(0)
    a = torch.randn(1, 32, 48, 200, generator=g)
    b = torch.randn(1, 32, 48, 200, generator=g)
    d = torch.rand(1, 1, 48, 200, generator=g) * 20
    # Rough in one half (scalar blocks), smooth in the other (window blocks).
    d[..., 100:] = torch.linspace(0, 20, 100)
    e = torch.rand(1, 1, 48, 200, generator=g)
    gc = torch.randn(1, 1, 29, 48, 200, generator=g)
    gw = torch.randn(1, 32, 48, 200, generator=g)
    ops = torch.ops.edgestereo_ops
    return [
        ("correlation1d", lambda: (ops.correlation1d(a, b, 24, -4, 1, 1),)),
        ("correlation1d_backward",
         lambda: ops.correlation1d_backward(gc, a, b, 24, -4, 1, 1, True, True)),
        ("disparity_warp", lambda: ops.disparity_warp(a, d, "zeros", True)),
        ("disparity_warp_backward",
         lambda: ops.disparity_warp_backward(gw, a, d, "zeros", True, True)),
        ("edge_aware_smoothness",
         lambda: (ops.edge_aware_smoothness(d, e, 2.0, None, "none"),)),
        ("edge_aware_smoothness_backward",
         lambda: ops.edge_aware_smoothness_backward(e, d, e, 2.0, None, "none", True, True)),
    ]


@pytest.mark.skipif(len(supported_isas()) < 2, reason="this CPU has only the portable path")
def test_path_changes_while_calls_run():
    calls = _calls()
    paths = supported_isas()
    # Each path's own results (the paths may differ in the last bits: other FMA use and
    # summation orders, so a call is checked against all of them).
    expected = {}
    for isa in paths:
        with eo.force_cpu_capability(isa):
            for name, fn in calls:
                expected.setdefault(name, []).append(fn())
    failures = []
    stop = threading.Event()
    previous = eo.cpu_capability()

    def flip():
        i = 0
        while not stop.is_set():
            eo.set_cpu_capability(paths[i % len(paths)])
            i += 1

    def call():
        for _ in range(40):
            for name, fn in calls:
                got = fn()
                if not any(all(torch.equal(x, y) for x, y in zip(got, want))
                           for want in expected[name]):
                    failures.append(name)

    try:
        with num_threads(2):
            flipper = threading.Thread(target=flip)
            flipper.start()
            callers = [threading.Thread(target=call) for _ in range(2)]
            for t in callers:
                t.start()
            for t in callers:
                t.join()
            stop.set()
            flipper.join()
    finally:
        stop.set()
        eo.set_cpu_capability(previous)
    assert not failures, f"results matching no path: {sorted(set(failures))}"
