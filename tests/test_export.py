"""torch.export of models using the ops: the graph calls our dispatcher ops, the exported
program runs our CPU kernels (forward and backward) and gives the eager results bitwise,
and torch.export.save/load round-trips through a fresh process."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
import torch
from torch.profiler import profile

from edgestereo.model import EdgeStereo
from export_toy import OPS, ThreeOps, toy_inputs

TINY_INPUT = (2, 3, 37, 75)  # batch 2, an odd size the network pads and crops back


def op_targets(program) -> set[str]:
    """The edgestereo ops a program's graph calls, e.g. {"correlation1d"}."""
    prefix = "edgestereo_ops."
    return {str(n.target)[len(prefix):].split(".")[0] for n in program.graph.nodes
            if n.op == "call_function" and str(n.target).startswith(prefix)}


def dispatched_ops(fn) -> set[str]:
    """The edgestereo ops the dispatcher ran (profiler events) while calling fn."""
    with profile() as prof:
        fn()
    prefix = "edgestereo_ops::"
    return {e.name[len(prefix):] for e in prof.events() if e.name.startswith(prefix)}


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(0)
    model = EdgeStereo.tiny().eval()
    g = torch.Generator().manual_seed(1)
    inputs = tuple(torch.rand(*TINY_INPUT, generator=g) for _ in range(2))
    return model, inputs, torch.export.export(model, inputs)


@pytest.fixture(scope="module")
def toy():
    inputs = toy_inputs()
    return ThreeOps(), inputs, torch.export.export(ThreeOps(), inputs)


def test_toy_program_calls_and_runs_the_native_ops(toy):
    module, inputs, program = toy
    assert op_targets(program) == set(OPS)
    expected = module(*inputs)
    outputs = {}
    assert dispatched_ops(lambda: outputs.update(got=program.module()(*inputs))) == set(OPS)
    assert len(outputs["got"]) == len(expected)
    for got, want in zip(outputs["got"], expected):
        assert torch.equal(got, want)


def test_toy_program_backward_matches_eager(toy):
    module, inputs, program = toy
    grads = []
    for fn in (module, program.module()):
        leaves = [t.clone().requires_grad_() for t in inputs[:4]]
        volume, warped, loss = fn(*leaves, inputs[4])
        (volume.square().sum() + (warped * warped.detach()).sum() + loss).backward()
        grads.append([t.grad for t in leaves])
    for got, want in zip(*grads):
        assert got is not None and torch.equal(got, want)


def test_tiny_edgestereo_program_matches_eager(tiny):
    model, inputs, program = tiny
    assert op_targets(program) == {"correlation1d", "disparity_warp"}  # the loss is not in the network
    with torch.no_grad():
        expected = model(*inputs)
        got = program.module()(*inputs)
        assert dispatched_ops(lambda: program.module()(*inputs)) == {"correlation1d", "disparity_warp"}
    assert got["disparity"].shape == (2, 1, 37, 75)
    for key in ("disparity", "edge", "edge_logits"):
        assert torch.equal(got[key], expected[key]), key
    for g, e in zip(got["disparities"], expected["disparities"]):
        assert torch.equal(g, e)


def test_save_load_in_a_fresh_process(tiny, toy, tmp_path):
    tiny_model, tiny_inputs, tiny_program = tiny
    toy_module, toy_in, toy_program = toy
    torch.export.save(tiny_program, tmp_path / "tiny.pt2")
    torch.export.save(toy_program, tmp_path / "toy.pt2")
    torch.save({"tiny": tiny_inputs, "toy": toy_in}, tmp_path / "inputs.pt")
    script = textwrap.dedent(f"""
        import sys, torch
        import edgestereo_ops  # registers the ops the programs call
        inputs = torch.load({str(tmp_path / "inputs.pt")!r})
        out, targets = {{}}, {{}}
        with torch.no_grad():
            for name in ("tiny", "toy"):
                program = torch.export.load({str(tmp_path)!r} + "/" + name + ".pt2")
                targets[name] = sorted(str(n.target) for n in program.graph.nodes if "edgestereo" in str(n.target))
                out[name] = program.module()(*inputs[name])
        torch.save({{"out": out, "targets": targets}}, {str(tmp_path / "outputs.pt")!r})
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    loaded = torch.load(tmp_path / "outputs.pt")
    assert {t.split(".")[1] for t in loaded["targets"]["toy"]} == set(OPS)
    loaded = loaded["out"]
    with torch.no_grad():
        want_tiny = tiny_model(*tiny_inputs)
        want_toy = toy_module(*toy_in)
    assert torch.equal(loaded["tiny"]["disparity"], want_tiny["disparity"])
    assert torch.equal(loaded["tiny"]["edge"], want_tiny["edge"])
    for got, want in zip(loaded["toy"], want_toy):
        assert torch.equal(got, want)
