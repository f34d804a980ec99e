"""Benchmark section: bfloat16 against float32, the native kernels at the op sections'
sizes, in the same run, against issue 14's targets:

- warp forward (every disparity kind) and residual correlation forward in bfloat16 at
  most 0.6x their float32 time (memory-bound ops: half the bytes);
- main correlation forward in bfloat16 not slower than float32.

The other rows (forward+backward, smoothness) have no target and are shown for the
record. Each repetition runs the float32 and the bfloat16 call in turn, so the ratio
compares times taken in the same moments of the run (it holds on a noisy machine
where absolute times do not). "copy bound" is the bytes the forward must move (its
inputs read, its outputs written once) at the copy bandwidth measured in the same run.
"""
from __future__ import annotations

import torch

from ..correlation import correlation1d
from ..smoothness import edge_aware_smoothness
from ..warp import disparity_warp
from . import correlation, smoothness, warp
from .timing import in_turns

DTYPES = (torch.float32, torch.bfloat16)


def _calls(fn, inputs, grad, dtype):
    """(fwd, fwd+bwd) calls of fn on the inputs converted to dtype (made once)."""
    args = [t.detach().to(dtype).requires_grad_() for t in inputs]
    g = None if grad is None else grad.to(dtype)

    def fwd():
        with torch.no_grad():
            fn(*args)

    def fwd_bwd():
        torch.autograd.grad(fn(*args), args, g)

    with torch.no_grad():
        out = fn(*args)
    nbytes = sum(t.numel() * t.element_size() for t in (*args, out))
    return fwd, fwd_bwd, nbytes


def cases(quick: bool):
    """(op, size, fn, inputs, grad, fwd target or None) at the op sections' first sizes."""
    out = []
    corr = correlation.QUICK_SIZES if quick else correlation.SIZES
    for label, target in (("main", 1.0), ("residual", 0.6)):
        key = next(k for k in corr if k.startswith(label))
        c, h, w, hi, lo = corr[key]
        left, right, grad = correlation.make_inputs(c, h, w, hi, lo)
        out.append(("correlation1d", f"{key}: C={c} {h}x{w} d={lo}..{hi}",
                    lambda a, b, hi=hi, lo=lo: correlation1d(a, b, hi, lo), (left, right), grad, target))
    c, h, w = (warp.QUICK_SIZES if quick else warp.SIZES)[0]
    for kind in warp.DISPARITY_KINDS:
        features, disparity, grad = warp.make_inputs(c, h, w, kind=kind)
        out.append(("disparity_warp", f"C={c} {h}x{w} {kind} disparity", disparity_warp,
                    (features, disparity), grad, 0.6))
    b, h, w = (smoothness.QUICK_SIZES if quick else smoothness.SIZES)[0]
    disparity, edge = smoothness.make_inputs(b, h, w)
    out.append(("edge_aware_smoothness", f"B={b} {h}x{w}", edge_aware_smoothness, (disparity, edge), None, None))
    return out


def run(machine: dict, quick: bool = False) -> list[dict]:
    budget = 0.6 if quick else 3.0
    rows = []
    for op, size, fn, inputs, grad, target in cases(quick):
        calls = {dtype: _calls(fn, inputs, grad, dtype) for dtype in DTYPES}
        for suffix, k, tgt in ((" fwd", 0, target), (" fwd+bwd", 1, None)):
            ms = in_turns({str(dt).replace("torch.", ""): calls[dt][k] for dt in DTYPES}, budget)
            r = {"half": True, "op": op + suffix, "size": size, "ms": ms,
                 "ratio": ms["bfloat16"] / ms["float32"], "target": tgt, "threads": machine["threads"]}
            if k == 0:
                r["bound_ms"] = {str(dt).replace("torch.", ""): calls[dt][2] / (machine["copy_gbps"] * 1e9) * 1e3
                                 for dt in DTYPES}
            if tgt is not None:
                r["met"] = r["ratio"] <= tgt
            rows.append(r)
    return rows


def format_rows(machine: dict, rows: list[dict]) -> str:
    head = (f"bfloat16 against float32 on {machine['cpu']} ({machine['threads']} threads; median ms, "
            f"the two dtypes taking turns in each repetition; copy bound at "
            f"{machine['copy_gbps']:.1f} GB/s; targets: issue 14).\n")
    lines = [head, "| op | size | float32 ms | bfloat16 ms | bf16 / f32 | float32 / copy bound | "
             "bfloat16 / copy bound | target | met |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        f32, bf = r["ms"]["float32"], r["ms"]["bfloat16"]
        bound = r.get("bound_ms")
        cells = [r["op"], r["size"], f"{f32:.3f}", f"{bf:.3f}", f"{r['ratio']:.2f}",
                 f"{f32 / bound['float32']:.1f}x" if bound else "", f"{bf / bound['bfloat16']:.1f}x" if bound else "",
                 "" if r["target"] is None else ("<= " if r["target"] < 1 else "not slower: <= ") + f"{r['target']:.1f}x",
                 "" if r["target"] is None else ("yes" if r["met"] else "NO")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
