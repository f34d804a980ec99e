"""The small preset and its training config (the shipped weights' recipe)."""
import torch

from edgestereo.config import load_config, model_config
from edgestereo.model import SMALL, EdgeStereo, count_parameters, full_config, small_config
from edgestereo.model.__main__ import parameter_report
from edgestereo.train import build_dataset


def test_small_preset_sits_between_tiny_and_full():
    small = parameter_report(preset="small")["total"]
    tiny = parameter_report(preset="tiny")["total"]
    full = parameter_report()["total"]
    assert small == 1_555_088  # the figure quoted in the README and the preset's comment
    assert tiny < small < full
    assert small_config(max_disp=24)["max_disp"] == 24 and SMALL["max_disp"] == 48


def test_small_model_runs_at_odd_sizes():
    torch.manual_seed(0)
    m = EdgeStereo.small(ops="reference").eval()
    assert count_parameters(m) == 1_555_088
    with torch.no_grad():
        out = m(torch.rand(1, 3, 37, 70), torch.rand(1, 3, 37, 70))
    assert out["disparity"].shape == (1, 1, 37, 70) and torch.isfinite(out["disparity"]).all()


def test_small_layered_config_builds():
    cfg = load_config("small_layered")
    assert model_config(cfg) == {**full_config(SMALL), "blocks": list(SMALL["blocks"])}
    for s in (1, 2, 3):  # iteration-based: no wall-clock caps
        assert cfg[f"stage{s}"]["max_seconds"] is None and cfg[f"stage{s}"]["iterations"] > 0
    ds = build_dataset({**cfg["data"]["val"], "textures": "procedural"}, "data.val")
    x = ds[0]
    assert x["left"].shape == (3, 128, 256) and float(x["disparity"].max()) <= 96.0
    edges = build_dataset({**cfg["data"]["edge"], "textures": "procedural"}, "data.edge")
    assert set(edges[0]) == {"image", "edge", "name"}
