"""Benchmark section: correlation1d, native kernel vs the pure-torch references."""
from __future__ import annotations

import torch

import edgestereo_ops
from edgestereo_ops import reference

from _timing import median_ms, no_output_cache
from baselines import correlation1d_bmm, groupwise_correlation_loop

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
# (C, H, W, max_disp, groups): group-wise correlation as the GwcNet family builds it
# (GwcNet, ACVNet, CFNet, PCWNet: 40 groups of 8 channels of 1/4-resolution features,
# d = 0..47 for a 192 px range), here at a 256 x 512 input.
GWC = (320, 64, 128, 47, 40)
GWC_QUICK = (320, 32, 64, 47, 40)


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
    rows.extend(_groupwise_rows(machine, quick))
    return rows


def _groupwise_rows(machine: dict, quick: bool) -> list[dict]:
    """Group-wise correlation at GwcNet's size beside the loop formulation of that
    family's code ("speedup" is against that loop). The limit is the copy bandwidth:
    with 8 channels a group there are 16 FLOP per 4-byte volume element, so the
    volume's bytes, not the FMAs, bound it."""
    c, h, w, max_disp, groups = GWC_QUICK if quick else GWC
    g = torch.Generator().manual_seed(0)
    left = torch.randn(1, c, h, w, generator=g, requires_grad=True)
    right = torch.randn(1, c, h, w, generator=g, requires_grad=True)
    d = max_disp + 1
    grad = torch.randn(1, groups, d, h, w, generator=g)
    size = f"group-wise: C={c} H={h} W={w} d=0..{max_disp} groups={groups} (speedup vs the GwcNet loop)"
    flop = 2 * c * h * w * d
    pixel_bytes = 4 * h * w
    fwd_bytes = pixel_bytes * (2 * c + groups * d)
    bwd_bytes = fwd_bytes + pixel_bytes * (groups * d + 4 * c)
    impls = [
        ("native", lambda: edgestereo_ops.correlation1d(left, right, max_disp, 0, groups=groups)),
        ("GwcNet loop over d", lambda: groupwise_correlation_loop(left, right, d, groups)),
        ("reference (loop over d)",
         lambda: reference.correlation1d(left, right, max_disp, 0, groups=groups)),
    ]
    rows = []
    for op, f, nbytes, bwd in (("correlation1d fwd", 1, fwd_bytes, False),
                               ("correlation1d fwd+bwd", 3, bwd_bytes, True)):
        times = {}
        for impl, fn in impls:
            def call(fn=fn):
                if bwd:
                    torch.autograd.grad(fn(), (left, right), grad)
                else:
                    with torch.no_grad():
                        fn()
            native = impl == "native"
            times[impl] = median_ms(call, warmup=2 if native else 1, reps=15 if native else 5,
                                    max_seconds=20 if native else 10)
        ref_ms = times["GwcNet loop over d"][0]
        for impl, _ in impls:
            rows.append(_row(op, size, impl, *times[impl], machine, f * flop, nbytes, ref_ms))
    return rows
