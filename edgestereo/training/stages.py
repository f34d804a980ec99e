"""What each stage trains: the trained and frozen parts of the model, their modes, the
initialisations, the optimizer, and one optimisation step (:class:`Stepper`)."""
from __future__ import annotations

import contextlib

import torch
import torch.nn as nn

from .. import distributed as D
from ..config import ConfigError
from ..losses import DisparityLoss, EdgeLoss, VolumeLoss
from ..model import EdgeStereo
from ..schedule import make_schedule


def stage_parts(model: EdgeStereo, stage: int, freeze_stem: bool = True) -> tuple[list[nn.Module], list[nn.Module]]:
    """(trained modules, frozen modules) of ``stage``: 1 the edge branch, 2 the disparity branch,
    3 both; the shared stem with them unless ``freeze_stem`` (the paper freezes its ImageNet
    stem in all three stages; see :meth:`edgestereo.training.run.Run.stem_frozen`)."""
    stem, edge, disp = model.stem_modules(), model.edge_modules(), model.disparity_modules()
    if stage == 1:
        return (edge, stem + disp) if freeze_stem else (stem + edge, disp)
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
    convs = [getattr(getattr(model, f"rp{s}"), f"disp_res_{s}")[0] for s in model.residual_scales]
    if model.cascade is not None:
        convs.append(model.cascade.casc_res[0])  # cascade: the cascaded network starts as the identity
    for conv in convs:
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
    constant instead of from noise (or, with ``coarse_prior``, from the soft argmax alone)."""
    s0 = model.scales[0]
    conv = getattr(model.decoder, f"disp_{s0}")[0]
    nn.init.zeros_(conv.weight)
    # With ``coarse_prior`` the head is a residual over the volume's soft argmax: it starts at 0.
    nn.init.constant_(conv.bias, 0.0 if model.config.get("coarse_prior") else float(disparity) / s0)


def _train_mode_bn(model: nn.Module) -> list[nn.Module]:
    return [m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm) and m.training
            and m.track_running_stats]


class EdgeForward(nn.Module):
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


class Stepper:
    """One optimisation step over a process's share of the global batch, in micro-batches."""

    def __init__(self, model, stage, cfg, ops: str, dist: D.DistInfo, params, edge_loss_on: bool):
        self.model, self.stage, self.dist = model, stage, dist
        s = cfg[f"stage{stage}"]
        self.optimizer = make_optimizer(params, s)
        self.schedule = make_schedule(self.optimizer, s)
        module = EdgeForward(model) if stage == 1 else model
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
            self.disp_loss = DisparityLoss(L["weights_r"], L["weights_sm"], L["beta"], L["smoothness"], ops=ops,
                                           charbonnier_alpha=L["charbonnier_alpha"],
                                           charbonnier_eps=L["charbonnier_eps"],
                                           second_order_beta=L["second_order_beta"])
        # [ours] the cost-volume cross-entropy (losses.VolumeLoss), in the stages that train matching.
        self.volume_weight = L["volume_weight"] if stage > 1 else 0.0
        self.volume_loss = VolumeLoss(L["volume_temperature"]) if self.volume_weight > 0 else None
        self.edge_weight = cfg["stage3"]["edge_loss_weight"] if stage == 3 and edge_loss_on else 0.0
        self.params, self.clip = params, s["clip_grad_norm"]

    def _loss(self, mb):
        if self.stage == 1:
            out = self.net(mb["image"])
            loss, t = self.edge_loss(out, mb["edge"])
            terms = {"edge_loss": t["edge_loss"], "edge_fuse": t["edge_fuse"]}
        else:
            out = self.net(mb["left"], mb["right"], return_volume=self.volume_loss is not None)
            loss, terms = self.disp_loss(out, mb["disparity"], mb["valid"], image=mb["left"],
                                         names=self.model.output_names)
            if self.volume_loss is not None:
                vl = self.volume_loss(out["cost_volume"], mb["disparity"], mb["valid"])
                loss = loss + self.volume_weight * vl
                terms["volume_ce"] = vl.detach()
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

