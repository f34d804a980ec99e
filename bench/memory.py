"""Peak memory of correlation1d forward+backward at the main size, in a fresh process:
the growth of the resident set over the inputs, against the tensors the call must
create (output, grad_output, two gradients). No B*H*W*W temporaries means the
difference stays a small constant (the per-thread row copies).

    python bench/memory.py
"""
from __future__ import annotations

import resource
import sys

import torch

import edgestereo_ops


def max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


def main() -> int:
    c, h, w, max_disp = 128, 272, 480, 96
    left = torch.randn(1, c, h, w, requires_grad=True)
    right = torch.randn(1, c, h, w, requires_grad=True)
    # Warm up on a small size: thread pool, per-thread scratch of that size, autograd.
    small = [t[:, :, :8].detach().requires_grad_() for t in (left, right)]
    out = edgestereo_ops.correlation1d(*small, max_disp)
    torch.autograd.grad(out, small, torch.ones_like(out))
    del out
    before = max_rss_mb()
    out = edgestereo_ops.correlation1d(left, right, max_disp)
    grad_out = torch.ones_like(out)
    gl, gr = torch.autograd.grad(out, (left, right), grad_out)
    grown = max_rss_mb() - before
    needed = sum(t.numel() * t.element_size() for t in (out, grad_out, gl, gr)) / 2**20
    print(f"correlation1d fwd+bwd, C={c} H={h} W={w} d=0..{max_disp}, float32, "
          f"{torch.get_num_threads()} threads: peak resident set grew {grown:.1f} MiB; "
          f"output + grad_output + gradients {needed:.1f} MiB; "
          f"difference {grown - needed:+.1f} MiB (row copies, allocator slack)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
