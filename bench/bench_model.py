"""pytest-benchmark: the EdgeStereo model on the native and reference op backends, the
report's workloads (edgestereo.bench): the tiny and small presets' training step, the full RP_4
forward at 272 x 480."""
from __future__ import annotations

import pytest
import torch

from edgestereo import bench as section
from edgestereo.model import EdgeStereo


@pytest.mark.parametrize("preset", ["tiny", "small"])
@pytest.mark.parametrize("impl", ["native", "reference"])
def test_train_step(record, impl, preset):
    torch.manual_seed(0)
    model = getattr(EdgeStereo, preset)(ops=impl).train()
    inputs = section.train_inputs(*section.TRAIN_SIZE)
    record(f"model train step {preset} %dx%d" % section.TRAIN_SIZE, impl,
           lambda: section.train_step(model, *inputs), rounds=5, reference_rounds=5)


@pytest.mark.parametrize("impl", ["native", "reference"])
def test_forward_full_rp4(record, impl):
    torch.manual_seed(0)
    model = EdgeStereo(pyramid="RP_4", ops=impl).eval()
    h, w = section.FORWARD_SIZES[0]
    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)

    def call():
        with torch.no_grad():
            model(left, right)

    record(f"model forward full RP_4 {h}x{w}", impl, call, rounds=3, reference_rounds=3)
