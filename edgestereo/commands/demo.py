"""``edgestereo demo``: the whole thing on a fresh machine, with no data and no network.

Generates seeded synthetic stereo scenes, trains the tiny preset through the paper's three
stages for a bounded time (--minutes), evaluates it on held-out synthetic pairs against a
constant prediction and winner-take-all on the raw correlation volume, and times the ops.
Every figure is measured in this run, on this machine.

Writes into OUTPUT:
  report.md, report.json   the short report (figures of this run)
  sheets/pair_NN.png       a picture sheet per held-out pair: left, ground truth, prediction,
                           edges, error
  training_curves.png      the training curves;   checkpoint.pt   the trained tiny model
  evaluation/              metrics.json, per_image.csv (as `edgestereo evaluate` writes them)
  train/                   the training run (as `edgestereo train` writes it)
"""
from __future__ import annotations

import argparse

from . import OPS_BACKENDS, OPS_HELP


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", default="demo_output", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--minutes", type=float, default=4.0,
                   help="training time budget over the three stages (default: %(default)s)")
    p.add_argument("--test-pairs", type=int, default=6, metavar="N", help="held-out synthetic pairs (default: %(default)s)")
    p.add_argument("--config", default="tiny_synthetic", metavar="NAME|FILE",
                   help="training config name or YAML file (default: %(default)s)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config entry (repeatable), e.g. --set stage2.iterations=100")
    p.add_argument("--ops", choices=OPS_BACKENDS, default="native", help=OPS_HELP)
    p.add_argument("--no-bench", action="store_true", help="skip the op timing summary")


def run(args) -> int:
    from ..demo import run as run_demo

    return run_demo(args)
