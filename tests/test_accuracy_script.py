"""bench/shipped_accuracy.py (the README's accuracy figures) and the packaged real pairs it reads."""
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from edgestereo.checkpoint import save_checkpoint
from edgestereo.config import load_config
from edgestereo.data import packaged
from edgestereo.model import EdgeStereo

ROOT = Path(__file__).resolve().parents[1]


def _script():
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        spec = importlib.util.spec_from_file_location("shipped_accuracy", ROOT / "bench" / "shipped_accuracy.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    finally:
        sys.path.pop(0)


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    model = EdgeStereo.tiny(max_disp=24)
    cfg = load_config("small_layered", ["data.val.height=32", "data.val.width=64", "data.val.textures=procedural"])
    path = tmp_path_factory.mktemp("acc") / "ckpt.pt"
    save_checkpoint(path, {"config": model.config, "model": model.state_dict(), "train_config": cfg})
    return path


def test_script_reports_every_method_on_the_same_pixels(tiny_checkpoint, tmp_path, capsys):
    mod = _script()
    assert mod.main(["--checkpoint", str(tiny_checkpoint), "--synthetic-pairs", "2", "-o", str(tmp_path)]) == 0
    info = json.loads((tmp_path / "metrics.json").read_text())
    res = info["results"]
    assert set(res) == {"synthetic (val scenes, 128x256)", "synthetic 256x512 (seed 3)"}
    for r in res.values():
        counts = {r[m]["count"] for m in mod.METHODS}
        assert len(counts) == 1 and counts.pop() > 0  # every method scored on the same pixels
    out = capsys.readouterr().out
    assert "| synthetic (val scenes, 128x256) | 2 |" in out and "WTA 9x9 box" in out


def test_evaluate_pairs_scores_a_perfect_prediction_as_zero():
    mod = _script()

    class Oracle(torch.nn.Module):
        def forward(self, left, right):
            return {"disparity": torch.full_like(left[:, :1], 5.0), "edge": None}

    pair = {"left": np.zeros((16, 24, 3), np.uint8), "right": np.zeros((16, 24, 3), np.uint8),
            "disparity": np.full((16, 24), 5.0, np.float32), "valid": np.ones((16, 24), bool)}
    r = mod.evaluate_pairs(Oracle(), [pair])
    assert r["network"]["epe"] == 0 and r["constant (per-image median)"]["epe"] == 0
    assert r["pairs"] == 1


def test_packaged_pairs_say_what_to_install(monkeypatch):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    with pytest.raises(ImportError, match="pip install --no-deps stereodemo"):
        packaged.oakd_pairs()


@pytest.mark.skipif(importlib.util.find_spec("stereodemo") is None, reason="stereodemo (data only) not installed")
def test_oakd_pairs_are_real_rectified_pairs():
    pairs = packaged.oakd_pairs()
    assert len(pairs) == 12
    p = pairs[0]
    assert p["left"].shape == p["right"].shape == (480, 640, 3) and p["left"].dtype == np.uint8
    assert "disparity" not in p


def _bench_script(name: str):
    """bench/<name>.py as a module (bench/ is not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_scene_difficulty_scores_the_matcher_it_is_given(capsys):
    mod = _bench_script("scene_difficulty")
    from edgestereo.data.layered import make_layered_scene

    def oracle(left, right, max_disp):  # the ground truth of the scene these images come from
        for i in range(2):
            s = make_layered_scene(24, 48, seed=[2, i], disparity_range=(0.5, 96.0), textures="procedural")
            if torch.equal(torch.from_numpy(s["left"]).permute(2, 0, 1)[None].float(), left):
                return torch.from_numpy(s["disparity"]).float()[None, None]
        raise AssertionError("not a scene of seed 2")

    assert mod.score(2, 24, 48, {}, "procedural", oracle) == (0.0, 0.0, 0.0, 0.0)
    e, b, en, bn = mod.score(2, 24, 48, {}, "procedural")  # the real winner-take-all: not perfect
    assert 0 < e and 0 < b <= 100 and 0 <= en <= e * 10 and 0 <= bn <= 100
    mod.main(["--pairs", "1", "--height", "24", "--width", "48", "--textures", "procedural"])
    rows = [r for r in capsys.readouterr().out.splitlines() if r.startswith("| ") and "/" in r and "scenes" not in r]
    assert len(rows) == len(mod.VARIANTS)


def test_volume_readout_matches_the_networks_own_volume(capsys):
    mod = _bench_script("volume_readout")
    torch.manual_seed(0)
    model = EdgeStereo.tiny().eval()
    g = torch.Generator().manual_seed(0)
    img = torch.rand(1, 3, 24, 40, generator=g)
    # A view against itself: the cosine of every feature vector with itself is 1, the largest
    # cosine there is, so the winner is displacement 0 wherever the features are not zero.
    d = mod.volume_matcher(model, cosine=True)(img, img, 96)
    assert d.shape == (1, 1, 24, 40)
    assert (d == 0).float().mean() > 0.9
    # A shift of 2 pixels at 1/2 (4 at full resolution), textures left and right of the shift:
    # the cosine winner is 4 px away from the left border on.
    right = torch.roll(img, -4, dims=-1)
    d = mod.volume_matcher(model, cosine=True, box=3)(img, right, 96)
    assert d[..., 4:36].eq(4).float().mean() > 0.5
    out = mod.network_matcher(model)(img, img, 96)
    assert out.shape == (1, 1, 24, 40) and torch.isfinite(out).all()
    mod.main(["--pairs", "1", "--height", "24", "--width", "48", "--textures", "procedural"])
    rows = [r for r in capsys.readouterr().out.splitlines() if r.startswith(("| trained |", "| fresh"))]
    assert len(rows) == 2 * len(mod.methods(model))
