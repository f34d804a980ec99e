"""The benchmark report's per-path section and CI's guard on it (no timing here: the
guard's logic on made-up rows, and the cases it times)."""
from __future__ import annotations

import types

import pytest

from edgestereo_ops import registry
from edgestereo_ops.bench import paths, report, warp


def test_cases_cover_every_op_and_disparity_kind():
    cases = paths.cases(quick=True)
    ops = {op for op, _, _ in cases}
    assert ops == set(registry.OPS)
    warp_sizes = [size for op, size, _ in cases if op == "disparity_warp"]
    for kind in warp.DISPARITY_KINDS:
        assert sum(kind in s for s in warp_sizes) == len(warp.QUICK_SIZES)
    assert any("group-wise" in size for _, size, _ in cases)


def _row(default_ms, portable_ms):
    return {"op": "x fwd", "size": "s", "paths": {"portable": portable_ms, "avx2": default_ms},
            "default": "avx2", "default_vs_best": default_ms / min(default_ms, portable_ms),
            "default_vs_portable": default_ms / portable_ms, "threads": 2}


def test_slow_rows_flags_only_a_default_slower_than_the_limit():
    rows = [_row(1.0, 1.0), _row(1.2, 1.0), _row(1.3, 1.0), _row(0.5, 1.0)]
    assert paths.slow_rows(rows, 1.25) == [rows[2]]
    assert "**0.500**" in paths.format_rows({"cpu": "c", "threads": 2}, rows[3:])


@pytest.mark.parametrize("default_ms, code", [(1.0, 0), (2.0, 1)])
def test_max_ratio_sets_the_exit_code(monkeypatch, capsys, default_ms, code):
    machine = {"cpu": "test cpu", "threads": 2, "peak_gflops": 100.0, "copy_gbps": 10.0}
    monkeypatch.setattr(report, "measure_machine", lambda: machine)
    sections = {"paths": lambda mach, quick=False: [_row(default_ms, 1.0)]}
    args = types.SimpleNamespace(only=None, quick=True, json=None, max_ratio=1.25)
    assert report.report(args, sections) == code
    out = capsys.readouterr().out
    assert "Per-path timings on test cpu" in out
    assert ("SLOW DEFAULT PATH" in out) == (code == 1)


def test_max_ratio_needs_the_paths_section():
    args = types.SimpleNamespace(only=None, quick=True, json=None, max_ratio=1.25)
    with pytest.raises(SystemExit):
        report.report(args, {"warp": lambda mach, quick=False: []})
