"""Timing and machine-limit helpers shared by the benchmark report sections."""
from __future__ import annotations

import contextlib
import platform
import statistics
import time

import torch


def median_ms(fn, warmup: int = 2, reps: int = 7, max_seconds: float = 20.0) -> tuple[float, float]:
    """Median and spread (max - min) in ms of `fn()` over `reps` runs after `warmup` runs.

    Stops early (at least 3 runs) once `max_seconds` have been spent, so slow
    references do not dominate the report's run time.
    """
    for _ in range(warmup):
        fn()
    times = []
    start = time.perf_counter()
    for i in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
        if i >= 2 and time.perf_counter() - start > max_seconds:
            break
    return statistics.median(times), max(times) - min(times)


def peak_gflops(n: int = 4096) -> float:
    """The machine's float32 matmul peak as torch.mm of n x n reaches it, GFLOP/s."""
    a = torch.randn(n, n)
    b = torch.randn(n, n)
    ms, _ = median_ms(lambda: torch.mm(a, b), warmup=2, reps=5)
    return 2 * n**3 / (ms * 1e-3) / 1e9


def copy_gbps(nbytes: int = 1 << 30) -> float:
    """Bandwidth of a large tensor copy (bytes read + bytes written), GB/s."""
    x = torch.ones(nbytes // 4)
    y = torch.empty_like(x)
    ms, _ = median_ms(lambda: y.copy_(x), warmup=1, reps=5)
    return 2 * nbytes / (ms * 1e-3) / 1e9


def cpu_model() -> str:
    """The CPU's model string as lscpu prints it ('AMD EPYC', 'Intel(R) Xeon(R) ...'),
    with the x86 family/model numbers or the Arm implementer/part where the kernel
    reports them: the same model string can name several microarchitectures."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if not line.strip():
                    break  # the first processor is enough
                key, _, value = line.partition(":")
                fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    name = fields.get("model name") or platform.processor() or platform.machine()
    if "cpu family" in fields:
        return f"{name} (family {fields['cpu family']} model {fields.get('model', '?')})"
    if "CPU implementer" in fields:
        return f"{name} (implementer {fields['CPU implementer']} part {fields.get('CPU part', '?')})"
    return name


def machine() -> dict:
    """Limits measured now, in this process: quote every figure against these."""
    return {
        "cpu": cpu_model(),
        "threads": torch.get_num_threads(),
        "peak_gflops": peak_gflops(),
        "copy_gbps": copy_gbps(),
    }


@contextlib.contextmanager
def no_output_cache():
    """Runs a block with the ops' output cache off (every large output freshly
    allocated and faulted in, as torch's own ops do), then restores it."""
    import edgestereo_ops

    previous = edgestereo_ops.set_output_cache_limit(0)
    try:
        yield
    finally:
        edgestereo_ops.set_output_cache_limit(previous)
