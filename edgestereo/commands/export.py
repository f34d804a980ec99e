"""``edgestereo export``: the network as an ONNX file and/or a ``torch.export`` program.

The ONNX file has the three ops lowered to standard ONNX operators (edgestereo_ops.onnx), so
onnxruntime or any other ONNX runtime runs it without this package. Inputs left, right:
float32 [B, 3, H, W] RGB in [0, 1]; outputs disparity [B, 1, H, W] in pixels and, with the
edge branch, edge [B, 1, ceil(H/2), ceil(W/2)]. B, H and W are fixed at export time (--size,
--batch). Without --checkpoint: a network of --preset with random weights. The Python call:
edgestereo.export.export_model.

Writes:
  OUT.onnx   with --onnx: the ONNX file (needs the onnx extra; --check compares it with the
             eager model under onnxruntime)
  OUT.pt2    with --program: the torch.export program (torch.export.save)
"""
from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--onnx", metavar="OUT.onnx", help="write the network as an ONNX file (needs the onnx extra)")
    p.add_argument("--program", metavar="OUT.pt2", help="write the torch.export program (torch.export.save)")
    p.add_argument("--checkpoint", metavar="FILE", help="weights from `edgestereo train` or `edgestereo demo`")
    p.add_argument("--preset", choices=("tiny", "paper"), default="tiny",
                   help="without --checkpoint: the tiny preset or the paper's RP_4 network, random weights "
                        "(default: %(default)s)")
    p.add_argument("--size", type=int, nargs=2, default=(272, 480), metavar=("H", "W"),
                   help="input size the graph is exported for (default: %(default)s)")
    p.add_argument("--batch", type=int, default=1, metavar="B", help="batch size (default: %(default)s)")
    p.add_argument("--opset", type=int, default=None, metavar="N", help="ONNX opset (default: torch's, at least 18)")
    p.add_argument("--check", action="store_true",
                   help="run the ONNX file with onnxruntime and compare it with the eager model")


def run(args) -> int:
    from ..export import run as run_export

    return run_export(args)
