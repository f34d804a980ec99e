"""Per-call cost of the dispatcher ops at tiny sizes, where the call itself (argument
unboxing, checks, allocation, thread hand-off) is all there is to measure: median
microseconds per call of each raw op (torch.ops.edgestereo_ops.*.default), forward and
backward, no autograd. Used to compare builds (e.g. the ATen entry points against the
stable-ABI ones): run it once per build, under /work/bin/cpu-exclusive.

    python bench/call_cost.py [--repeat 2000] [--threads 2] [--large] [--json out.json]

--large adds the full-size forwards (the correlation of bench/report_correlation.py's
"main" row, a 544x960 / 4 warp): there the plumbing must cost nothing either.
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import torch

import edgestereo_ops


def _median_us(fn, repeat: int) -> float:
    for _ in range(max(20, repeat // 20)):
        fn()
    samples = []
    batch = 20
    for _ in range(max(1, repeat // batch)):
        t0 = time.perf_counter()
        for _ in range(batch):
            fn()
        samples.append((time.perf_counter() - t0) / batch * 1e6)
    return statistics.median(samples)


def cases():
    ops = torch.ops.edgestereo_ops
    g = torch.Generator().manual_seed(0)
    left = torch.randn(1, 4, 4, 8, generator=g)
    right = torch.randn(1, 4, 4, 8, generator=g)
    corr = ops.correlation1d.default(left, right, 3, 0, 1, 1)
    gcorr = torch.randn_like(corr)
    feats = torch.randn(1, 4, 4, 8, generator=g)
    disp = torch.rand(1, 1, 4, 8, generator=g) * 3
    gwarp = torch.randn_like(feats)
    d = torch.rand(1, 1, 8, 8, generator=g)
    e = torch.rand(1, 1, 8, 8, generator=g)
    one = torch.tensor(1.0)
    return {
        "correlation1d 1x4x4x8 D=4": lambda: ops.correlation1d.default(left, right, 3, 0, 1, 1),
        "correlation1d_backward": lambda: ops.correlation1d_backward.default(
            gcorr, left, right, 3, 0, 1, 1, True, True),
        "disparity_warp 1x4x4x8": lambda: ops.disparity_warp.default(feats, disp, "zeros", False),
        "disparity_warp_backward": lambda: ops.disparity_warp_backward.default(
            gwarp, feats, disp, "zeros", True, True),
        "edge_aware_smoothness 8x8": lambda: ops.edge_aware_smoothness.default(
            d, e, 2.0, None, "mean"),
        "edge_aware_smoothness_backward": lambda: ops.edge_aware_smoothness_backward.default(
            one, d, e, 2.0, None, "mean", True, True),
        "cpu_capability()": lambda: ops.cpu_capability.default(),
    }


def large_cases():
    ops = torch.ops.edgestereo_ops
    g = torch.Generator().manual_seed(0)
    left = torch.randn(1, 128, 272, 480, generator=g)
    right = torch.randn(1, 128, 272, 480, generator=g)
    feats = torch.randn(1, 32, 136, 240, generator=g)
    disp = torch.rand(1, 1, 136, 240, generator=g) * 40
    return {
        "correlation1d main 128x272x480 D=97": lambda: ops.correlation1d.default(
            left, right, 96, 0, 1, 1),
        "disparity_warp 32x136x240": lambda: ops.disparity_warp.default(
            feats, disp, "zeros", False),
    }


def _median_ms(fn, repeat: int) -> float:
    fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2000)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--large", action="store_true")
    parser.add_argument("--json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = {name: _median_us(fn, args.repeat) for name, fn in cases().items()}
    if args.large:
        rows.update({name: 1e3 * _median_ms(fn, 15) for name, fn in large_cases().items()})
    try:
        from edgestereo_ops import _build_info as info
    except ImportError:  # a build from before the build-info file
        info = None
    print(f"# {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{args.threads} threads, _C from {edgestereo_ops._lib.__file__.rsplit('/', 1)[0]}"
          + (f" (built against {info.TORCH_VERSION})" if info else ""))
    for name, us in rows.items():
        print(f"{name:36s} {us:8.2f} us")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
