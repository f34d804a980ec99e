"""Benchmark section: every op and benchmark shape on every SIMD path this CPU runs,
side by side, so that a default path slower than another one shows on whatever
machine runs the report.

    python -m edgestereo_ops.bench --only paths [--quick] [--max-ratio 1.25]

The shapes are those of the op sections (correlation incl. the group-wise case at
GwcNet's size, the warp with every disparity kind, the smoothness at batch 1). Each
repetition runs every path once, in turn, so that the ratios compare times taken in
the same moments of the same run (they hold on a noisy machine where absolute times
do not). ``default / best`` is the default path's median over the fastest path's;
``--max-ratio R`` makes the report exit 1 when the default path is more than R times
slower than the portable one on any row (CI's guard, on the quick sizes).
"""
from __future__ import annotations

import torch

from .._lib import best_cpu_capability, force_cpu_capability, supported_cpu_capabilities
from ..correlation import correlation1d
from ..smoothness import edge_aware_smoothness
from ..warp import disparity_warp
from . import correlation, smoothness, warp
from .timing import in_turns

def paths() -> list[str]:
    """The SIMD paths this CPU can run, portable first."""
    return supported_cpu_capabilities()


def default_path() -> str:
    """The path picked without EDGESTEREO_OPS_ISA (the best one this CPU supports)."""
    return best_cpu_capability()


def _grad_call(fn, inputs, grad=None):
    def fwd():
        with torch.no_grad():
            fn()

    def fwd_bwd():
        torch.autograd.grad(fn(), inputs, grad)

    return fwd, fwd_bwd


def cases(quick: bool):
    """(op, size, make) with make() -> (fwd call, fwd+bwd call), inputs made lazily."""
    out = []
    for label, (c, h, w, max_disp, min_disp) in (correlation.QUICK_SIZES if quick
                                                 else correlation.SIZES).items():
        def make(c=c, h=h, w=w, hi=max_disp, lo=min_disp):
            left, right, grad = correlation.make_inputs(c, h, w, hi, lo)
            return _grad_call(lambda: correlation1d(left, right, hi, lo), (left, right), grad)
        out.append(("correlation1d", f"{label}: C={c} {h}x{w} d={min_disp}..{max_disp}", make))
    c, h, w, max_disp, groups = correlation.GWC_QUICK if quick else correlation.GWC

    def make_gwc(c=c, h=h, w=w, hi=max_disp, groups=groups):
        left, right, grad = correlation.groupwise_inputs(c, h, w, hi, groups)
        return _grad_call(lambda: correlation1d(left, right, hi, 0, groups=groups), (left, right), grad)
    out.append(("correlation1d", f"group-wise: C={c} {h}x{w} d=0..{max_disp} groups={groups}", make_gwc))
    for c, h, w in warp.QUICK_SIZES if quick else warp.SIZES:
        for kind in warp.DISPARITY_KINDS:
            def make(c=c, h=h, w=w, kind=kind):
                features, disparity, grad = warp.make_inputs(c, h, w, kind=kind)
                return _grad_call(lambda: disparity_warp(features, disparity), (features, disparity), grad)
            out.append(("disparity_warp", f"C={c} {h}x{w} {kind} disparity", make))
    for b, h, w in smoothness.QUICK_SIZES if quick else smoothness.SIZES:
        if b != 1:
            continue

        def make(h=h, w=w):
            disparity, edge = smoothness.make_inputs(1, h, w)
            return _grad_call(lambda: edge_aware_smoothness(disparity, edge), (disparity, edge))
        out.append(("edge_aware_smoothness", f"B=1 {h}x{w}", make))
    return out


def time_paths(fn, names: list[str], budget_s: float, min_reps: int = 5,
               max_reps: int = 400) -> dict[str, float]:
    """Median ms of fn() on each path, the paths taking turns within each repetition."""
    return in_turns({name: fn for name in names}, budget_s, min_reps, max_reps, setting=force_cpu_capability)


def run(machine: dict, quick: bool = False) -> list[dict]:
    names = paths()
    default = default_path()
    budget = 0.6 if quick else 2.0
    rows = []
    for op, size, make in cases(quick):
        fwd, fwd_bwd = make()
        for suffix, fn in ((" fwd", fwd), (" fwd+bwd", fwd_bwd)):
            ms = time_paths(fn, names, budget)
            best = min(ms.values())
            rows.append({
                "op": op + suffix,
                "size": size,
                "paths": ms,
                "default": default,
                "default_vs_best": ms[default] / best,
                "default_vs_portable": ms[default] / ms["portable"],
                "threads": machine["threads"],
            })
    return rows


def format_rows(machine: dict, rows: list[dict]) -> str:
    names = list(rows[0]["paths"]) if rows else paths()
    default = rows[0]["default"] if rows else default_path()
    head = (f"Per-path timings on {machine['cpu']} ({machine['threads']} threads; paths this CPU "
            f"runs: {', '.join(names)}; default: {default}). Median ms, the paths taking turns "
            f"in each repetition; the fastest path of each row in bold.\n")
    cols = [f"{n} (default)" if n == default else n for n in names]
    lines = [head, "| op | size | " + " | ".join(cols) + " | default / best | default / portable |",
             "|---|---|" + "---|" * (len(names) + 2)]
    for r in rows:
        best = min(r["paths"].values())
        cells = [(f"**{v:.3f}**" if v == best else f"{v:.3f}") for v in r["paths"].values()]
        lines.append(f"| {r['op']} | {r['size']} | " + " | ".join(cells) +
                     f" | {r['default_vs_best']:.2f} | {r['default_vs_portable']:.2f} |")
    return "\n".join(lines)


def slow_rows(rows: list[dict], max_ratio: float) -> list[dict]:
    """Rows where the default path is more than max_ratio times slower than portable."""
    return [r for r in rows if "paths" in r and r["default_vs_portable"] > max_ratio]
