"""Train EdgeStereo in the paper's three stages, on one process or data-parallel over many.

Quick start (synthetic scenes, the tiny model, a few minutes on a 2-core CPU)::

    edgestereo train --config tiny_synthetic -o runs/tiny     # or: python -m edgestereo.train ...
    edgestereo train --config paper --set data.stereo.root=/data/FlyingThings3D \\
        --set data.val.root=/data/FlyingThings3D --set data.edge.root=/data/HED-BSDS -o runs/paper

The stages (``stageN`` sections of the config, see :mod:`edgestereo.config`):

1. the edge branch and the shared stem on an edge dataset (``data.edge``), with the RCF edge
   loss on the fused and side outputs (:class:`~edgestereo.losses.EdgeLoss`);
2. the disparity branch (matching, encoder, decoder, residual pyramid) on stereo pairs
   (``data.stereo``) with the multi-scale L1 and edge-aware smoothness loss
   (:class:`~edgestereo.losses.DisparityLoss`); the stem and the edge branch are frozen:
   no gradient, and their BatchNorm layers in eval mode (running statistics fixed);
3. everything but the shared stem jointly (stem frozen as in stage 2), with the same
   disparity loss, whose smoothness term now also trains the edge branch. When the stereo
   data carries edge ground truth (the synthetic scenes do, FlyingThings3D does not) the edge
   loss is added with weight ``stage3.edge_loss_weight`` (our choice, 1.0), so that the edge
   branch keeps detecting edges instead of drifting to whatever lowers the smoothness term.

``stage2/3.freeze_stem: false`` (not the paper's schedule; the tiny preset's choice) trains the stem
in those stages too. Each stage: SGD with momentum (``stageN.optimizer: adamw`` for AdamW, see
:func:`make_optimizer`), weight decay, optional gradient-norm clipping, and the poly rate
``lr = base * (1 - iter / max_iter) ^ power`` (:mod:`edgestereo.schedule`). A stage with
``iterations: 0`` is skipped; a model without an edge branch skips stage 1. After each stage the
model is evaluated on ``data.val`` and the EPE is printed next to the EPE of a constant
prediction (the mean ground-truth disparity of the first ``data.constant_pairs`` training pairs).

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
import contextlib
import csv
import json
import math
import os
import random
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
from torch.utils.data import DataLoader, Dataset, Sampler, default_collate

from . import distributed as D
from .checkpoint import CheckpointError, is_checkpoint, load_checkpoint, save_checkpoint
from .config import ConfigError, diff_configs, dump_config, load_config, model_config
from .losses import DisparityLoss, EdgeLoss, resize_to_scale
from .metrics import DisparityMetrics, EdgeMetrics
from .model import EdgeStereo
from .model.backend import BACKENDS, OpsBackend, get_backend
from .schedule import PolySchedule

__all__ = ["train", "load_config", "TrainingInterrupted", "add_arguments", "run", "main",
           "StageBatches", "evaluate", "plot_curves", "CHECKPOINT_NAME", "LOG_NAME", "PLOT_NAME"]

STAGES = (1, 2, 3)
CHECKPOINT_NAME, LOG_NAME, PLOT_NAME = "checkpoint.pt", "train_log.csv", "training_curves.png"
CONFIG_NAME, SUMMARY_NAME = "config.yaml", "summary.json"
STATE_VERSION = 1
# Config keys that may differ when resuming (they change neither the data stream nor the maths).
RESUMABLE_CHANGES = {"data.workers", "train.log_every", "train.checkpoint_every", "train.micro_batches", "train.threads",
                     "stage1.max_seconds", "stage2.max_seconds", "stage3.max_seconds"}
_STOP_TIME, _STOP_ASKED, _STOP_SIGNAL = 1, 2, 100  # stop codes; a signal is 100 + signum


class TrainingInterrupted(Exception):
    """Training stopped on a signal or at ``stop_after``, after saving a checkpoint."""

    def __init__(self, message: str, signum: int | None, stage: int, iteration: int, checkpoint: Path):
        super().__init__(message)
        self.signum, self.stage, self.iteration, self.checkpoint = signum, stage, iteration, checkpoint


# ----------------------------------------------------------------------------- ops

class _NativeWithFallback(OpsBackend):
    """The native backend, with the pure-torch reference for any op the build does not provide yet."""

    def __init__(self):
        super().__init__("native")
        self.fallbacks: list[str] = []

    def function(self, op: str):
        try:
            return super().function(op)
        except ImportError as e:
            if "does not provide" not in str(e):
                raise  # the extension itself is missing: say so
            if op not in self.fallbacks:
                self.fallbacks.append(op)
            return OpsBackend("reference").function(op)


def resolve_ops(ops) -> OpsBackend:
    """``"native"`` (missing kernels fall back to the reference), ``"reference"`` or a backend."""
    if isinstance(ops, OpsBackend):
        return ops
    if ops == "native":
        backend = _NativeWithFallback()
        for op in ("correlation1d", "disparity_warp", "edge_aware_smoothness"):
            backend.function(op)  # import now: a missing extension is an error before training
        return backend
    return get_backend(ops)


# ----------------------------------------------------------------------------- data

def _dataset_classes():
    from . import data

    return {"synthetic": data.SyntheticStereo, "layered": data.LayeredStereo, "flyingthings3d": data.FlyingThings3D,
            "kitti": data.KITTIStereo, "middlebury": data.Middlebury, "edge": data.EdgeDataset}


def build_dataset(spec: dict, key: str) -> Dataset:
    """The dataset of config section ``key`` (``data.stereo``, ``data.edge``, ``data.val``).

    ``name: synthetic`` (or ``layered``) in ``data.edge`` is the edge view of those synthetic scenes.
    """
    classes = _dataset_classes()
    kwargs = dict(spec)
    name = kwargs.pop("name")
    if name not in classes:
        raise ConfigError(f"{key}.name: expected one of {sorted(classes)}, got {name!r}")
    if key == "data.edge" and name not in ("edge", "synthetic", "layered"):
        raise ConfigError(f"{key}.name: stage 1 needs an edge dataset ('edge', 'synthetic' or 'layered'), got {name!r}")
    if key != "data.edge" and name == "edge":
        raise ConfigError(f"{key}.name: 'edge' has no stereo pairs; use a stereo dataset")
    if "root" in kwargs and kwargs["root"] is None:
        raise ConfigError(f"{key}.root: not set; give the {name} directory (--set {key}.root=DIR), "
                          f"or train on synthetic scenes with --config tiny_synthetic")
    for k, v in list(kwargs.items()):
        if isinstance(v, list):
            kwargs[k] = tuple(v)
    try:
        ds = classes[name](**kwargs)
    except (TypeError, ValueError, FileNotFoundError) as e:
        raise ConfigError(f"{key} ({name}): {e}") from None
    return ds.edge_view() if key == "data.edge" and name in ("synthetic", "layered") else ds


class StageBatches(Sampler):
    """This process's share of each global batch of one stage, as lists of ``(epoch, index)``.

    Step ``i`` (``start <= i < stop``) of a stage takes global batch ``i mod S`` (``S = n // B``
    full batches per epoch) of epoch ``e = i // S``, in the permutation ``default_rng([seed, 1,
    stage, e])``; rank ``r`` of ``P`` takes its slice ``[r B/P, (r+1) B/P)``. A function of the
    step alone: resuming at step i continues the same stream.
    """

    def __init__(self, n: int, global_batch: int, seed: int, stage: int, start: int, stop: int,
                 rank: int = 0, world_size: int = 1):
        if global_batch % world_size:
            raise ConfigError(f"stage{stage}.batch_size: {global_batch} is not divisible by the "
                              f"{world_size} processes")
        if n < global_batch:
            raise ConfigError(f"stage{stage}.batch_size: {global_batch} is larger than the training set ({n})")
        self.n, self.batch, self.seed, self.stage = n, global_batch, seed, stage
        self.start, self.stop, self.rank, self.per_rank = start, stop, rank, global_batch // world_size
        self.per_epoch = n // global_batch
        self._perm = (None, None)

    def position(self, step: int) -> tuple[int, int]:
        """(epoch, batch within the epoch) of ``step``."""
        return divmod(step, self.per_epoch)

    def permutation(self, epoch: int) -> np.ndarray:
        if self._perm[0] != epoch:
            self._perm = (epoch, np.random.default_rng([self.seed, 1, self.stage, epoch]).permutation(self.n))
        return self._perm[1]

    def global_batch(self, step: int) -> list[tuple[int, int]]:
        epoch, k = self.position(step)
        perm = self.permutation(epoch)
        return [(epoch, int(j)) for j in perm[k * self.batch:(k + 1) * self.batch]]

    def __len__(self) -> int:
        return max(self.stop - self.start, 0)

    def __iter__(self):
        lo = self.rank * self.per_rank
        for step in range(self.start, self.stop):
            yield self.global_batch(step)[lo:lo + self.per_rank]


class StageData(Dataset):
    """``dataset`` indexed by ``(epoch, index)``: the sample restricted to ``keys``, augmented
    with ``default_rng([seed, 2, stage, epoch, index])``."""

    def __init__(self, dataset, augment, keys, seed: int, stage: int):
        self.dataset, self.augment, self.keys, self.seed, self.stage = dataset, augment, tuple(keys), seed, stage

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, item):
        epoch, index = item
        sample = self.dataset[index]
        sample = {k: sample[k] for k in self.keys}
        if self.augment is not None:
            sample = self.augment(sample, np.random.default_rng([self.seed, 2, self.stage, epoch, index]))
        return sample


def _worker_init(_worker_id):
    # Ctrl-C reaches the whole process group: the main process handles it (saves and stops);
    # a worker dying of it would turn a clean stop into a DataLoader error.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _augment(cfg: dict, stage: int, sample_size):
    from .data import StereoAugment

    d = cfg["data"]
    crop = cfg[f"stage{stage}"]["crop"] or d["crop"]
    if crop is not None and d["scale_range"] is None and (crop[0] > sample_size[0] or crop[1] > sample_size[1]):
        raise ConfigError(f"data.crop: {list(crop)} is larger than the training samples {list(sample_size)} "
                          f"and data.scale_range is null (nothing can enlarge them)")
    return StereoAugment(crop_size=None if crop is None else tuple(crop), scale_range=d["scale_range"],
                         color_shift=d["color_shift"] / 255.0, contrast_range=d["contrast_range"])


# ----------------------------------------------------------------------------- stages

def stage_parts(model: EdgeStereo, stage: int, freeze_stem: bool = True) -> tuple[list[nn.Module], list[nn.Module]]:
    """(trained modules, frozen modules) of ``stage``. ``freeze_stem=False`` (stages 2 and 3, not
    the paper's schedule) trains the shared stem with them."""
    stem, edge, disp = model.stem_modules(), model.edge_modules(), model.disparity_modules()
    if stage == 1:
        return stem + edge, disp
    if stage == 2:
        return (disp, stem + edge) if freeze_stem else (stem + disp, edge)
    return (edge + disp, stem) if freeze_stem else (stem + edge + disp, [])


def set_stage_mode(model: EdgeStereo, stage: int, freeze_stem: bool = True) -> list[nn.Parameter]:
    """Train mode and gradients for the stage's modules; eval mode (BatchNorm statistics fixed)
    and no gradient for the frozen ones. Returns the trained parameters."""
    trained, frozen = stage_parts(model, stage, freeze_stem)
    model.train()
    for m in frozen:
        m.eval()
        for p in m.parameters():
            p.requires_grad_(False)
    params = []
    for m in trained:
        m.train()
        for p in m.parameters():
            p.requires_grad_(True)
            params.append(p)
    return params


def zero_init_residual(model: EdgeStereo) -> None:
    """Zeroes the last convolution (weights and bias) of every residual-pyramid step, so that
    ``disp_s = up(disp_2s) + disp_res_s`` starts as the identity (as ResNets zero the last
    BatchNorm of each residual branch, Goyal et al. 2017). Its gradient is still non-zero, so the
    step learns; what it avoids is a random residual that adds noise to every finer scale, which
    with small heads (the tiny preset's 4-channel ones) SGD tends to "fix" by switching the
    head's ReLUs off for good."""
    for s in model.scales[1:]:
        conv = getattr(getattr(model, f"rp{s}"), f"disp_res_{s}")[0]
        nn.init.zeros_(conv.weight)
        nn.init.zeros_(conv.bias)


def constant_init_coarse(model: EdgeStereo, disparity: float) -> None:
    """Starts the decoder's regression conv ``disp_{s0}`` (the initial disparity at the coarsest
    scale 1/s0) as the constant prediction: zero weights, bias ``disparity / s0`` (``disparity``
    in full-resolution pixels, the mean training ground truth).

    Why: with the default (Kaiming) init the head outputs noise of a few pixels around 0, and the
    quickest way for SGD to cut that error is to switch the ReLUs of ``disp_conv6`` (4 channels in
    the tiny preset) off for good, after which the head is a constant and nothing upstream (cost
    volume, encoder, decoder) gets a gradient again. Zero weights still receive a gradient (the
    activations are not zero), so the head learns from the first step, starting from the best
    constant instead of from noise."""
    s0 = model.scales[0]
    conv = getattr(model.decoder, f"disp_{s0}")[0]
    nn.init.zeros_(conv.weight)
    nn.init.constant_(conv.bias, float(disparity) / s0)


def _train_mode_bn(model: nn.Module) -> list[nn.Module]:
    return [m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm) and m.training
            and m.track_running_stats]


class _EdgeForward(nn.Module):
    """Stage 1's forward (stem + edge branch), as a module DDP can wrap."""

    def __init__(self, model: EdgeStereo):
        super().__init__()
        self.model = model

    def forward(self, image):
        return self.model.forward_edge(image)


def make_optimizer(params, s: dict) -> torch.optim.Optimizer:
    """The optimizer of a stage section ``s``: ``sgd`` (the paper: momentum, L2 weight decay) or
    ``adamw`` (Adam with ``betas = (momentum, 0.999)`` and decoupled weight decay, Loshchilov and
    Hutter 2019); the poly schedule sets the rate of either."""
    if s["optimizer"] == "sgd":
        return torch.optim.SGD(params, lr=s["lr"], momentum=s["momentum"], weight_decay=s["weight_decay"])
    return torch.optim.AdamW(params, lr=s["lr"], betas=(s["momentum"], 0.999), weight_decay=s["weight_decay"])


class _Stepper:
    """One optimisation step over a process's share of the global batch, in micro-batches."""

    def __init__(self, model, stage, cfg, backend, dist: D.DistInfo, params, edge_loss_on: bool):
        self.model, self.stage, self.dist = model, stage, dist
        s = cfg[f"stage{stage}"]
        self.optimizer = make_optimizer(params, s)
        self.schedule = PolySchedule(self.optimizer, s["lr"], s["iterations"], s["power"])
        module = _EdgeForward(model) if stage == 1 else model
        if dist.enabled:
            from torch.nn.parallel import DistributedDataParallel as DDP

            # broadcast_buffers=False: running statistics are averaged after each step instead
            # (see the module docstring); unused parameters: stage 3 without edge ground truth
            # leaves the side-output scores without gradient.
            module = DDP(module, broadcast_buffers=False,
                         find_unused_parameters=stage == 3 and not edge_loss_on)
        self.net = module
        self.micro = cfg["train"]["micro_batches"]
        self.bn = _train_mode_bn(model)
        L = cfg["loss"]
        self.edge_loss = EdgeLoss(L["edge_eta"], L["edge_lambda"], L["edge_side_weight"], L["edge_fuse_weight"])
        self.disp_loss = None
        if stage > 1:
            self.disp_loss = DisparityLoss(L["weights_r"], L["weights_sm"], L["beta"], L["smoothness"], ops=backend)
        self.edge_weight = cfg["stage3"]["edge_loss_weight"] if stage == 3 and edge_loss_on else 0.0
        self.params, self.clip = params, s["clip_grad_norm"]

    def _loss(self, mb):
        if self.stage == 1:
            out = self.net(mb["image"])
            loss, t = self.edge_loss(out, mb["edge"])
            terms = {"edge_loss": t["edge_loss"], "edge_fuse": t["edge_fuse"]}
        else:
            out = self.net(mb["left"], mb["right"])
            loss, terms = self.disp_loss(out, mb["disparity"], mb["valid"], image=mb["left"])
            if self.edge_weight > 0:
                el, t = self.edge_loss(out, mb["edge"])
                loss = loss + self.edge_weight * el
                terms.update(edge_loss=t["edge_loss"], edge_fuse=t["edge_fuse"])
        terms["loss"] = loss.detach()
        return loss, terms

    def step(self, batch: dict) -> dict:
        n = next(iter(batch.values())).shape[0]
        if n % self.micro:
            raise ConfigError(f"train.micro_batches: {self.micro} does not divide this process's batch of {n}")
        size = n // self.micro
        floats = [b for m in self.bn for b in (m.running_mean, m.running_var)]
        counts = [m.num_batches_tracked for m in self.bn]
        if self.micro > 1:
            start = [b.clone() for b in floats + counts]
            acc = [torch.zeros_like(b) for b in floats]
        self.optimizer.zero_grad(set_to_none=True)
        sums: dict = {}
        for j in range(self.micro):
            mb = {k: v[j * size:(j + 1) * size] for k, v in batch.items()}
            if j > 0:  # every micro-batch starts from the same running statistics, like every process
                for b, s in zip(floats + counts, start):
                    b.copy_(s)
            last = j == self.micro - 1
            sync = self.net.no_sync() if self.dist.enabled and not last else contextlib.nullcontext()
            with sync:
                loss, terms = self._loss(mb)
                (loss / self.micro if self.micro > 1 else loss).backward()
            if self.micro > 1:
                for a, b in zip(acc, floats):
                    a.add_(b)
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + float(v) / self.micro
        if self.micro > 1:
            for b, a in zip(floats, acc):
                b.copy_(a.div_(self.micro))
        D.all_reduce_mean_(floats, self.dist)
        if self.clip is not None:  # after DDP's all-reduce: every rank clips the same gradient
            sums["grad_norm"] = float(torch.nn.utils.clip_grad_norm_(self.params, self.clip))
        self.optimizer.step()
        return sums


# ----------------------------------------------------------------------------- evaluation

@torch.no_grad()
def evaluate(model: EdgeStereo, dataset, constant: float, cfg: dict) -> dict:
    """Disparity metrics of ``model`` (eval mode) and of the constant prediction over ``dataset``,
    plus edge ODS/OIS when the samples have edge ground truth and the model an edge branch."""
    modes = {m: m.training for m in model.modules()}
    model.eval()
    v = cfg["val"]
    rng = None if v["gt_range"] is None else tuple(v["gt_range"])
    ours, const = DisparityMetrics(rng), DisparityMetrics(rng)
    edges = None
    if v["max_pairs"] is not None and v["max_pairs"] < len(dataset):
        dataset = torch.utils.data.Subset(dataset, range(v["max_pairs"]))
    loader = DataLoader(dataset, batch_size=v["batch_size"], shuffle=False, num_workers=0)
    try:
        for batch in loader:
            out = model(batch["left"], batch["right"])
            gt, valid = batch["disparity"], batch["valid"]
            ours.update(out["disparity"], gt, valid)
            const.update(torch.full_like(gt, constant), gt, valid)
            if out.get("edge") is not None and "edge" in batch:
                if edges is None:
                    edges = EdgeMetrics(thresholds=v["edge_thresholds"])
                edges.update(resize_to_scale(out["edge"], 2, 1, tuple(gt.shape[-2:])), batch["edge"])
    finally:
        for m, training in modes.items():
            m.training = training
    a, c = ours.compute(), const.compute()
    res = {"val_epe": a["epe"], "val_d3": a["bad3"], "val_bad1": a["bad1"], "val_d1": a["d1"],
           "const_epe": c["epe"], "const_d3": c["bad3"], "val_pairs": len(dataset), "val_pixels": a["count"]}
    if edges is not None:
        e = edges.compute()
        res.update(edge_ods=e["ods"], edge_ois=e["ois"])
    return res


def mean_disparity(dataset, pairs: int) -> float:
    """The mean valid ground-truth disparity of the first ``pairs`` samples (no augmentation)."""
    total, count = 0.0, 0
    for i in range(min(pairs, len(dataset))):
        s = dataset[i]
        d, v = s["disparity"], s["valid"].bool()
        total += float(d[v].double().sum())
        count += int(v.sum())
    if count == 0:
        raise ConfigError(f"data.stereo: no valid ground truth in the first {pairs} pairs")
    return total / count


# ----------------------------------------------------------------------------- logging

def _columns(scales) -> list[str]:
    return (["kind", "stage", "iteration", "step", "lr", "loss", "edge_loss", "edge_fuse", "disparity_loss"]
            + [f"l1_s{s}" for s in scales] + [f"smooth_s{s}" for s in scales]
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
        fine = [k for k in rs[0] if k.startswith("l1_s")]
        if fine:
            key = sorted(fine, key=lambda k: int(k[4:]))[0]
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


# ----------------------------------------------------------------------------- state

def _rng_state() -> dict:
    name, keys, pos, has_gauss, cached = np.random.get_state()
    py = random.getstate()
    return {"torch": torch.get_rng_state(),
            "numpy": [name, torch.from_numpy(keys.astype(np.int64)), int(pos), int(has_gauss), float(cached)],
            "python": [py[0], list(py[1]), py[2]]}


def _set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))


class _Signals:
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


# ----------------------------------------------------------------------------- the run

class _Run:
    def __init__(self, cfg, out: Path, backend, progress, max_seconds, stop_after, dist):
        self.cfg, self.out, self.backend, self.progress = cfg, out, backend, progress
        self.max_seconds, self.stop_after, self.dist = max_seconds, stop_after, dist
        self.ckpt = out / CHECKPOINT_NAME
        self.model_cfg = model_config(cfg)
        self.results: dict = {}
        self.elapsed: dict = {}
        self.done_iterations: dict = {}
        self.constant = None
        self._datasets: dict = {}
        self._samplers: dict = {}

    def log(self, msg: str) -> None:
        if self.dist.is_main:
            print(msg, flush=True)

    def dataset(self, key: str):
        if key not in self._datasets:
            section = key.split(".")[1]
            self._datasets[key] = build_dataset(self.cfg["data"][section], key)
        return self._datasets[key]

    def state(self, stage, iteration, stage_done, stepper=None) -> dict:
        return {
            "config": self.model_cfg, "model": self.model.state_dict(), "state_version": STATE_VERSION,
            "train_config": self.cfg, "stage": stage, "iteration": iteration, "stage_done": stage_done,
            "optimizer": None if stepper is None else stepper.optimizer.state_dict(),
            "schedule": None if stepper is None else stepper.schedule.state_dict(),
            "rng": _rng_state(), "data_state": self._data_state(stage, iteration), "results": self.results,
            "elapsed": self.elapsed, "done_iterations": self.done_iterations, "constant": self.constant,
            "world_size": self.dist.world_size, "ops": self.backend.name,
        }

    def _data_state(self, stage: int, iteration: int) -> dict:
        """Where the data stream stands (informative: the stream is a function of these)."""
        state = {"seed": self.cfg["seed"], "stage": stage, "iteration": iteration}
        sampler = self._samplers.get(stage)
        if sampler is not None:
            epoch, batch = sampler.position(iteration)
            state.update(epoch=epoch, batch_in_epoch=batch, global_batch=sampler.batch, dataset_length=sampler.n)
        return state

    def save(self, *args, **kwargs) -> None:
        if self.dist.is_main:
            save_checkpoint(self.ckpt, self.state(*args, **kwargs))
        D.barrier(self.dist)

    def step_offset(self, stage: int) -> int:
        return sum(self.done_iterations.get(k, 0) for k in STAGES if k < stage)

    # -- one stage ----------------------------------------------------------------------
    def run_stage(self, stage: int, start: int, resume_state, signals) -> None:
        cfg, dist = self.cfg, self.dist
        s = cfg[f"stage{stage}"]
        iterations = s["iterations"]
        data = self.dataset("data.edge" if stage == 1 else "data.stereo")
        first = data[0]
        keys = ["image", "edge"] if stage == 1 else ["left", "right", "disparity", "valid"]
        edge_loss_on = stage == 3 and "edge" in first and cfg["stage3"]["edge_loss_weight"] > 0
        if edge_loss_on:
            keys.append("edge")
        size = tuple(first[keys[0]].shape[-2:])
        sampler = StageBatches(len(data), s["batch_size"], cfg["seed"], stage, start, iterations,
                               dist.rank, dist.world_size)
        self._samplers[stage] = sampler
        if (s["batch_size"] // dist.world_size) % cfg["train"]["micro_batches"]:
            raise ConfigError(f"train.micro_batches: {cfg['train']['micro_batches']} does not divide the "
                              f"per-process batch {s['batch_size'] // dist.world_size} of stage {stage}")
        stage_data = StageData(data, _augment(cfg, stage, size), keys, cfg["seed"], stage)
        workers = cfg["data"]["workers"]
        loader = DataLoader(stage_data, batch_sampler=sampler, num_workers=workers, collate_fn=default_collate,
                            worker_init_fn=_worker_init if workers else None,
                            persistent_workers=False, prefetch_factor=2 if workers else None)
        params = set_stage_mode(self.model, stage, s.get("freeze_stem", True))
        stepper = _Stepper(self.model, stage, cfg, self.backend, dist, params, edge_loss_on)
        if resume_state is not None:
            stepper.optimizer.load_state_dict(resume_state["optimizer"])
            stepper.schedule.load_state_dict(resume_state["schedule"])
        stepper.schedule.iteration = start
        cap = min([c for c in (s["max_seconds"], self.max_seconds) if c is not None], default=None)
        stage_elapsed = self.elapsed.get(stage, 0.0)
        stem = s.get("freeze_stem", True)
        what = {1: "edge branch + stem (edge loss)",
                2: "disparity branch (stem, edge branch frozen)" if stem else "disparity branch + stem (edge branch frozen)",
                3: ("edge + disparity branches (stem frozen)" if stem else "stem + edge + disparity branches")
                + (", + edge loss" if edge_loss_on else "")}[stage]
        if s["optimizer"] != "sgd":
            what += f", {s['optimizer']}"
        crop = s["crop"] or cfg["data"]["crop"]
        self.log(f"stage {stage}: {what}; {iterations} iterations, batch {s['batch_size']}"
                 f"{f' over {dist.world_size} processes' if dist.enabled else ''}, crop {crop}, "
                 f"lr {s['lr']:g}" + (f", capped at {cap:g} s" if cap else ""))
        bar = None
        if self.progress and dist.is_main:
            from tqdm.auto import tqdm

            bar = tqdm(total=iterations, initial=start, desc=f"stage {stage}", unit="it", dynamic_ncols=True,
                       file=sys.stderr, leave=True)
        log_every, ckpt_every = cfg["train"]["log_every"], cfg["train"]["checkpoint_every"]
        window: dict = {}
        window_n, window_t0 = 0, time.perf_counter()
        running = None
        stop = 0
        it = start
        t0 = time.perf_counter()
        batches = iter(loader)
        try:
            while True:
                try:
                    batch = next(batches)
                except StopIteration:
                    break
                except Exception:
                    # A data error (unreadable file, ...): keep the progress made so far. (With
                    # several processes the others are inside a collective; they time out.)
                    if not dist.enabled:
                        self.save(stage, it, False, stepper)
                        print(f"edgestereo train: data error in stage {stage} after iteration {it}; "
                              f"checkpoint saved to {self.ckpt} (fix the data, then --resume)",
                              file=sys.stderr, flush=True)
                    raise
                lr = stepper.schedule.apply()
                terms = stepper.step(batch)
                stepper.schedule.step()
                it += 1
                for k, v in terms.items():
                    window[k] = window.get(k, 0.0) + v
                window_n += 1
                running = terms["loss"] if running is None else 0.9 * running + 0.1 * terms["loss"]
                now = time.perf_counter()
                elapsed = stage_elapsed + now - t0
                local = 0
                if signals.signum is not None:
                    local = _STOP_SIGNAL + signals.signum
                elif self.stop_after is not None and (stage, it) == tuple(self.stop_after):
                    local = _STOP_ASKED
                elif cap is not None and elapsed >= cap and it < iterations:
                    local = _STOP_TIME
                stop = D.all_reduce_max(local, dist)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(f"loss {running:.3f} lr {lr:.2e} "
                                        f"{s['batch_size'] * window_n / max(now - window_t0, 1e-9):.1f} pairs/s")
                # Not on a signal or stop_after: a resumed run then logs the same rows as a straight one.
                if it % log_every == 0 or it == iterations or stop == _STOP_TIME:
                    names = sorted(window)
                    vec = torch.tensor([window[k] / window_n for k in names], dtype=torch.float64)
                    D.all_reduce_mean_([vec], dist)
                    row = dict(zip(names, vec.tolist()))
                    row.update(kind="train", stage=stage, iteration=it, step=self.step_offset(stage) + it, lr=lr,
                               pairs_per_s=s["batch_size"] * window_n / max(now - window_t0, 1e-9), wall_s=elapsed)
                    if dist.is_main:
                        self.csv.write(row)
                    window, window_n, window_t0 = {}, 0, time.perf_counter()
                self.elapsed[stage] = elapsed
                if stop:
                    break
                if it % ckpt_every == 0 and it < iterations:
                    self.save(stage, it, False, stepper)
        finally:
            if bar is not None:
                bar.close()
        self.elapsed[stage] = stage_elapsed + time.perf_counter() - t0
        if stop >= _STOP_SIGNAL or stop == _STOP_ASKED:
            self.save(stage, it, False, stepper)
            signum = stop - _STOP_SIGNAL if stop >= _STOP_SIGNAL else None
            why = f"{signal.Signals(signum).name} received" if signum else "stopped as asked (stop_after)"
            raise TrainingInterrupted(f"{why}: stage {stage} stopped after iteration {it} of {iterations}; "
                                      f"checkpoint saved to {self.ckpt}; continue with --resume",
                                      signum, stage, it, self.ckpt)
        self.done_iterations[stage] = it
        secs = self.elapsed[stage]
        res = {"iterations": it, "planned_iterations": iterations, "stopped_early": it < iterations,
               "seconds": secs, "pairs_per_s": s["batch_size"] * (it - start) / max(time.perf_counter() - t0, 1e-9),
               "final_loss": running, "edge_loss_in_stage3": edge_loss_on if stage == 3 else None}
        self.finish_stage(stage, res)

    def finish_stage(self, stage: int, res: dict) -> None:
        if self.constant is None:
            self.constant = mean_disparity(self.dataset("data.stereo"), self.cfg["data"]["constant_pairs"])
        if self.dist.is_main:
            res.update(evaluate(self.model, self.dataset("data.val"), self.constant, self.cfg))
        res = self._broadcast(res)
        self.results[stage] = res
        if self.dist.is_main:
            self.csv.write({"kind": "val", "stage": stage, "iteration": res["iterations"],
                            "step": self.step_offset(stage) + res["iterations"], "wall_s": res["seconds"],
                            **{k: res.get(k) for k in ("val_epe", "val_d3", "const_epe", "edge_ods")}})
        early = f" (time cap: {res['iterations']}/{res['planned_iterations']} iterations)" if res["stopped_early"] else ""
        edge = f", edge ODS {res['edge_ods']:.3f} OIS {res['edge_ois']:.3f}" if "edge_ods" in res else ""
        note = " (disparity branch not trained yet)" if stage == 1 else ""
        self.log(f"stage {stage} done in {res['seconds']:.1f} s{early}: validation EPE {res['val_epe']:.3f} px"
                 f"{note}, >3px {res['val_d3']:.1f} %{edge} on {res['val_pairs']} held-out pairs | constant "
                 f"prediction ({self.constant:.2f} px): EPE {res['const_epe']:.3f} px, >3px {res['const_d3']:.1f} %")
        self.save(stage, res["iterations"], True)

    def _broadcast(self, res: dict) -> dict:
        if not self.dist.enabled:
            return res
        import torch.distributed as dist

        box = [res]
        dist.broadcast_object_list(box, src=0)
        return box[0]

    # -- everything -----------------------------------------------------------------------
    def run(self, resume: bool, overwrite: bool, signals) -> dict:
        cfg, dist = self.cfg, self.dist
        state = None
        if resume:
            state = load_checkpoint(self.ckpt, expected_config=self.model_cfg)
            if state.get("state_version") != STATE_VERSION or "train_config" not in state:
                raise CheckpointError(f"{self.ckpt}: holds model weights but no training state to resume from")
            changed = [k for k in diff_configs(state["train_config"], cfg) if k not in RESUMABLE_CHANGES]
            if changed:
                raise ConfigError(f"--resume: the config differs from the checkpoint's in {', '.join(changed)}; "
                                  f"resume with the same settings (without --config the checkpoint's are used) "
                                  f"or train into a new output folder")
        elif self.ckpt.exists():
            if not is_checkpoint(self.ckpt):
                raise CheckpointError(f"{self.ckpt}: exists and is not a readable edgestereo checkpoint; "
                                      f"not overwriting it (move it away, or choose another output folder)")
            if not overwrite:
                raise CheckpointError(f"{self.ckpt}: a checkpoint exists; continue it with --resume, replace it "
                                      f"with --overwrite, or choose another output folder (-o)")
        if cfg["loss"]["smoothness"] == "edge_aware" and not self.model_cfg["use_edge"]:
            raise ConfigError("loss.smoothness: 'edge_aware' needs the edge branch (model.use_edge is false); "
                              "use charbonnier, second_order or none")
        seed = cfg["seed"]
        torch.manual_seed(seed)
        np.random.seed(seed)
        random.seed(seed)
        self.model = EdgeStereo(**self.model_cfg, ops=self.backend)
        scales = list(self.model.scales)
        if len(cfg["loss"]["weights_r"]) != len(scales):
            raise ConfigError(f"loss.weights_r: expected {len(scales)} weights for {self.model_cfg['pyramid']} "
                              f"(scales {scales}), got {len(cfg['loss']['weights_r'])}")
        if cfg["train"]["zero_init_residual"] and state is None:
            zero_init_residual(self.model)
        if cfg["train"]["constant_init_coarse"] and state is None:
            self.constant = mean_disparity(self.dataset("data.stereo"), cfg["data"]["constant_pairs"])
            constant_init_coarse(self.model, self.constant)
        position = (0, 0, True)  # (stage, iteration, stage done) reached so far
        if state is not None:
            self.model.load_state_dict(state["model"])
            self.results = {int(k): v for k, v in state["results"].items()}
            self.elapsed = {int(k): v for k, v in state["elapsed"].items()}
            self.done_iterations = {int(k): v for k, v in state["done_iterations"].items()}
            self.constant = state["constant"]
            position = (state["stage"], state["iteration"], state["stage_done"])
            _set_rng_state(state["rng"])
        if dist.is_main:
            self.out.mkdir(parents=True, exist_ok=True)
            (self.out / CONFIG_NAME).write_text(dump_config(cfg))

            def keep(row, pos=position):
                st, i = int(row["stage"]), int(row["iteration"])
                if row["kind"] == "val":
                    return st < pos[0] or (st == pos[0] and pos[2])
                return (st, i) <= pos[:2]

            self.csv = CsvLog(self.out / LOG_NAME, _columns(scales), keep if state is not None else None)
        D.barrier(dist)
        if state is not None:
            where = "done" if position[2] else f"iteration {position[1]}"
            self.log(f"resuming {self.ckpt}: stage {position[0]} {where}")
        for stage in STAGES:
            if stage < position[0] or (stage == position[0] and position[2]):
                continue
            if signals.signum is not None:  # during the previous stage's validation (checkpoint saved since)
                raise TrainingInterrupted(f"{signal.Signals(signals.signum).name} received between stages; "
                                          f"checkpoint saved to {self.ckpt}; continue with --resume",
                                          signals.signum, stage, 0, self.ckpt)
            iterations = cfg[f"stage{stage}"]["iterations"]
            skip = "no iterations" if iterations == 0 else None
            if stage == 1 and not self.model_cfg["use_edge"]:
                skip = "no edge branch (model.use_edge is false)"
            if skip:
                self.log(f"stage {stage}: skipped ({skip})")
                self.results[stage] = {"skipped": skip, "iterations": 0}
                self.done_iterations[stage] = 0
                continue
            start, rs = 0, None
            if stage == position[0] and not position[2]:
                start, rs = position[1], state
            self.run_stage(stage, start, rs, signals)
        return self.results


def train(config, output_dir, *, ops="native", progress=True, max_seconds_per_stage=None, resume=False,
          overwrite=False, stop_after=None) -> dict:
    """Trains the three stages (see the module docstring) into ``output_dir``.

    Args:
        config: a config dict (:func:`edgestereo.config.load_config`), or a path / shipped name.
        ops: "native" (our kernels; any the build lacks fall back to the reference), "reference".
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
    t0 = time.perf_counter()
    out = Path(output_dir)
    threads = torch.get_num_threads()
    dist = D.setup()
    try:
        if resume and config is None:
            config = load_checkpoint(out / CHECKPOINT_NAME)["train_config"]
        cfg = load_config(config) if isinstance(config, (str, os.PathLike)) else config
        if not isinstance(cfg, dict):
            raise ConfigError(f"config: expected a dict or a config file, got {type(cfg).__name__}")
        backend = resolve_ops(ops)
        if cfg["train"]["threads"] is not None:
            torch.set_num_threads(cfg["train"]["threads"])  # restored on return
        run = _Run(cfg, out, backend, progress, max_seconds_per_stage, stop_after, dist)
        with _Signals(verbose=dist.is_main) as signals:
            results = run.run(resume, overwrite, signals)
        fallbacks = getattr(backend, "fallbacks", [])
        if fallbacks:
            run.log(f"note: ops='native' used the pure-torch reference for {', '.join(fallbacks)} "
                    f"(not in this build of edgestereo_ops yet)")
        plot = out / PLOT_NAME
        summary = {"stages": results, "checkpoint": str(run.ckpt), "log_csv": str(out / LOG_NAME),
                   "plot": str(plot), "config": run.model_cfg, "constant_disparity": run.constant,
                   "ops": backend.name, "ops_reference_fallbacks": list(fallbacks),
                   "world_size": dist.world_size, "wall_seconds": time.perf_counter() - t0}
        if dist.is_main:
            plot_curves(out / LOG_NAME, plot)
            (out / SUMMARY_NAME).write_text(json.dumps(summary, indent=2, default=str))
            last = max((k for k in results if "val_epe" in results[k]), default=None)
            if last is not None:
                r = results[last]
                ratio = r["val_epe"] / r["const_epe"] if r["const_epe"] else math.nan
                run.log(f"done in {summary['wall_seconds']:.0f} s: validation EPE {r['val_epe']:.3f} px vs "
                        f"{r['const_epe']:.3f} px for a constant prediction ({ratio:.0%} of it); "
                        f"checkpoint {run.ckpt}, log {out / LOG_NAME}, curves {plot}")
        D.barrier(dist)
        return {**summary, "summary": str(out / SUMMARY_NAME), "train_config": cfg, "model": run.model}
    finally:
        torch.set_num_threads(threads)
        D.teardown(dist)


# ----------------------------------------------------------------------------- command line

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-c", "--config", default=None, metavar="NAME|FILE",
                        help="a YAML config file or a shipped config (paper, tiny_synthetic); default "
                             "tiny_synthetic, or with --resume the checkpoint's own")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value (YAML syntax), e.g. --set stage2.lr=0.01 "
                             "--set data.crop=[64,128]; repeatable")
    parser.add_argument("-o", "--output", default=None, metavar="DIR",
                        help="output folder for the checkpoint, CSV log, plot (default runs/<config name>)")
    parser.add_argument("--resume", action="store_true", help="continue DIR/checkpoint.pt where it stopped")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing checkpoint in DIR")
    parser.add_argument("--ops", choices=BACKENDS, default="native",
                        help="op backend: our native kernels (default) or the pure-torch reference")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--max-seconds-per-stage", type=float, default=None, metavar="S",
                        help="wall-clock cap per stage (iteration counts are the reproducible cap)")
    parser.add_argument("--stop-after", default=None, metavar="STAGE:ITER",
                        help="stop after that iteration of that stage, saving a checkpoint (resume later)")
    parser.add_argument("--print-config", action="store_true", help="print the resolved config and exit")


def _stop_after(text):
    if text is None:
        return None
    try:
        stage, it = (int(x) for x in text.split(":"))
    except ValueError:
        raise ConfigError(f"--stop-after: expected STAGE:ITERATION, e.g. 2:100, got {text!r}") from None
    if stage not in STAGES or it < 1:
        raise ConfigError(f"--stop-after: expected a stage in 1..3 and an iteration >= 1, got {text!r}")
    return stage, it


def run(args: argparse.Namespace) -> int:
    try:
        stop_after = _stop_after(args.stop_after)
        name = args.config
        if name is None and args.resume and not args.overrides:
            config = None  # the checkpoint's own config
        else:
            config = load_config(name or "tiny_synthetic", args.overrides)
        if args.print_config:
            print(dump_config(config if config is not None else load_config("tiny_synthetic")), end="")
            return 0
        output = args.output or os.path.join("runs", Path(name or "tiny_synthetic").stem)
        train(config, output, ops=args.ops, progress=not args.no_progress,
              max_seconds_per_stage=args.max_seconds_per_stage, resume=args.resume, overwrite=args.overwrite,
              stop_after=stop_after)
        return 0
    except TrainingInterrupted as e:
        print(f"edgestereo train: {e}", file=sys.stderr, flush=True)
        return 0 if e.signum is None else 128 + e.signum
    except (ConfigError, CheckpointError, ImportError) as e:
        print(f"edgestereo train: error: {e}", file=sys.stderr, flush=True)
        return 2


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m edgestereo.train",
                                     description=(__doc__ or "").strip().splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
