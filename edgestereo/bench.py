"""``edgestereo bench``: the op benchmark report (:mod:`edgestereo_ops.bench`) plus the
model section: EdgeStereo on the native and the reference op backends.

Model rows (float32, batch 1, the process's thread count):

- one training step (forward + loss + backward) of the tiny and the small preset (the
  shipped weights' model) at 256 x 512; the loss
  is the paper's: L1 at every scale, edge-aware smoothness at every scale (our third
  op), and the edge branch's binary cross-entropy;
- one forward (eval mode, no grad) of the full RP_4 model at 272 x 480 and 544 x 960.

``ops_share`` is the percentage of the step's time spent in our three ops, from one
run under torch.profiler: the ``edgestereo_ops.<op>`` ranges the ops' modules put around
each call (forward), plus the backward nodes the autograd engine ran for the ops recorded
inside those ranges (matched by their sequence numbers), so the backward of the
reference (many small aten ops) and of the native ops is counted the same way.
``gflops`` counts only the convolutions (torch.utils.flop_counter), the bulk of the
network's arithmetic, so it says how close the whole model runs to the matmul peak.
"""
from __future__ import annotations

import copy
import time

TRAIN_SIZE, QUICK_TRAIN_SIZE = (256, 512), (128, 256)
FORWARD_SIZES, QUICK_FORWARD_SIZES = [(272, 480), (544, 960)], [(136, 240)]
BACKWARD_EVENT = "autograd::engine::evaluate_function: "
LAMBDA_R = {4: 0.6, 2: 0.8, 1: 1.0}  # the paper's RP_4 weights, coarse to fine
LAMBDA_SM = {4: 0.06, 2: 0.08, 1: 0.1}


def ops_share(fn) -> float:
    """Percentage of one call of ``fn`` spent in our ops (forward and backward)."""
    from torch.profiler import ProfilerActivity, profile

    from edgestereo_ops._module import RANGE_PREFIX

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
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    probe = copy.deepcopy(model).set_ops("reference").to("meta")
    with torch.no_grad(), counter:
        probe(left.to("meta"), right.to("meta"))
    return counter.get_total_flops() / 1e9


def train_step(model, left, right, gt, edge_gt):
    """Forward, the paper's multi-scale loss, backward."""
    import torch.nn.functional as F

    from edgestereo_ops import EdgeAwareSmoothnessLoss

    smoothness = EdgeAwareSmoothnessLoss(beta=2.0, ops=model.ops)
    out = model(left, right)
    loss = F.binary_cross_entropy_with_logits(out["edge_logits"], edge_gt)
    edge = out["edge"].detach()  # the edge map guides smoothness; it is not trained by it
    for s, d in zip(out["scales"], out["disparities"]):
        target = F.interpolate(gt, size=d.shape[-2:], mode="nearest") / s
        e = F.interpolate(edge, size=d.shape[-2:], mode="bilinear", align_corners=False)
        loss = loss + LAMBDA_R[s] * (d - target).abs().mean()
        loss = loss + LAMBDA_SM[s] * smoothness(d, e)
    model.zero_grad(set_to_none=True)
    loss.backward()


def train_inputs(h: int, w: int, seed: int = 0):
    """Images, a ground-truth disparity in 0..64 px and a sparse edge ground truth."""
    import torch

    g = torch.Generator().manual_seed(seed)
    left, right = torch.rand(1, 3, h, w, generator=g), torch.rand(1, 3, h, w, generator=g)
    gt = torch.rand(1, 1, h, w, generator=g) * 64
    edge_gt = (torch.rand(1, 1, -(-h // 2), -(-w // 2), generator=g) > 0.9).float()
    return left, right, gt, edge_gt


def run_model(machine: dict, quick: bool = False) -> list[dict]:
    """The model section's rows: reference first, so that native rows get the speedup."""
    import torch

    from edgestereo_ops.bench.rows import row
    from edgestereo_ops.bench.timing import measure

    from .model import EdgeStereo

    torch.manual_seed(0)
    rows = []
    h, w = QUICK_TRAIN_SIZE if quick else TRAIN_SIZE
    inputs = train_inputs(h, w)
    for preset in ("tiny", "small"):  # small: the shipped weights' model
        model = getattr(EdgeStereo, preset)(ops="reference").train()
        times = {}
        for impl in ("reference", "native"):
            model.set_ops(impl)
            fn = lambda: train_step(model, *inputs)  # noqa: E731
            times[impl] = measure(fn, warmup=2, reps=3 if quick else 7)
            rows.append(row(f"model train step ({preset}, fwd+bwd)", f"{h}x{w}", impl, times[impl], machine,
                            ops_share=ops_share(fn),
                            ref_ms=times["reference"].median_ms if impl == "native" else None))
    model = EdgeStereo(pyramid="RP_4", ops="reference").eval()
    for h, w in QUICK_FORWARD_SIZES if quick else FORWARD_SIZES:
        left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
        flop = conv_gflop(model, left, right) * 1e9
        times = {}
        for impl in ("reference", "native"):
            model.set_ops(impl)

            def fn():
                with torch.no_grad():
                    model(left, right)

            share = ops_share(fn)  # also the warm-up run: a forward here takes seconds
            times[impl] = measure(fn, warmup=0, reps=3, max_seconds=30)
            rows.append(row("model forward (full RP_4)", f"{h}x{w}", impl, times[impl], machine,
                            flop=flop, ops_share=share,
                            ref_ms=times["reference"].median_ms if impl == "native" else None))
    return rows


def sections() -> dict:
    from edgestereo_ops.bench.report import op_sections

    return {**op_sections(), "model": run_model}


def add_arguments(p) -> None:
    from edgestereo_ops.bench.report import add_arguments as add
    from edgestereo_ops.registry import OPS

    add(p, [op.bench for op in OPS.values()] + ["model"])


def run(args) -> int:
    from edgestereo_ops.bench.report import report

    return report(args, sections())
