"""pytest-benchmark: the EdgeStereo model on the native and reference op backends.

    pytest bench/bench_model.py --benchmark-columns=median,iqr,rounds
Same workloads as report_model.py (the tiny and small presets' training step at 256 x 512, the full
RP_4 forward at 272 x 480); the thread count goes into every record (extra_info).
"""
from __future__ import annotations

import pytest
import torch

from edgestereo.model import EdgeStereo, native_available

from report_model import train_step

IMPLS = ["native", "reference"]


def _skip_native(impl):
    ok, why = native_available()
    if impl == "native" and not ok:
        pytest.skip(f"native edgestereo_ops not importable: {why}")


@pytest.mark.parametrize("preset", ["tiny", "small"])
@pytest.mark.parametrize("impl", IMPLS)
def test_train_step_256x512(benchmark, impl, preset):
    _skip_native(impl)
    torch.manual_seed(0)
    model = getattr(EdgeStereo, preset)(ops=impl).train()
    left, right = torch.rand(1, 3, 256, 512), torch.rand(1, 3, 256, 512)
    gt = torch.rand(1, 1, 256, 512) * 64
    edge_gt = (torch.rand(1, 1, 128, 256) > 0.9).float()
    benchmark.group = f"model train step {preset} 256x512"
    benchmark.extra_info["threads"] = torch.get_num_threads()
    benchmark.pedantic(lambda: train_step(model, left, right, gt, edge_gt),
                       rounds=5, warmup_rounds=1)


@pytest.mark.parametrize("impl", IMPLS)
def test_forward_full_rp4_272x480(benchmark, impl):
    _skip_native(impl)
    torch.manual_seed(0)
    model = EdgeStereo(pyramid="RP_4", ops=impl).eval()
    left, right = torch.rand(1, 3, 272, 480), torch.rand(1, 3, 272, 480)
    benchmark.group = "model forward full RP_4 272x480"
    benchmark.extra_info["threads"] = torch.get_num_threads()

    def call():
        with torch.no_grad():
            model(left, right)

    benchmark.pedantic(call, rounds=3, warmup_rounds=1)
