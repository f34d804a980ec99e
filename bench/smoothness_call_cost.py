"""Per-call cost of edge_aware_smoothness: forward, and forward + backward of both
gradients, at sizes where the arithmetic is small (8x8: almost only the fixed cost of a
call; 136x240: the pyramid's coarsest scale at 544x960).

    python bench/smoothness_call_cost.py [--seconds 1.0]

The fixed cost is what the Python wrapper, the dispatcher, the autograd layer and the
allocation add to each call; it is what moving the loss's autograd between C++ and
torch.library.register_autograd changes. Each figure is the median over blocks of a
torch.utils.benchmark blocked_autorange run, at the process's thread count.
"""
from __future__ import annotations

import argparse
import platform
import sys

import torch
from torch.utils import benchmark

import edgestereo_ops

SIZES = [(8, 8), (136, 240)]


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def time_call(fn, seconds: float) -> float:
    """Median microseconds of one `fn()` call."""
    timer = benchmark.Timer(stmt="fn()", globals={"fn": fn}, num_threads=torch.get_num_threads())
    return timer.blocked_autorange(min_run_time=seconds).median * 1e6


def cases(h: int, w: int):
    g = torch.Generator().manual_seed(0)
    d = (4 * torch.randn(1, 1, h, w, generator=g)).requires_grad_()
    e = torch.rand(1, 1, h, w, generator=g).requires_grad_()

    def fwd():
        with torch.no_grad():
            edgestereo_ops.edge_aware_smoothness(d, e)

    def fwd_bwd():
        torch.autograd.grad(edgestereo_ops.edge_aware_smoothness(d, e), (d, e))

    return {"fwd": fwd, "fwd+bwd": fwd_bwd}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="timed seconds per figure")
    args = parser.parse_args(argv)
    print(f"{cpu_name()}, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads, SIMD path {edgestereo_ops.cpu_capability()}, float32, B=1")
    for h, w in SIZES:
        for name, fn in cases(h, w).items():
            fn()
            print(f"edge_aware_smoothness {name:8s} {h}x{w}: {time_call(fn, args.seconds):8.1f} us per call")
    return 0


if __name__ == "__main__":
    sys.exit(main())
