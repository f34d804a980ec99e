"""The "poly" learning-rate schedule of the paper: ``lr(i) = base * (1 - i / max_iter) ^ power``.

``i`` is the 0-based index of the iteration about to run, so the first step uses ``base`` and
the last (``i = max_iter - 1``) a small positive rate; ``lr(max_iter) = 0``.
"""
from __future__ import annotations

__all__ = ["poly_lr", "PolySchedule"]


def poly_lr(base: float, iteration: int, max_iter: int, power: float = 0.9) -> float:
    if max_iter < 1:
        raise ValueError(f"max_iter: expected >= 1, got {max_iter}")
    if not 0 <= iteration <= max_iter:
        raise ValueError(f"iteration: expected 0 <= iteration <= max_iter ({max_iter}), got {iteration}")
    return base * (1.0 - iteration / max_iter) ** power


class PolySchedule:
    """Sets the poly rate on an optimizer's parameter groups; ``state_dict()`` for checkpoints."""

    def __init__(self, optimizer, base: float, max_iter: int, power: float = 0.9, iteration: int = 0):
        self.optimizer, self.base, self.max_iter, self.power = optimizer, float(base), int(max_iter), float(power)
        self.iteration = int(iteration)

    def lr(self) -> float:
        return poly_lr(self.base, self.iteration, self.max_iter, self.power)

    def apply(self) -> float:
        """Sets the rate of the current iteration on every group and returns it."""
        lr = self.lr()
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        return lr

    def step(self) -> None:
        self.iteration += 1

    def state_dict(self) -> dict:
        return {"base": self.base, "max_iter": self.max_iter, "power": self.power, "iteration": self.iteration}

    def load_state_dict(self, state: dict) -> None:
        for key in ("base", "max_iter", "power"):
            if state[key] != getattr(self, key):
                raise ValueError(f"schedule: checkpoint has {key}={state[key]}, this run {getattr(self, key)}")
        self.iteration = int(state["iteration"])
