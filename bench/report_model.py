"""Benchmark section: the EdgeStereo model on the native and the reference op backends.

Rows (float32, batch 1, the process's thread count):

- one training step (forward + loss + backward) of the tiny and the small preset (the
  shipped weights' model) at 256 x 512; the loss
  is the paper's: L1 at every scale, edge-aware smoothness at every scale (our third
  op), and the edge branch's binary cross-entropy;
- one forward (eval mode, no grad) of the full RP_4 model at 272 x 480 and 544 x 960.

``ops_share`` is the percentage of the step's time spent in our three ops, from one
run under torch.profiler: the ``edgestereo::<op>`` ranges the backend puts around each
call (forward), plus the backward nodes the autograd engine ran for the ops recorded
inside those ranges (matched by their sequence numbers), so the backward of the
reference (many small aten ops) and of the native ops is counted the same way.
``gflops`` counts only the convolutions (torch.utils.flop_counter), the bulk of the
network's arithmetic, so it says how close the whole model runs to the matmul peak.
"""
from __future__ import annotations

import copy
import time

import torch
import torch.nn.functional as F
from torch.profiler import ProfilerActivity, profile
from torch.utils.flop_counter import FlopCounterMode

from edgestereo.model import EdgeStereo, native_available
from edgestereo.model.backend import RANGE_PREFIX, OpsBackend

from _timing import median_ms

MODEL_OPS = ("correlation1d", "disparity_warp", "edge_aware_smoothness")  # the step uses all three
BACKWARD_EVENT = "autograd::engine::evaluate_function: "
LAMBDA_R = {4: 0.6, 2: 0.8, 1: 1.0}  # the paper's RP_4 weights, coarse to fine
LAMBDA_SM = {4: 0.06, 2: 0.08, 1: 0.1}


def ops_share(fn) -> float:
    """Percentage of one call of ``fn`` spent in our ops (forward and backward)."""
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        t0 = time.perf_counter()
        fn()
        total_us = (time.perf_counter() - t0) * 1e6
    events = prof.events()
    ranges = [e for e in events if e.name.startswith(RANGE_PREFIX)]
    inside = set(map(id, ranges))
    seq = set()
    for e in events:
        parent = e.cpu_parent
        while parent is not None and id(parent) not in inside:
            parent = parent.cpu_parent
        if parent is not None and e.sequence_nr >= 0:
            seq.add(e.sequence_nr)
    forward_us = sum(e.time_range.elapsed_us() for e in ranges)
    backward_us = sum(
        e.time_range.elapsed_us() for e in events
        if e.name.startswith(BACKWARD_EVENT) and e.sequence_nr in seq
    )
    return 100 * (forward_us + backward_us) / total_us


def conv_gflop(model, left, right) -> float:
    """Convolution GFLOP of one forward, counted on the meta device (no arithmetic)."""
    counter = FlopCounterMode(display=False)
    probe = copy.deepcopy(model).set_ops("reference").to("meta")
    with torch.no_grad(), counter:
        probe(left.to("meta"), right.to("meta"))
    return counter.get_total_flops() / 1e9


def train_step(model, left, right, gt, edge_gt):
    """Forward, the paper's multi-scale loss, backward."""
    backend: OpsBackend = model.backend
    out = model(left, right)
    loss = F.binary_cross_entropy_with_logits(out["edge_logits"], edge_gt)
    edge = out["edge"].detach()  # the edge map guides smoothness; it is not trained by it
    for s, d in zip(out["scales"], out["disparities"]):
        target = F.interpolate(gt, size=d.shape[-2:], mode="nearest") / s
        e = F.interpolate(edge, size=d.shape[-2:], mode="bilinear", align_corners=False)
        loss = loss + LAMBDA_R[s] * (d - target).abs().mean()
        loss = loss + LAMBDA_SM[s] * backend.edge_aware_smoothness(d, e, beta=2.0)
    model.zero_grad(set_to_none=True)
    loss.backward()


def _row(op, size, impl, ms, spread, machine, share, gflop=None, ref_ms=None):
    row = {"op": op, "size": size, "impl": impl, "median_ms": ms, "spread_ms": spread,
           "threads": machine["threads"], "ops_share": share,
           "vs_ref": None if ref_ms is None else ref_ms / ms}
    if gflop is not None:
        row["gflops"] = gflop / (ms * 1e-3)
        row["pct"] = 100 * row["gflops"] / machine["peak_gflops"]
    return row


def run(machine: dict, quick: bool = False) -> list[dict]:
    torch.manual_seed(0)
    rows = []
    # Reference first: native rows get the speedup. Without the native ops (not built yet,
    # or a missing op) the section still reports the reference.
    impls = ("reference", "native") if native_available(MODEL_OPS)[0] else ("reference",)

    # -- training step, tiny and small presets (small: the shipped weights' model) -----------
    h, w = (128, 256) if quick else (256, 512)
    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
    gt = torch.rand(1, 1, h, w) * 64
    edge_gt = (torch.rand(1, 1, -(-h // 2), -(-w // 2)) > 0.9).float()
    for preset in ("tiny", "small"):
        model = getattr(EdgeStereo, preset)(ops="reference").train()
        times = {}
        for impl in impls:
            model.set_ops(impl)
            fn = lambda: train_step(model, left, right, gt, edge_gt)  # noqa: E731
            times[impl] = median_ms(fn, warmup=2, reps=3 if quick else 7)
            rows.append(_row(f"model train step ({preset}, fwd+bwd)", f"{h}x{w}", impl, *times[impl],
                             machine, ops_share(fn),
                             ref_ms=times["reference"][0] if impl == "native" else None))

    # -- forward, full RP_4 ---------------------------------------------------------------
    model = EdgeStereo(pyramid="RP_4", ops="reference").eval()
    for h, w in [(136, 240)] if quick else [(272, 480), (544, 960)]:
        left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
        gflop = conv_gflop(model, left, right)
        times = {}
        for impl in impls:
            model.set_ops(impl)

            def fn():
                with torch.no_grad():
                    model(left, right)

            share = ops_share(fn)  # also the warm-up run: a forward here takes seconds
            times[impl] = median_ms(fn, warmup=0, reps=3, max_seconds=30)
            rows.append(_row("model forward (full RP_4)", f"{h}x{w}", impl, *times[impl],
                             machine, share, gflop,
                             ref_ms=times["reference"][0] if impl == "native" else None))
    return rows


if __name__ == "__main__":
    import sys

    from _timing import machine as measure

    mach = measure()
    print(f"threads {mach['threads']}, peak {mach['peak_gflops']:.0f} GFLOP/s, "
          f"copy {mach['copy_gbps']:.1f} GB/s")
    print("| op | size | impl | median ms | spread ms | conv GFLOP/s | % of peak | ops share |"
          " speedup |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in run(mach, quick="--quick" in sys.argv):
        f = lambda k, fmt: "" if r.get(k) is None else fmt.format(r[k])  # noqa: E731
        print(f"| {r['op']} | {r['size']} | {r['impl']} | {r['median_ms']:.1f} | "
              f"{r['spread_ms']:.1f} | {f('gflops', '{:.1f}')} | {f('pct', '{:.0f}%')} | "
              f"{r['ops_share']:.1f}% | {f('vs_ref', '{:.2f}x')} |")
