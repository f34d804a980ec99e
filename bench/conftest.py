"""pytest-benchmark over the benchmark cases of the installed package
(edgestereo_ops.bench): the same sizes, inputs and implementations as the report.

    pytest bench/ --benchmark-columns=median,iqr,rounds
"""
from __future__ import annotations

import pytest
import torch

import edgestereo_ops


@pytest.fixture
def record(benchmark):
    """Runs ``fn`` under pytest-benchmark, the thread count and SIMD path in every record;
    the (slow) references and alternatives get fewer rounds."""

    def run(group: str, impl: str, fn, rounds: int = 10, reference_rounds: int = 2):
        benchmark.group = group
        benchmark.extra_info["threads"] = torch.get_num_threads()
        benchmark.extra_info["simd"] = edgestereo_ops.cpu_capability()
        if impl.startswith("native"):
            benchmark.pedantic(fn, rounds=rounds, warmup_rounds=2)
        else:
            benchmark.pedantic(fn, rounds=reference_rounds, warmup_rounds=1)

    return run
