"""Per-call cost of edge_aware_smoothness: forward, and forward + backward of both
gradients, at sizes where the arithmetic is small (8x8: almost only the fixed cost of a
call; 136x240: the pyramid's coarsest scale at 544x960).

    python bench/smoothness_call_cost.py [--seconds 1.0]

The fixed cost is what the Python wrapper, the dispatcher, the autograd layer and the
allocation add to each call; it is what moving the loss's autograd between C++ and
torch.library.register_autograd changes. Each figure is the median over blocks of a
torch.utils.benchmark blocked_autorange run, at the process's thread count; the inputs
and calls are those of the report's smoothness section.
"""
from __future__ import annotations

import argparse
import sys

import torch
from torch.utils import benchmark

import edgestereo_ops
from edgestereo_ops.bench import smoothness as section
from edgestereo_ops.bench.timing import cpu_name

SIZES = [(1, 8, 8), (1, 136, 240)]


def time_call(fn, seconds: float) -> float:
    """Median microseconds of one `fn()` call."""
    timer = benchmark.Timer(stmt="fn()", globals={"fn": fn}, num_threads=torch.get_num_threads())
    return timer.blocked_autorange(min_run_time=seconds).median * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="timed seconds per figure")
    args = parser.parse_args(argv)
    print(f"{cpu_name()}, torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"SIMD path {edgestereo_ops.cpu_capability()}, float32")
    for b, h, w in SIZES:
        inputs = section.make_inputs(b, h, w)
        for name, make in (("fwd", section.forward), ("fwd+bwd", section.forward_backward)):
            fn = make(section.IMPLS["native"], *inputs)
            fn()
            print(f"edge_aware_smoothness {name:8s} B={b} {h}x{w}: "
                  f"{time_call(fn, args.seconds):8.1f} us per call")
    return 0


if __name__ == "__main__":
    sys.exit(main())
