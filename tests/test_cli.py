"""The command line: demo (short mode), predict, evaluate, bench, --help, --version.

The demo runs once (module fixture) with a few iterations per stage; its checkpoint
then drives predict and evaluate. Each test checks the files a command writes.
"""
from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from edgestereo import __version__
from edgestereo.cli import COMMANDS, build_parser, main
from edgestereo.data import SyntheticStereo, read_kitti_disparity, read_pfm, write_image

SHORT = ["--set", "stage1.iterations=2", "--set", "stage2.iterations=3", "--set", "stage3.iterations=2",
         "--set", "data.val.length=2", "--test-pairs", "2", "--no-bench"]


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "-o", str(out), *SHORT]) == 0
    return out


def _png(path) -> np.ndarray:
    with Image.open(path) as im:
        return np.array(im)


def test_demo_writes_its_files(demo_dir, capsys):
    report = (demo_dir / "report.md").read_text()
    assert "constant prediction" in report and "winner-take-all" in report
    info = json.loads((demo_dir / "report.json").read_text())
    for key in ("network", "constant", "wta"):
        assert np.isfinite(info[key]["epe"]) and info[key]["epe"] >= 0
        assert 0 <= info[key]["bad3"] <= 100
    sheets = sorted((demo_dir / "sheets").glob("pair_*.png"))
    assert len(sheets) == 2
    sheet = _png(sheets[0])
    assert sheet.dtype == np.uint8 and sheet.ndim == 3 and sheet.shape[1] > 3 * sheet.shape[0]
    assert _png(demo_dir / "training_curves.png").ndim == 3
    rows = list(csv.DictReader(open(demo_dir / "evaluation" / "per_image.csv")))
    assert len(rows) == 2 and all(float(r["epe"]) >= 0 for r in rows)
    assert (demo_dir / "checkpoint.pt").stat().st_size > 10_000


@pytest.fixture(scope="module")
def pair_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pairs")
    left_dir, right_dir = folder / "left", folder / "right"
    left_dir.mkdir()
    right_dir.mkdir()
    ds = SyntheticStereo(2, height=37, width=75, seed=9)  # odd size: padded and cropped back
    for i in range(2):
        s = ds[i]
        for view, d in (("left", left_dir), ("right", right_dir)):
            write_image(d / f"scene{i}.png", (s[view].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8))
    return left_dir, right_dir


def test_predict_one_pair(demo_dir, pair_files, tmp_path):
    left_dir, right_dir = pair_files
    out = tmp_path / "pred"
    ckpt = str(demo_dir / "checkpoint.pt")
    assert main(["predict", str(left_dir / "scene0.png"), str(right_dir / "scene0.png"),
                 "--checkpoint", ckpt, "-o", str(out)]) == 0
    disp, valid = read_kitti_disparity(out / "scene0_disp.png")
    assert disp.shape == (37, 75) and disp.dtype == np.float32
    raw = _png(out / "scene0_disp.png")
    assert raw.dtype == np.uint16 or raw.dtype == np.int32  # 16-bit PNG
    pfm = read_pfm(out / "scene0_disp.pfm")
    assert pfm.shape == (37, 75) and pfm.dtype == np.float32 and np.isfinite(pfm).all()
    # The 16-bit PNG holds the PFM's values to 1/256 px where they fit its range.
    inside = (pfm > 0) & (pfm < 255)
    np.testing.assert_allclose(disp[inside], pfm[inside], atol=1 / 256 + 1e-6)
    color = _png(out / "scene0_disp_color.png")
    assert color.shape == (37, 75, 3) and color.dtype == np.uint8
    edge = _png(out / "scene0_edge.png")
    assert edge.shape == (37, 75) and edge.dtype == np.uint8


def test_predict_folders_and_list(demo_dir, pair_files, tmp_path):
    left_dir, right_dir = pair_files
    ckpt = str(demo_dir / "checkpoint.pt")
    assert main(["predict", str(left_dir), str(right_dir), "--checkpoint", ckpt, "-o", str(tmp_path / "a")]) == 0
    assert sorted(p.name for p in (tmp_path / "a").glob("*_disp.pfm")) == ["scene0_disp.pfm", "scene1_disp.pfm"]
    listing = tmp_path / "pairs.txt"
    listing.write_text(f"{left_dir / 'scene1.png'} {right_dir / 'scene1.png'}\n")
    assert main(["predict", "--list", str(listing), "--checkpoint", ckpt, "-o", str(tmp_path / "b"),
                 "--ops", "reference"]) == 0
    # Both op backends give the same prediction.
    np.testing.assert_allclose(read_pfm(tmp_path / "b" / "scene1_disp.pfm"),
                               read_pfm(tmp_path / "a" / "scene1_disp.pfm"), atol=1e-3)


def test_predict_errors(demo_dir, pair_files, tmp_path):
    left_dir, right_dir = pair_files
    ckpt = str(demo_dir / "checkpoint.pt")
    left = str(left_dir / "scene0.png")
    small = tmp_path / "small.png"
    write_image(small, np.zeros((20, 30, 3), np.uint8))
    with pytest.raises(SystemExit, match="a stereo pair must have one size"):
        main(["predict", left, str(small), "--checkpoint", ckpt, "-o", str(tmp_path)])
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not an image")
    with pytest.raises(SystemExit, match="broken.png"):
        main(["predict", str(broken), left, "--checkpoint", ckpt, "-o", str(tmp_path)])
    with pytest.raises(SystemExit, match="not a readable checkpoint|not an edgestereo checkpoint"):
        main(["predict", left, left, "--checkpoint", left, "-o", str(tmp_path)])
    # A checkpoint whose weights belong to another configuration.
    import torch

    state = torch.load(ckpt, weights_only=True)
    state["config"] = {**state["config"], "width": 0.25}
    other = tmp_path / "other.pt"
    torch.save(state, other)
    with pytest.raises(SystemExit, match="does not match the model it describes"):
        main(["predict", left, left, "--checkpoint", str(other), "-o", str(tmp_path)])


def test_evaluate(demo_dir, tmp_path):
    out = tmp_path / "eval"
    assert main(["evaluate", "--dataset", "synthetic", "--num", "3", "--size", "40", "80",
                 "--checkpoint", str(demo_dir / "checkpoint.pt"), "-o", str(out), "--worst", "1"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    m = metrics["metrics"]
    assert m["count"] == 3 * 40 * 80 and m["epe"] >= 0 and 0 <= m["bad3"] <= m["bad1"] <= 100
    rows = list(csv.DictReader(open(out / "per_image.csv")))
    assert len(rows) == 3
    # Pooled over pixels: with equal pixel counts per image, the mean of the per-image EPEs.
    assert abs(np.mean([float(r["epe"]) for r in rows]) - m["epe"]) < 1e-6
    assert _png(out / "worst_01.png").ndim == 3
    with pytest.raises(SystemExit, match="--root is required"):
        main(["evaluate", "--dataset", "kitti2012", "--checkpoint", str(demo_dir / "checkpoint.pt")])


def test_help_and_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and __version__ in capsys.readouterr().out
    parser = build_parser()
    for name in COMMANDS:
        with pytest.raises(SystemExit) as exc:
            parser.parse_args([name, "--help"])
        assert exc.value.code == 0
        assert "usage: edgestereo " + name in capsys.readouterr().out


def test_console_script_runs():
    # The module entry point (the console script `edgestereo` calls the same main).
    result = subprocess.run([sys.executable, "-m", "edgestereo.cli", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    for name in COMMANDS:
        assert name in result.stdout


def test_demo_splits_its_budget_by_planned_work(tmp_path):
    from edgestereo.config import load_config
    from edgestereo.demo import stage_caps

    cfg = load_config("tiny_synthetic", ["stage1.iterations=10", "stage1.batch_size=8", "stage2.iterations=30",
                                         "stage2.batch_size=4", "stage3.iterations=0"])
    caps = stage_caps(cfg, 2.0)  # work 80 : 120 : 0 of 120 s
    assert caps.keys() == {1, 2} and caps == pytest.approx({1: 48.0, 2: 72.0})
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), *SHORT, "--set", "stage3.iterations=0"]) == 0  # a skipped stage is fine
    info = json.loads((out / "report.json").read_text())
    assert np.isfinite(info["stage_epe"]["2"]) and np.isfinite(info["network"]["epe"])
