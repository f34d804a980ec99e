"""Training logs: the CSV log (``train_log.csv``) and the plot of its curves."""
from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np


def columns(names) -> list[str]:
    """The CSV columns for a model whose outputs are ``names`` (``model.output_names``)."""
    return (["kind", "stage", "iteration", "step", "lr", "loss", "edge_loss", "edge_fuse", "disparity_loss"]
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


def plot_curves(csv_path, png_path) -> Path:
    """Training curves from the CSV log: losses, fine-scale L1 and edge loss, lr, validation EPE."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure  # no pyplot: leaves the caller's backend alone

    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    num = lambda r, k: float(r[k]) if r.get(k) not in (None, "") else math.nan  # noqa: E731
    train_rows = [r for r in rows if r["kind"] == "train"]
    val_rows = [r for r in rows if r["kind"] == "val"]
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
    if val_rows:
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

