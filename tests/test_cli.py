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
    for name in COMMANDS:
        with pytest.raises(SystemExit) as exc:
            build_parser(name).parse_args([name, "--help"])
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


# ----------------------------------------------------------------------------- predict: inputs and outputs

def _write_pair(folder, left_name, right_name, seed, size=(24, 40)):
    s = SyntheticStereo(1, height=size[0], width=size[1], seed=seed)[0]
    for view, name in (("left", left_name), ("right", right_name)):
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        write_image(path, (s[view].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8))


def test_predict_names_never_collide(demo_dir, tmp_path):
    # A Middlebury-style list: every left image is im0.png. Relative to the list's folder, with a
    # third (ground-truth) column, and one pair listed twice.
    data = tmp_path / "MiddEval3"
    for scene, seed in (("Adirondack", 1), ("Piano", 2)):
        _write_pair(data / scene, "im0.png", "im1.png", seed)
    listing = data / "list.txt"
    listing.write_text("Adirondack/im0.png Adirondack/im1.png Adirondack/disp0GT.pfm\n"
                       "# a comment\nPiano/im0.png Piano/im1.png\nPiano/im0.png Piano/im1.png\n")
    out = tmp_path / "out"
    assert main(["predict", "--list", str(listing), "--checkpoint", str(demo_dir / "checkpoint.pt"),
                 "-o", str(out), "--formats", "pfm"]) == 0
    written = sorted(p.relative_to(out).as_posix() for p in out.rglob("*.pfm"))
    assert written == ["Adirondack/im0_disp.pfm", "Piano/im0_line3_disp.pfm", "Piano/im0_line4_disp.pfm"]
    # The same list from elsewhere, paths relative to --root.
    moved = tmp_path / "elsewhere.txt"
    moved.write_text("Piano/im0.png Piano/im1.png\n")
    assert main(["predict", "--list", str(moved), "--root", str(data), "--checkpoint",
                 str(demo_dir / "checkpoint.pt"), "-o", str(tmp_path / "out2"), "--formats", "pfm"]) == 0
    np.testing.assert_array_equal(read_pfm(tmp_path / "out2" / "im0_disp.pfm"),
                                  read_pfm(out / "Piano" / "im0_line3_disp.pfm"))


def test_predict_kitti_folders_and_submission(demo_dir, tmp_path):
    left, right = tmp_path / "image_2", tmp_path / "image_3"
    for i, frame in ((0, "10"), (0, "11"), (1, "10")):
        _write_pair(tmp_path, f"image_2/{i:06d}_{frame}.png", f"image_3/{i:06d}_{frame}.png", 10 * i + int(frame))
    ckpt = str(demo_dir / "checkpoint.pt")
    out = tmp_path / "pred"
    assert main(["predict", str(left), str(right), "--checkpoint", ckpt, "-o", str(out), "--formats", "png"]) == 0
    assert sorted(p.name for p in out.glob("*.png")) == ["000000_10_disp.png", "000001_10_disp.png"]  # no _11
    assert main(["predict", str(left), str(right), "--checkpoint", ckpt, "-o", str(tmp_path / "all"),
                 "--formats", "png", "--all-frames"]) == 0
    assert len(list((tmp_path / "all").glob("*.png"))) == 3
    sub = tmp_path / "submission"
    assert main(["predict", str(left), str(right), "--checkpoint", ckpt, "-o", str(sub), "--kitti-submission"]) == 0
    assert sorted(p.relative_to(sub).as_posix() for p in sub.rglob("*") if p.is_file()) == \
        ["disp_0/000000_10.png", "disp_0/000001_10.png"]
    disp, valid = read_kitti_disparity(sub / "disp_0" / "000000_10.png")
    assert disp.shape == (24, 40) and valid.all()  # dense: every pixel has a prediction
    assert _png(sub / "disp_0" / "000000_10.png").dtype in (np.uint16, np.int32)
    with pytest.raises(SystemExit, match="not a KITTI frame"):  # named so before anything is predicted
        main(["predict", str(left), str(right), "--checkpoint", ckpt, "-o", str(sub), "--kitti-submission",
              "--all-frames"])


def _list(folder, *lines):  # a pair list in folder
    path = folder / "pairs.txt"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_predict_skip_errors_and_formats(demo_dir, tmp_path, capsys):
    _write_pair(tmp_path, "good/l.png", "good/r.png", 3)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "l.png").write_bytes(b"not an image")
    listing = _list(tmp_path, "bad/l.png good/r.png", "good/l.png good/r.png")
    args = ["predict", "--list", str(listing), "--checkpoint", str(demo_dir / "checkpoint.pt"), "-o", str(tmp_path / "o")]
    with pytest.raises(SystemExit, match=r"pairs.txt:1: .*bad/l.png"):  # without --skip-errors: stops, naming it
        main(args)
    assert main(args + ["--skip-errors", "--formats", "pfm,edge"]) == 1  # reported, the rest predicted
    assert "bad/l.png" in capsys.readouterr().err
    assert sorted(p.relative_to(tmp_path / "o").as_posix() for p in (tmp_path / "o").rglob("*") if p.is_file()) == \
        ["errors.txt", "good/l_disp.pfm", "good/l_edge.png"]
    assert "pairs.txt:1" in (tmp_path / "o" / "errors.txt").read_text()
    with pytest.raises(SystemExit):
        main(args + ["--formats", "png,jpeg"])


def test_colour_range_covers_full_resolution_disparities(tmp_path):
    from edgestereo.api import disparity_range
    from edgestereo.commands.predict import write_outputs

    config = {"max_disp": 16}  # correlation at 1/2 resolution: disparities up to 32 px at full resolution
    ramp = np.tile(np.linspace(0, disparity_range(config), 65, dtype=np.float32), (4, 1))
    write_outputs(tmp_path, "ramp", {"disparity": ramp}, ("color",), disparity_range(config))
    colour = _png(tmp_path / "ramp_disp_color.png")[0].astype(int)
    upper = colour[33:]  # 16..32 px: each a colour of its own, none saturated
    assert len({tuple(c) for c in upper}) == len(upper)
    assert disparity_range(config) == 32


# ----------------------------------------------------------------------------- the command line itself

def _run_python(code: str) -> str:
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_help_and_version_import_no_torch():
    # What keeps `edgestereo --help` / `--version` well under 0.5 s (bench/cli_startup.py measures it).
    code = """
import sys
from edgestereo.cli import main
for argv in (["--version"], ["--help"], ["predict", "--help"], ["evaluate", "--help"], ["train", "--help"],
             ["demo", "--help"], ["export", "--help"]):  # not bench: its options come from the op registry
    try:
        main(argv)
    except SystemExit as e:
        assert e.code == 0, argv
    heavy = [m for m in ("torch", "numpy", "edgestereo_ops") if m in sys.modules]
    assert not heavy, (argv, heavy)
print("ok")
"""
    assert _run_python(code).strip().endswith("ok")


def test_every_option_has_help_and_each_command_says_what_it_writes():
    import argparse

    for name in COMMANDS:
        parser = build_parser(name)
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[name]
        for action in sub._actions:
            assert action.help and action.help != argparse.SUPPRESS, f"{name} {action.option_strings or action.dest}"
        if name != "bench":  # bench prints its table (and --json FILE)
            assert "Writes" in sub.description, name


def test_python_m_edgestereo():
    result = subprocess.run([sys.executable, "-m", "edgestereo", "--version"], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.strip() == f"edgestereo {__version__}"


def test_ops_choices_are_the_registry_backends():
    from edgestereo.commands import OPS_BACKENDS
    from edgestereo_ops.registry import BACKENDS

    assert tuple(OPS_BACKENDS) == tuple(BACKENDS)
