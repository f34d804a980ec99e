"""The learning-rate schedules of the paper's stages.

- ``poly`` (stages 2 and 3): ``lr(i) = base * (1 - i / max_iter) ^ power``. ``i`` is the 0-based
  index of the iteration about to run, so the first step uses ``base`` and the last
  (``i = max_iter - 1``) a small positive rate; ``lr(max_iter) = 0``.
- ``step`` (stage 1: "divided by 10 every 10K iterations"): ``lr(i) = base * gamma ^ floor(i /
  step_size)``, so iterations ``0 .. step_size - 1`` use ``base``.

:func:`make_schedule` builds either from a stage's config section.
"""
from __future__ import annotations

__all__ = ["poly_lr", "step_lr", "PolySchedule", "StepSchedule", "make_schedule", "SCHEDULES"]

SCHEDULES = ("poly", "step")


def _check_iteration(iteration: int, max_iter: int) -> None:
    if max_iter < 1:
        raise ValueError(f"max_iter: expected >= 1, got {max_iter}")
    if not 0 <= iteration <= max_iter:
        raise ValueError(f"iteration: expected 0 <= iteration <= max_iter ({max_iter}), got {iteration}")


def poly_lr(base: float, iteration: int, max_iter: int, power: float = 0.9) -> float:
    _check_iteration(iteration, max_iter)
    return base * (1.0 - iteration / max_iter) ** power


def step_lr(base: float, iteration: int, step_size: int, gamma: float = 0.1) -> float:
    if step_size < 1:
        raise ValueError(f"step_size: expected >= 1, got {step_size}")
    if iteration < 0:
        raise ValueError(f"iteration: expected >= 0, got {iteration}")
    return base * gamma ** (iteration // step_size)


class _Schedule:
    """Sets the rate of the current iteration on an optimizer's parameter groups; ``state_dict()``
    for checkpoints (a resumed run must use the same schedule)."""

    kind = ""
    fields: tuple = ()

    def __init__(self, optimizer, iteration: int = 0):
        self.optimizer, self.iteration = optimizer, int(iteration)

    def lr(self) -> float:
        raise NotImplementedError

    def apply(self) -> float:
        """Sets the rate of the current iteration on every group and returns it."""
        lr = self.lr()
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        return lr

    def step(self) -> None:
        self.iteration += 1

    def state_dict(self) -> dict:
        return {"kind": self.kind, **{k: getattr(self, k) for k in self.fields}, "iteration": self.iteration}

    def load_state_dict(self, state: dict) -> None:
        kind = state.get("kind", "poly")  # checkpoints written before the step schedule were poly
        if kind != self.kind:
            raise ValueError(f"schedule: checkpoint has a {kind} schedule, this run {self.kind}")
        for key in self.fields:
            if state[key] != getattr(self, key):
                raise ValueError(f"schedule: checkpoint has {key}={state[key]}, this run {getattr(self, key)}")
        self.iteration = int(state["iteration"])


class PolySchedule(_Schedule):
    kind, fields = "poly", ("base", "max_iter", "power")

    def __init__(self, optimizer, base: float, max_iter: int, power: float = 0.9, iteration: int = 0):
        super().__init__(optimizer, iteration)
        self.base, self.max_iter, self.power = float(base), int(max_iter), float(power)

    def lr(self) -> float:
        return poly_lr(self.base, self.iteration, self.max_iter, self.power)


class StepSchedule(_Schedule):
    kind, fields = "step", ("base", "step_size", "gamma")

    def __init__(self, optimizer, base: float, step_size: int, gamma: float = 0.1, iteration: int = 0):
        super().__init__(optimizer, iteration)
        self.base, self.step_size, self.gamma = float(base), int(step_size), float(gamma)

    def lr(self) -> float:
        return step_lr(self.base, self.iteration, self.step_size, self.gamma)


def make_schedule(optimizer, s: dict) -> _Schedule:
    """The schedule of a stage section ``s`` (``schedule``, ``lr``, ``iterations``, ``power`` for
    poly; ``step_size``, ``gamma`` for step)."""
    if s.get("schedule", "poly") == "step":
        return StepSchedule(optimizer, s["lr"], s["step_size"], s["gamma"])
    return PolySchedule(optimizer, s["lr"], s["iterations"], s["power"])
