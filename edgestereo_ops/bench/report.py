"""The benchmark report: every op against its references, as one markdown table, with
the machine's limits measured in the same run.

    python -m edgestereo_ops.bench                   # every op section (a few minutes)
    python -m edgestereo_ops.bench --quick           # small sizes, few repeats (CI)
    python -m edgestereo_ops.bench --only correlation --json out.json
    python -m edgestereo_ops.bench --quick --only paths --max-ratio 1.25   # CI's path guard
    python -m edgestereo_ops.bench --only half       # bfloat16 against float32

``edgestereo bench`` prints the same report plus the model section. Each op's section is
the module named by its registry entry (edgestereo_ops.registry), with
``run(machine, quick) -> rows``; then the ``half`` section (:mod:`.half`: bfloat16 against
float32, issue 14's targets) and the ``paths`` section (:mod:`.paths`: every op and shape
on every SIMD path this CPU runs), each printed as its own table.
"""
from __future__ import annotations

import argparse
import importlib
import json
from typing import Callable

import torch

from ..registry import OPS
from . import half, paths
from .rows import format_table
from .timing import machine as measure_machine

Section = Callable[..., list]


def op_sections() -> dict[str, Section]:
    """Section name -> run function, one per op of the registry, in its order, then the
    bfloat16 and the per-path sections."""
    sections = {op.bench: importlib.import_module(f"{__package__}.{op.bench}").run for op in OPS.values()}
    sections["half"] = half.run
    sections["paths"] = paths.run
    return sections


def add_arguments(parser: argparse.ArgumentParser, names) -> None:
    parser.add_argument("--quick", action="store_true", help="small sizes, few repeats")
    parser.add_argument("--only", default=None, help=f"comma-separated sections of: {', '.join(names)}")
    parser.add_argument("--json", help="also write the rows and machine figures to this file")
    parser.add_argument("--max-ratio", type=float, default=None,
                        help="with the paths section: exit 1 when the default SIMD path is more "
                             "than this many times slower than the portable one on any row")


def select(sections: dict[str, Section], only: str | None) -> dict[str, Section]:
    if only is None:
        return sections
    names = [s for s in only.split(",") if s]
    unknown = sorted(set(names) - set(sections))
    if unknown:
        raise SystemExit(f"--only: unknown sections {unknown}; expected some of {list(sections)}")
    return {n: sections[n] for n in names}


def run(sections: dict[str, Section], quick: bool = False) -> tuple[dict, list[dict]]:
    torch.manual_seed(0)
    mach = measure_machine()
    rows: list[dict] = []
    for fn in sections.values():
        rows.extend(fn(mach, quick=quick))
    return mach, rows


def report(args, sections: dict[str, Section]) -> int:
    """Runs the selected sections and prints the table (``args``: see add_arguments)."""
    from .._lib import cpu_capability

    chosen = select(sections, args.only)
    if args.max_ratio is not None and "paths" not in chosen:
        raise SystemExit("--max-ratio needs the paths section")
    mach, all_rows = run(chosen, quick=args.quick)
    rows = [r for r in all_rows if "paths" not in r and "half" not in r]
    half_rows = [r for r in all_rows if "half" in r]
    path_rows = [r for r in all_rows if "paths" in r]
    print(
        f"Machine: {mach['cpu']}, torch {torch.__version__}, {mach['threads']} threads, "
        f"SIMD path {cpu_capability()}; measured now: torch.mm 4096^2 float32 peak "
        f"{mach['peak_gflops']:.0f} GFLOP/s, copy bandwidth {mach['copy_gbps']:.1f} GB/s (read + write)."
    )
    print("'% of limit' is achieved GFLOP/s over that peak for compute-bound rows, and the "
          "memory-bound time over the measured time for bandwidth-bound rows.\n")
    if rows:
        print(format_table(rows))
    if half_rows:
        print()
        print(half.format_rows(mach, half_rows))
    if path_rows:
        print()
        print(paths.format_rows(mach, path_rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": mach, "rows": rows, "half": half_rows, "paths": path_rows}, f, indent=1)
    if args.max_ratio is not None:
        bad = paths.slow_rows(path_rows, args.max_ratio)
        for r in bad:
            print(f"SLOW DEFAULT PATH: {r['op']} {r['size']}: {r['default']} takes "
                  f"{r['default_vs_portable']:.2f}x the portable path's time (limit {args.max_ratio}x)")
        if bad:
            return 1
    return 0


def main(argv=None) -> int:
    sections = op_sections()
    parser = argparse.ArgumentParser(prog="python -m edgestereo_ops.bench",
                                     description=__doc__.splitlines()[0])
    add_arguments(parser, sections)
    return report(parser.parse_args(argv), sections)
