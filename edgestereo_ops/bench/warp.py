"""Benchmark section: disparity_warp, the native kernel against the pure-torch gather
reference and torch.nn.functional.grid_sample.

Bytes counted (the minimum a warp must move, e = 4 bytes for float32):
- forward: read features and disparity, write out: (2 C + 1) B H W e;
- forward+backward: the forward, then read grad_output, features and disparity and
  write grad_features and grad_disparity: (5 C + 3) B H W e.
"% of limit" is the time those bytes take at the copy bandwidth measured in the same
run over the measured time. grid_sample's time includes building its grid from the
disparity (a user swapping it in has to).
"""
from __future__ import annotations

import contextlib

import torch
import torch.nn.functional as F

from .. import reference
from ..warp import disparity_warp
from .alternatives import grid_sample_warp
from .rows import row
from .timing import measure, no_output_cache

NO_CACHE = "native, no output cache"
IMPLS = {
    "native": disparity_warp,
    NO_CACHE: disparity_warp,
    "reference": reference.disparity_warp,
    "grid_sample": grid_sample_warp,
}

# (C, H, W): the full-resolution residual-pyramid level and a coarser, wider one.
SIZES = [(32, 544, 960), (128, 272, 480)]
QUICK_SIZES = [(32, 136, 240), (64, 68, 120)]


def make_inputs(c: int, h: int, w: int, seed: int = 0, rough: bool = False):
    """Features ~ N(0, 1) ``[1, C, H, W]`` and a disparity ``[1, 1, H, W]`` in 0..48 px
    (both requiring grad), and an incoming gradient of the output.

    The default disparity is smooth like an upsampled network output: a random
    field at 1/32 resolution upsampled bilinearly (slopes up to ~1 px/px), so that
    some samples look outside the row and some rows stretch or squeeze. ``rough``
    gives i.i.d. uniform disparities instead (the kernel's slow path).
    """
    g = torch.Generator().manual_seed(seed)
    features = torch.randn(1, c, h, w, generator=g)
    if rough:
        disparity = torch.rand(1, 1, h, w, generator=g) * 48
    else:
        coarse = torch.rand(1, 1, max(h // 32, 2), max(w // 32, 2), generator=g) * 48
        disparity = F.interpolate(coarse, size=(h, w), mode="bilinear", align_corners=False)
    grad = torch.randn(features.shape, generator=g)
    return features.requires_grad_(), disparity.contiguous().requires_grad_(), grad


def forward(fn, features, disparity, grad=None):
    def call():
        with torch.no_grad():
            fn(features, disparity)
    return call


def forward_backward(fn, features, disparity, grad):
    def call():
        out = fn(features, disparity)
        torch.autograd.grad(out, (features, disparity), grad)
    return call


def run(machine: dict, quick: bool = False) -> list[dict]:
    rows = []
    reps = 3 if quick else 9
    sizes = QUICK_SIZES if quick else SIZES
    for (c, h, w), rough in [(s, False) for s in sizes] + [(sizes[0], True)]:
        features, disparity, grad = make_inputs(c, h, w, rough=rough)
        size = f"C={c} H={h} W={w}" + (" rough disparity" if rough else "")
        pixels = h * w * features.shape[0]
        for op, make, nbytes in (
            ("disparity_warp fwd", forward, 4 * pixels * (2 * c + 1)),
            ("disparity_warp fwd+bwd", forward_backward, 4 * pixels * (5 * c + 3)),
        ):
            times = {}
            for impl, fn in IMPLS.items():
                native = impl.startswith("native")
                with no_output_cache() if impl == NO_CACHE else contextlib.nullcontext():
                    times[impl] = measure(make(fn, features, disparity, grad), warmup=2 if native else 1,
                                          reps=reps if native else 3, max_seconds=20 if native else 10)
            for impl, t in times.items():
                rows.append(row(op, size, impl, t, machine, nbytes=nbytes,
                                ref_ms=times["reference"].median_ms,
                                grid_sample_ms=times["grid_sample"].median_ms))
    return rows
