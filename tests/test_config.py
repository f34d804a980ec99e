"""Config checking: every key has a type and range check whose error names the key (keys whose
default is null included), and `train --resume` takes the config and op backend from the checkpoint."""
from __future__ import annotations

import pytest

from edgestereo.checkpoint import save_checkpoint
from edgestereo.cli import main
from edgestereo.config import DEFAULTS, ConfigError, load_config, model_config
from edgestereo.config_checks import checks, leaf_keys


def test_every_key_has_a_check():
    assert sorted(checks()) == sorted(leaf_keys(DEFAULTS))


@pytest.mark.parametrize("key", leaf_keys(DEFAULTS))
def test_a_wrong_type_or_range_names_the_key(key):
    for bad in ("{a: 1}", "-1", "[1, two]"):
        with pytest.raises(ConfigError, match=rf"^{key.replace('.', '[.]')}: expected"):
            load_config("tiny_synthetic", [f"{key}={bad}"])


def test_null_default_keys_are_checked_too():
    # The example: a raw TypeError deep in the model before.
    with pytest.raises(ConfigError, match=r"model\.blocks: expected a list of 4 integers >= 1, got 3"):
        load_config("tiny_synthetic", ["model.blocks=3"])
    with pytest.raises(ConfigError, match=r"model\.pyramid: expected one of"):
        load_config("tiny_synthetic", ["model.pyramid=RP_3"])
    with pytest.raises(ConfigError, match=r"stage2\.clip_grad_norm"):
        load_config("tiny_synthetic", ["stage2.clip_grad_norm=0"])
    with pytest.raises(ConfigError, match=r"loss\.beta"):
        load_config("tiny_synthetic", ["loss.beta=null"])
    cfg = load_config("tiny_synthetic", ["model.blocks=[1,2,1,1]", "model.width=1", "stage2.clip_grad_norm=2"])
    assert model_config(cfg)["blocks"] == [1, 2, 1, 1] and cfg["model"]["width"] == 1.0
    assert cfg["stage2"]["clip_grad_norm"] == 2.0


def test_a_config_dict_is_merged_over_the_defaults():
    old = load_config("tiny_synthetic")
    del old["val"]["every"], old["train"]["tensorboard"]  # a config written before these keys existed
    assert load_config(old) == load_config("tiny_synthetic")


def _checkpoint(folder, train_config, ops="reference"):
    from edgestereo.model import EdgeStereo

    mc = model_config(train_config)
    save_checkpoint(folder / "checkpoint.pt", {"config": mc, "model": EdgeStereo(**mc).state_dict(),
                                               "train_config": train_config, "ops": ops, "state_version": 1})


def test_resume_takes_the_config_and_ops_from_the_checkpoint(tmp_path, capsys):
    from edgestereo.commands.train import resolve

    cfg = load_config("tiny_synthetic", ["stage2.lr=0.0123", "seed=7"])
    _checkpoint(tmp_path, cfg)
    assert main(["train", "--resume", "-o", str(tmp_path), "--print-config"]) == 0
    printed = capsys.readouterr().out
    assert "lr: 0.0123" in printed and "seed: 7" in printed
    assert main(["train", "--resume", "-o", str(tmp_path), "--set", "train.log_every=5", "--print-config"]) == 0
    assert "log_every: 5" in capsys.readouterr().out  # --set on top of the checkpoint's config

    class Args:
        resume, output, config, overrides, ops = True, str(tmp_path), None, [], None

    config, output, ops = resolve(Args)
    assert config == cfg and output == str(tmp_path) and ops == "reference"
    assert main(["train", "--resume"]) == 2
    assert "--resume: give the folder of the run to continue (-o DIR)" in capsys.readouterr().err
