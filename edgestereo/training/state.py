"""What a checkpoint and a stop need: the random states, the signal handlers, and why a
stage stopped early."""
from __future__ import annotations

import enum
import random
import signal
import sys
import threading

import numpy as np
import torch

from .. import distributed as D


class StopReason(enum.IntEnum):
    """Why a stage's loop stopped before its last iteration, in priority order: over the
    processes the largest wins, so that every rank stops the same way."""

    NONE = 0
    TIME_CAP = 1  # a max_seconds cap: the stage ends, is evaluated, training goes on
    STOP_AFTER = 2  # the stop_after point: checkpoint, then TrainingInterrupted
    SIGNAL = 3  # SIGINT/SIGTERM: checkpoint, then TrainingInterrupted

    @property
    def interrupts(self) -> bool:
        """Whether training stops here (with a checkpoint to resume from)."""
        return self in (StopReason.STOP_AFTER, StopReason.SIGNAL)


def agree_on_stop(reason: StopReason, signum: int | None, dist: D.DistInfo) -> tuple[StopReason, int | None]:
    """The stop every process takes: the highest-priority reason of any rank (and its signal)."""
    code = D.all_reduce_max(int(reason) * 256 + (signum or 0), dist)
    reason, signum = divmod(code, 256)
    return StopReason(reason), signum or None


def rng_state() -> dict:
    name, keys, pos, has_gauss, cached = np.random.get_state()
    py = random.getstate()
    return {"torch": torch.get_rng_state(),
            "numpy": [name, torch.from_numpy(keys.astype(np.int64)), int(pos), int(has_gauss), float(cached)],
            "python": [py[0], list(py[1]), py[2]]}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))


class Signals:
    """SIGINT/SIGTERM set a flag (the loop saves and stops after the current step); a second
    SIGINT interrupts at once. Handlers are installed only from the main thread, and restored."""

    def __init__(self, verbose: bool):
        self.signum = None
        self.verbose = verbose
        self.previous = {}

    def _handle(self, signum, frame):
        if self.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signum = signum
        if self.verbose:
            print(f"\nedgestereo train: {signal.Signals(signum).name} received; saving a checkpoint after "
                  f"this step (Ctrl-C again to abort without saving)", file=sys.stderr, flush=True)

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self.previous[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        for s, h in self.previous.items():
            signal.signal(s, h)
        return False

