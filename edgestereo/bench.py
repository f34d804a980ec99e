"""``edgestereo bench``: runs the op benchmark report (bench/report.py of the source tree)."""
from __future__ import annotations

import runpy
import sys
from pathlib import Path


def report_script() -> Path:
    # The benchmark suite lives beside the packages in the source tree (bench/), where
    # CI and `pip install -e .` users have it; an installed wheel does not carry it.
    script = Path(__file__).resolve().parents[1] / "bench" / "report.py"
    if not script.is_file():
        raise SystemExit(
            "bench: the benchmark suite ships with the source tree (bench/report.py), not with the wheel; "
            "run `edgestereo bench` from an editable install (`pip install --no-build-isolation -e .`)"
        )
    return script


def add_arguments(p) -> None:
    p.add_argument("--quick", action="store_true", help="small sizes, few repeats")
    p.add_argument("--only", help="comma-separated sections: correlation, warp, smoothness, model")
    p.add_argument("--json", help="also write the rows and machine figures to this file")


def run(args) -> int:
    argv = [str(report_script())]
    if args.quick:
        argv.append("--quick")
    if args.only:
        argv += ["--only", args.only]
    if args.json:
        argv += ["--json", args.json]
    saved = sys.argv
    sys.argv = argv
    try:
        runpy.run_path(argv[0], run_name="__main__")
    except SystemExit as exc:
        return int(exc.code or 0)
    finally:
        sys.argv = saved
    return 0
