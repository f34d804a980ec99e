"""Training: config files and overrides, the poly schedule, the data stream, stage freezing, the
three-stage loop end to end, exact resume, checkpoint refusals, signals, and DDP equivalence.

Every run here is tiny (32 x 64 scenes, a handful of iterations) so the file stays quick; the
acceptance run (tiny_synthetic, minutes) is the README's command, not a test.
"""
from __future__ import annotations

import copy
import csv
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from edgestereo.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from edgestereo.config import DEFAULTS, ConfigError, load_config, model_config, validate
from edgestereo.model import EdgeStereo
from edgestereo.schedule import PolySchedule, StepSchedule, make_schedule, poly_lr, step_lr
from edgestereo.train import (CHECKPOINT_NAME, LOG_NAME, PLOT_NAME, StageBatches, TrainingInterrupted,
                              Stepper, main, set_stage_mode, stage_parts, train)
from edgestereo import distributed as D

from conftest import num_threads

REPO = Path(__file__).resolve().parents[1]


def _scenes(length, seed):
    return (f"{{name: synthetic, length: {length}, height: 32, width: 64, seed: {seed}, "
            f"disparity_range: [1.0, 12.0], num_objects: [1, 2]}}")


def small_config(*overrides) -> dict:
    """Three short stages on 32 x 64 scenes with the real augmentation (crop, scale, colour)."""
    return load_config("tiny_synthetic", [
        f"data.stereo={_scenes(12, 1)}", f"data.edge={_scenes(12, 1)}", f"data.val={_scenes(2, 2)}",
        "data.crop=[24,48]", "stage1.crop=null", "data.scale_range=[0.8,1.2]", "data.constant_pairs=4", "model.max_disp=8",
        "stage1.iterations=3", "stage1.batch_size=2", "stage2.iterations=4", "stage2.batch_size=2",
        "stage3.iterations=3", "stage3.batch_size=2", "train.log_every=1", "train.checkpoint_every=2",
        "val.batch_size=2", "val.edge_thresholds=5", *overrides])


def assert_same_weights(a: dict, b: dict, exact=True, **tol):
    assert a.keys() == b.keys()
    for k in a:
        if exact:
            assert torch.equal(a[k], b[k]), f"{k} differs (max |diff| {(a[k].double() - b[k].double()).abs().max()})"
        else:
            torch.testing.assert_close(a[k], b[k], msg=lambda m, k=k: f"{k}: {m}", **tol)


def csv_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ----------------------------------------------------------------------------- config

def test_paper_yaml_is_the_defaults():
    assert load_config("paper") == validate(copy.deepcopy(DEFAULTS))
    cfg = load_config(None)
    assert cfg["stage2"]["momentum"] == 0.9 and cfg["stage2"]["power"] == 0.9
    assert cfg["data"]["crop"] == [321, 513] and cfg["data"]["scale_range"] == [0.5, 2.0]
    assert cfg["loss"]["weights_r"] == [0.6, 0.8, 1.0] and cfg["loss"]["weights_sm"] == [0.06, 0.08, 0.1]
    assert cfg["loss"]["volume_weight"] == 0.0  # the cost-volume loss is ours: off in the paper's recipe
    assert model_config(cfg) == dict(pyramid="RP_4", max_disp=96, use_edge=True, width=1.0, blocks=[3, 4, 6, 3],
                                     embed_edge=True, stem="deep", input_norm="none", head_relu=True, corr_norm="none",
                                     coarse_prior=False)


def test_paper_yaml_is_the_papers_recipe():
    """The values of "Implementation Details", stage by stage (the paper's numbers, typed in here
    from the paper, not read back from the file)."""
    cfg = load_config("paper")
    s1, s2, s3 = cfg["stage1"], cfg["stage2"], cfg["stage3"]
    assert (s1["batch_size"], s1["lr"], s1["momentum"], s1["weight_decay"], s1["iterations"]) == (16, 0.01, 0.9, 2e-4, 40000)
    assert (s1["schedule"], s1["step_size"], s1["gamma"], s1["crop"]) == ("step", 10000, 0.1, [513, 513])
    assert not s1["random_scale"] and not s1["photometric"]
    for s in (s2, s3):
        assert (s["batch_size"], s["momentum"], s["weight_decay"], s["iterations"]) == (16, 0.9, 1e-4, 200000)
        assert (s["schedule"], s["power"], s["optimizer"]) == ("poly", 0.9, "sgd")
    assert (s2["lr"], s3["lr"]) == (0.01, 0.002)
    assert all(cfg[f"stage{k}"]["freeze_stem"] == "auto" for k in (1, 2, 3))
    edge = cfg["data"]["edge"]
    assert edge["name"] == "mix" and sorted(edge["parts"]) == ["multicue", "pascal_context"]
    assert edge["parts"]["multicue"]["rotations"] == [0, 90, 180, 270] and edge["parts"]["multicue"]["flip"]
    assert edge["parts"]["pascal_context"]["rotations"] == [0] and edge["parts"]["pascal_context"]["flip"]
    assert cfg["data"]["val"]["protocol"] == 2 and cfg["loss"]["beta"] == 2.0
    kitti, midd = load_config("paper_kitti"), load_config("paper_middlebury")
    assert (kitti["stage3"]["iterations"], kitti["stage3"]["lr"]) == (50000, 0.002)
    assert (midd["stage3"]["iterations"], midd["stage3"]["lr"], midd["stage3"]["batch_size"]) == (10000, 0.002, 16)
    for c in (kitti, midd):
        assert c["stage1"]["iterations"] == 0 and c["stage2"]["iterations"] == 0


def test_paper_yaml_labels_every_value():
    """Every value line of paper.yaml says where it comes from ([paper] or [ours]), or is a
    null / structural key documented by its neighbour; and no label claims what the old file
    wrongly claimed."""
    text = (REPO / "edgestereo/configs/paper.yaml").read_text()
    edge_section = text.split("\n  edge:")[1].split("\n  val:")[0]
    assert "not at hand" not in text and "BSDS" not in edge_section and "multicue" in edge_section
    for key in ("iterations", "batch_size", "lr", "weight_decay", "schedule", "momentum", "optimizer"):
        lines = [ln for ln in text.splitlines() if ln.strip().startswith(f"{key}:")]
        labelled = [ln for ln in lines if "[paper" in ln or "[ours" in ln]
        assert len(labelled) >= 3, f"{key}: {lines}"


def test_overrides_parse_yaml_and_check_keys():
    cfg = load_config("tiny_synthetic", ["stage2.lr=0.02", "data.crop=[48,96]", "stage1.weight_decay=1e-4",
                                         "stage3.max_seconds=30", "data.val.length=3"])
    assert cfg["stage2"]["lr"] == 0.02 and cfg["data"]["crop"] == [48, 96]
    assert cfg["stage1"]["weight_decay"] == 1e-4  # YAML 1.1 reads 1e-4 as a string; we do not
    assert cfg["stage3"]["max_seconds"] == 30
    assert cfg["data"]["val"]["length"] == 3
    assert model_config(cfg)["max_disp"] == 16 and model_config(cfg)["width"] == 0.125
    for bad, words in [("stage2.lrr=0.1", "did you mean lr"), ("stage2.lr=fast", "expected a number"),
                       ("data.crop=[64]", "list of 2"), ("nope.x=1", "unknown key 'nope'"),
                       ("stage2.lr", "KEY=VALUE"), ("stage2.iterations=-1", ">= 0"),
                       ("model.preset=huge", "model.preset"), ("data.stereo=3", "'name'")]:
        with pytest.raises(ConfigError, match=words):
            load_config("tiny_synthetic", [bad])
    with pytest.raises(ConfigError, match="neither a file nor"):
        load_config("no_such_config")


def test_config_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("stage2:\n  learning_rate: 0.1\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*stage2\.learning_rate"):
        load_config(bad)


# ----------------------------------------------------------------------------- schedule, data order

def test_step_schedule_divides_by_ten_every_step_size():
    assert step_lr(0.01, 0, 10000) == 0.01 and step_lr(0.01, 9999, 10000) == 0.01
    assert step_lr(0.01, 10000, 10000) == pytest.approx(0.001, rel=1e-12)
    assert step_lr(0.01, 39999, 10000) == pytest.approx(1e-5, rel=1e-12)
    with pytest.raises(ValueError, match="step_size"):
        step_lr(0.01, 0, 0)
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    s = make_schedule(opt, {"schedule": "step", "lr": 1.0, "iterations": 6, "power": 0.9, "step_size": 2, "gamma": 0.5})
    assert isinstance(s, StepSchedule)
    seen = []
    for _ in range(6):
        seen.append(s.apply())
        s.step()
    assert seen == [1.0, 1.0, 0.5, 0.5, 0.25, 0.25]
    state = s.state_dict()
    poly = PolySchedule(opt, 1.0, 6)
    with pytest.raises(ValueError, match="checkpoint has a step schedule, this run poly"):
        poly.load_state_dict(state)
    with pytest.raises(ConfigError, match="stage1.schedule"):
        load_config("tiny_synthetic", ["stage1.schedule=cosine"])


def test_poly_schedule():
    assert poly_lr(0.01, 0, 10) == 0.01
    assert poly_lr(0.01, 5, 10, 0.9) == pytest.approx(0.01 * 0.5 ** 0.9, rel=1e-12)
    assert poly_lr(0.01, 10, 10) == 0.0
    with pytest.raises(ValueError, match="iteration"):
        poly_lr(0.01, 11, 10)
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    s = PolySchedule(opt, 0.1, 4, 1.0)
    seen = []
    for _ in range(4):
        seen.append(s.apply())
        s.step()
    assert seen == pytest.approx([0.1, 0.075, 0.05, 0.025]) and opt.param_groups[0]["lr"] == pytest.approx(0.025)


def test_stage_batches_are_a_function_of_the_step():
    n, b = 10, 4
    full = list(StageBatches(n, b, seed=3, stage=2, start=0, stop=7))
    assert full[3:] == list(StageBatches(n, b, seed=3, stage=2, start=3, stop=7))  # resuming at step 3
    assert len(full) == 7 and all(len(x) == b for x in full)
    per_epoch = n // b  # 2 full batches, the last 2 samples of each epoch dropped
    for e in range(3):
        batches = full[e * per_epoch:(e + 1) * per_epoch]
        idx = [i for batch in batches for ep, i in batch]
        assert all(ep == e for batch in batches for ep, _ in batch)
        assert len(set(idx)) == len(idx) == per_epoch * b
    assert full[0] != full[per_epoch]  # another epoch, another order
    assert full != list(StageBatches(n, b, seed=3, stage=3, start=0, stop=7))  # each stage its own stream
    ranks = [list(StageBatches(n, b, 3, 2, 0, 7, rank=r, world_size=2)) for r in range(2)]
    for step in range(7):
        assert ranks[0][step] + ranks[1][step] == full[step]
    with pytest.raises(ConfigError, match="not divisible"):
        StageBatches(n, 3, 0, 1, 0, 1, rank=0, world_size=2)
    with pytest.raises(ConfigError, match="larger than the training set"):
        StageBatches(3, 4, 0, 1, 0, 1)


# ----------------------------------------------------------------------------- freezing

@pytest.mark.parametrize("stage", [1, 2, 3])
def test_stage_freezes_the_right_parts(stage):
    torch.manual_seed(0)
    model = EdgeStereo.tiny(max_disp=8, ops="reference")
    params = set_stage_mode(model, stage)
    trained, frozen = stage_parts(model, stage)
    names = {1: {"edge"}, 2: {"matching", "encoder", "decoder", "rp2", "rp1"},
             3: {"edge", "matching", "encoder", "decoder", "rp2", "rp1"}}[stage]
    by_name = dict(model.named_children())
    assert {n for n, m in by_name.items() if any(m is t for t in trained)} == names
    assert len(params) == sum(1 for m in trained for _ in m.parameters())
    for m in frozen:
        assert all(not p.requires_grad for p in m.parameters()) and not any(x.training for x in m.modules())
    before = copy.deepcopy(model.state_dict())
    cfg = small_config()
    stepper = Stepper(model, stage, cfg, model.ops, D.DistInfo(), params, edge_loss_on=stage == 3)
    g = torch.Generator().manual_seed(1)
    batch = {"left": torch.rand(2, 3, 24, 48, generator=g), "right": torch.rand(2, 3, 24, 48, generator=g),
             "disparity": torch.rand(2, 1, 24, 48, generator=g) * 8, "valid": torch.ones(2, 1, 24, 48, dtype=torch.bool),
             "edge": (torch.rand(2, 1, 24, 48, generator=g) > 0.9).float()}
    if stage == 1:
        batch = {"image": batch["left"], "edge": batch["edge"]}
    terms = stepper.step(batch)
    assert np.isfinite(terms["loss"])
    after = model.state_dict()
    frozen_keys = {f"{n}." for n, m in by_name.items() if any(m is f for f in frozen)}
    for k in before:
        same = torch.equal(before[k], after[k])
        if any(k.startswith(p) for p in frozen_keys):
            assert same, f"frozen {k} changed in stage {stage}"  # weights and BatchNorm statistics
    changed = {k.split(".")[0] for k in before if not torch.equal(before[k], after[k])}
    assert changed == names


def test_freeze_stem_false_trains_the_stem_too():
    torch.manual_seed(0)
    model = EdgeStereo.tiny(max_disp=8, ops="reference")
    for stage, names in ((1, {"stem", "edge"}), (2, {"stem", "matching", "encoder", "decoder", "rp2", "rp1"}),
                         (3, {"stem", "edge", "matching", "encoder", "decoder", "rp2", "rp1"})):
        trained, frozen = stage_parts(model, stage, freeze_stem=False)
        by_name = dict(model.named_children())
        assert {n for n, m in by_name.items() if any(m is t for t in trained)} == names
        params = set_stage_mode(model, stage, freeze_stem=False)
        assert all(p.requires_grad for p in model.stem.parameters()) and model.stem.training
        assert len(params) == sum(1 for m in trained for _ in m.parameters())
    assert stage_parts(model, 2, freeze_stem=False)[1] == model.edge_modules()


def _step_batch(n=2, h=24, w=48, seed=1):
    g = torch.Generator().manual_seed(seed)
    return {"left": torch.rand(n, 3, h, w, generator=g), "right": torch.rand(n, 3, h, w, generator=g),
            "disparity": torch.rand(n, 1, h, w, generator=g) * 8, "valid": torch.ones(n, 1, h, w, dtype=torch.bool)}


def test_optimizer_choice_and_clipping():
    assert load_config("paper")["stage2"]["optimizer"] == "sgd"  # the paper's
    with pytest.raises(ConfigError, match="stage2.optimizer.*sgd"):
        load_config("tiny_synthetic", ["stage2.optimizer=adam"])
    with pytest.raises(ConfigError, match="stage1.clip_grad_norm"):
        load_config("tiny_synthetic", ["stage1.clip_grad_norm=0"])
    for name, cls in (("sgd", torch.optim.SGD), ("adamw", torch.optim.AdamW)):
        cfg = small_config(f"stage2.optimizer={name}", "stage2.momentum=0.8", "stage2.clip_grad_norm=1e-3")
        torch.manual_seed(0)
        model = EdgeStereo.tiny(max_disp=8, ops="reference")
        params = set_stage_mode(model, 2)
        stepper = Stepper(model, 2, cfg, model.ops, D.DistInfo(), params, edge_loss_on=False)
        assert type(stepper.optimizer) is cls
        group = stepper.optimizer.param_groups[0]
        assert (group["betas"][0] if name == "adamw" else group["momentum"]) == 0.8
        terms = stepper.step(_step_batch())
        # The reported norm is the one before clipping; the gradient the optimizer used is clipped.
        assert terms["grad_norm"] > 1e-3
        after = torch.linalg.vector_norm(torch.stack([p.grad.norm() for p in params if p.grad is not None]))
        assert after <= 1e-3 * (1 + 1e-5)


def test_initialisations_start_from_the_constant_prediction():
    from edgestereo.model.layers import upsample
    from edgestereo.train import constant_init_coarse, zero_init_residual

    torch.manual_seed(0)
    model = EdgeStereo.tiny(max_disp=8, ops="reference").eval()
    b = _step_batch(h=32, w=64)
    with torch.no_grad():
        before = model(b["left"], b["right"])["disparities"]
    assert before[0].std() > 0.1 and (before[1] - 2 * upsample(before[0], 2)).abs().max() > 0.1  # random heads
    zero_init_residual(model)
    constant_init_coarse(model, 5.0)
    with torch.no_grad():
        out = model(b["left"], b["right"])["disparities"]
    assert torch.equal(out[0], torch.full_like(out[0], 5.0 / 4))  # 5 px at full resolution, in 1/4 pixels
    for coarse, fine in zip(out, out[1:]):  # each residual step starts as the (upsampling) identity
        torch.testing.assert_close(fine, 2 * upsample(coarse, 2)[..., :fine.shape[-2], :fine.shape[-1]])
    torch.testing.assert_close(out[-1], torch.full_like(out[-1], 5.0))
    # Zero weights still get a gradient: the heads learn from the first step.
    cfg = small_config()
    model.train()
    params = set_stage_mode(model, 2)
    stepper = Stepper(model, 2, cfg, model.ops, D.DistInfo(), params, edge_loss_on=False)
    stepper.step(_step_batch())
    for conv in (model.decoder.disp_4[0], model.rp2.disp_res_2[0], model.rp1.disp_res_1[0]):
        assert conv.weight.abs().max() > 0


def test_train_options_threads_max_pairs_and_init(tmp_path, monkeypatch):
    seen = []
    real = torch.set_num_threads
    monkeypatch.setattr(torch, "set_num_threads", lambda n: (seen.append(n), real(n)))
    threads = torch.get_num_threads()
    cfg = small_config("stage1.iterations=1", "stage2.iterations=0", "stage3.iterations=0", "train.threads=1",
                       "data.val={name: synthetic, length: 3, height: 32, width: 64, seed: 2, "
                       "disparity_range: [1.0, 12.0], num_objects: [1, 2]}", "val.max_pairs=2",
                       "train.constant_init_coarse=true", "train.zero_init_residual=true")
    res = train(cfg, tmp_path / "a", progress=False)
    assert seen == [1, threads] and torch.get_num_threads() == threads  # set for the run, then restored
    assert res["stages"][1]["val_pairs"] == 2
    with pytest.raises(ConfigError, match="train.threads"):
        load_config("tiny_synthetic", ["train.threads=0"])
    # Both initialisations on: after stage 1 (disparity branch untouched) the network predicts the
    # constant, so its EPE is the constant's; with neither it is not.
    r = res["stages"][1]
    assert r["val_epe"] == pytest.approx(r["const_epe"], rel=1e-5)
    off = train(small_config("stage1.iterations=1", "stage2.iterations=0", "stage3.iterations=0",
                             "train.constant_init_coarse=false", "train.zero_init_residual=false"),
                tmp_path / "b", progress=False)
    assert off["stages"][1]["val_epe"] != pytest.approx(off["stages"][1]["const_epe"], rel=1e-3)


def test_data_error_saves_a_checkpoint(tmp_path, capsys, monkeypatch):
    import edgestereo.train as T

    real = T.StageData.__getitem__
    calls = {"n": 0}

    def flaky(self, item):
        if self.stage == 2:
            calls["n"] += 1
            if calls["n"] > 2 * 2:  # batch 2: the third batch of stage 2 fails
                raise OSError("unreadable file scene_3.pfm")
        return real(self, item)

    monkeypatch.setattr(T.StageData, "__getitem__", flaky)
    cfg = small_config("data.workers=0")
    with pytest.raises(OSError, match="scene_3"):
        train(cfg, tmp_path, progress=False)
    assert "data error in stage 2 after iteration 2" in capsys.readouterr().err
    state = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert (state["stage"], state["iteration"], state["stage_done"]) == (2, 2, False)
    monkeypatch.setattr(T.StageData, "__getitem__", real)
    res = train(cfg, tmp_path, resume=True, progress=False)  # fixed data: --resume finishes the run
    assert res["stages"][3]["iterations"] == 3


# ----------------------------------------------------------------------------- end to end, resume

def test_three_stages_end_to_end_and_exact_resume(tmp_path, capsys):
    cfg = small_config("val.every=2")
    straight = train(cfg, tmp_path / "a", progress=False)
    for k in (1, 2, 3):
        r = straight["stages"][k]
        assert r["iterations"] == cfg[f"stage{k}"]["iterations"] and not r["stopped_early"]
        assert np.isfinite(r["val_epe"]) and 0 <= r["val_d3"] <= 100 and r["const_epe"] > 0
        assert 0 <= r["edge_ods"] <= 1
    assert straight["stages"][3]["edge_loss_in_stage3"] is True  # synthetic pairs have edge ground truth
    # The constant baseline: the mean training disparity, scored on the held-out pairs.
    from edgestereo.train import build_dataset
    train_set, val_set = build_dataset(cfg["data"]["stereo"], "data.stereo"), build_dataset(cfg["data"]["val"], "data.val")
    c = torch.cat([train_set[i]["disparity"].flatten().double() for i in range(4)]).mean().item()
    gt = torch.stack([val_set[i]["disparity"] for i in range(2)]).double()
    assert straight["constant_disparity"] == pytest.approx(c, rel=1e-9)
    assert straight["stages"][2]["const_epe"] == pytest.approx((gt - c).abs().mean().item(), rel=1e-9)
    assert straight["config"] == model_config(cfg)
    state = load_checkpoint(straight["checkpoint"], expected_config=model_config(cfg))
    assert state["stage"] == 3 and state["stage_done"] and state["iteration"] == 3
    for key in ("optimizer", "schedule", "rng", "data_state", "train_config"):
        assert key in state
    png = Path(straight["plot"]).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    rows = csv_rows(straight["log_csv"])
    t = lambda stage, *its: [("train", str(stage), str(i)) for i in its]  # noqa: E731
    assert [(r["kind"], r["stage"], r["iteration"]) for r in rows] == (  # val.every=2: val_step rows
        t(1, 1, 2) + [("val_step", "1", "2")] + t(1, 3) + [("val", "1", "3")]
        + t(2, 1, 2) + [("val_step", "2", "2")] + t(2, 3, 4) + [("val", "2", "4")]
        + t(3, 1, 2) + [("val_step", "3", "2")] + t(3, 3) + [("val", "3", "3")])
    printed = capsys.readouterr().out
    for stage in (1, 2, 3):  # the run-time estimate at each stage's start
        assert re.search(rf"stage {stage}: \S+ s per iteration \(iterations 2-\d\): about .* for "
                         rf"{cfg[f'stage{stage}']['iterations']} iterations", printed), printed
    assert "stage 2 iteration 2: validation EPE" in printed
    # One checkpoint per finished stage, and the best validation of stages 2-3 (weights only).
    from edgestereo.api import load_checkpoint_model

    out = tmp_path / "a"
    stage2 = load_checkpoint(out / "checkpoint_stage2.pt")
    assert (stage2["stage"], stage2["stage_done"]) == (2, True)
    assert not torch.equal(stage2["model"]["stem.conv1_1.0.weight"], straight["model"].state_dict()["stem.conv1_1.0.weight"])
    assert_same_weights(load_checkpoint(out / "checkpoint_stage3.pt")["model"], straight["model"].state_dict())
    vals = [r for r in rows if r["kind"] in ("val", "val_step") and r["stage"] != "1"]
    best_row = min(vals, key=lambda r: float(r["val_epe"]))
    best_model, best = load_checkpoint_model(out / "checkpoint_best.pt")
    assert (best["best"]["stage"], best["best"]["iteration"]) == (int(best_row["stage"]), int(best_row["iteration"]))
    assert f"{best['best']['val_epe']:.6g}" == best_row["val_epe"]
    assert json.loads(Path(straight["summary"]).read_text())["stages"]["2"]["val_epe"] == straight["stages"][2]["val_epe"]

    # Interrupted mid-stage 2 (momentum buffers live), then resumed: bitwise the same weights,
    # since the data stream is a function of (seed, stage, iteration) and the kernels are deterministic.
    with pytest.raises(TrainingInterrupted, match="stage 2 stopped after iteration 2") as info:
        train(cfg, tmp_path / "b", progress=False, stop_after=(2, 2))
    partial = load_checkpoint(info.value.checkpoint)
    assert (partial["stage"], partial["iteration"], partial["stage_done"]) == (2, 2, False)
    assert partial["optimizer"]["state"]  # momentum buffers saved
    resumed = train(None, tmp_path / "b", progress=False, resume=True)
    assert_same_weights(straight["model"].state_dict(), resumed["model"].state_dict())
    assert resumed["stages"][3]["val_epe"] == straight["stages"][3]["val_epe"]
    assert [(r["kind"], r["stage"], r["iteration"]) for r in csv_rows(resumed["log_csv"])] == \
        [(r["kind"], r["stage"], r["iteration"]) for r in rows]


def test_time_cap_ends_each_stage_early(tmp_path):
    cfg = small_config("stage1.iterations=50", "stage2.iterations=50", "stage3.iterations=50")
    res = train(cfg, tmp_path, progress=False, max_seconds_per_stage=1e-3)
    for k in (1, 2, 3):  # one step each, then the cap; validated and checkpointed like a full stage
        r = res["stages"][k]
        assert r["stopped_early"] and r["iterations"] == 1 and np.isfinite(r["val_epe"])
    state = load_checkpoint(res["checkpoint"])
    assert (state["stage"], state["iteration"], state["stage_done"]) == (3, 1, True)


def test_checkpoint_refusals(tmp_path, capsys):
    cfg = small_config("stage1.iterations=1", "stage2.iterations=1", "stage3.iterations=0")
    out = tmp_path / "run"
    res = train(cfg, out, progress=False)
    ckpt = Path(res["checkpoint"])
    good = ckpt.read_bytes()
    with pytest.raises(CheckpointError, match="--resume"):  # never replaced without being asked
        train(cfg, out, progress=False)
    changed = copy.deepcopy(cfg)
    changed["stage2"]["lr"] = 0.5
    with pytest.raises(ConfigError, match="stage2.lr"):
        train(changed, out, resume=True, progress=False)
    other = small_config("model.max_disp=4", "stage1.iterations=1", "stage2.iterations=1", "stage3.iterations=0")
    with pytest.raises(CheckpointError, match="max_disp"):
        train(other, out, resume=True, progress=False)
    assert ckpt.read_bytes() == good
    ckpt.write_bytes(good[: len(good) // 2])  # truncated
    truncated = ckpt.read_bytes()
    for kwargs in (dict(resume=True), dict(overwrite=True), {}):
        with pytest.raises(CheckpointError, match="checkpoint"):
            train(cfg, out, progress=False, **kwargs)
        assert ckpt.read_bytes() == truncated  # never overwritten
    assert main(["--resume", "-o", str(out), "--no-progress"]) == 2
    assert "not a readable checkpoint" in capsys.readouterr().err
    ckpt.write_bytes(b"\x89PNG\r\n\x1a\n not a checkpoint")  # foreign
    assert main(["-o", str(out), "--no-progress", "--overwrite"]) == 2
    assert "not overwriting" in capsys.readouterr().err and ckpt.read_bytes().startswith(b"\x89PNG")
    save_checkpoint(tmp_path / "weights.pt", {"config": model_config(cfg), "model": res["model"].state_dict()})
    os.replace(tmp_path / "weights.pt", ckpt)
    with pytest.raises(CheckpointError, match="no training state"):  # model-only file: nothing to resume
        train(cfg, out, resume=True, progress=False)


def test_sigterm_saves_and_resume_continues(tmp_path):
    """In-process SIGTERM (the handler path); the subprocess test below covers SIGINT and exit codes."""
    cfg = small_config("stage1.iterations=500", "train.checkpoint_every=1000")
    out = tmp_path / "run"
    log = out / LOG_NAME

    def send_when_running():
        deadline = time.time() + 60
        while time.time() < deadline:
            if log.is_file() and len(csv_rows(log)) >= 2:
                os.kill(os.getpid(), signal.SIGTERM)
                return
            time.sleep(0.05)

    sender = threading.Thread(target=send_when_running, daemon=True)
    previous = signal.getsignal(signal.SIGTERM)
    sender.start()
    with pytest.raises(TrainingInterrupted, match="SIGTERM") as info:
        train(cfg, out, progress=False)
    sender.join()
    assert signal.getsignal(signal.SIGTERM) == previous  # handlers restored
    e = info.value
    assert e.signum == signal.SIGTERM and e.stage == 1 and 2 <= e.iteration < 500
    state = load_checkpoint(out / CHECKPOINT_NAME)
    assert (state["stage"], state["iteration"], state["stage_done"]) == (1, e.iteration, False)
    assert [int(r["iteration"]) for r in csv_rows(log)] == list(range(1, e.iteration + 1))
    with open(log, "a") as f:  # a row logged after the checkpoint (as after a crash): dropped on resume
        f.write(f"train,1,{e.iteration + 1},{e.iteration + 1},0.1,99,,,,,,,,,,,,,,,\n")
    with pytest.raises(TrainingInterrupted) as again:
        train(None, out, progress=False, resume=True, stop_after=(1, e.iteration + 2))
    assert again.value.iteration == e.iteration + 2 and again.value.signum is None
    rows = csv_rows(log)
    assert [int(r["iteration"]) for r in rows] == list(range(1, e.iteration + 3))
    assert all(float(r["loss"]) != 99 for r in rows)


def test_sigint_subprocess_exits_cleanly(tmp_path):
    out = tmp_path / "run"
    sets = ["data.stereo=" + _scenes(12, 1), "data.edge=" + _scenes(12, 1), "data.val=" + _scenes(2, 2),
            "data.crop=[24,48]", "stage1.crop=null", "model.max_disp=8", "data.constant_pairs=4", "stage1.iterations=100000",
            "stage1.batch_size=2", "train.log_every=1", "val.edge_thresholds=5"]
    cmd = [sys.executable, "-m", "edgestereo.train", "--config", "tiny_synthetic", "-o", str(out), "--no-progress"]
    for s in sets:
        cmd += ["--set", s]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 90
        while time.time() < deadline and proc.poll() is None:
            if (out / LOG_NAME).is_file() and len(csv_rows(out / LOG_NAME)) >= 1:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGINT, stderr
    assert "SIGINT received" in stderr and "continue with --resume" in stderr and "Traceback" not in stderr
    state = load_checkpoint(out / CHECKPOINT_NAME)
    assert state["stage"] == 1 and not state["stage_done"] and state["iteration"] >= 1


# ----------------------------------------------------------------------------- data parallel

_WORKER = """
import json, os, sys, torch
from edgestereo.train import train
cfg, out = json.load(open(sys.argv[1])), sys.argv[2]
res = train(cfg, out, progress=False, ops="native")
torch.save(res["model"].state_dict(), os.path.join(out, f"rank{os.environ['RANK']}.pt"))
"""


@pytest.mark.slow
def test_ddp_two_processes_equal_single_process_micro_batches(tmp_path):
    """2 processes x 2 pairs (DDP, gloo) == 1 process, global batch 4 in 2 micro-batches.

    Each DDP rank normalises its own 2 pairs with its own BatchNorm batch statistics, so the
    single-process reference processes the same two halves as separate micro-batches, with
    gradient accumulation (loss / 2 each, as DDP averages) and the running statistics averaged
    over the halves (as train() averages them over ranks). Both use one thread per process.
    """
    cfg = small_config("stage1.iterations=2", "stage1.batch_size=4", "stage2.iterations=3",
                       "stage2.batch_size=4", "stage3.iterations=2", "stage3.batch_size=4")
    (tmp_path / "cfg.json").write_text(json.dumps(cfg))
    (tmp_path / "worker.py").write_text(_WORKER)
    ddp_out = tmp_path / "ddp"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           str(tmp_path / "worker.py"), str(tmp_path / "cfg.json"), str(ddp_out)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    rank0 = torch.load(ddp_out / "rank0.pt", weights_only=True)
    rank1 = torch.load(ddp_out / "rank1.pt", weights_only=True)
    assert_same_weights(rank0, rank1)  # identical on both ranks, bitwise
    assert load_checkpoint(ddp_out / CHECKPOINT_NAME)["world_size"] == 2

    single_cfg = copy.deepcopy(cfg)
    single_cfg["train"]["micro_batches"] = 2
    with num_threads(1):
        single = train(single_cfg, tmp_path / "single", progress=False, ops="native")
    ref = single["model"].state_dict()
    assert_same_weights(rank0, ref, exact=False, rtol=1e-5, atol=1e-6)
    torch.manual_seed(cfg["seed"])  # train() initialises the model from this seed
    init = EdgeStereo(**model_config(cfg), ops="reference").state_dict()
    for part in ("stem.", "edge.", "matching.", "rp1."):  # every stage moved its weights
        assert any(not torch.equal(init[k], ref[k]) for k in ref if k.startswith(part)), part


def test_tensorboard_log_and_stale_checkpoints(tmp_path, monkeypatch):
    import types

    scalars = []

    class FakeWriter:  # the SummaryWriter interface the log uses (the tensorboard package is optional)
        def __init__(self, log_dir):
            self.log_dir = log_dir

        def add_scalar(self, tag, value, global_step):
            scalars.append((tag, value, global_step))

        def close(self):
            scalars.append("closed")

    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", types.SimpleNamespace(SummaryWriter=FakeWriter))
    cfg = small_config("stage1.iterations=1", "stage2.iterations=2", "stage3.iterations=0", "train.tensorboard=true")
    train(cfg, tmp_path, progress=False)
    tags = {s[0] for s in scalars if s != "closed"}
    assert {"train/loss", "train/lr", "val/val_epe", "val/const_epe"} <= tags and scalars[-1] == "closed"
    assert ("val/val_epe", pytest.approx(load_checkpoint(tmp_path / "checkpoint_best.pt")["best"]["val_epe"]), 3) in \
        [s for s in scalars if s != "closed"]  # step 3: stage 1's one iteration + stage 2's two
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # not installed
    with pytest.raises(ConfigError, match="train.tensorboard: true needs the tensorboard package"):
        train(cfg, tmp_path / "b", progress=False)
    # A previous run's stage and best checkpoints are not replaced silently either.
    (tmp_path / CHECKPOINT_NAME).unlink()
    with pytest.raises(CheckpointError, match="checkpoint_best.pt: a checkpoint exists"):
        train(small_config("stage1.iterations=1", "stage2.iterations=0", "stage3.iterations=0"), tmp_path, progress=False)
    train(small_config("stage1.iterations=1", "stage2.iterations=0", "stage3.iterations=0"), tmp_path,
          progress=False, overwrite=True)
    assert not (tmp_path / "checkpoint_best.pt").exists() and not (tmp_path / "checkpoint_stage2.pt").exists()


# ----------------------------------------------------------------------------- fine-tuning

def test_init_from_loads_weights_only_with_a_new_config(tmp_path, capsys):
    pre = train(small_config(), tmp_path / "pre", progress=False)
    pre_state = load_checkpoint(pre["checkpoint"])
    # The fine-tuning run: stage 3 only, another lr and schedule, model keys left to the checkpoint.
    cfg = small_config("stage1.iterations=0", "stage2.iterations=0", "stage3.iterations=2", "stage3.lr=0.0005",
                       "stage3.optimizer=sgd", "stage3.freeze_stem=auto", f"train.init_from={pre['checkpoint']}",
                       "model.max_disp=null", "train.zero_init_residual=true")
    res = train(cfg, tmp_path / "ft", progress=False)
    out = capsys.readouterr().out
    assert f"weights from {pre['checkpoint']}" in out and "stem frozen (weights of" in out
    assert "train.zero_init_residual and train.constant_init_coarse: not applied" in out
    assert res["stages"][1]["iterations"] == 0 and res["stages"][3]["iterations"] == 2
    # A new schedule and optimizer: this config's SGD at lr 0.0005, poly over its 2 iterations (the
    # pre-training ended its stage 3 with AdamW at rate 0).
    rows = [r for r in csv_rows(tmp_path / "ft" / LOG_NAME) if r["kind"] == "train"]
    assert [(r["stage"], r["iteration"]) for r in rows] == [("3", "1"), ("3", "2")]
    assert [float(r["lr"]) for r in rows] == pytest.approx([0.0005, 0.0005 * 0.5 ** 0.9], rel=1e-5)
    stage3 = [ln for ln in out.splitlines() if ln.startswith("stage 3:") and ", batch " in ln][-1]  # fine-tuning
    assert "adamw" not in stage3 and "lr 0.0005 (poly 0.9)" in stage3
    state = load_checkpoint(res["checkpoint"])
    assert state["config"]["max_disp"] == 8  # from the checkpoint
    # The stem is frozen (it holds the checkpoint's trained weights): still exactly the checkpoint's.
    for k, v in pre_state["model"].items():
        if k.startswith("stem."):
            assert torch.equal(state["model"][k], v), k
    changed = [k for k, v in pre_state["model"].items() if not torch.equal(state["model"][k], v)]
    assert changed and not any(k.startswith("stem.") for k in changed)


def test_init_from_refusals(tmp_path):
    pre = train(small_config("stage1.iterations=1", "stage2.iterations=1", "stage3.iterations=0"),
                tmp_path / "pre", progress=False)
    with pytest.raises(CheckpointError, match="max_disp"):
        train(small_config("model.max_disp=16", f"train.init_from={pre['checkpoint']}"), tmp_path / "a", progress=False)
    with pytest.raises(ConfigError, match="set only one of the two"):
        small_config(f"train.init_from={pre['checkpoint']}", "model.pretrained_stem=x.pth")
    with pytest.raises(CheckpointError, match="--init-from"):
        train(small_config(f"train.init_from={tmp_path / 'none.pt'}"), tmp_path / "b", progress=False)
    # The command line: --init-from sets train.init_from (a path, not parsed as YAML).
    code = main(["-c", "tiny_synthetic", "--init-from", str(tmp_path / "none.pt"), "-o", str(tmp_path / "c"),
                 "--no-progress"])
    assert code == 2
