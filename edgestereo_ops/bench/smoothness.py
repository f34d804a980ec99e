"""Benchmark section: edge_aware_smoothness, the native kernel against the pure-torch
reference, at the pyramid's scales and at 8x8 (the fixed cost of one call).

The loss is memory-bound: its minimal traffic is reading d and E (forward: 8 bytes
per float32 pixel) and, for forward+backward, also writing both gradients (16 bytes
per pixel; the backward's second read of d and E is not counted, as a fused kernel
pair could keep it in cache at best). "% of limit" is that byte count at the copy
bandwidth measured in the same run, over the measured time.
"""
from __future__ import annotations

import torch

from .. import reference
from ..smoothness import edge_aware_smoothness
from .rows import row
from .timing import measure

IMPLS = {"native": edge_aware_smoothness, "reference": reference.edge_aware_smoothness}

# (B, H, W): the pyramid's scales at 544 x 960, batch 1 and 4; then the per-call cost.
SIZES = [(b, h, w) for h, w in ((544, 960), (272, 480), (136, 240)) for b in (1, 4)]
QUICK_SIZES = [(b, h, w) for h, w in ((272, 480), (136, 240)) for b in (1, 4)]
CALL_COST_SIZE = (1, 8, 8)


def make_inputs(b: int, h: int, w: int, seed: int = 0):
    """A disparity ~ 4 N(0, 1) and an edge map ~ U(0, 1), ``[B, 1, H, W]``, requiring grad."""
    g = torch.Generator().manual_seed(seed)
    disparity = (4 * torch.randn(b, 1, h, w, generator=g)).requires_grad_()
    edge = torch.rand(b, 1, h, w, generator=g).requires_grad_()
    return disparity, edge


def forward(fn, disparity, edge):
    def call():
        with torch.no_grad():
            fn(disparity, edge)
    return call


def forward_backward(fn, disparity, edge):
    def call():
        torch.autograd.grad(fn(disparity, edge), (disparity, edge))
    return call


def run(machine: dict, quick: bool = False) -> list[dict]:
    rows = []
    reps = 5 if quick else 15
    for b, h, w in (QUICK_SIZES if quick else SIZES) + [CALL_COST_SIZE]:
        disparity, edge = make_inputs(b, h, w)
        size = f"B={b} {h}x{w}" + (" (per-call cost)" if (b, h, w) == CALL_COST_SIZE else "")
        pixel_bytes = 4 * disparity.numel()
        for op, make, nbytes in (
            ("edge_aware_smoothness fwd", forward, 2 * pixel_bytes),  # read d, E
            ("edge_aware_smoothness fwd+bwd", forward_backward, 4 * pixel_bytes),  # + write 2 grads
        ):
            times = {impl: measure(make(fn, disparity, edge), reps=reps, warmup=5, max_seconds=10)
                     for impl, fn in IMPLS.items()}
            for impl, t in times.items():
                rows.append(row(op, size, impl, t, machine, nbytes=nbytes,
                                ref_ms=times["reference"].median_ms))
    return rows
