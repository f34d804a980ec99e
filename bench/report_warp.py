"""Benchmark section: disparity_warp, native kernel vs the pure-torch gather
reference and torch.nn.functional.grid_sample.

    python bench/report_warp.py [--quick]      # this section alone, as a markdown table

Bytes counted (the minimum a warp must move, e = 4 bytes for float32):
- forward: read features and disparity, write out: (2 C + 1) B H W e;
- forward+backward: the forward, then read grad_output, features and disparity and
  write grad_features and grad_disparity: (5 C + 3) B H W e.
"% of limit" is the time those bytes take at the copy bandwidth measured in the same
run (bench/_timing.py copy_gbps) over the measured time. grid_sample's time includes
building its grid from the disparity (a user swapping it in has to).

Every call returns fresh 67 MB outputs, which the OS must fault in and zero: on this VM
that costs about as much as the warp itself (the kernel alone runs at copy speed).
An allocator that keeps freed blocks (e.g. GLIBC_TUNABLES=glibc.malloc.mmap_threshold=
1073741824:glibc.malloc.trim_threshold=4294967296) removes it for every implementation.
"""
from __future__ import annotations

import contextlib
import os
import sys

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import edgestereo_ops  # noqa: E402
from edgestereo_ops import reference  # noqa: E402

from _timing import median_ms, no_output_cache  # noqa: E402

# (C, H, W): the full-resolution residual-pyramid level and a coarser, wider one.
SIZES = [(32, 544, 960), (128, 272, 480)]
QUICK_SIZES = [(32, 136, 240), (64, 68, 120)]


# The disparities a warp meets: a constant (a fronto-parallel plane, or a network's
# first iterations), a smooth field like an upsampled network output, and i.i.d.
# noise (the worst case for the kernel's window blocks).
DISPARITY_KINDS = ("constant", "smooth", "rough")


def make_inputs(c: int, h: int, w: int, seed: int = 0, kind: str = "smooth"):
    """Features ~ N(0, 1) [1, C, H, W] and a disparity [1, 1, H, W] of the given kind.

    - ``constant``: 20.3 px everywhere (a fractional shift: both taps are used);
    - ``smooth``: a random field in 0..48 px at 1/32 resolution upsampled bilinearly
      (slopes up to ~1 px/px), so that some samples look outside the row and some rows
      stretch or squeeze;
    - ``rough``: i.i.d. uniform disparities in 0..48 px.
    """
    g = torch.Generator().manual_seed(seed)
    features = torch.randn(1, c, h, w, generator=g)
    if kind == "rough":
        disparity = torch.rand(1, 1, h, w, generator=g) * 48
    elif kind == "constant":
        disparity = torch.full((1, 1, h, w), 20.3)
    elif kind == "smooth":
        coarse = torch.rand(1, 1, max(h // 32, 2), max(w // 32, 2), generator=g) * 48
        disparity = F.interpolate(coarse, size=(h, w), mode="bilinear", align_corners=False)
    else:
        raise ValueError(f"kind: expected one of {DISPARITY_KINDS}, got {kind!r}")
    return features, disparity.contiguous()


def grid_sample_warp(features, disparity, padding_mode="zeros"):
    """The same warp with grid_sample: grid from x - disparity and the exact row."""
    b, _, h, w = features.shape
    x = torch.arange(w, dtype=features.dtype).view(1, 1, w)
    y = torch.arange(h, dtype=features.dtype).view(1, h, 1)
    gx = 2 * (x - disparity[:, 0]) / max(w - 1, 1) - 1
    gy = (2 * y / max(h - 1, 1) - 1).expand(b, h, w)
    grid = torch.stack([gx, gy], dim=-1)
    return F.grid_sample(features, grid, mode="bilinear", padding_mode=padding_mode,
                         align_corners=True)


NO_CACHE = "native, no output cache"
IMPLS = [
    ("native", edgestereo_ops.disparity_warp),
    (NO_CACHE, edgestereo_ops.disparity_warp),
    ("reference", reference.disparity_warp),
    ("grid_sample", grid_sample_warp),
]


def _row(op, size, impl, ms, spread, machine, nbytes, ref_ms, gs_ms):
    bound_ms = nbytes / (machine["copy_gbps"] * 1e9) * 1e3
    return {
        "op": op,
        "size": size,
        "impl": impl,
        "median_ms": ms,
        "spread_ms": spread,
        "gflops": None,
        "gbps": nbytes / (ms * 1e-3) / 1e9,
        "pct": 100 * bound_ms / ms,
        "vs_ref": ref_ms / ms,
        "vs_grid_sample": gs_ms / ms,
        "threads": machine["threads"],
    }


def _fwd(fn, features, disparity):
    def call():
        with torch.no_grad():
            fn(features, disparity)
    return call


def _fwd_bwd(fn, features, disparity, grad):
    def call():
        out = fn(features, disparity)
        torch.autograd.grad(out, (features, disparity), grad)
    return call


def run(machine: dict, quick: bool = False) -> list[dict]:
    rows = []
    reps = 3 if quick else 9
    sizes = QUICK_SIZES if quick else SIZES
    # Every disparity kind at the full-resolution size, the smooth one at the other.
    cases = [(sizes[0], kind) for kind in DISPARITY_KINDS] + [(size, "smooth") for size in sizes[1:]]
    for (c, h, w), kind in cases:
        features, disparity = make_inputs(c, h, w, kind=kind)
        features.requires_grad_()
        disparity.requires_grad_()
        grad = torch.randn(features.shape, generator=torch.Generator().manual_seed(1))
        size = f"C={c} H={h} W={w} {kind} disparity"
        pixels = h * w * features.shape[0]
        for op, make, nbytes in (
            ("disparity_warp fwd", lambda fn: _fwd(fn, features, disparity), 4 * pixels * (2 * c + 1)),
            ("disparity_warp fwd+bwd", lambda fn: _fwd_bwd(fn, features, disparity, grad),
             4 * pixels * (5 * c + 3)),
        ):
            times = {}
            for impl, fn in IMPLS:
                native = impl.startswith("native")
                with no_output_cache() if impl == NO_CACHE else contextlib.nullcontext():
                    times[impl] = median_ms(make(fn), warmup=2 if native else 1,
                                            reps=reps if native else 3, max_seconds=20 if native else 10)
            for impl, _ in IMPLS:
                rows.append(_row(op, size, impl, *times[impl], machine, nbytes,
                                 times["reference"][0], times["grid_sample"][0]))
    return rows


def main(argv=None) -> int:
    from _timing import machine as measure_machine

    quick = "--quick" in (argv if argv is not None else sys.argv[1:])
    mach = measure_machine()
    print(f"threads {mach['threads']}, SIMD {edgestereo_ops.cpu_capability()}, "
          f"copy {mach['copy_gbps']:.1f} GB/s, mm peak {mach['peak_gflops']:.0f} GFLOP/s\n")
    keys = ["op", "size", "impl", "median_ms", "spread_ms", "gbps", "pct", "vs_ref",
            "vs_grid_sample", "threads"]
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for row in run(mach, quick=quick):
        cells = [f"{row[k]:.2f}" if isinstance(row[k], float) else str(row[k]) for k in keys]
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
