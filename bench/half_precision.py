"""bfloat16/float16 against float32, the three ops' forward and forward+backward at the
benchmark report's sizes, native kernels on the active SIMD path, median ms:

    python bench/half_precision.py [--quick] [--reps N]

The kernels take the half types themselves (csrc/simd/convert.h: half in memory, float32
in registers), so the memory-bound ops move half the bytes. Each forward row also gives
its copy bound: the bytes it must move (inputs read, output written) at the bandwidth of a
1 GiB copy measured in the same run. The issue's targets: bfloat16 warp fwd and residual
correlation fwd <= 0.6x float32, main correlation fwd not slower than float32.
"""
from __future__ import annotations

import argparse

import torch

import edgestereo_ops
from edgestereo_ops.bench.timing import copy_gbps, cpu_name, measure

DTYPES = (torch.float32, torch.bfloat16, torch.float16)


def cases(quick: bool):
    s = 4 if quick else 1
    h, w = 544 // s, 960 // s
    g = torch.Generator().manual_seed(0)
    rand = lambda *shape: torch.randn(*shape, generator=g)  # noqa: E731
    disparity = torch.rand(1, 1, h, w, generator=g) * 48
    return [
        (f"correlation main (C=128, {h // 2}x{w // 2}, 0..96)",
         lambda a, b: edgestereo_ops.correlation1d(a, b, 96), (rand(1, 128, h // 2, w // 2), rand(1, 128, h // 2, w // 2))),
        (f"correlation residual (C=32, {h}x{w}, -10..10)",
         lambda a, b: edgestereo_ops.correlation1d(a, b, 10, -10), (rand(1, 32, h, w), rand(1, 32, h, w))),
        (f"warp (C=32, {h}x{w})", edgestereo_ops.disparity_warp, (rand(1, 32, h, w), disparity)),
        (f"smoothness ({h}x{w})", edgestereo_ops.edge_aware_smoothness,
         (disparity, torch.rand(1, 1, h, w, generator=g))),
    ]


def forward_bytes(fn, args) -> int:
    """Bytes a forward must move: its inputs read and its output written once."""
    with torch.no_grad():
        out = fn(*args)
    outs = out if isinstance(out, tuple) else (out,)
    return sum(t.numel() * t.element_size() for t in (*args, *outs))


def timings(fn, inputs, dtype, reps):
    args = [t.to(dtype) for t in inputs]
    with torch.no_grad():
        fwd = measure(lambda: fn(*args), reps=reps).median_ms
    leaves = [a.detach().requires_grad_() for a in args]
    out = fn(*leaves)
    grad = torch.ones_like(out[0] if isinstance(out, tuple) else out)

    def step():
        o = fn(*leaves)
        torch.autograd.grad(o[0] if isinstance(o, tuple) else o, leaves, grad)

    return fwd, measure(step, reps=reps).median_ms, forward_bytes(fn, args)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="1/4 of the sizes")
    p.add_argument("--reps", type=int, default=7)
    args = p.parse_args(argv)
    gbps = copy_gbps()
    print(f"CPU: {cpu_name()}; {torch.get_num_threads()} threads; SIMD path {edgestereo_ops.cpu_capability()}; "
          f"1 GiB copy {gbps:.1f} GB/s (read + write)\n")
    print("| op | dtype | fwd ms | x float32 | fwd copy bound ms | fwd / bound | fwd+bwd ms | x float32 |\n"
          "|---|---|---|---|---|---|---|---|")
    for name, fn, inputs in cases(args.quick):
        base = None
        for dtype in DTYPES:
            fwd, both, nbytes = timings(fn, inputs, dtype, args.reps)
            base = base or (fwd, both)
            bound = nbytes / (gbps * 1e9) * 1e3
            print(f"| {name} | {str(dtype).removeprefix('torch.')} | {fwd:,.2f} | {fwd / base[0]:.2f}x | "
                  f"{bound:,.2f} | {fwd / bound:.2f}x | {both:,.2f} | {both / base[1]:.2f}x |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
