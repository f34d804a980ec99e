"""Benchmark section: correlation1d, the native kernel against the pure-torch reference
and the batched-matmul formulation, with the output cache off and on one thread too."""
from __future__ import annotations

import torch

from .. import reference
from ..correlation import correlation1d
from .alternatives import correlation1d_bmm
from .rows import row
from .timing import measure, no_output_cache, threads

NO_CACHE = "native, no output cache"
REFERENCE = "reference (loop over d)"
IMPLS = {
    "native": correlation1d,
    REFERENCE: reference.correlation1d,
    "batched matmul + band": correlation1d_bmm,
}

# label -> (C, H, W, max_disp, min_disp): the two cost volumes of EdgeStereo.
SIZES = {
    "main": (128, 272, 480, 96, 0),
    "residual": (32, 544, 960, 10, -10),
}
QUICK_SIZES = {
    "main (quick)": (64, 68, 240, 96, 0),
    "residual (quick)": (32, 136, 240, 10, -10),
}


def make_inputs(c: int, h: int, w: int, max_disp: int, min_disp: int, seed: int = 0):
    """Left and right features ~ N(0, 1) ``[1, C, H, W]`` (requiring grad), and the
    incoming gradient of the volume, made once: a fresh 50 MB tensor per call would
    time torch's allocation (page faults), not the op."""
    g = torch.Generator().manual_seed(seed)
    left = torch.randn(1, c, h, w, generator=g, requires_grad=True)
    right = torch.randn(1, c, h, w, generator=g, requires_grad=True)
    grad = torch.randn(1, max_disp - min_disp + 1, h, w, generator=g)
    return left, right, grad


def forward(fn, left, right, max_disp, min_disp, grad=None):
    def call():
        with torch.no_grad():
            fn(left, right, max_disp, min_disp)
    return call


def forward_backward(fn, left, right, max_disp, min_disp, grad):
    def call():
        out = fn(left, right, max_disp, min_disp)
        torch.autograd.grad(out, (left, right), grad)
    return call


def run(machine: dict, quick: bool = False) -> list[dict]:
    rows = []
    reps = 3 if quick else 7
    for label, (c, h, w, max_disp, min_disp) in (QUICK_SIZES if quick else SIZES).items():
        left, right, grad = make_inputs(c, h, w, max_disp, min_disp)
        d = max_disp - min_disp + 1
        size = f"{label}: C={c} H={h} W={w} d={min_disp}..{max_disp}"
        flop = 2 * c * h * w * d
        pixel_bytes = 4 * h * w
        fwd_bytes = pixel_bytes * (2 * c + d)  # read left, right; write out
        bwd_bytes = fwd_bytes + pixel_bytes * (d + 4 * c)  # + read grad, left, right; write 2 grads
        args = (left, right, max_disp, min_disp, grad)
        for op, make, f, nbytes in (
            ("correlation1d fwd", forward, 1, fwd_bytes),
            ("correlation1d fwd+bwd", forward_backward, 3, bwd_bytes),
        ):
            times = {}
            for impl, fn in IMPLS.items():
                slow = impl != "native"
                times[impl] = measure(make(fn, *args), warmup=1 if slow else 2, reps=3 if slow else reps,
                                      max_seconds=10 if slow else 20)
            with no_output_cache():
                times[NO_CACHE] = measure(make(correlation1d, *args), warmup=1, reps=reps)
            if label.startswith("main"):
                with threads(1):
                    times["native, 1 thread"] = measure(make(correlation1d, *args), warmup=1, reps=reps)
            for impl, t in times.items():
                rows.append(row(op, size, impl, t, machine, flop=f * flop, nbytes=nbytes,
                                ref_ms=times[REFERENCE].median_ms, threads=1 if "1 thread" in impl else None))
    return rows
