"""``edgestereo export``: the network as an ONNX file and/or a ``torch.export`` program.

The ONNX file has the three ops lowered to standard ONNX operators
(:mod:`edgestereo_ops.onnx`): onnxruntime or any other ONNX runtime runs it without this
package. Inputs ``left``, ``right``: float32 ``[B, 3, H, W]`` RGB in [0, 1] (what
:func:`edgestereo.data.base.image_to_tensor` gives); outputs ``disparity``
``[B, 1, H, W]`` in pixels and, with the edge branch, ``edge`` ``[B, 1, ceil(H/2),
ceil(W/2)]``. B, H and W are fixed at export time (``--size``, ``--batch``): the network's
padding to a multiple of 8 specialises on them.

The Python call: ``export_model(model, (H, W), onnx_path=..., program_path=...)``.
"""
from __future__ import annotations

import time
from pathlib import Path

import torch
from torch import nn

# What `--check` (and the tests) accept between onnxruntime and the eager float32 model:
# the disparity within 1e-4 of its largest magnitude (1 px at least), the edge
# probabilities within 1e-3. Measured on the full RP_4 network at 272x480 (random
# weights, bench/onnx_report.py): disparity 4.8e-6 of its largest magnitude, edge 1.8e-4,
# as far as eager float32 itself is from float64 (4.7e-6, 1.9e-4): other convolution
# kernels, the same float32 rounding. README "Export and ONNX".
DISPARITY_RTOL = 1e-4
EDGE_ATOL = 1e-3


class InferenceOutputs(nn.Module):
    """The model with the outputs a deployment needs: ``(disparity, edge)`` (or
    ``(disparity,)`` without the edge branch) instead of the training dict."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    @property
    def output_names(self) -> list[str]:
        return ["disparity", "edge"] if self.model.config["use_edge"] else ["disparity"]

    def forward(self, left: torch.Tensor, right: torch.Tensor):
        out = self.model(left, right)
        return (out["disparity"], out["edge"]) if out["edge"] is not None else (out["disparity"],)


def example_inputs(size, batch: int = 1, seed: int = 0):
    """A random stereo pair of the export size (the values do not shape the graph)."""
    g = torch.Generator().manual_seed(seed)
    h, w = size
    return tuple(torch.rand(batch, 3, h, w, generator=g) for _ in range(2))


def export_model(model: nn.Module, size, *, batch: int = 1, onnx_path=None, program_path=None,
                 opset_version: int | None = None):
    """Exports ``model`` (an :class:`~edgestereo.model.EdgeStereo`, put in eval mode) for
    inputs ``[batch, 3, H, W]``: to ONNX at ``onnx_path`` and/or as a ``torch.export``
    program at ``program_path`` (``torch.export.save``; load it with
    ``torch.export.load`` after ``import edgestereo_ops``, which registers our ops).
    Returns ``{"onnx": ONNXProgram, "program": ExportedProgram}`` for what was asked."""
    if onnx_path is None and program_path is None:
        raise ValueError("export_model: give onnx_path and/or program_path")
    wrapper = InferenceOutputs(model.eval()).eval()
    args = example_inputs(size, batch)
    result = {}
    if program_path is not None:
        result["program"] = torch.export.export(wrapper, args)
        torch.export.save(result["program"], program_path)
    if onnx_path is not None:
        from edgestereo_ops.onnx import export_onnx

        result["onnx"] = export_onnx(wrapper, args, onnx_path, opset_version=opset_version,
                                     input_names=["left", "right"], output_names=wrapper.output_names,
                                     verbose=False)
    return result


def check_onnx(model: nn.Module, onnx_path, size, batch: int = 1, seed: int = 1) -> dict:
    """Runs the ONNX file with onnxruntime and the model eagerly on one random pair:
    ``{output name: (max abs difference, allowed)}``."""
    import onnxruntime as ort

    args = example_inputs(size, batch, seed)
    wrapper = InferenceOutputs(model.eval())
    with torch.no_grad():
        expected = wrapper(*args)
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    got = session.run(None, {"left": args[0].numpy(), "right": args[1].numpy()})
    report = {}
    for name, e, g in zip(wrapper.output_names, expected, got):
        err = float((torch.from_numpy(g) - e).abs().max()) if e.numel() else 0.0
        allowed = EDGE_ATOL if name == "edge" else DISPARITY_RTOL * max(float(e.abs().max()), 1.0)
        report[name] = (err, allowed)
    return report


def build_model(args) -> nn.Module:
    from .model import EdgeStereo

    if args.checkpoint:
        from .api import load_checkpoint_model
        from .checkpoint import CheckpointError

        try:
            return load_checkpoint_model(args.checkpoint, "native")[0]
        except CheckpointError as exc:
            raise SystemExit(f"export: {exc}") from None
    print(f"export: no --checkpoint, exporting the {args.preset} network with random weights")
    return EdgeStereo.tiny() if args.preset == "tiny" else EdgeStereo()


def run(args) -> int:
    """``edgestereo export`` (the options: :mod:`edgestereo.commands.export`)."""
    if not args.onnx and not args.program:
        raise SystemExit("export: give --onnx OUT.onnx and/or --program OUT.pt2")
    if args.check and not args.onnx:
        raise SystemExit("export: --check runs the ONNX file: give --onnx OUT.onnx too")
    if min(args.size) < 1 or args.batch < 1:
        raise SystemExit(f"export: --size and --batch must be >= 1, got {tuple(args.size)} and {args.batch}")
    if args.onnx:
        try:
            import onnx  # noqa: F401
            import onnxscript  # noqa: F401
            if args.check:
                import onnxruntime  # noqa: F401
        except ImportError as exc:
            raise SystemExit(f'export --onnx needs the onnx extra ({exc}): pip install "edgestereo[onnx]"') from None
    model = build_model(args)
    start = time.perf_counter()
    export_model(model, tuple(args.size), batch=args.batch, onnx_path=args.onnx, program_path=args.program,
                 opset_version=args.opset)
    for path in (args.program, args.onnx):
        if path:
            print(f"export: wrote {path} ({Path(path).stat().st_size / 2**20:.1f} MiB)")
    print(f"export: {time.perf_counter() - start:.1f} s")
    if args.check and args.onnx:
        failed = False
        for name, (err, allowed) in check_onnx(model, args.onnx, tuple(args.size), args.batch).items():
            ok = err <= allowed
            failed |= not ok
            print(f"check: {name}: onnxruntime vs eager max abs difference {err:.3g} "
                  f"(allowed {allowed:.3g}) {'ok' if ok else 'FAILED'}")
        return 1 if failed else 0
    return 0
