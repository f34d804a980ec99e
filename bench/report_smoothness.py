"""Benchmark section: edge_aware_smoothness, native kernel vs the pure-torch reference.

    python bench/report_smoothness.py [--quick]     # this section alone

The loss is memory-bound: its minimal traffic is reading d and E (forward: 8 bytes
per float32 pixel) and, for forward+backward, also writing both gradients (16 bytes
per pixel; the backward's second read of d and E is not counted, as a fused kernel
pair could keep it in cache at best). "% of limit" is that byte count at the copy
bandwidth measured in the same run, over the measured time.
"""
from __future__ import annotations

import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import edgestereo_ops  # noqa: E402
from edgestereo_ops import reference  # noqa: E402

from _timing import median_ms  # noqa: E402

SCALES = [(544, 960), (272, 480), (136, 240)]  # the pyramid's scales
QUICK_SCALES = [(272, 480), (136, 240)]


def _reps(fn, budget_s: float, lo: int, hi: int) -> int:
    """Enough repetitions to fill about budget_s (microsecond calls need hundreds)."""
    import time

    fn()
    t0 = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t0, 1e-7)
    return int(min(hi, max(lo, budget_s / one)))


def _row(op, size, impl, ms, spread, machine, nbytes, ref_ms):
    bound_ms = nbytes / (machine["copy_gbps"] * 1e9) * 1e3
    return {
        "op": op,
        "size": size,
        "impl": impl,
        "median_ms": ms,
        "spread_ms": spread,
        "gbps": nbytes / (ms * 1e-3) / 1e9,
        "pct": 100 * bound_ms / ms,
        "vs_ref": ref_ms / ms,
        "threads": machine["threads"],
    }


def run(machine: dict, quick: bool = False) -> list[dict]:
    rows = []
    budget = 0.2 if quick else 1.0
    for h, w in QUICK_SCALES if quick else SCALES:
        for b in (1, 4):
            g = torch.Generator().manual_seed(0)
            disparity = (4 * torch.randn(b, 1, h, w, generator=g)).requires_grad_()
            edge = torch.rand(b, 1, h, w, generator=g).requires_grad_()
            size = f"B={b} {h}x{w}"
            pixel_bytes = 4 * disparity.numel()

            def fwd(fn):
                def call():
                    with torch.no_grad():
                        fn(disparity, edge)
                return call

            def fwd_bwd(fn):
                def call():
                    torch.autograd.grad(fn(disparity, edge), (disparity, edge))
                return call

            impls = [("native", edgestereo_ops.edge_aware_smoothness),
                     ("reference", reference.edge_aware_smoothness)]
            for op, make, nbytes in (
                ("edge_aware_smoothness fwd", fwd, 2 * pixel_bytes),  # read d, E
                ("edge_aware_smoothness fwd+bwd", fwd_bwd, 4 * pixel_bytes),  # + write 2 grads
            ):
                times = {}
                for impl, fn in impls:
                    call = make(fn)
                    slow = impl == "reference"
                    reps = _reps(call, budget / (2 if slow else 1), 5, 101 if slow else 2001)
                    times[impl] = median_ms(call, warmup=2, reps=reps, max_seconds=10 * budget)
                ref_ms = times["reference"][0]
                for impl, _ in impls:
                    rows.append(_row(op, size, impl, *times[impl], machine, nbytes, ref_ms))
    rows.extend(_overhead_rows(machine, budget))
    return rows


def _overhead_rows(machine: dict, budget: float) -> list[dict]:
    """The fixed cost of one call (Python wrapper, dispatcher, autograd, allocation) on
    an 8x8 map, where the arithmetic is negligible."""
    rows = []
    disparity = torch.randn(1, 1, 8, 8).requires_grad_()
    edge = torch.rand(1, 1, 8, 8).requires_grad_()
    impls = [("native", edgestereo_ops.edge_aware_smoothness),
             ("reference", reference.edge_aware_smoothness)]
    for op, grads in (("edge_aware_smoothness fwd", False), ("edge_aware_smoothness fwd+bwd", True)):
        times = {}
        for impl, fn in impls:
            def call(fn=fn):
                if grads:
                    torch.autograd.grad(fn(disparity, edge), (disparity, edge))
                else:
                    with torch.no_grad():
                        fn(disparity, edge)
            reps = _reps(call, budget / 4, 101, 2001)
            times[impl] = median_ms(call, warmup=20, reps=reps, max_seconds=5 * budget)
        for impl, _ in impls:
            rows.append(_row(op, "B=1 8x8 (per-call cost)", impl, *times[impl], machine,
                             (4 if grads else 2) * 4 * 64, times["reference"][0]))
    return rows


def main(argv=None) -> int:
    import argparse

    from _timing import machine as measure_machine

    parser = argparse.ArgumentParser(description="edge_aware_smoothness benchmark section")
    parser.add_argument("--quick", action="store_true", help="smaller sizes, fewer repeats")
    args = parser.parse_args(argv)
    mach = measure_machine()
    print(f"threads {mach['threads']}, SIMD {edgestereo_ops.cpu_capability()}, "
          f"copy {mach['copy_gbps']:.1f} GB/s, mm peak {mach['peak_gflops']:.0f} GFLOP/s")
    print("| op | size | impl | median ms | spread ms | GB/s | % of copy bw | vs reference | threads |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in run(mach, quick=args.quick):
        print(f"| {r['op']} | {r['size']} | {r['impl']} | {r['median_ms']:.4f} | "
              f"{r['spread_ms']:.4f} | {r['gbps']:.1f} | {r['pct']:.0f}% | "
              f"{r['vs_ref']:.1f}x | {r['threads']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
