"""The report's rows: one builder for every section, and the markdown table."""
from __future__ import annotations

from .timing import Timing

COLUMNS = [
    ("op", "op", "{}"),
    ("size", "size", "{}"),
    ("impl", "implementation", "{}"),
    ("median_ms", "median ms", "{:.3f}"),
    ("spread_ms", "spread ms", "{:.3f}"),
    ("gflops", "GFLOP/s", "{:.1f}"),
    ("gbps", "GB/s", "{:.1f}"),
    ("pct", "% of limit", "{:.0f}%"),
    ("vs_ref", "speedup vs reference", "{:.1f}x"),
    ("vs_grid_sample", "speedup vs grid_sample", "{:.1f}x"),
    ("ops_share", "% of time in our ops", "{:.1f}%"),
    ("threads", "threads", "{}"),
]


def row(op: str, size: str, impl: str, timing: Timing, machine: dict, *, flop: float | None = None,
        nbytes: float | None = None, ref_ms: float | None = None, grid_sample_ms: float | None = None,
        ops_share: float | None = None, threads: int | None = None) -> dict:
    """One row: the timing, and what it means against the machine's limits.

    ``flop`` gives GFLOP/s, ``nbytes`` (the least data the op must move) GB/s. "% of
    limit" is the share of the torch.mm peak for a compute-bound row (more FLOP per byte
    than peak / copy bandwidth, or no byte count), else the time those bytes take at the
    copy bandwidth over the measured time.
    """
    ms = timing.median_ms
    r = {"op": op, "size": size, "impl": impl, "median_ms": ms, "spread_ms": timing.spread_ms,
         "threads": threads or machine["threads"]}
    compute_bound = flop is not None and (
        nbytes is None or flop / nbytes > machine["peak_gflops"] / machine["copy_gbps"])
    if flop is not None:
        r["gflops"] = flop / (ms * 1e-3) / 1e9
    if nbytes is not None:
        r["gbps"] = nbytes / (ms * 1e-3) / 1e9
    if compute_bound:
        r["pct"] = 100 * r["gflops"] / machine["peak_gflops"]
    elif nbytes is not None:
        r["pct"] = 100 * (nbytes / (machine["copy_gbps"] * 1e9) * 1e3) / ms
    for key, other in (("vs_ref", ref_ms), ("vs_grid_sample", grid_sample_ms)):
        if other is not None:
            r[key] = other / ms
    if ops_share is not None:
        r["ops_share"] = ops_share
    return r


def format_table(rows: list[dict]) -> str:
    lines = [
        "| " + " | ".join(title for _, title, _ in COLUMNS) + " |",
        "|" + "|".join("---" for _ in COLUMNS) + "|",
    ]
    for r in rows:
        cells = ["" if r.get(key) is None else fmt.format(r[key]) for key, _, fmt in COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
