"""onnxruntime against our eager native run: the exported EdgeStereo network and each op.

    python bench/onnx_report.py [--model full|tiny] [--size H W] [--dir DIR] [--variants]

Prints markdown tables (float32, batch 1, the same thread count for torch and
onnxruntime, median ms):

- the network exported by ``edgestereo.export`` (seeded random weights): eager native,
  onnxruntime, and the largest difference of each output against eager float32, beside
  float32's own rounding (eager float32 against the same network in float64);
- each op at the network's sizes for that input (the main correlation at 1/2, the
  residual correlation and the warp at 1/1, the smoothness loss), native against its
  ONNX translation;
- ``--variants``: the alternatives measured for the translations (correlation tile
  widths and a dense per-row product, ONNX GridSample for the warp), time and error.

Exports take tens of seconds and are not timed: with ``--dir`` the ONNX files (and the
network's weights) are kept and reused (delete them after changing a translation), so
the exports can run first (``--export-only``, under ``/work/bin/cpu-shared``) and the
timing run after (under ``/work/bin/cpu-exclusive``)::

    cpu-shared python bench/onnx_report.py --dir /tmp/onnx_report --variants --export-only
    cpu-exclusive python bench/onnx_report.py --dir /tmp/onnx_report --variants

Timings: eager first, then onnxruntime, whose idle worker threads spin for a while after
each run.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import onnxruntime as ort
import torch
from onnxscript import opset18 as op
from torch import nn

import edgestereo_ops
import edgestereo_ops.onnx as eonnx
from edgestereo.export import InferenceOutputs, example_inputs, export_model
from edgestereo.model import EdgeStereo
from edgestereo_ops.bench.timing import cpu_name, measure


def median_ms(fn, reps: int) -> float:
    return measure(fn, reps=reps, warmup=1, max_seconds=60.0).median_ms


def session(path) -> ort.InferenceSession:
    options = ort.SessionOptions()
    options.intra_op_num_threads = torch.get_num_threads()
    options.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def ort_ms(sess, feeds, reps):
    return median_ms(lambda: sess.run(None, feeds), reps)


# --- the network -----------------------------------------------------------------------


def network_rows(which: str, size, folder: Path, reps: int) -> list[str]:
    path, weights = folder / f"{which}_{size[0]}x{size[1]}.onnx", folder / f"{which}_weights.pt"
    build = EdgeStereo.tiny if which == "tiny" else EdgeStereo
    torch.manual_seed(0)
    model = build().eval()
    if weights.exists() and path.exists():
        model.load_state_dict(torch.load(weights))
    else:
        export_model(model, size, onnx_path=path)
        torch.save(model.state_dict(), weights)
    if reps == 0:
        return []
    wrapper = InferenceOutputs(model).eval()
    left, right = example_inputs(size, 1, seed=1)
    with torch.no_grad():
        eager_ms = median_ms(lambda: wrapper(left, right), reps)
        eager = wrapper(left, right)
        wrapper64 = InferenceOutputs(build())
        wrapper64.model.load_state_dict(model.state_dict())
        wrapper64 = wrapper64.double().eval()
        exact = wrapper64(left.double(), right.double())
    sess = session(path)
    feeds = {"left": left.numpy(), "right": right.numpy()}
    onnx_ms = ort_ms(sess, feeds, reps)
    got = sess.run(None, feeds)
    del sess
    rows = [f"| {which} network, {size[0]}x{size[1]} | {eager_ms:,.1f} | {onnx_ms:,.1f} | {onnx_ms / eager_ms:.2f}x | |"]
    for name, e, x, g in zip(wrapper.output_names, eager, exact, got):
        g = torch.from_numpy(g)
        scale = float(e.abs().max())
        err, floor = float((g - e).abs().max()), float((e.double() - x).abs().max())
        rows.append(f"| {name} (max abs {scale:.3g}) | | | | onnxruntime - eager: {err:.3g} ({err / scale:.1e} of max); "
                    f"eager float32 - float64: {floor:.3g}; onnxruntime - float64: {float((g.double() - x).abs().max()):.3g} |")
    return rows


# --- the ops ------------------------------------------------------------------------------


class Call(nn.Module):
    def __init__(self, fn, *args):
        super().__init__()
        self.fn, self.args = fn, args

    def forward(self, *inputs):
        out = self.fn(*inputs, *self.args)
        return out[0] if isinstance(out, tuple) else out


def op_cases(size):
    """(name, fn, inputs, args) of the network's ops for an input of `size`."""
    h, w = size
    g = torch.Generator().manual_seed(3)
    rand = lambda *s: torch.randn(*s, generator=g)  # noqa: E731
    disparity = torch.rand(1, 1, h, w, generator=g) * 96
    return [
        (f"correlation main (C=128, {h // 2}x{w // 2}, 0..96)", edgestereo_ops.correlation1d,
         (rand(1, 128, h // 2, w // 2), rand(1, 128, h // 2, w // 2)), (96,)),
        (f"correlation residual (C=32, {h}x{w}, -10..10)", edgestereo_ops.correlation1d,
         (rand(1, 32, h, w), rand(1, 32, h, w)), (10, -10)),
        (f"warp (C=32, {h}x{w})", edgestereo_ops.disparity_warp, (rand(1, 32, h, w), disparity), ()),
        (f"smoothness ({h}x{w})", edgestereo_ops.edge_aware_smoothness,
         (disparity, torch.rand(1, 1, h, w, generator=g)), ()),
    ]


def measure_op(module, inputs, path, reps, table=None):
    """(native ms, onnxruntime ms, max abs difference); exports to `path` unless it exists."""
    names = [f"in{i}" for i in range(len(inputs))]
    if not path.exists():
        torch.onnx.export(module.eval(), inputs, str(path), dynamo=True, verbose=False, input_names=names,
                          external_data=False, custom_translation_table=table or eonnx.translation_table())
    if reps == 0:
        return None
    with torch.no_grad():
        native = module(*inputs)
        native_ms = median_ms(lambda: module(*inputs), reps)
    sess = session(path)
    feeds = {n: t.numpy() for n, t in zip(names, inputs)}
    onnx_ms = ort_ms(sess, feeds, reps)
    err = float((torch.from_numpy(sess.run(None, feeds)[0]) - native).abs().max())
    return native_ms, onnx_ms, err


def op_rows(size, folder: Path, reps: int) -> list[str]:
    rows = []
    for i, (name, fn, inputs, args) in enumerate(op_cases(size)):
        measured = measure_op(Call(fn, *args), inputs, folder / f"op{i}_{size[0]}x{size[1]}.onnx", reps)
        if measured is None:
            continue
        native_ms, onnx_ms, err = measured
        rows.append(f"| {name} | {native_ms:,.2f} | {onnx_ms:,.2f} | {onnx_ms / native_ms:.1f}x | {err:.2g} |")
    return rows


# --- alternatives measured for the translations ----------------------------------------


def warp_gridsample(features, disparity, padding_mode: str, return_mask: bool):
    """The warp as ONNX GridSample (bilinear, align_corners): x normalised to [-1, 1],
    non-finite and far positions parked as in our translation, rows exact."""
    w = op.CastLike(op.Shape(features, start=3, end=4), features)
    last = op.Squeeze(op.Sub(w, op.CastLike(1.0, features)))
    xs = op.Sub(op.CastLike(eonnx._arange(features, 3), features), disparity)
    finite = op.Not(op.Or(op.IsNaN(xs), op.IsInf(xs)))
    parked = op.CastLike(-2.0, features)
    xs = op.Where(finite, op.Clip(xs, parked, op.Add(last, op.CastLike(2.0, features))), parked)
    gx = op.Sub(op.Mul(xs, op.Div(op.CastLike(2.0, features), op.Max(last, op.CastLike(1.0, features)))),
                op.CastLike(1.0, features))
    h = op.CastLike(op.Shape(features, start=2, end=3), features)
    ys = op.CastLike(eonnx._arange(features, 2), features)
    gy = op.Sub(op.Mul(ys, op.Div(op.CastLike(2.0, features), op.Max(op.Sub(h, op.CastLike(1.0, features)),
                                                                      op.CastLike(1.0, features)))),
                op.CastLike(1.0, features))
    gx = op.Unsqueeze(op.Squeeze(gx, [1]), [3])  # [B, H, W, 1]
    gy = op.Expand(op.Unsqueeze(gy, [0, 2, 3]), op.Shape(gx))
    out = op.GridSample(features, op.Concat(gx, gy, axis=3), mode="bilinear", padding_mode=padding_mode,
                        align_corners=1)
    return out, eonnx._empty_like(features)


def variant_rows(size, folder: Path, reps: int) -> list[str]:
    cases = op_cases(size)
    rows = []
    tag = f"{size[0]}x{size[1]}"
    for i, (name, fn, inputs, args) in enumerate(cases[:2]):
        width = inputs[0].shape[3]
        for tile in (16, 32, 64, 128, width):
            default, eonnx._TILE = eonnx._TILE, tile
            try:
                measured = measure_op(Call(fn, *args), inputs, folder / f"corr{i}_tile{tile}_{tag}.onnx", reps)
            finally:
                eonnx._TILE = default
            if measured:
                label = f"one tile (dense row product, T = W = {width})" if tile == width else f"tiles of T = {tile}"
                rows.append(f"| {name}: {label} | {measured[1]:,.2f} | {measured[2]:.2g} |")
    name, fn, inputs, args = cases[2]
    for label, translation in (("gather (ours)", eonnx.disparity_warp), ("GridSample", warp_gridsample)):
        table = {**eonnx.translation_table(), torch.ops.edgestereo_ops.disparity_warp.default: translation}
        measured = measure_op(Call(fn, *args), inputs, folder / f"warp_{label[:6].strip()}_{tag}.onnx", reps, table)
        if measured:
            rows.append(f"| {name}: {label} | {measured[1]:,.2f} | {measured[2]:.2g} |")
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", choices=("full", "tiny"), default="full")
    p.add_argument("--size", type=int, nargs=2, default=(272, 480), metavar=("H", "W"))
    p.add_argument("--dir", help="keep (and reuse) the exported files here")
    p.add_argument("--reps", type=int, default=7)
    p.add_argument("--only", choices=("network", "ops", "variants"), help="one section")
    p.add_argument("--variants", action="store_true", help="also the alternatives' section")
    p.add_argument("--export-only", action="store_true", help="export the network and stop")
    args = p.parse_args(argv)
    folder = Path(args.dir or tempfile.mkdtemp(prefix="onnx_report_"))
    folder.mkdir(parents=True, exist_ok=True)
    size = tuple(args.size)
    if args.export_only:  # every file the timing run needs, nothing timed
        network_rows(args.model, size, folder, reps=0)
        op_rows(size, folder, reps=0)
        if args.variants:
            variant_rows(size, folder, reps=0)
        return 0
    print(f"CPU: {cpu_name()}; {torch.get_num_threads()} threads (torch and onnxruntime); torch "
          f"{torch.__version__}, onnxruntime {ort.__version__}; SIMD path {edgestereo_ops.cpu_capability()}\n")
    if args.only in (None, "network"):
        print("| network | eager native ms | onnxruntime ms | ratio | outputs |\n|---|---|---|---|---|")
        print("\n".join(network_rows(args.model, size, folder, args.reps)) + "\n")
    if args.only in (None, "ops"):
        print("| op | native ms | onnxruntime ms | ratio | max abs difference |\n|---|---|---|---|---|")
        print("\n".join(op_rows(size, folder, args.reps)) + "\n")
    if args.variants or args.only == "variants":
        print("| translation variant | onnxruntime ms | max abs difference to native |\n|---|---|---|")
        print("\n".join(variant_rows(size, folder, args.reps)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
