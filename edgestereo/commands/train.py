"""``edgestereo train``: train EdgeStereo in the paper's three stages from a config file.

The config: a shipped one (paper, tiny_synthetic, paper_kitti, ablations/ROW, ...) or a YAML
file, several merged in order with repeated -c, with --set KEY=VALUE overrides; every key is type- and range-checked (edgestereo.config). With --resume the run
continues DIR/checkpoint.pt exactly where it stopped, with the checkpoint's own config and op
backend (--set may change only what does not alter the result: logging, checkpoint interval,
threads, time caps). --init-from CKPT fine-tunes: the checkpoint's weights only, this config's
optimizer, schedule and stages (paper_kitti, paper_middlebury). Data-parallel with torchrun (see
edgestereo.train).

Writes into OUTPUT:
  checkpoint.pt               the latest state (weights, optimizer, schedule, random states):
                              what --resume continues
  checkpoint_stage{1,2,3}.pt  the weights at the end of each finished stage
  checkpoint_best.pt          the weights of the best validation EPE so far (stages 2 and 3)
  train_log.csv               one row per logged step and per validation (val.every, stage ends)
  training_curves.png         the curves of the log
  config.yaml                 the resolved config;   summary.json   the results
  tensorboard/                with train.tensorboard: true (needs the tensorboard package)
At the start of each stage it prints an estimate of the stage's run time from its first
iterations.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from . import OPS_BACKENDS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-c", "--config", action="append", default=None, metavar="NAME|FILE",
                        help="a YAML config file or a shipped config (paper, paper_kitti, ablations/t3_rp8, "
                             "tiny_synthetic, small_layered, ...); repeat to merge several in order (-c paper_kitti "
                             "-c ablations/t3_rp8); default tiny_synthetic, or with --resume the checkpoint's own")
    parser.add_argument("--init-from", default=None, metavar="CKPT",
                        help="start from the weights of this checkpoint (fine-tuning): only the weights; the "
                             "config, optimizer, schedule and stages are this run's (sets train.init_from)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value (YAML syntax), e.g. --set stage2.lr=0.01 "
                             "--set data.crop=[64,128]; repeatable")
    parser.add_argument("-o", "--output", default=None, metavar="DIR",
                        help="output folder (default runs/<config name>; required with --resume)")
    parser.add_argument("--resume", action="store_true",
                        help="continue DIR/checkpoint.pt where it stopped, with its config and op backend")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing checkpoint in DIR")
    parser.add_argument("--ops", choices=OPS_BACKENDS, default=None,
                        help="op backend: our native kernels or the pure-torch reference "
                             "(default: native, or with --resume the checkpoint's)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--max-seconds-per-stage", type=float, default=None, metavar="S",
                        help="wall-clock cap per stage (iteration counts are the reproducible cap)")
    parser.add_argument("--stop-after", default=None, metavar="STAGE:ITER",
                        help="stop after that iteration of that stage, saving a checkpoint (resume later)")
    parser.add_argument("--print-config", action="store_true",
                        help="print the resolved config (with --resume: the checkpoint's, with the --set changes) and exit")


def _stop_after(text):
    from ..config import ConfigError

    if text is None:
        return None
    try:
        stage, it = (int(x) for x in text.split(":"))
    except ValueError:
        raise ConfigError(f"--stop-after: expected STAGE:ITERATION, e.g. 2:100, got {text!r}") from None
    if stage not in (1, 2, 3) or it < 1:
        raise ConfigError(f"--stop-after: expected a stage in 1..3 and an iteration >= 1, got {text!r}")
    return stage, it


def resolve(args) -> tuple[dict, str, str]:
    """``(config, output folder, ops)`` of the arguments: with --resume (and no --config) the
    checkpoint's config with the --set changes, and its op backend unless --ops is given."""
    from ..checkpoint import load_checkpoint
    from ..config import ConfigError, load_config, validate
    from ..training.run import CHECKPOINT_NAME

    init_from = getattr(args, "init_from", None)  # callers building their own namespace may omit it
    if args.resume and init_from is not None:
        raise ConfigError("--init-from starts a new run from a checkpoint's weights; --resume continues a run: "
                          "give one of the two")
    if args.resume:
        if args.output is None:
            raise ConfigError("--resume: give the folder of the run to continue (-o DIR)")
        state = None
        if args.config is None or args.ops is None:
            state = load_checkpoint(Path(args.output) / CHECKPOINT_NAME)
        config = (load_config(args.config, args.overrides) if args.config is not None
                  else load_config(state.get("train_config"), args.overrides))
        ops = args.ops or state.get("ops") or "native"
        return config, args.output, ops
    names = args.config or ["tiny_synthetic"]
    output = args.output or os.path.join("runs", Path(names[-1]).stem)
    config = load_config(names, args.overrides)
    if init_from is not None:  # a path, not parsed as YAML
        config["train"]["init_from"] = init_from
        validate(config)
    return config, output, args.ops or "native"


def run(args: argparse.Namespace) -> int:
    from ..checkpoint import CheckpointError
    from ..config import ConfigError, dump_config
    from ..train import TrainingInterrupted, train

    try:
        stop_after = _stop_after(args.stop_after)
        config, output, ops = resolve(args)
        if args.print_config:
            print(dump_config(config), end="")
            return 0
        train(config, output, ops=ops, progress=not args.no_progress,
              max_seconds_per_stage=args.max_seconds_per_stage, resume=args.resume, overwrite=args.overwrite,
              stop_after=stop_after)
        return 0
    except TrainingInterrupted as e:
        print(f"edgestereo train: {e}", file=sys.stderr, flush=True)
        return 0 if e.signum is None else 128 + e.signum
    except (ConfigError, CheckpointError, ImportError) as e:
        print(f"edgestereo train: error: {e}", file=sys.stderr, flush=True)
        return 2
