"""Peak memory of `edgestereo evaluate` against the dataset size: the command run in a fresh
process on N synthetic pairs (an untrained tiny-preset checkpoint written here: memory does
not depend on the weights), its peak resident set from the kernel (wait4's ru_maxrss).
A streaming evaluation keeps the peak flat as N grows; one that keeps every prediction grows
by about 2 x H x W x 4 bytes (disparity + edge map) per pair. ``PYTHONPATH=CHECKOUT``
measures another checkout (the header says which).

    python bench/evaluate_memory.py [--pairs 20 200] [--size 256 512]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

from cli_startup import cpu_model, edgestereo_command, package_location


def write_checkpoint(path: str) -> None:
    import torch

    from edgestereo.checkpoint import save_checkpoint
    from edgestereo.model import EdgeStereo, tiny_config

    torch.manual_seed(0)
    config = tiny_config()
    model = EdgeStereo(**config)
    save_checkpoint(path, {"config": {**config, "blocks": list(config["blocks"])}, "model": model.state_dict()})


def peak_rss_mib(cmd: list[str]) -> tuple[float, float]:
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t0
    err = proc.stderr.read().decode()
    proc.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {err[-800:]}")
    return usage.ru_maxrss / 1024, seconds  # KiB on Linux


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pairs", type=int, nargs="+", default=[20, 200])
    p.add_argument("--size", type=int, nargs=2, default=[256, 512], metavar=("H", "W"))
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    h, w = args.size
    print(f"CPU: {cpu_model()}; synthetic {h}x{w}, tiny preset, {args.threads} threads; package {package_location()}")
    print("| pairs | peak RSS MiB | wall s |")
    print("|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = os.path.join(tmp, "tiny.pt")
        write_checkpoint(ckpt)
        env_cmd = ["env", f"OMP_NUM_THREADS={args.threads}"]
        for n in args.pairs:
            cmd = env_cmd + [*edgestereo_command(), "evaluate", "--dataset", "synthetic", "--num", str(n), "--size", str(h), str(w),
                             "--checkpoint", ckpt, "-o", os.path.join(tmp, f"eval{n}")]
            rss, seconds = peak_rss_mib(cmd)
            print(f"| {n} | {rss:.0f} | {seconds:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
