"""The benchmark report: every op (and the model) against its references, as one
markdown table, with the machine's limits measured in the same run.

    python bench/report.py                 # full report (a few minutes)
    python bench/report.py --quick         # small sizes, few repeats (CI)
    python bench/report.py --only correlation --json out.json
    python bench/report.py --quick --only paths --max-ratio 1.25   # CI's path guard

Each section is a module bench/report_<name>.py with `run(machine, quick) -> rows`;
a section with its own columns (`paths`: every op and shape on every SIMD path this
CPU runs) also has `format_rows(machine, rows)` and is printed as its own table.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _timing import machine as measure_machine  # noqa: E402

SECTIONS = ("correlation", "warp", "smoothness", "paths", "model")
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


def format_table(rows: list[dict]) -> str:
    lines = [
        "| " + " | ".join(title for _, title, _ in COLUMNS) + " |",
        "|" + "|".join("---" for _ in COLUMNS) + "|",
    ]
    for row in rows:
        cells = []
        for key, _, fmt in COLUMNS:
            value = row.get(key)
            cells.append("" if value is None else fmt.format(value))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run(sections=SECTIONS, quick: bool = False) -> tuple[dict, list[dict], dict]:
    """The machine figures, the rows of the common table, and the rows of each section
    that prints its own table (by section name)."""
    torch.manual_seed(0)
    mach = measure_machine()
    rows: list[dict] = []
    own: dict[str, list[dict]] = {}
    for name in sections:
        module = importlib.import_module(f"report_{name}")
        section_rows = module.run(mach, quick=quick)
        if hasattr(module, "format_rows"):
            own[name] = section_rows
        else:
            rows.extend(section_rows)
    return mach, rows, own


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, few repeats")
    parser.add_argument("--only", default=None, help=f"comma-separated sections of {SECTIONS}")
    parser.add_argument("--json", help="also write the rows and machine figures here")
    parser.add_argument("--max-ratio", type=float, default=None,
                        help="with the paths section: exit 1 when the default SIMD path is more "
                             "than this many times slower than the portable one on any row")
    args = parser.parse_args(argv)
    here = os.path.dirname(os.path.abspath(__file__))
    available = [s for s in SECTIONS if os.path.exists(os.path.join(here, f"report_{s}.py"))]
    sections = available if args.only is None else [s for s in args.only.split(",") if s]
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        parser.error(f"--only: unknown sections {sorted(unknown)}; expected some of {SECTIONS}")
    import edgestereo_ops

    mach, rows, own = run(sections, quick=args.quick)
    print(
        f"Machine: {mach['cpu']}, torch {torch.__version__}, "
        f"{mach['threads']} threads, SIMD path {edgestereo_ops.cpu_capability()}; "
        f"measured now: torch.mm 4096^2 float32 peak {mach['peak_gflops']:.0f} GFLOP/s, "
        f"copy bandwidth {mach['copy_gbps']:.1f} GB/s (read + write)."
    )
    print("'% of limit' is achieved GFLOP/s over that peak for compute-bound rows, and the "
          "memory-bound time over the measured time for bandwidth-bound rows.\n")
    if rows:
        print(format_table(rows))
    for name, section_rows in own.items():
        print()
        print(importlib.import_module(f"report_{name}").format_rows(mach, section_rows))
    missing = [s for s in SECTIONS if s not in available]
    if missing:
        print(f"\n(no report section for {', '.join(missing)} yet)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": mach, "rows": rows, **own}, f, indent=1)
    if args.max_ratio is not None:
        if "paths" not in own:
            parser.error("--max-ratio needs the paths section")
        import report_paths

        bad = report_paths.slow_rows(own["paths"], args.max_ratio)
        for r in bad:
            print(f"SLOW DEFAULT PATH: {r['op']} {r['size']}: {r['default']} takes "
                  f"{r['default_vs_portable']:.2f}x the portable path's time (limit {args.max_ratio}x)")
        if bad:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
