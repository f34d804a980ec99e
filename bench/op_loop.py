"""One op case in a loop, for profiling (`perf record -g -- python bench/op_loop.py ...`)
and quick A/B timings of kernel changes; prints the median ms of the calls.

    python bench/op_loop.py warp --kind rough --dtype bfloat16 --pass fwd --seconds 5
    python bench/op_loop.py smoothness --pass fwd+bwd

Inputs are the benchmark report's (edgestereo_ops.bench.warp / .smoothness) at their
full sizes unless --size says otherwise (C,H,W for the warp, B,H,W for smoothness).
"""
from __future__ import annotations

import argparse
import statistics
import time

import torch

import edgestereo_ops
from edgestereo_ops.bench import smoothness as smooth_section
from edgestereo_ops.bench import warp as warp_section


def make_case(op: str, kind: str, dtype: torch.dtype, size):
    if op == "warp":
        c, h, w = size or (32, 544, 960)
        f, d, g = warp_section.make_inputs(c, h, w, kind=kind)
        args = [f.detach().to(dtype).requires_grad_(), d.detach().to(dtype).requires_grad_()]
        grad = g.to(dtype)
        fn = edgestereo_ops.disparity_warp
    else:
        b, h, w = size or (1, 544, 960)
        d, e = smooth_section.make_inputs(b, h, w)
        args = [d.detach().to(dtype).requires_grad_(), e.detach().to(dtype).requires_grad_()]
        grad = None
        fn = edgestereo_ops.edge_aware_smoothness
    return fn, args, grad


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("op", choices=("warp", "smoothness"))
    p.add_argument("--kind", default="smooth", choices=warp_section.DISPARITY_KINDS)
    p.add_argument("--dtype", default="float32")
    p.add_argument("--pass", dest="pass_", default="fwd", choices=("fwd", "fwd+bwd", "bwd"))
    p.add_argument("--size", default=None, help="C,H,W (warp) or B,H,W (smoothness)")
    p.add_argument("--seconds", type=float, default=3.0)
    a = p.parse_args(argv)
    size = tuple(int(v) for v in a.size.split(",")) if a.size else None
    fn, args, grad = make_case(a.op, a.kind, getattr(torch, a.dtype), size)
    if a.pass_ == "fwd":
        def call():
            with torch.no_grad():
                fn(*args)
    elif a.pass_ == "fwd+bwd":
        def call():
            torch.autograd.grad(fn(*args), args, grad)
    else:
        out = fn(*args)

        def call():
            torch.autograd.grad(out, args, grad, retain_graph=True)
    for _ in range(3):
        call()
    times = []
    end = time.perf_counter() + a.seconds
    while time.perf_counter() < end or len(times) < 5:
        t0 = time.perf_counter()
        call()
        times.append((time.perf_counter() - t0) * 1e3)
    print(f"{a.op} {a.pass_} {a.kind if a.op == 'warp' else ''} {a.dtype}: median {statistics.median(times):.3f} ms "
          f"(min {min(times):.3f}, {len(times)} calls, {torch.get_num_threads()} threads, "
          f"path {edgestereo_ops.cpu_capability()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
