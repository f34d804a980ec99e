"""The run-time choice of the SIMD path: each call runs wholly on one path, even while
another thread changes the path (each op looks its kernel table up once per call and
takes everything, scratch sizes included, from that one table)."""
from __future__ import annotations

import os
import platform
import subprocess
import sys
import threading

import pytest
import torch

import edgestereo_ops as eo

from conftest import num_threads, supported_isas

# The paths of each architecture's build, portable first and the best one the CPU may
# have last (NEON is part of every AArch64 CPU).
_ARCH_PATHS = {"x86_64": ("portable", "avx2", "avx512"), "aarch64": ("portable", "neon")}


def test_detected_path_belongs_to_this_architecture():
    paths = supported_isas()
    assert paths[0] == "portable"
    assert paths[-1] == eo.best_cpu_capability()
    arch = _ARCH_PATHS.get(platform.machine().lower())
    if arch is not None:
        assert tuple(paths) == arch[: len(paths)]
    if platform.machine().lower() == "aarch64":
        assert eo.best_cpu_capability() == "neon"
    if not os.environ.get("EDGESTEREO_OPS_ISA"):
        assert eo.cpu_capability() == eo.best_cpu_capability()


def test_unsupported_or_unknown_path_is_refused():
    previous = eo.cpu_capability()
    for name in ("avx2", "avx512", "neon"):
        if name in supported_isas():
            continue
        # A path of another architecture or one this CPU lacks: an error, not a crash.
        with pytest.raises(ValueError, match=f"isa: '{name}' is not supported by this CPU"):
            eo.set_cpu_capability(name)
    with pytest.raises(ValueError, match="isa: expected one of 'portable', 'avx2', 'avx512', 'neon', got 'sse9'"):
        eo.set_cpu_capability("sse9")
    assert eo.cpu_capability() == previous


def test_paths_left_out_of_the_build_are_refused():
    # A build may leave SIMD paths out (EDGESTEREO_ISAS; the sanitizer run builds only
    # the paths its CPU runs): they are never reported as supported and selecting one is
    # a clear error, whether the CPU lacks the path or the build does.
    info = pytest.importorskip("edgestereo_ops._build_info")
    left_out = getattr(info, "ISAS_LEFT_OUT", [])
    if not left_out:
        pytest.skip("this build compiles every path of its architecture")
    previous = eo.cpu_capability()
    for name in left_out:
        assert name not in supported_isas()
        with pytest.raises(ValueError, match=f"isa: '{name}' (is not supported by this CPU|"
                                             "was left out of this build)"):
            eo.set_cpu_capability(name)
    assert eo.cpu_capability() == previous


def test_environment_selects_the_path_at_import():
    code = "import edgestereo_ops as eo; print(eo.cpu_capability())"
    for wanted, expect in (("portable", "portable"), ("sse9", eo.best_cpu_capability())):
        env = dict(os.environ, EDGESTEREO_OPS_ISA=wanted)
        try:
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, check=True).stdout.split()
        except OSError as e:  # an emulated interpreter (tests/aarch64.sh) cannot exec itself
            pytest.skip(f"cannot start {sys.executable}: {e}")
        # An unknown request falls back to the best path instead of failing the import.
        assert out[-1] == expect, out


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
