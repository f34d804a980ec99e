"""``edgestereo evaluate`` and :func:`edgestereo.evaluate.evaluate_model`: streaming (only the K
worst predictions kept), the settings in metrics.json, the dataset options (FlyingThings3D pass
and protocol, KITTI noc/occ, Middlebury resolution and non-occluded pixels), the per-pair mean,
and the same numbers as training validation on the same checkpoint and data.

The datasets are small fixture trees in the published layouts, written here.
"""
from __future__ import annotations

import csv
import json
import weakref

import numpy as np
import pytest
import torch

from edgestereo.cli import main
from edgestereo.data import SyntheticStereo, write_edge_map, write_image, write_kitti_disparity, write_pfm

H, W = 32, 64


@pytest.fixture(scope="module")
def checkpoint(tiny_checkpoint):
    return str(tiny_checkpoint)


def _images(seed):
    s = SyntheticStereo(1, height=H, width=W, seed=seed)[0]
    return [(s[v].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8) for v in ("left", "right")]


def _gt(seed, high_fraction=0.0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(1, 12, size=(H, W)).astype(np.float32)
    d[: int(round(high_fraction * H))] = 350.0  # rows of disparities far above 192 and 300
    return d


@pytest.fixture(scope="module")
def ft3d(tmp_path_factory):
    """FlyingThings3D TEST: pair 0006 with 40 % of its ground truth at 350 px, pair 0007 without;
    the final pass a noisier rendering than the clean one."""
    root = tmp_path_factory.mktemp("FlyingThings3D")
    for k, (frame, high) in enumerate((("0006", 0.4), ("0007", 0.0))):
        left, right = _images(k)
        noisy = [np.clip(a.astype(int) + np.random.default_rng(k).integers(-40, 40, a.shape), 0, 255).astype(np.uint8)
                 for a in (left, right)]
        for pass_name, (l, r) in (("clean", (left, right)), ("final", noisy)):
            seq = root / f"frames_{pass_name}pass" / "TEST" / "A" / "0000"
            for view, img in (("left", l), ("right", r)):
                (seq / view).mkdir(parents=True, exist_ok=True)
                write_image(seq / view / f"{frame}.png", img)
        (root / "disparity" / "TEST" / "A" / "0000" / "left").mkdir(parents=True, exist_ok=True)
        write_pfm(root / "disparity" / "TEST" / "A" / "0000" / "left" / f"{frame}.pfm", _gt(k, high))
    return root


def _evaluate(tmp_path, *args) -> dict:
    out = tmp_path / "eval"
    assert main(["evaluate", *args, "-o", str(out), "--no-progress"]) == 0
    return json.loads((out / "metrics.json").read_text())


def test_flyingthings3d_pass_and_protocol(ft3d, checkpoint, tmp_path, capsys):
    base = ["--dataset", "flyingthings3d", "--root", str(ft3d), "--checkpoint", checkpoint]
    default = _evaluate(tmp_path, *base)
    s = default["settings"]
    assert (s["pass_name"], s["protocol"], s["split"]) == ("final", 2, "test")  # the protocol training validates with
    assert default["metrics"] == _evaluate(tmp_path, *base, "--pass", "final", "--protocol", "2")["metrics"]
    clean = _evaluate(tmp_path, *base, "--pass", "clean")
    assert clean["settings"]["pass_name"] == "clean" and clean["metrics"]["epe"] != default["metrics"]["epe"]
    # Protocol 2 scores the pixels below 192: 60 % of pair 0006 and all of 0007; none scores all.
    assert default["metrics"]["count"] == round(0.6 * H) * W + H * W
    assert _evaluate(tmp_path, *base, "--protocol", "none")["metrics"]["count"] == 2 * H * W
    p1 = _evaluate(tmp_path, *base, "--protocol", "1")  # drops pair 0006 (> 25 % above 300)
    assert p1["count"] == 1 and p1["settings"]["protocol1_dropped"] == 1 and p1["metrics"]["count"] == H * W
    main(["evaluate", *base, "--protocol", "1", "-o", str(tmp_path / "p1")])
    assert "protocol 1 scan" in capsys.readouterr().err  # the scan has its own progress bar (with an ETA)


def test_settings_in_metrics_json_and_the_per_pair_mean(checkpoint, tmp_path):
    m = _evaluate(tmp_path, "--dataset", "synthetic", "--num", "3", "--size", str(H), str(W),
                  "--checkpoint", checkpoint, "--gt-range", "0", "16", "--ops", "reference")
    s = m["settings"]
    assert s["dataset"] == "synthetic" and s["num"] == 3 and s["size"] == [H, W] and s["seed"] == 1000
    assert s["gt_range"] == [0.0, 16.0] and s["ops"] == "reference" and s["checkpoint"].endswith("tiny.pt")
    assert len(s["checkpoint_sha256"]) == 64 and s["model"]["max_disp"] == 8
    for key in ("edgestereo", "torch", "threads", "edge_thresholds", "batch_size", "command", "date"):
        assert key in s
    rows = list(csv.DictReader(open(tmp_path / "eval" / "per_image.csv")))
    counts = [int(r["count"]) for r in rows]
    assert len(set(counts)) > 1  # the range leaves the pairs different pixel counts: mean != pooled
    epe = [float(r["epe"]) for r in rows]
    assert m["per_image_mean"]["epe"] == pytest.approx(np.mean(epe), rel=1e-5)
    assert m["metrics"]["epe"] == pytest.approx(np.average(epe, weights=counts), rel=1e-5)
    assert m["per_image_mean"]["epe"] != pytest.approx(m["metrics"]["epe"], rel=1e-6)


def test_evaluation_streams(checkpoint):
    """Memory does not grow with the dataset: only the ``worst`` predictions are kept alive."""
    from edgestereo.api import load_model
    from edgestereo.evaluate import evaluate_model

    model = load_model(checkpoint)
    outputs, alive = [], []

    class Recording(torch.nn.Module):
        def __init__(self, inner):
            super().__init__()
            self.inner = inner

        def forward(self, left, right):
            out = self.inner(left, right)
            outputs.append(weakref.ref(out["disparity"]))
            return out

    class Counting(torch.utils.data.Dataset):
        def __init__(self):
            self.data = SyntheticStereo(12, height=H, width=W, seed=5)

        def __len__(self):
            return len(self.data)

        def __getitem__(self, i):
            alive.append(sum(r() is not None for r in outputs))
            return self.data[i]

    res = evaluate_model(Recording(model), Counting(), worst=2, progress=False)
    assert res["count"] == 12 and max(alive) <= 3  # the 2 worst and at most the one just scored
    worst = sorted(res["per_image"], key=lambda r: -r["epe"])[:2]
    assert [w["index"] for w in res["worst"]] == [r["index"] for r in worst]


def test_evaluate_and_training_validation_agree(ft3d, checkpoint, tmp_path):
    """One checkpoint, one dataset: the same numbers from `edgestereo evaluate` (its defaults) and
    from the validation during training (the config's defaults), edge ODS/OIS included."""
    from edgestereo.api import load_model
    from edgestereo.config import load_config
    from edgestereo.training.data import build_dataset
    from edgestereo.training.validation import evaluate as validate

    model = load_model(checkpoint)
    cfg = load_config(None, [f"data.val.root={ft3d}"])
    val = validate(model, build_dataset(cfg["data"]["val"], "data.val"), 5.0, cfg)
    m = _evaluate(tmp_path, "--dataset", "flyingthings3d", "--root", str(ft3d), "--checkpoint", checkpoint)
    assert (m["metrics"]["epe"], m["metrics"]["bad3"], m["metrics"]["count"]) == \
        (val["val_epe"], val["val_d3"], val["val_pixels"])
    cfg = load_config(None, [f"data.val={{name: synthetic, length: 3, height: {H}, width: {W}, seed: 1000}}"])
    val = validate(model, build_dataset(cfg["data"]["val"], "data.val"), 5.0, cfg)
    m = _evaluate(tmp_path, "--dataset", "synthetic", "--num", "3", "--size", str(H), str(W), "--checkpoint", checkpoint)
    assert (m["metrics"]["epe"], m["edge_metrics"]["ods"], m["edge_metrics"]["ois"]) == \
        (val["val_epe"], val["edge_ods"], val["edge_ois"])


def test_kitti_gt_noc_or_occ(checkpoint, tmp_path):
    root = tmp_path / "kitti2015"
    t = root / "training"
    for i in range(2):
        left, right = _images(20 + i)
        name = f"{i:06d}_10.png"
        for sub, img in (("image_2", left), ("image_3", right)):
            (t / sub).mkdir(parents=True, exist_ok=True)
            write_image(t / sub / name, img)
        occ = _gt(i)
        noc_valid = np.ones((H, W), bool)
        noc_valid[:, :10] = False  # the occluded band at the left border
        for sub, valid in (("disp_occ_0", np.ones((H, W), bool)), ("disp_noc_0", noc_valid)):
            (t / sub).mkdir(parents=True, exist_ok=True)
            write_kitti_disparity(t / sub / name, occ, valid)
    base = ["--dataset", "kitti2015", "--root", str(root), "--split", "trainval", "--checkpoint", checkpoint]
    occ = _evaluate(tmp_path, *base)
    noc = _evaluate(tmp_path, *base, "--gt", "noc")
    assert occ["settings"]["gt"] == "occ" and noc["settings"]["gt"] == "noc"
    assert occ["metrics"]["count"] == 2 * H * W and noc["metrics"]["count"] == 2 * H * (W - 10)


def test_middlebury_resolution_and_nocc(checkpoint, tmp_path):
    root = tmp_path / "MiddEval3"
    for res, scale in (("Q", 1), ("H", 2)):
        d = root / f"training{res}" / "Piano"
        d.mkdir(parents=True)
        left, right = (np.repeat(np.repeat(a, scale, 0), scale, 1) for a in _images(30))
        write_image(d / "im0.png", left)
        write_image(d / "im1.png", right)
        write_pfm(d / "disp0GT.pfm", np.full((H * scale, W * scale), 4.0 * scale, np.float32))
        mask = np.full((H * scale, W * scale), 255, np.uint8)
        mask[:, : 8 * scale] = 128  # occluded
        write_edge_map(d / "mask0nocc.png", mask / 255.0)
    base = ["--dataset", "middlebury", "--root", str(root), "--checkpoint", checkpoint]
    q = _evaluate(tmp_path, *base)
    assert (q["settings"]["resolution"], q["settings"]["nocc"], q["metrics"]["count"]) == ("Q", False, H * W)
    h = _evaluate(tmp_path, *base, "--resolution", "H", "--nocc")
    assert (h["settings"]["resolution"], h["settings"]["nocc"]) == ("H", True)
    assert h["metrics"]["count"] == (2 * H) * (2 * W - 16)


def test_options_for_another_dataset_are_errors(checkpoint):
    for option in (["--pass", "final"], ["--gt", "noc"], ["--resolution", "H"], ["--nocc"], ["--protocol", "1"]):
        with pytest.raises(SystemExit, match=f"{option[0]} applies to"):
            main(["evaluate", "--dataset", "synthetic", "--checkpoint", checkpoint, *option])
