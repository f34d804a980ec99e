"""Benchmark section: every op and benchmark shape on every SIMD path this CPU runs,
side by side, so that a default path slower than another one shows on whatever
machine runs the report.

    python bench/report.py --only paths [--quick]
    python bench/report_paths.py [--quick] [--max-ratio 1.25]

The shapes are those of the other sections (correlation, warp, smoothness), plus the
group-wise correlation at GwcNet's size. Each repetition runs every path once, in
turn, so that the ratios compare times taken in the same moments of the same run
(they hold on a noisy machine where absolute times do not). `default / best` is the
default path's median over the fastest path's; `--max-ratio R` makes the script exit
1 when the default path is more than R times slower than the portable one on any row
(the CI guard).
"""
from __future__ import annotations

import contextlib
import os
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import edgestereo_ops  # noqa: E402

import report_correlation  # noqa: E402
import report_smoothness  # noqa: E402
import report_warp  # noqa: E402

ORDER = ("portable", "avx2", "avx512")


def paths() -> list[str]:
    """The SIMD paths this CPU can run, portable first."""
    best = edgestereo_ops.best_cpu_capability()
    return list(ORDER[: ORDER.index(best) + 1])


def default_path() -> str:
    """The path picked without EDGESTEREO_OPS_ISA (the best one this CPU supports)."""
    return edgestereo_ops.best_cpu_capability()


def _cases(quick: bool):
    """(op, size, make) with make() -> (fwd call, fwd+bwd call)."""
    cases = []
    for label, c, h, w, max_disp, min_disp in (
        report_correlation.QUICK_SIZES if quick else report_correlation.SIZES
    ):
        cases.append(("correlation1d", f"{label}: C={c} {h}x{w} d={min_disp}..{max_disp}",
                      _correlation(c, h, w, max_disp, min_disp, 1)))
    c, h, w, max_disp, groups = report_correlation.GWC_QUICK if quick else report_correlation.GWC
    cases.append(("correlation1d", f"group-wise: C={c} {h}x{w} d=0..{max_disp} groups={groups}",
                  _correlation(c, h, w, max_disp, 0, groups)))
    for c, h, w in report_warp.QUICK_SIZES if quick else report_warp.SIZES:
        for kind in report_warp.DISPARITY_KINDS:
            cases.append(("disparity_warp", f"C={c} {h}x{w} {kind} disparity", _warp(c, h, w, kind)))
    for h, w in report_smoothness.QUICK_SCALES if quick else report_smoothness.SCALES:
        cases.append(("edge_aware_smoothness", f"B=1 {h}x{w}", _smoothness(h, w)))
    return cases


def _correlation(c, h, w, max_disp, min_disp, groups):
    def make():
        g = torch.Generator().manual_seed(0)
        left = torch.randn(1, c, h, w, generator=g, requires_grad=True)
        right = torch.randn(1, c, h, w, generator=g, requires_grad=True)
        out_shape = (1, groups, max_disp - min_disp + 1, h, w) if groups > 1 else \
            (1, max_disp - min_disp + 1, h, w)
        grad = torch.randn(out_shape, generator=g)
        op = edgestereo_ops.correlation1d

        def fwd():
            with torch.no_grad():
                op(left, right, max_disp, min_disp, groups=groups)

        def fwd_bwd():
            torch.autograd.grad(op(left, right, max_disp, min_disp, groups=groups), (left, right), grad)

        return fwd, fwd_bwd
    return make


def _warp(c, h, w, kind):
    def make():
        features, disparity = report_warp.make_inputs(c, h, w, kind=kind)
        features.requires_grad_()
        disparity.requires_grad_()
        grad = torch.randn(features.shape, generator=torch.Generator().manual_seed(1))
        op = edgestereo_ops.disparity_warp

        def fwd():
            with torch.no_grad():
                op(features, disparity)

        def fwd_bwd():
            torch.autograd.grad(op(features, disparity), (features, disparity), grad)

        return fwd, fwd_bwd
    return make


def _smoothness(h, w):
    def make():
        g = torch.Generator().manual_seed(0)
        disparity = (4 * torch.randn(1, 1, h, w, generator=g)).requires_grad_()
        edge = torch.rand(1, 1, h, w, generator=g).requires_grad_()
        op = edgestereo_ops.edge_aware_smoothness

        def fwd():
            with torch.no_grad():
                op(disparity, edge)

        def fwd_bwd():
            torch.autograd.grad(op(disparity, edge), (disparity, edge))

        return fwd, fwd_bwd
    return make


def time_paths(fn, names: list[str], budget_s: float, min_reps: int = 5,
               max_reps: int = 400) -> dict[str, float]:
    """Median ms of fn() on each path, the paths taking turns within each repetition."""
    one = {}
    for name in names:  # warm-up (and one timing to size the repetitions)
        with edgestereo_ops.force_cpu_capability(name):
            fn()
            t0 = time.perf_counter()
            fn()
            one[name] = time.perf_counter() - t0
    reps = int(min(max_reps, max(min_reps, budget_s / max(sum(one.values()), 1e-7))))
    times: dict[str, list[float]] = {name: [] for name in names}
    for _ in range(reps):
        for name in names:
            with edgestereo_ops.force_cpu_capability(name):
                t0 = time.perf_counter()
                fn()
                times[name].append((time.perf_counter() - t0) * 1e3)
    return {name: statistics.median(t) for name, t in times.items()}


def run(machine: dict, quick: bool = False) -> list[dict]:
    names = paths()
    default = default_path()
    budget = 0.6 if quick else 2.0
    rows = []
    for op, size, make in _cases(quick):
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
    return [r for r in rows if r["default_vs_portable"] > max_ratio]


def main(argv=None) -> int:
    import argparse

    from _timing import machine as measure_machine

    parser = argparse.ArgumentParser(description="every op and shape on every SIMD path")
    parser.add_argument("--quick", action="store_true", help="the quick sizes")
    parser.add_argument("--max-ratio", type=float, default=None,
                        help="exit 1 if default / portable exceeds this on any row")
    args = parser.parse_args(argv)
    mach = measure_machine()
    rows = run(mach, quick=args.quick)
    print(format_rows(mach, rows))
    if args.max_ratio is not None:
        bad = slow_rows(rows, args.max_ratio)
        for r in bad:
            print(f"SLOW DEFAULT PATH: {r['op']} {r['size']}: {r['default']} is "
                  f"{r['default_vs_portable']:.2f}x the portable path's time (limit {args.max_ratio}x)")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
