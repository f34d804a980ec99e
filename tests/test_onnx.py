"""ONNX export: each op's translation (edgestereo_ops/onnx.py) run by onnxruntime against
the native kernels over awkward shapes and values, dynamic shapes, the ops at the full
network's sizes, and the tiny EdgeStereo exported by `edgestereo export`. Skipped only
when the onnx extra (onnx, onnxscript, onnxruntime) is not installed."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxscript")
ort = pytest.importorskip("onnxruntime")

import edgestereo_ops  # noqa: E402
from edgestereo_ops.onnx import TRANSLATIONS, export_onnx, translation_table  # noqa: E402
from edgestereo_ops.registry import OPS  # noqa: E402

from conftest import TOLERANCES  # noqa: E402
from op_cases import CASES  # noqa: E402
from export_toy import ThreeOps, toy_inputs  # noqa: E402

DTYPES = (torch.float32, torch.float64)


class Calls(nn.Module):
    """Calls `fn(*inputs[i], *args)` for each (fn, i, args) and returns every output."""

    def __init__(self, calls):
        super().__init__()
        self.calls = calls

    def forward(self, *inputs):
        outs = []
        for fn, index, args in self.calls:
            out = fn(*(inputs[i] for i in index), *args)
            outs += list(out) if isinstance(out, tuple) else [out]
        return tuple(outs)


def standard_only(path) -> onnx.ModelProto:
    """The model at `path`, checked: valid, and only standard ONNX operators."""
    model = onnx.load(str(path))
    onnx.checker.check_model(model, full_check=True)
    assert {n.domain for n in model.graph.node} <= {"", "ai.onnx"}
    assert {o.domain for o in model.opset_import} <= {"", "ai.onnx"}
    assert not model.functions
    return model


def run_onnx(module, inputs, path, feeds=None, **export_kwargs):
    """Exports `module` for `inputs`, checks the file, runs it with onnxruntime on `feeds`
    (default: the export inputs); returns the outputs as torch tensors."""
    names = [f"in{i}" for i in range(len(inputs))]
    export_onnx(module.eval(), inputs, path, input_names=names, verbose=False, **export_kwargs)
    standard_only(path)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    feeds = inputs if feeds is None else feeds
    return [torch.from_numpy(o) for o in session.run(None, {n: t.numpy() for n, t in zip(names, feeds)})]


def assert_matches(got, want, **tolerance):
    """Same shape, the same NaN and inf positions, finite values within the tolerance."""
    assert got.shape == want.shape and got.dtype == want.dtype
    assert torch.equal(torch.isnan(got), torch.isnan(want))
    assert torch.equal(torch.isinf(got), torch.isinf(want))
    assert torch.equal(got[torch.isinf(got)], want[torch.isinf(want)])
    finite = torch.isfinite(want)
    torch.testing.assert_close(got[finite], want[finite], **(tolerance or TOLERANCES["op"][want.dtype]))


def check_calls(cases, path):
    """`cases`: (calls, inputs) pairs, e.g. one per dtype, exported as one graph."""
    calls, inputs = [], []
    for case_calls, case_inputs in cases:
        calls += [(fn, tuple(i + len(inputs) for i in index), args) for fn, index, args in case_calls]
        inputs += case_inputs
    module = Calls(calls)
    got = run_onnx(module, inputs, path)
    want = module(*inputs)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert_matches(g, w)


def test_every_op_has_a_translation():
    edgestereo_ops.cpu_capability()  # the library is loaded
    schemas = {s.name.split("::")[1] for s in torch._C._jit_get_all_schemas()
               if s.name.startswith("edgestereo_ops::") and any(str(a.type) == "Tensor" for a in s.arguments)
               and not s.name.endswith("_backward")}
    assert schemas == set(OPS) == set(TRANSLATIONS)
    assert len(translation_table()) == len(OPS)


def test_registry_cases(tmp_path):
    """Every op's case of the registry-driven tests (tests/op_cases.py), float64, in one graph."""
    cases = []
    for name in OPS:
        case = CASES[name](torch.float64)
        where = [i for i, a in enumerate(case.args) if isinstance(a, torch.Tensor)]

        def call(*tensors, case=case, where=where, fn=OPS[name].function):  # the graph's inputs as the tensors
            args = list(case.args)
            for i, t in zip(where, tensors):
                args[i] = t
            return fn(*args)

        cases.append(([(call, tuple(range(len(where))), ())], [case.args[i] for i in where]))
    check_calls(cases, tmp_path / "registry_cases.onnx")


def correlation_cases(dtype):
    g = torch.Generator().manual_seed(0)
    pair = lambda *shape: [torch.randn(*shape, generator=g, dtype=dtype) for _ in range(2)]  # noqa: E731
    inputs = pair(2, 6, 3, 13) + pair(1, 4, 2, 1) + pair(1, 5, 2, 70)
    inputs[0][0, 1, 1, 2] = math.inf  # non-finite values, on and off the row of some displacements
    inputs[0][1, 0, 2, 12] = math.nan
    inputs[1][0, 3, 0, 5] = -math.inf
    corr = edgestereo_ops.correlation1d
    calls = [
        (corr, (0, 1), (4, 0, 1, 1)),
        (corr, (0, 1), (7, -3, 2, 2)),  # stride, groups
        (corr, (0, 1), (20, 15, 1, 1)),  # every partner off the row (W = 13)
        (corr, (0, 1), (-2, -9, 3, 3)),  # negative displacements only, max_disp not reached
        (corr, (0, 1), (30, -30, 1, 6)),  # a range wider than the row, one channel per group
        (corr, (2, 3), (3, -3, 1, 2)),  # W = 1
        (corr, (4, 5), (40, -5, 1, 1)),  # three column tiles, the last one partial
        (corr, (4, 5), (0, 0, 1, 1)),
    ]
    return calls, inputs


def test_correlation1d(tmp_path):
    check_calls([correlation_cases(dtype) for dtype in DTYPES], tmp_path / "corr.onnx")


def warp_cases(dtype):
    g = torch.Generator().manual_seed(1)
    b, c, h, w = 2, 3, 4, 13
    features = torch.randn(b, c, h, w, generator=g, dtype=dtype)
    disparity = torch.rand(b, 1, h, w, generator=g, dtype=dtype) * (w + 6) - 3
    x = torch.arange(w, dtype=dtype)
    # exact borders and taps (xs = 0, W - 1, -1, W, -0.5, W - 0.5), huge and non-finite values
    disparity[0, 0, 0] = x - torch.tensor([0, w - 1, -1, w, -0.5, w - 0.5, 0, 0, 0, 0, 0, 0, 0], dtype=dtype)
    disparity[0, 0, 0, 6:12] = torch.tensor([math.nan, math.inf, -math.inf, 1e30, -1e30, 3e38], dtype=dtype)
    one_col = torch.randn(1, 2, 3, 1, generator=g, dtype=dtype)
    one_col_disp = torch.tensor([0.0, 0.5, -0.75], dtype=dtype).view(1, 1, 3, 1)
    one_row = torch.randn(1, 2, 1, 9, generator=g, dtype=dtype)
    one_row_disp = torch.linspace(-3, 12, 9, dtype=dtype).view(1, 1, 1, 9)
    warp = edgestereo_ops.disparity_warp
    calls = [(warp, (0, 1), (mode, mask)) for mode in ("zeros", "border") for mask in (False, True)]
    calls += [(warp, (2, 3), (mode, True)) for mode in ("zeros", "border")]  # W = 1
    calls += [(warp, (4, 5), (mode, True)) for mode in ("zeros", "border")]  # H = 1
    calls += [(lambda f, d: warp(f, d[:, 0]), (0, 1), ())]  # a [B, H, W] disparity
    return calls, [features, disparity, one_col, one_col_disp, one_row, one_row_disp]


def test_disparity_warp(tmp_path):
    check_calls([warp_cases(dtype) for dtype in DTYPES], tmp_path / "warp.onnx")


def smoothness_cases(dtype):
    g = torch.Generator().manual_seed(2)
    shape = (2, 1, 5, 7)
    disparity = torch.randn(*shape, generator=g, dtype=dtype) * 3
    edge = torch.rand(*shape, generator=g, dtype=dtype)
    mask = torch.rand(*shape, generator=g) > 0.3
    weights = torch.where(mask, torch.rand(*shape, generator=g, dtype=dtype) + 0.5, torch.zeros((), dtype=dtype))
    nan_outside = disparity.clone()
    nan_outside[~mask] = math.nan  # invalid pixels hold NaN: it must not reach the loss
    no_valid = torch.zeros(*shape, dtype=torch.bool)
    column, row = torch.randn(1, 1, 6, 1, generator=g, dtype=dtype), torch.randn(1, 1, 1, 6, generator=g, dtype=dtype)
    sm = edgestereo_ops.edge_aware_smoothness
    calls = [(sm, (0, 1), (2.0, None, red)) for red in ("mean", "sum", "none")]
    calls += [(lambda d, e, m, r=red: sm(d, e, 0.5, m, r), (0, 1, 2), ()) for red in ("mean", "sum", "none")]
    calls += [
        (lambda d, e, m: sm(d, e, 3.0, m), (0, 1, 3), ()),  # float mask, nonzero = valid
        (lambda d, e, m: sm(d, e, 0.0, m, "sum"), (4, 1, 2), ()),  # beta 0, NaN off the mask
        (lambda d, e, m: sm(d, e, 2.0, m), (0, 1, 5), ()),  # no valid pixel: 0
        (lambda d: sm(d, d.abs()), (6,), ()),  # W = 1
        (lambda d: sm(d, d.abs(), 1.0, None, "none"), (7,), ()),  # H = 1
    ]
    return calls, [disparity, edge, mask, weights, nan_outside, no_valid, column, row]


def test_edge_aware_smoothness(tmp_path):
    check_calls([smoothness_cases(dtype) for dtype in DTYPES], tmp_path / "smoothness.onnx")


def test_dynamic_shapes_and_empty_tensors(tmp_path):
    """The toy exported once with a dynamic batch, height and width, run at other sizes,
    a one-column image, a row longer than a correlation tile and empty tensors included."""
    dim = {name: torch.export.Dim(name) for name in ("B", "H", "W")}
    dynamic = [{0: dim["B"], 2: dim["H"], 3: dim["W"]}] * 5
    session_path = tmp_path / "toy.onnx"
    run_onnx(ThreeOps(), toy_inputs(), session_path, dynamic_shapes=dynamic)
    session = ort.InferenceSession(str(session_path), providers=["CPUExecutionProvider"])
    for size in [(3, 4, 6, 9), (1, 4, 2, 1), (1, 4, 3, 75), (0, 4, 5, 11), (2, 4, 0, 11), (2, 4, 5, 0)]:
        batch, channels, height, width = size
        inputs = toy_inputs(batch, channels, height, width, seed=sum(size))
        got = session.run(None, {f"in{i}": t.numpy() for i, t in enumerate(inputs)})
        for g, w in zip(got, ThreeOps()(*inputs)):
            assert_matches(torch.from_numpy(g), w)


def test_ops_at_the_full_networks_sizes(tmp_path):
    """The full RP_4 network's ops at a 272x480 input: the main correlation (128 channels
    at 1/2, 0..96), the residual one and the warp (32 channels at 1/1, -10..10)."""
    g = torch.Generator().manual_seed(3)
    main = [torch.randn(1, 128, 136, 240, generator=g) for _ in range(2)]
    fine = [torch.randn(1, 32, 272, 480, generator=g) for _ in range(2)]
    disparity = torch.rand(1, 1, 272, 480, generator=g) * 96
    edge = torch.rand(1, 1, 272, 480, generator=g)
    calls = [
        (edgestereo_ops.correlation1d, (0, 1), (96,)),
        (edgestereo_ops.correlation1d, (2, 3), (10, -10)),
        (edgestereo_ops.disparity_warp, (3, 4), ()),
        (edgestereo_ops.edge_aware_smoothness, (4, 5), ()),
    ]
    check_calls([(calls, [*main, *fine, disparity, edge])], tmp_path / "full_sizes.onnx")


def test_tiny_edgestereo_through_the_command_line(tmp_path, capsys):
    from edgestereo.checkpoint import save_checkpoint
    from edgestereo.cli import main
    from edgestereo.export import DISPARITY_RTOL, EDGE_ATOL, example_inputs
    from edgestereo.model import EdgeStereo

    torch.manual_seed(0)
    model = EdgeStereo.tiny().eval()
    save_checkpoint(tmp_path / "tiny.pt", {"config": model.config, "model": model.state_dict()})
    path = tmp_path / "tiny.onnx"
    size = ("37", "75")  # odd: the network pads to a multiple of 8 and crops back
    assert main(["export", "--onnx", str(path), "--checkpoint", str(tmp_path / "tiny.pt"),
                 "--size", *size, "--batch", "2", "--check"]) == 0
    printed = capsys.readouterr().out
    assert printed.count(" ok") == 2 and "FAILED" not in printed
    graph = standard_only(path).graph
    assert [i.name for i in graph.input] == ["left", "right"]
    assert [o.name for o in graph.output] == ["disparity", "edge"]
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    left, right = example_inputs((37, 75), 2, seed=5)
    disparity, edge = session.run(None, {"left": left.numpy(), "right": right.numpy()})
    with torch.no_grad():
        want = model(left, right)
    assert disparity.shape == (2, 1, 37, 75) and edge.shape == (2, 1, 19, 38)
    scale = max(float(want["disparity"].abs().max()), 1.0)
    torch.testing.assert_close(torch.from_numpy(disparity), want["disparity"], rtol=0, atol=DISPARITY_RTOL * scale)
    torch.testing.assert_close(torch.from_numpy(edge), want["edge"], rtol=0, atol=EDGE_ATOL)


def test_export_command_line_errors(tmp_path):
    from edgestereo.cli import main

    with pytest.raises(SystemExit, match="--onnx OUT.onnx and/or --program"):
        main(["export"])
    with pytest.raises(SystemExit, match="--check runs the ONNX file"):
        main(["export", "--program", str(tmp_path / "p.pt2"), "--check"])
    with pytest.raises(SystemExit, match="--size and --batch must be >= 1"):
        main(["export", "--onnx", str(tmp_path / "m.onnx"), "--size", "0", "8"])
    with pytest.raises(ValueError, match="opset_version: expected >= 18"):
        export_onnx(ThreeOps(), toy_inputs(), tmp_path / "m.onnx", opset_version=17)
