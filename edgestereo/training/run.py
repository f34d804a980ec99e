"""The run: each stage's set-up, its loop, its end (validation, checkpoint), and the
three stages in order, resumable from a checkpoint (see :mod:`edgestereo.train`)."""
from __future__ import annotations

import random
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from .. import distributed as D
from ..checkpoint import CheckpointError, check_config, is_checkpoint, load_checkpoint, save_checkpoint
from ..config import ConfigError, diff_configs, dump_config, load_config, model_config
from ..model import EdgeStereo
from .data import StageBatches, build_dataset, stage_loader
from .log import CsvLog, RunEstimate, columns, tensorboard_log
from .stages import Stepper, constant_init_coarse, set_stage_mode, zero_init_residual
from .state import StopReason, agree_on_stop, rng_state, set_rng_state
from .validation import evaluate, mean_disparity

STAGES = (1, 2, 3)
CHECKPOINT_NAME, LOG_NAME, PLOT_NAME = "checkpoint.pt", "train_log.csv", "training_curves.png"
CONFIG_NAME, SUMMARY_NAME = "config.yaml", "summary.json"
BEST_NAME, TENSORBOARD_DIR = "checkpoint_best.pt", "tensorboard"


def stage_checkpoint_name(stage: int) -> str:
    """The checkpoint kept at the end of ``stage`` (the whole state then, resumable)."""
    return f"checkpoint_stage{stage}.pt"


CHECKPOINT_NAMES = (CHECKPOINT_NAME, BEST_NAME, *(stage_checkpoint_name(k) for k in STAGES))
STATE_VERSION = 1
# Config keys that may differ when resuming (they change neither the data stream nor the maths).
RESUMABLE_CHANGES = {"data.workers", "train.log_every", "train.checkpoint_every", "train.micro_batches", "train.threads",
                     "stage1.max_seconds", "stage2.max_seconds", "stage3.max_seconds"}


class TrainingInterrupted(Exception):
    """Training stopped on a signal or at ``stop_after``, after saving a checkpoint."""

    def __init__(self, message: str, signum: int | None, stage: int, iteration: int, checkpoint: Path):
        super().__init__(message)
        self.signum, self.stage, self.iteration, self.checkpoint = signum, stage, iteration, checkpoint


@dataclass
class Stage:
    """One stage, set up: its config section ``s``, where it starts, its data and stepper."""

    number: int
    s: dict
    start: int
    loader: DataLoader
    stepper: Stepper
    edge_loss_on: bool
    cap: float | None  # wall-clock cap in seconds
    elapsed_before: float  # seconds spent in this stage before a resume

    @property
    def iterations(self) -> int:
        return self.s["iterations"]


@dataclass
class Window:
    """The loss terms of the steps since the last log row, and how fast they went."""

    sums: dict = field(default_factory=dict)
    n: int = 0
    t0: float = field(default_factory=time.perf_counter)

    def add(self, terms: dict) -> None:
        for k, v in terms.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.n += 1

    def pairs_per_s(self, batch_size: int, now: float) -> float:
        return batch_size * self.n / max(now - self.t0, 1e-9)


class Run:
    """One training run into ``out`` (the arguments of :func:`edgestereo.train.train`)."""

    def __init__(self, cfg, out: Path, ops: str, progress, max_seconds, stop_after, dist):
        self.cfg, self.out, self.ops, self.progress = cfg, out, ops, progress
        self.max_seconds, self.stop_after, self.dist = max_seconds, stop_after, dist
        self.ckpt = out / CHECKPOINT_NAME
        self.init_from = cfg["train"]["init_from"]
        self.model_cfg = model_config(cfg, self._init_state()["config"] if self.init_from else None)
        self.results: dict = {}
        self.elapsed: dict = {}
        self.done_iterations: dict = {}
        self.constant = None
        self.best: dict | None = None  # the best validation so far (stages 2-3): val_epe, stage, iteration
        self.logs: list = []  # CsvLog (rank 0), and a TensorBoard log with train.tensorboard
        self._datasets: dict = {}
        self._samplers: dict = {}

    def _init_state(self) -> dict:
        """The ``train.init_from`` checkpoint (read once)."""
        if not hasattr(self, "_init"):
            try:
                self._init = load_checkpoint(self.init_from)
            except CheckpointError as e:
                raise CheckpointError(f"--init-from: {e}") from None
        return self._init

    def log(self, msg: str) -> None:
        if self.dist.is_main:
            print(msg, flush=True)

    def dataset(self, key: str):
        if key not in self._datasets:
            section = key.split(".")[1]
            self._datasets[key] = build_dataset(self.cfg["data"][section], key)
        return self._datasets[key]

    # -- checkpointing ----------------------------------------------------------------------
    def state(self, stage, iteration, stage_done, stepper=None) -> dict:
        return {
            "config": self.model_cfg, "model": self.model.state_dict(), "state_version": STATE_VERSION,
            "train_config": self.cfg, "stage": stage, "iteration": iteration, "stage_done": stage_done,
            "optimizer": None if stepper is None else stepper.optimizer.state_dict(),
            "schedule": None if stepper is None else stepper.schedule.state_dict(),
            "rng": rng_state(), "data_state": self._data_state(stage, iteration), "results": self.results,
            "elapsed": self.elapsed, "done_iterations": self.done_iterations, "constant": self.constant,
            "world_size": self.dist.world_size, "ops": self.ops, "best": self.best,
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

    # -- one stage: set-up ------------------------------------------------------------------
    def setup_stage(self, stage: int, start: int, resume_state) -> Stage:
        cfg, dist = self.cfg, self.dist
        s = cfg[f"stage{stage}"]
        data = self.dataset("data.edge" if stage == 1 else "data.stereo")
        first = data[0]
        keys = ["image", "edge"] if stage == 1 else ["left", "right", "disparity", "valid"]
        edge_loss_on = (stage == 3 and self.model.edge is not None and "edge" in first
                        and cfg["stage3"]["edge_loss_weight"] > 0)
        if edge_loss_on:
            keys.append("edge")
        size = tuple(first[keys[0]].shape[-2:])
        sampler = StageBatches(len(data), s["batch_size"], cfg["seed"], stage, start, s["iterations"],
                               dist.rank, dist.world_size)
        self._samplers[stage] = sampler
        if (s["batch_size"] // dist.world_size) % cfg["train"]["micro_batches"]:
            raise ConfigError(f"train.micro_batches: {cfg['train']['micro_batches']} does not divide the "
                              f"per-process batch {s['batch_size'] // dist.world_size} of stage {stage}")
        loader = stage_loader(data, sampler, cfg, stage, keys, size)
        params = set_stage_mode(self.model, stage, self.freeze[stage])
        stepper = Stepper(self.model, stage, cfg, self.ops, dist, params, edge_loss_on)
        if resume_state is not None:
            stepper.optimizer.load_state_dict(resume_state["optimizer"])
            stepper.schedule.load_state_dict(resume_state["schedule"])
        stepper.schedule.iteration = start
        cap = min([c for c in (s["max_seconds"], self.max_seconds) if c is not None], default=None)
        return Stage(stage, s, start, loader, stepper, edge_loss_on, cap, self.elapsed.get(stage, 0.0))

    def describe(self, st: Stage) -> str:
        """The stage's first log line: what it trains, how long, on what."""
        s, frozen = st.s, self.freeze[st.number]
        no_edge = self.model.edge is None
        what = {1: "edge branch (edge loss)",
                2: "disparity branch" + ("" if no_edge else " (edge branch frozen)"),
                3: ("disparity branch (no edge branch)" if no_edge else "edge + disparity branches")
                + (", + edge loss" if st.edge_loss_on else "")}[st.number]
        what += f"; stem {'frozen' if frozen else 'trained'} ({self.stem_source(st.number)})"
        if s["optimizer"] != "sgd":
            what += f", {s['optimizer']}"
        crop = s["crop"] or self.cfg["data"]["crop"]
        schedule = (f"poly {s['power']:g}" if s["schedule"] == "poly"
                    else f"step x{s['gamma']:g} every {s['step_size']}")
        micro = self.cfg["train"]["micro_batches"]
        return (f"stage {st.number}: {what}; {st.iterations} iterations, batch {s['batch_size']}"
                f"{f' over {self.dist.world_size} processes' if self.dist.enabled else ''}"
                f"{f' in {micro} micro-batches' if micro > 1 else ''}, "
                f"crop {crop}, lr {s['lr']:g} ({schedule})" + (f", capped at {st.cap:g} s" if st.cap else ""))

    # -- the shared stem: where its weights come from, when it is frozen -----------------
    def stem_source(self, stage: int, freeze: dict | None = None) -> str:
        """Where the stem's weights come from when ``stage`` starts (``freeze``: the stages before
        it, default the plan)."""
        freeze = self.freeze if freeze is None else freeze
        if self.init_from:
            return f"weights of {self.init_from}"
        if self.cfg["model"]["pretrained_stem"]:
            return f"ImageNet ResNet-50 {self.cfg['model']['pretrained_stem']}"
        earlier = [k for k in STAGES if k < stage and self.skip_reason(k) is None and not freeze[k]]
        return f"trained in stage {earlier[-1]}" if earlier else "random initialisation"

    def plan_freezing(self) -> dict:
        """``{stage: stem frozen}``. ``freeze_stem: auto`` freezes the stem once it holds trained
        weights (ImageNet, --init-from, or an earlier stage of this run) and trains it while it
        is random; ``true`` on a random stem is an error (it would stay random for good)."""
        plan = {}
        for k in STAGES:
            trained = self.stem_source(k, plan) != "random initialisation"
            setting = self.cfg[f"stage{k}"]["freeze_stem"]
            if setting is True and not trained and self.skip_reason(k) is None:
                raise ConfigError(f"stage{k}.freeze_stem: true, but the stem is randomly initialised at stage {k} "
                                  f"(no model.pretrained_stem, no --init-from, no earlier stage training it); "
                                  f"it would stay random. Give ImageNet weights or use freeze_stem: auto")
            plan[k] = trained if setting == "auto" else setting
        return plan

    def progress_bar(self, st: Stage):
        if not (self.progress and self.dist.is_main):
            return None
        from tqdm.auto import tqdm

        return tqdm(total=st.iterations, initial=st.start, desc=f"stage {st.number}", unit="it",
                    dynamic_ncols=True, file=sys.stderr, leave=True)

    # -- one stage: the loop ------------------------------------------------------------------
    def next_batch(self, st: Stage, batches, it: int):
        """The next batch, or None at the end; on a data error, first saves the progress made."""
        try:
            return next(batches)
        except StopIteration:
            return None
        except Exception:
            # An unreadable file, ...: keep the progress made so far. (With several
            # processes the others are inside a collective; they time out.)
            if not self.dist.enabled:
                self.save(st.number, it, False, st.stepper)
                print(f"edgestereo train: data error in stage {st.number} after iteration {it}; "
                      f"checkpoint saved to {self.ckpt} (fix the data, then --resume)",
                      file=sys.stderr, flush=True)
            raise

    def stop_reason(self, st: Stage, it: int, elapsed: float, signals) -> tuple[StopReason, int | None]:
        """Why this process would stop after iteration ``it``, agreed over all processes."""
        reason = StopReason.NONE
        if signals.signum is not None:
            reason = StopReason.SIGNAL
        elif self.stop_after is not None and (st.number, it) == tuple(self.stop_after):
            reason = StopReason.STOP_AFTER
        elif st.cap is not None and elapsed >= st.cap and it < st.iterations:
            reason = StopReason.TIME_CAP
        return agree_on_stop(reason, signals.signum if reason is StopReason.SIGNAL else None, self.dist)

    def log_row(self, st: Stage, window: Window, it: int, lr: float, elapsed: float, now: float) -> None:
        """One ``train`` row of the CSV log: the window's mean terms over all processes."""
        names = sorted(window.sums)
        vec = torch.tensor([window.sums[k] / window.n for k in names], dtype=torch.float64)
        D.all_reduce_mean_([vec], self.dist)
        row = dict(zip(names, vec.tolist()))
        row.update(kind="train", stage=st.number, iteration=it, step=self.step_offset(st.number) + it, lr=lr,
                   pairs_per_s=window.pairs_per_s(st.s["batch_size"], now), wall_s=elapsed)
        self.write_row(row)

    def write_row(self, row: dict) -> None:
        """One row of every log (the CSV, TensorBoard), on rank 0."""
        if self.dist.is_main:
            for log in self.logs:
                log.write(row)

    def loop(self, st: Stage, signals, t0: float):
        """Steps from ``st.start`` to the end of the stage or a stop; returns
        ``(iteration reached, running loss, stop reason, signal number)``."""
        log_every, ckpt_every = self.cfg["train"]["log_every"], self.cfg["train"]["checkpoint_every"]
        window, running, it = Window(), None, st.start
        reason, signum = StopReason.NONE, None
        bar = self.progress_bar(st)
        estimate = RunEstimate(st.start, st.iterations)
        every = self.cfg["val"]["every"]
        batches = iter(st.loader)
        try:
            while (batch := self.next_batch(st, batches, it)) is not None:
                lr = st.stepper.schedule.apply()
                terms = st.stepper.step(batch)
                st.stepper.schedule.step()
                it += 1
                window.add(terms)
                running = terms["loss"] if running is None else 0.9 * running + 0.1 * terms["loss"]
                now = time.perf_counter()
                elapsed = st.elapsed_before + now - t0
                reason, signum = self.stop_reason(st, it, elapsed, signals)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(f"loss {running:.3f} lr {lr:.2e} "
                                        f"{window.pairs_per_s(st.s['batch_size'], now):.1f} pairs/s")
                # Not on a signal or stop_after: a resumed run then logs the same rows as a straight one.
                if it % log_every == 0 or it == st.iterations or reason is StopReason.TIME_CAP:
                    self.log_row(st, window, it, lr, elapsed, now)
                    window = Window()
                if estimate.add(it, now):
                    self.say(f"stage {st.number}: {estimate.describe(st.cap, st.elapsed_before + now - t0)}", bar)
                # Also on a signal or stop_after (a resumed run then logs the same rows); not where
                # the stage ends (its end validates).
                if every and it % every == 0 and it < st.iterations and reason is not StopReason.TIME_CAP:
                    self.validate(st.number, it, "val_step", bar)
                self.elapsed[st.number] = elapsed
                if reason is not StopReason.NONE:
                    break
                if it % ckpt_every == 0 and it < st.iterations:
                    self.save(st.number, it, False, st.stepper)
        finally:
            if bar is not None:
                bar.close()
        return it, running, reason, signum

    # -- one stage: its end ---------------------------------------------------------------------
    def run_stage(self, stage: int, start: int, resume_state, signals) -> None:
        st = self.setup_stage(stage, start, resume_state)
        self.log(self.describe(st))
        t0 = time.perf_counter()
        it, running, reason, signum = self.loop(st, signals, t0)
        self.elapsed[stage] = st.elapsed_before + time.perf_counter() - t0
        if reason.interrupts:
            self.save(stage, it, False, st.stepper)
            why = f"{signal.Signals(signum).name} received" if signum else "stopped as asked (stop_after)"
            raise TrainingInterrupted(f"{why}: stage {stage} stopped after iteration {it} of {st.iterations}; "
                                      f"checkpoint saved to {self.ckpt}; continue with --resume",
                                      signum, stage, it, self.ckpt)
        self.done_iterations[stage] = it
        res = {"iterations": it, "planned_iterations": st.iterations, "stopped_early": it < st.iterations,
               "seconds": self.elapsed[stage],
               "pairs_per_s": st.s["batch_size"] * (it - start) / max(time.perf_counter() - t0, 1e-9),
               "final_loss": running, "edge_loss_in_stage3": st.edge_loss_on if stage == 3 else None}
        self.finish_stage(stage, res)

    def say(self, msg: str, bar=None) -> None:
        """A log line on rank 0, above the progress bar if one is drawn."""
        if not self.dist.is_main:
            return
        if bar is not None:
            bar.write(msg, file=sys.stdout)
        else:
            print(msg, flush=True)

    def validate(self, stage: int, iteration: int, kind: str, bar=None) -> dict:
        """Validation on rank 0 (shared with every rank): its log row, its line and, in stages
        2-3, ``checkpoint_best.pt`` when the EPE is the best so far. ``kind``: "val" (a stage's
        end) or "val_step" (every ``val.every`` iterations)."""
        if self.constant is None:
            self.constant = mean_disparity(self.dataset("data.stereo"), self.cfg["data"]["constant_pairs"])
        res = evaluate(self.model, self.dataset("data.val"), self.constant, self.cfg) if self.dist.is_main else {}
        res = self._broadcast(res)
        self.write_row({"kind": kind, "stage": stage, "iteration": iteration,
                        "step": self.step_offset(stage) + iteration, "wall_s": self.elapsed.get(stage),
                        **{k: res.get(k) for k in ("val_epe", "val_d3", "const_epe", "edge_ods")}})
        if kind == "val_step":
            self.say(f"stage {stage} iteration {iteration}: validation EPE {res['val_epe']:.3f} px, "
                     f">3px {res['val_d3']:.1f} % (constant: {res['const_epe']:.3f} px)", bar)
        if stage > 1 and (self.best is None or res["val_epe"] < self.best["val_epe"]):
            self.best = {"val_epe": res["val_epe"], "stage": stage, "iteration": iteration}
            if self.dist.is_main:  # weights only: predict / evaluate read it
                save_checkpoint(self.out / BEST_NAME, {"config": self.model_cfg, "model": self.model.state_dict(),
                                                       "train_config": self.cfg, "best": self.best,
                                                       "validation": res})
        return res

    def finish_stage(self, stage: int, res: dict) -> None:
        res.update(self.validate(stage, res["iterations"], "val"))
        self.results[stage] = res
        early = f" (time cap: {res['iterations']}/{res['planned_iterations']} iterations)" if res["stopped_early"] else ""
        edge = f", edge ODS {res['edge_ods']:.3f} OIS {res['edge_ois']:.3f}" if "edge_ods" in res else ""
        note = " (disparity branch not trained yet)" if stage == 1 else ""
        self.log(f"stage {stage} done in {res['seconds']:.1f} s{early}: validation EPE {res['val_epe']:.3f} px"
                 f"{note}, >3px {res['val_d3']:.1f} %{edge} on {res['val_pairs']} held-out pairs | constant "
                 f"prediction ({self.constant:.2f} px): EPE {res['const_epe']:.3f} px, >3px {res['const_d3']:.1f} %")
        self.save(stage, res["iterations"], True)
        if self.dist.is_main:  # the stage's weights stay when the next stage trains on
            save_checkpoint(self.out / stage_checkpoint_name(stage), self.state(stage, res["iterations"], True))

    def _broadcast(self, res: dict) -> dict:
        if not self.dist.enabled:
            return res
        import torch.distributed as dist

        box = [res]
        dist.broadcast_object_list(box, src=0)
        return box[0]

    # -- the whole run ----------------------------------------------------------------------------
    def resume_state(self, resume: bool, overwrite: bool) -> dict | None:
        """The checkpoint to continue (``resume``), after checking it may be; else None, after
        checking that no checkpoint would be overwritten without ``overwrite``."""
        if resume:
            state = load_checkpoint(self.ckpt, expected_config=self.model_cfg)
            if state.get("state_version") != STATE_VERSION or "train_config" not in state:
                raise CheckpointError(f"{self.ckpt}: holds model weights but no training state to resume from")
            # Merged over today's defaults: a key added since the checkpoint was written is no change.
            changed = [k for k in diff_configs(load_config(state["train_config"]), self.cfg)
                       if k not in RESUMABLE_CHANGES]
            if changed:
                raise ConfigError(f"--resume: the config differs from the checkpoint's in {', '.join(changed)}; "
                                  f"resume with the same settings (without --config the checkpoint's are used) "
                                  f"or train into a new output folder")
            return state
        for path in (self.out / name for name in CHECKPOINT_NAMES):
            if not path.exists():
                continue
            if not is_checkpoint(path):
                raise CheckpointError(f"{path}: exists and is not a readable edgestereo checkpoint; "
                                      f"not overwriting it (move it away, or choose another output folder)")
            if not overwrite:
                raise CheckpointError(f"{path}: a checkpoint exists; continue it with --resume, replace it "
                                      f"with --overwrite, or choose another output folder (-o)")
        if self.dist.is_main and overwrite:  # none of the previous run's checkpoints may pass for this one's
            for path in (self.out / name for name in CHECKPOINT_NAMES[1:]):
                path.unlink(missing_ok=True)
        return None

    def build_model(self, state: dict | None) -> tuple:
        """The seeded model, initialised or restored from ``state``; returns the position
        ``(stage, iteration, stage done)`` reached so far."""
        cfg = self.cfg
        if cfg["loss"]["smoothness"] == "edge_aware" and not self.model_cfg["use_edge"]:
            raise ConfigError("loss.smoothness: 'edge_aware' needs the edge branch (model.use_edge is false); "
                              "use charbonnier, second_order or none")
        seed = cfg["seed"]
        torch.manual_seed(seed)
        np.random.seed(seed)
        random.seed(seed)
        self.model = EdgeStereo(**self.model_cfg, ops=self.ops)
        names = list(self.model.output_names)
        for key in ("weights_r", "weights_sm"):
            if len(cfg["loss"][key]) != len(names):
                raise ConfigError(f"loss.{key}: expected {len(names)} weights for {self.model_cfg['pyramid']} "
                                  f"(outputs {names}, coarse to fine), got {len(cfg['loss'][key])}")
        self.freeze = self.plan_freezing()
        if state is None:
            self.initialise()
            return (0, 0, True)
        self.model.load_state_dict(state["model"])
        self.results = {int(k): v for k, v in state["results"].items()}
        self.elapsed = {int(k): v for k, v in state["elapsed"].items()}
        self.done_iterations = {int(k): v for k, v in state["done_iterations"].items()}
        self.constant = state["constant"]
        self.best = state.get("best")
        set_rng_state(state["rng"])
        return (state["stage"], state["iteration"], state["stage_done"])

    def initialise(self) -> None:
        """A new run's weights: the --init-from checkpoint's, else the ImageNet stem (when
        given) and the optional initialisations of the heads."""
        cfg = self.cfg
        if self.init_from:
            try:
                check_config(self.init_from, self._init_state()["config"], self.model_cfg)
            except CheckpointError as e:
                raise CheckpointError(f"--init-from: {e}; leave those model keys null (they then follow the "
                                      f"checkpoint) or start from a checkpoint of this model") from None
            self.model.load_state_dict(self._init_state()["model"])
            self.log(f"weights from {self.init_from} (train.init_from; optimizer, schedule and stages are this config's)")
            skipped = [k for k in ("zero_init_residual", "constant_init_coarse") if cfg["train"][k]]
            if skipped:
                self.log(f"train.{' and train.'.join(skipped)}: not applied (they would overwrite the loaded weights)")
            return
        if cfg["model"]["pretrained_stem"]:
            from ..model.imagenet import PretrainedError, load_resnet50

            try:
                report = load_resnet50(self.model, cfg["model"]["pretrained_stem"])
            except PretrainedError as e:
                raise ConfigError(f"model.pretrained_stem: {e}") from None
            self.log(f"model.pretrained_stem: {len(report['loaded'])} tensors of a {report['layout']}-layout "
                     f"ResNet-50 into the stem and the edge backbone; {len(report['unused'])} unused (layer4, fc, ...)")
        if cfg["train"]["zero_init_residual"]:
            zero_init_residual(self.model)
        if cfg["train"]["constant_init_coarse"]:
            self.constant = mean_disparity(self.dataset("data.stereo"), cfg["data"]["constant_pairs"])
            constant_init_coarse(self.model, self.constant)

    def open_log(self, position: tuple, resumed: bool) -> None:
        """The output folder, its config.yaml and the CSV log (on resume, without the rows
        logged after the checkpoint)."""
        if self.dist.is_main:
            self.out.mkdir(parents=True, exist_ok=True)
            (self.out / CONFIG_NAME).write_text(dump_config(self.cfg))

            def keep(row, pos=position):
                st, i = int(row["stage"]), int(row["iteration"])
                if row["kind"] == "val":
                    return st < pos[0] or (st == pos[0] and pos[2])
                return (st, i) <= pos[:2]  # train and val_step rows

            self.logs = [CsvLog(self.out / LOG_NAME, columns(list(self.model.output_names)), keep if resumed else None)]
            if self.cfg["train"]["tensorboard"]:
                self.logs.append(tensorboard_log(self.out / TENSORBOARD_DIR))
        D.barrier(self.dist)
        if resumed:
            where = "done" if position[2] else f"iteration {position[1]}"
            self.log(f"resuming {self.ckpt}: stage {position[0]} {where}")

    def skip_reason(self, stage: int) -> str | None:
        if stage == 1 and not self.model_cfg["use_edge"]:
            return "no edge branch (model.use_edge is false)"
        if self.cfg[f"stage{stage}"]["iterations"] == 0:
            return "no iterations"
        return None

    def run(self, resume: bool, overwrite: bool, signals) -> dict:
        state = self.resume_state(resume, overwrite)
        position = self.build_model(state)
        self.open_log(position, state is not None)
        try:
            return self.run_stages(position, state, signals)
        finally:
            for log in self.logs:
                log.close()

    def run_stages(self, position: tuple, state: dict | None, signals) -> dict:
        for stage in STAGES:
            if stage < position[0] or (stage == position[0] and position[2]):
                continue
            if signals.signum is not None:  # during the previous stage's validation (checkpoint saved since)
                raise TrainingInterrupted(f"{signal.Signals(signals.signum).name} received between stages; "
                                          f"checkpoint saved to {self.ckpt}; continue with --resume",
                                          signals.signum, stage, 0, self.ckpt)
            skip = self.skip_reason(stage)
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
