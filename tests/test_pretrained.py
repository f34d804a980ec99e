"""The shipped weights: present, loadable, used by `edgestereo predict` and `edgestereo.load_model()` by default."""
import json

import numpy as np
import pytest
import torch

import edgestereo
from edgestereo import pretrained
from edgestereo.cli import main
from edgestereo.data import LayeredStereo, write_image
from edgestereo.metrics import DisparityMetrics
from edgestereo.model import SMALL, full_config


def test_shipped_checkpoint_is_small_and_described():
    path = pretrained.default_checkpoint()
    assert path.stat().st_size < 8 * 2**20  # a few MB: weights only, no optimizer state
    info = pretrained.default_checkpoint_info()
    assert info["config"] == "small_layered" and "edgestereo train --config small_layered" in info["command"]
    for key in ("wall_seconds", "machine", "validation", "summary"):
        assert key in info


def test_load_model_defaults_to_the_shipped_weights():
    model = edgestereo.load_model()
    assert not model.training
    # The preset as it is now (docs/training_small.md, the fourth run): no head ReLU, a cosine
    # volume and the coarse head a residual over its soft argmax.
    assert dict(model.config) == full_config(SMALL) and model.config["head_relu"] is False
    assert model.config["corr_norm"] == "cosine" and model.config["coarse_prior"] is True
    ds = LayeredStereo(4, 128, 256, seed=123)  # the training scenes' size; neither their seed nor the val one
    ours, zero = DisparityMetrics(), DisparityMetrics()
    with torch.no_grad():
        for i in range(len(ds)):
            s = ds[i]
            pred = model(s["left"][None], s["right"][None])["disparity"][0]
            ours.update(pred, s["disparity"], s["valid"])
            zero.update(torch.zeros_like(pred), s["disparity"], s["valid"])
    # Trained weights, not an initialisation (which predicts about 0): well below the zero
    # prediction's error. (The shipped network is weak: see the README's figures.)
    assert ours.compute()["epe"] < 0.8 * zero.compute()["epe"]


def test_predict_without_checkpoint_uses_the_shipped_weights(tmp_path, capsys):
    s = LayeredStereo(1, 48, 80, seed=7, textures="procedural").scene(0)
    lp, rp = tmp_path / "l.png", tmp_path / "r.png"
    write_image(lp, s["left"])
    write_image(rp, s["right"])
    assert main(["predict", str(lp), str(rp), "-o", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "no --checkpoint given: using the shipped weights" in err and "small_layered.pt" in err
    assert (tmp_path / "out" / "l_disp.pfm").is_file()


def test_missing_shipped_weights_are_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(pretrained, "WEIGHTS_DIR", tmp_path)
    with pytest.raises(FileNotFoundError, match="shipped weights are missing"):
        pretrained.default_checkpoint()
    with pytest.raises(SystemExit, match="no --checkpoint given and .*shipped weights are missing"):
        main(["predict", "a.png", "b.png", "-o", str(tmp_path)])


def test_export_weights_strips_the_training_state(tmp_path):
    from edgestereo.checkpoint import load_checkpoint, save_checkpoint
    from edgestereo.model import EdgeStereo

    run = tmp_path / "run"
    model = EdgeStereo.tiny(max_disp=8)
    save_checkpoint(run / "checkpoint.pt", {"config": model.config, "model": model.state_dict(), "stage": 3,
                                            "stage_done": True, "train_config": {"seed": 0},
                                            "optimizer": {"big": torch.zeros(1000)}})
    (run / "summary.json").write_text(json.dumps({"wall_seconds": 12.0, "stages": {"2": {"val_epe": 1.5}}}))
    path = pretrained.export_weights(run, "x", tmp_path / "w", command="edgestereo train ...")
    state = load_checkpoint(path)
    assert set(state) == {"format", "version", "config", "model", "train_config"}
    info = json.loads((tmp_path / "w" / "x.json").read_text())
    assert info["validation"]["2"]["val_epe"] == 1.5 and info["wall_seconds"] == 12.0
    assert info["command"] == "edgestereo train ..."
    save_checkpoint(run / "checkpoint.pt", {"config": model.config, "model": model.state_dict(), "stage": 2,
                                            "stage_done": False})
    with pytest.raises(ValueError, match="not finished its three stages"):
        pretrained.export_weights(run, "y", tmp_path / "w")
