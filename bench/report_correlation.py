"""Benchmark section: correlation1d, native kernel vs the pure-torch references."""
from __future__ import annotations

import torch

import edgestereo_ops
from edgestereo_ops import reference

from _timing import median_ms, no_output_cache
from baselines import correlation1d_bmm

NO_CACHE = "native, no output cache"

# (label, C, H, W, max_disp, min_disp): the two cost volumes of EdgeStereo.
SIZES = [
    ("main", 128, 272, 480, 96, 0),
    ("residual", 32, 544, 960, 10, -10),
]
QUICK_SIZES = [
    ("main (quick)", 64, 68, 240, 96, 0),
    ("residual (quick)", 32, 136, 240, 10, -10),
]


def _row(op, size, impl, ms, spread, machine, flop, nbytes, ref_ms=None, threads=None):
    gflops = flop / (ms * 1e-3) / 1e9
    bound_ms = nbytes / (machine["copy_gbps"] * 1e9) * 1e3
    compute_bound = flop / nbytes > machine["peak_gflops"] / machine["copy_gbps"]
    return {
        "op": op,
        "size": size,
        "impl": impl,
        "median_ms": ms,
        "spread_ms": spread,
        "gflops": gflops,
        "gbps": nbytes / (ms * 1e-3) / 1e9,
        # Compute-bound rows: share of the mm peak; memory-bound rows: bound / time.
        "pct": 100 * (gflops / machine["peak_gflops"] if compute_bound else bound_ms / ms),
        "vs_ref": None if ref_ms is None else ref_ms / ms,
        "threads": threads or machine["threads"],
    }


def run(machine: dict, quick: bool = False) -> list[dict]:
    rows = []
    reps = 3 if quick else 7
    for label, c, h, w, max_disp, min_disp in QUICK_SIZES if quick else SIZES:
        left = torch.randn(1, c, h, w, requires_grad=True)
        right = torch.randn(1, c, h, w, requires_grad=True)
        d = max_disp - min_disp + 1
        # The incoming gradient exists before the backward (made once, as in the warp
        # section): a fresh 50 MB tensor per call would time torch's allocation (page faults).
        grad = torch.randn(1, d, h, w)
        size = f"{label}: C={c} H={h} W={w} d={min_disp}..{max_disp}"
        flop = 2 * c * h * w * d
        pixel_bytes = 4 * h * w
        fwd_bytes = pixel_bytes * (2 * c + d)  # read left, right; write out
        bwd_bytes = fwd_bytes + pixel_bytes * (d + 4 * c)  # + read grad, left, right; write 2 grads

        def fwd(fn):
            def call():
                with torch.no_grad():
                    fn(left, right, max_disp, min_disp)
            return call

        def fwd_bwd(fn):
            def call():
                out = fn(left, right, max_disp, min_disp)
                torch.autograd.grad(out, (left, right), grad)
            return call

        impls = [
            ("native", edgestereo_ops.correlation1d),
            ("reference (loop over d)", reference.correlation1d),
            ("batched matmul + band", correlation1d_bmm),
        ]
        for op, make, f, nbytes in (
            ("correlation1d fwd", fwd, 1, fwd_bytes),
            ("correlation1d fwd+bwd", fwd_bwd, 3, bwd_bytes),
        ):
            times = {}
            for impl, fn in impls:
                slow = impl != "native"
                times[impl] = median_ms(make(fn), warmup=1 if slow else 2, reps=3 if slow else reps,
                                        max_seconds=10 if slow else 20)
            with no_output_cache():
                times[NO_CACHE] = median_ms(make(edgestereo_ops.correlation1d), warmup=1, reps=reps)
            ref_ms = times["reference (loop over d)"][0]
            for impl in [impls[0][0], NO_CACHE] + [name for name, _ in impls[1:]]:
                rows.append(_row(op, size, impl, *times[impl], machine, f * flop, nbytes, ref_ms))
            if label.startswith("main"):
                previous = torch.get_num_threads()
                torch.set_num_threads(1)
                try:
                    ms1 = median_ms(make(edgestereo_ops.correlation1d), warmup=1, reps=reps)
                finally:
                    torch.set_num_threads(previous)
                rows.append(_row(op, size, "native, 1 thread", *ms1, machine, f * flop, nbytes,
                                 ref_ms, threads=1))
    return rows
