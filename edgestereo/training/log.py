"""Training logs: the CSV log (``train_log.csv``), the optional TensorBoard log, the run-time
estimate, and the plot of the curves."""
from __future__ import annotations

import csv
import math
import os
import time
from pathlib import Path

import numpy as np


def columns(names) -> list[str]:
    """The CSV columns for a model whose outputs are ``names`` (``model.output_names``)."""
    return (["kind", "stage", "iteration", "step", "lr", "loss", "edge_loss", "edge_fuse", "disparity_loss", "volume_ce"]
            + [f"l1_{n}" for n in names] + [f"smooth_{n}" for n in names]
            + ["grad_norm", "pairs_per_s", "wall_s", "val_epe", "val_d3", "const_epe", "edge_ods"])


class CsvLog:
    """``train_log.csv``: appends rows; on resume, first drops rows logged after the checkpoint."""

    def __init__(self, path: Path, columns: list[str], keep=None):
        self.path, self.columns = path, columns
        rows = []
        if keep is not None and path.is_file():
            with open(path, newline="") as f:
                rows = [r for r in csv.DictReader(f) if keep(r)]
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, columns, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, path)

    def write(self, row: dict) -> None:
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, self.columns, extrasaction="ignore").writerow(
                {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})

    def close(self) -> None:
        pass  # every row is written and closed at once


class TensorBoardLog:
    """The rows of the CSV log as TensorBoard scalars (``train/<term>``, ``val/<metric>``) at the
    global step; ``writer`` is a ``torch.utils.tensorboard.SummaryWriter``."""

    SKIP = ("kind", "stage", "iteration", "step", "wall_s")

    def __init__(self, writer):
        self.writer = writer

    def write(self, row: dict) -> None:
        group = "train" if row["kind"] == "train" else "val"
        for k, v in row.items():
            if k not in self.SKIP and isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                self.writer.add_scalar(f"{group}/{k}", v, global_step=int(row["step"]))

    def close(self) -> None:
        self.writer.close()


def tensorboard_log(folder: Path) -> TensorBoardLog:
    """``train.tensorboard: true``: a :class:`TensorBoardLog` into ``folder``, or a clear error
    when the ``tensorboard`` package is missing."""
    from ..config import ConfigError

    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise ConfigError("train.tensorboard: true needs the tensorboard package (pip install tensorboard), "
                          "or set it to false") from None
    return TensorBoardLog(SummaryWriter(log_dir=str(folder)))


class RunEstimate:
    """How long a stage will take, from the time per iteration over its first few iterations
    (the first one left out: it warms up caches and allocators)."""

    def __init__(self, start: int, iterations: int, window: int = 5):
        self.start, self.iterations = start, iterations
        self.window = min(window, iterations - start - 1)  # iterations timed after the first
        self.t_first = None
        self.per_iteration = None

    def add(self, iteration: int, now: float) -> bool:
        """Call after each iteration; True once, when the estimate is ready."""
        if self.window < 1 or self.per_iteration is not None:
            return False
        if iteration == self.start + 1:
            self.t_first = now
            return False
        if iteration == self.start + 1 + self.window:
            self.per_iteration = (now - self.t_first) / self.window
            return True
        return False

    def describe(self, cap: float | None, elapsed: float) -> str:
        """"1.20 s per iteration (iterations 2-6): about 4 h 10 min for 12,500 iterations (done about
        15:40), validation not counted" (the elapsed time and the cap taken into account)."""
        total = elapsed + self.per_iteration * (self.iterations - self.start - 1 - self.window)
        capped = cap is not None and total > cap
        seconds = min(total, cap) if capped else total
        lo, hi = self.start + 2, self.start + 1 + self.window
        end = time.strftime("%Y-%m-%d %H:%M", time.localtime(time.time() + seconds - elapsed))
        return (f"{self.per_iteration:.3g} s per iteration (iterations {lo}-{hi}): about {duration(seconds)} "
                f"for {self.iterations:,} iterations" + (f" (capped at {duration(cap)})" if capped else "")
                + f", done about {end}, validation not counted")


def duration(seconds: float) -> str:
    """``42 s``, ``7 min``, ``3 h 05 min``, ``12 days 4 h``."""
    s = max(0.0, float(seconds))
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    if s < 2 * 86400:
        h, m = divmod(int(round(s / 60)), 60)
        return f"{h} h {m:02d} min"
    d, h = divmod(int(round(s / 3600)), 24)
    return f"{d} days {h} h"


def plot_curves(csv_path, png_path) -> Path:
    """Training curves from the CSV log: losses, fine-scale L1 and edge loss, lr, validation EPE."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure  # no pyplot: leaves the caller's backend alone

    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    num = lambda r, k: float(r[k]) if r.get(k) not in (None, "") else math.nan  # noqa: E731
    train_rows = [r for r in rows if r["kind"] == "train"]
    val_rows = [r for r in rows if r["kind"] == "val"]
    step_rows = [r for r in rows if r["kind"] in ("val_step", "val")]
    fig = Figure(figsize=(11, 7), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2)
    colors = {"1": "tab:green", "2": "tab:blue", "3": "tab:purple"}
    for stage in ("1", "2", "3"):
        rs = [r for r in train_rows if r["stage"] == stage]
        if not rs:
            continue
        x = [num(r, "step") for r in rs]
        axes[0, 0].plot(x, [num(r, "loss") for r in rs], color=colors[stage], label=f"stage {stage}")
        fine = [k for k in rs[0] if k.startswith("l1_s") and k[4:].isdigit()]
        if fine:  # the final output: the finest scale, or the cascaded network's
            key = "l1_cascade" if "l1_cascade" in rs[0] else sorted(fine, key=lambda k: int(k[4:]))[0]
            axes[0, 1].plot(x, [num(r, key) for r in rs], color=colors[stage], label=f"{key} (stage {stage})")
        axes[0, 1].plot(x, [num(r, "edge_loss") for r in rs], color=colors[stage], linestyle=":",
                        label=f"edge loss (stage {stage})")
        axes[1, 0].plot(x, [num(r, "lr") for r in rs], color=colors[stage], label=f"stage {stage}")
    for ax, title in ((axes[0, 0], "training loss"), (axes[0, 1], "fine-scale L1 (px) and edge loss"),
                      (axes[1, 0], "learning rate")):
        ax.set_title(title)
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7)
    if train_rows and any(num(r, "loss") > 0 for r in train_rows):
        axes[0, 0].set_yscale("log")
    ax = axes[1, 1]
    if len(step_rows) > len(val_rows):  # val.every: the validation EPE over the steps
        ax.plot([num(r, "step") for r in step_rows], [num(r, "val_epe") for r in step_rows], "o-", label="model")
        ax.plot([num(r, "step") for r in step_rows], [num(r, "const_epe") for r in step_rows], "--",
                label="constant prediction")
        ax.set_xlabel("step")
        ax.legend(fontsize=7)
    elif val_rows:
        labels = [f"after stage {r['stage']}" for r in val_rows]
        xs = np.arange(len(val_rows))
        ax.bar(xs - 0.2, [num(r, "val_epe") for r in val_rows], 0.4, label="model")
        ax.bar(xs + 0.2, [num(r, "const_epe") for r in val_rows], 0.4, label="constant prediction")
        ax.set_xticks(xs, labels)
        ax.legend(fontsize=7)
    ax.set_title("validation EPE (px)")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    tmp = Path(png_path).with_name(Path(png_path).name + ".tmp.png")
    fig.savefig(tmp)
    os.replace(tmp, png_path)
    return Path(png_path)

