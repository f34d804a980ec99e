"""The one timer of the benchmarks, and the machine's limits measured in the same run."""
from __future__ import annotations

import contextlib
import platform
import statistics
import time
from typing import NamedTuple

import torch
from torch.utils import benchmark


class Timing(NamedTuple):
    median_ms: float
    spread_ms: float  # max - min over the samples


def measure(fn, reps: int = 7, warmup: int = 2, max_seconds: float = 20.0) -> Timing:
    """Median and spread in ms of one ``fn()`` call over ``reps`` samples, after ``warmup`` calls.

    A sample is one torch.utils.benchmark ``Timer.timeit`` of enough calls to last about
    a millisecond (one call for slow functions, hundreds for microsecond ones, whose
    single timings the clock's own cost would distort), at the process's thread count.
    Stops early (after at least 3 samples) once ``max_seconds`` have been spent, so that
    slow references do not dominate a report's run time.
    """
    for _ in range(warmup):
        fn()
    t0 = time.perf_counter()
    fn()
    one = time.perf_counter() - t0
    number = max(1, int(1e-3 / max(one, 1e-7)))
    timer = benchmark.Timer(stmt="fn()", globals={"fn": fn}, num_threads=torch.get_num_threads())
    samples = []
    start = time.perf_counter()
    for i in range(reps):
        samples.append(timer.timeit(number).median * 1e3)
        if i >= 2 and time.perf_counter() - start > max_seconds:
            break
    return Timing(statistics.median(samples), max(samples) - min(samples))


def cpu_name() -> str:
    """The CPU model (``lscpu``'s "Model name"), for quoting figures."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def peak_gflops(n: int = 4096) -> float:
    """The machine's float32 matmul peak as torch.mm of n x n reaches it, GFLOP/s."""
    a = torch.randn(n, n)
    b = torch.randn(n, n)
    ms = measure(lambda: torch.mm(a, b), reps=5).median_ms
    return 2 * n**3 / (ms * 1e-3) / 1e9


def copy_gbps(nbytes: int = 1 << 30) -> float:
    """Bandwidth of a large tensor copy (bytes read + bytes written), GB/s."""
    x = torch.ones(nbytes // 4)
    y = torch.empty_like(x)
    ms = measure(lambda: y.copy_(x), reps=5, warmup=1).median_ms
    return 2 * nbytes / (ms * 1e-3) / 1e9


def machine() -> dict:
    """Limits measured now, in this process: quote every figure against these."""
    return {
        "cpu": cpu_name(),
        "threads": torch.get_num_threads(),
        "peak_gflops": peak_gflops(),
        "copy_gbps": copy_gbps(),
    }


@contextlib.contextmanager
def threads(n: int):
    """Runs a block with ``n`` torch threads, then restores the count."""
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@contextlib.contextmanager
def no_output_cache():
    """Runs a block with the ops' output cache off (every large output freshly
    allocated and faulted in, as torch's own ops do), then restores it."""
    from .._lib import set_output_cache_limit

    previous = set_output_cache_limit(0)
    try:
        yield
    finally:
        set_output_cache_limit(previous)


def in_turns(calls: dict, budget_s: float, min_reps: int = 5, max_reps: int = 400,
             setting=None) -> dict[str, float]:
    """Median ms of each ``calls[name]()``, the calls taking turns within each repetition
    (so their ratios compare the same moments of a noisy run), after one warm-up call each;
    repetitions to fill about ``budget_s`` seconds. ``setting(name)``: a context manager
    entered around each of that name's calls, outside the timed region (the per-path
    section forces a SIMD path this way)."""
    setting = setting or (lambda name: contextlib.nullcontext())
    one = {}
    for name, fn in calls.items():
        with setting(name):
            fn()
            t0 = time.perf_counter()
            fn()
            one[name] = time.perf_counter() - t0
    reps = int(min(max_reps, max(min_reps, budget_s / max(sum(one.values()), 1e-7))))
    times: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(reps):
        for name, fn in calls.items():
            with setting(name):
                t0 = time.perf_counter()
                fn()
                times[name].append((time.perf_counter() - t0) * 1e3)
    return {name: statistics.median(t) for name, t in times.items()}
