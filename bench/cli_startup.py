"""Start-up time of the command line: wall time of `edgestereo --version`, `--help` and each
command's `--help`, each in a fresh process (``python -m edgestereo.cli``, what the console
script runs), the median and minimum of N runs: what a user waits for before argparse answers.
The package measured is the one this Python imports (``PYTHONPATH=CHECKOUT`` measures another
checkout; the header says which).

    python bench/cli_startup.py [--runs 7]
"""
from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time


def cpu_model() -> str:
    from edgestereo_ops.bench.timing import cpu_name  # in this (harness) process only, not the timed ones

    return cpu_name()


def time_command(cmd: list[str], runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        times.append(time.perf_counter() - t0)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr.decode()[-500:]}")
    return times


def edgestereo_command() -> list[str]:
    return [sys.executable, "-m", "edgestereo.cli"]


def package_location() -> str:
    code = "import edgestereo, os; print(os.path.dirname(edgestereo.__file__))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=7)
    args = p.parse_args()
    cases = [["--version"], ["--help"]] + [[c, "--help"] for c in ("predict", "evaluate", "train", "demo", "bench")]
    print(f"CPU: {cpu_model()}; python {platform.python_version()}; {args.runs} runs each, fresh process; "
          f"package {package_location()}")
    print("| command | median s | min s |")
    print("|---|---|---|")
    for case in cases:
        t = time_command([*edgestereo_command(), *case], args.runs)
        print(f"| edgestereo {' '.join(case)} | {statistics.median(t):.3f} | {min(t):.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
