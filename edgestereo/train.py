"""Train EdgeStereo in the paper's three stages, on one process or data-parallel over many.

Quick start (synthetic scenes, the tiny model, a few minutes on a 2-core CPU)::

    edgestereo train --config tiny_synthetic -o runs/tiny     # or: python -m edgestereo.train ...
    edgestereo train --config paper --set model.pretrained_stem=resnet50.pth \\
        --set data.edge.parts.multicue.root=/data/multicue --set data.edge.parts.pascal_context.root=/data/PASCAL \\
        --set data.stereo.root=/data/FlyingThings3D --set data.val.root=/data/FlyingThings3D -o runs/paper
    edgestereo train -c paper_kitti --init-from runs/paper/checkpoint.pt --set data.stereo.root=/data/kitti2012 \\
        --set data.val.root=/data/kitti2012 -o runs/paper_kitti2012       # fine-tuning

The stages (``stageN`` sections of the config, see :mod:`edgestereo.config`):

1. the edge branch on an edge dataset (``data.edge``; the paper's Multicue + PASCAL-Context
   mix), with the RCF edge loss on the fused and side outputs (:class:`~edgestereo.losses.EdgeLoss`);
2. the disparity branch (matching, encoder, decoder, residual pyramid) on stereo pairs
   (``data.stereo``) with the multi-scale L1 and edge-aware smoothness loss
   (:class:`~edgestereo.losses.DisparityLoss`); the edge branch is frozen: no gradient, and
   its BatchNorm layers in eval mode (running statistics fixed);
3. everything but the shared stem jointly, with the same disparity loss, whose smoothness
   term now also trains the edge branch. When the stereo data carries edge ground truth (the
   synthetic scenes do, FlyingThings3D does not) the edge loss is added with weight
   ``stage3.edge_loss_weight`` (our choice, 1.0), so that the edge branch keeps detecting
   edges instead of drifting to whatever lowers the smoothness term.

The shared stem (``conv1_1`` .. ``conv1_3``) is "fixed in all three stages" in the paper, which
starts it from ImageNet (``model.pretrained_stem``, :mod:`edgestereo.model.imagenet`).
``stageN.freeze_stem: auto`` (the default) freezes it whenever it holds trained weights (ImageNet,
``--init-from``, or an earlier stage of the run) and trains it while it is still random; ``true`` /
``false`` force it (``true`` on a random stem is an error). Each stage: SGD with momentum
(``stageN.optimizer: adamw`` for AdamW, see :func:`make_optimizer`), weight decay, optional
gradient-norm clipping, and the rate schedule ``stageN.schedule``: ``poly``, ``lr = base * (1 -
iter / max_iter) ^ power``, or ``step``, ``base * gamma ^ (iter // step_size)`` (the paper's stage 1;
:mod:`edgestereo.schedule`). A stage with ``iterations: 0`` is skipped; a model without an edge
branch skips stage 1. After each stage the model is evaluated on ``data.val`` and the EPE is
printed next to the EPE of a constant prediction (the mean ground-truth disparity of the first
``data.constant_pairs`` training pairs).

Fine-tuning: ``--init-from CKPT`` (``train.init_from``) starts from that checkpoint's weights
only; the config, optimizer, schedule and stages are the run's (``paper_kitti``,
``paper_middlebury``). Model keys the config leaves ``null`` take the checkpoint's values; one it
sets to another value is an error.

Output folder (``-o``): ``checkpoint.pt`` (model, optimizer, schedule, stage, iteration, random
states of torch/numpy/python, data-order state, results), ``train_log.csv`` (one row per logged
step, plus a ``val`` row per stage), ``training_curves.png``, ``config.yaml`` (the resolved
config) and ``summary.json``.

Determinism and resuming. The data order is a function of (seed, stage, iteration) alone: epoch
``e`` of stage ``k`` visits the training set in the permutation drawn from
``default_rng([seed, 1, k, e])``, step ``i`` takes the global batch ``i mod (N // B)`` of epoch
``i // (N // B)`` (the last incomplete batch of an epoch is dropped), and sample ``j`` of epoch
``e`` is augmented with ``default_rng([seed, 2, k, e, j])``, in whichever process or worker
loads it. So a checkpoint needs only the stage and iteration to continue the data stream, and
``--resume`` continues exactly where the run stopped: an interrupted and resumed run reaches
bitwise the same weights as a straight one (same thread count and op backend; our kernels are
deterministic, see ``tests/test_train.py``). SIGINT/SIGTERM finish the current step, save a
checkpoint and exit with 130/143; ``--resume`` continues. A checkpoint file that is truncated,
foreign or of another model configuration is an error, and is never overwritten; an existing
checkpoint is replaced only with ``--overwrite`` (or continued with ``--resume``).

Data-parallel training (DDP, gloo backend, CPU). ``stageN.batch_size`` is the global batch: with
P processes each takes its ``B / P`` share of the same global batch (rank r the r-th slice),
gradients are averaged by DDP, and BatchNorm running statistics are averaged over the processes
after every step (each process normalises its own share with its own batch statistics, as DDP
does; the averaging keeps the running statistics, hence evaluation, identical on every rank).
``train.micro_batches = M`` splits a process's share into M micro-batches with gradient
accumulation and the same running-statistics averaging: one process with M = P computes exactly
what P processes compute (the test checks this), and M > 1 also bounds memory. One machine, two
processes::

    torchrun --standalone --nproc_per_node=2 -m edgestereo.train --config tiny_synthetic -o runs/ddp

Several machines: the same command on each of N machines, with a rendezvous point on one of
them (any free port; the same ``--rdzv_id`` everywhere)::

    torchrun --nnodes=N --nproc_per_node=P --rdzv_backend=c10d \\
        --rdzv_endpoint=HOST:29400 --rdzv_id=edgestereo-run1 \\
        -m edgestereo.train --config paper --set data.stereo.root=/data/FlyingThings3D -o /shared/runs/paper

Every machine needs the data at the same path, and the output folder on a shared file system
(rank 0 writes it, every rank reads the checkpoint on ``--resume``). Set ``GLOO_SOCKET_IFNAME``
to the network interface if gloo picks the wrong one; ``--nnodes=MIN:MAX`` with
``--max_restarts`` gives an elastic job that restarts from the last checkpoint when run with
``--resume``. torchrun sets ``OMP_NUM_THREADS=1`` per process unless it is set.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import torch

from . import distributed as D
from .checkpoint import load_checkpoint
from .commands.train import add_arguments, run
from .config import ConfigError, load_config
from .training.data import StageBatches, StageData, build_dataset
from .training.log import plot_curves
from .training.run import (CHECKPOINT_NAME, CONFIG_NAME, LOG_NAME, PLOT_NAME, SUMMARY_NAME, Run,
                           TrainingInterrupted)
from .training.stages import Stepper, constant_init_coarse, make_optimizer, set_stage_mode, stage_parts, zero_init_residual
from .training.state import Signals
from .training.validation import evaluate

__all__ = ["train", "load_config", "TrainingInterrupted", "add_arguments", "run", "main", "StageBatches",
           "StageData", "Stepper", "build_dataset", "evaluate", "plot_curves", "make_optimizer", "set_stage_mode",
           "stage_parts", "zero_init_residual", "constant_init_coarse", "CHECKPOINT_NAME", "LOG_NAME", "PLOT_NAME",
           "CONFIG_NAME"]


def train(config, output_dir, *, ops="native", progress=True, max_seconds_per_stage=None, resume=False,
          overwrite=False, stop_after=None) -> dict:
    """Trains the three stages (see the module docstring) into ``output_dir``.

    Args:
        config: a config dict (:func:`edgestereo.config.load_config`), or a path / shipped name.
        ops: "native" (our kernels; the reference where they do not run), "reference".
        progress: tqdm bars with running loss, lr and throughput (on rank 0).
        max_seconds_per_stage: wall-clock cap of every stage (on top of ``stageN.max_seconds``); a
            capped stage ends early (lr not annealed to 0), so iteration counts are the
            reproducible way to bound a run.
        resume: continue ``output_dir/checkpoint.pt`` exactly where it stopped.
        overwrite: replace an existing checkpoint (never a file that is not one).
        stop_after: ``(stage, iteration)``: stop there as a signal would (checkpoint saved,
            :class:`TrainingInterrupted` raised); splits a run into jobs, and tests resuming.

    Returns ``{"stages": {1: {...}, 2: {"val_epe", "val_d3", ...}, 3: {...}}, "checkpoint",
    "log_csv", "plot", "summary", "config" (the model's), "train_config", "constant_disparity",
    "model" (the trained EdgeStereo), "ops", "world_size", "wall_seconds"}``.
    Raises :class:`TrainingInterrupted` after SIGINT/SIGTERM (checkpoint saved first),
    :class:`~edgestereo.config.ConfigError`, :class:`~edgestereo.checkpoint.CheckpointError`.
    """
    from edgestereo_ops import native_available, registry

    t0 = time.perf_counter()
    out = Path(output_dir)
    threads = torch.get_num_threads()
    registry.check_backend(ops)
    dist = D.setup()
    try:
        if resume and config is None:
            config = load_checkpoint(out / CHECKPOINT_NAME)["train_config"]
        cfg = load_config(config) if isinstance(config, (str, os.PathLike)) else config
        if not isinstance(cfg, dict):
            raise ConfigError(f"config: expected a dict or a config file, got {type(cfg).__name__}")
        if cfg["train"]["threads"] is not None:
            torch.set_num_threads(cfg["train"]["threads"])  # restored on return
        run = Run(cfg, out, ops, progress, max_seconds_per_stage, stop_after, dist)
        with Signals(verbose=dist.is_main) as signals:
            results = run.run(resume, overwrite, signals)
        # Without the compiled kernels (their load error was warned about) "native" ran the reference.
        fallbacks = list(registry.OPS) if ops == "native" and not native_available() else []
        summary = {"stages": results, "checkpoint": str(run.ckpt), "log_csv": str(out / LOG_NAME),
                   "plot": str(out / PLOT_NAME), "config": run.model_cfg, "constant_disparity": run.constant,
                   "ops": ops, "ops_reference_fallbacks": fallbacks,
                   "world_size": dist.world_size, "wall_seconds": time.perf_counter() - t0}
        if dist.is_main:
            _write_summary(run, summary)
        D.barrier(dist)
        return {**summary, "summary": str(out / SUMMARY_NAME), "train_config": cfg, "model": run.model}
    finally:
        torch.set_num_threads(threads)
        D.teardown(dist)


def _write_summary(run: Run, summary: dict) -> None:
    """The plot, summary.json and the closing log line (rank 0)."""
    plot_curves(run.out / LOG_NAME, summary["plot"])
    (run.out / SUMMARY_NAME).write_text(json.dumps(summary, indent=2, default=str))
    results = summary["stages"]
    if summary["ops_reference_fallbacks"]:
        run.log(f"note: ops='native' ran the pure-torch reference for {', '.join(summary['ops_reference_fallbacks'])} "
                f"(the compiled edgestereo_ops kernels did not load)")
    last = max((k for k in results if "val_epe" in results[k]), default=None)
    if last is not None:
        r = results[last]
        ratio = r["val_epe"] / r["const_epe"] if r["const_epe"] else math.nan
        run.log(f"done in {summary['wall_seconds']:.0f} s: validation EPE {r['val_epe']:.3f} px vs "
                f"{r['const_epe']:.3f} px for a constant prediction ({ratio:.0%} of it); "
                f"checkpoint {run.ckpt}, log {run.out / LOG_NAME}, curves {summary['plot']}")


# ----------------------------------------------------------------------------- command line
# The options and their handling are edgestereo.commands.train (also `edgestereo train`).


def main(argv=None) -> int:
    from .commands import train as command  # the help page

    parser = argparse.ArgumentParser(prog="python -m edgestereo.train", description=command.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
