"""The paper's region metrics in ``edgestereo evaluate``: KITTI 2015's D1-bg / D1-fg / D1-all
from its object maps (Table 10), the error near boundaries (``--boundary-band``, Table 6), and
the edge ODS/OIS of an edge dataset (``--dataset edges``, Table 5).

The accumulator is checked on the hand-computed case of tests/test_metrics.py; the command line
on fixture trees, against the same metrics recomputed here from the model's own predictions.
"""
from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest
import torch

from edgestereo.accumulators import RegionScores
from edgestereo.cli import main
from edgestereo.data import write_edge_map, write_image, write_kitti_disparity
from edgestereo.metrics import EdgeMetrics, boundary_band, disparity_metrics

H, W = 32, 64

# tests/test_metrics.py's case: errors 0.5, 2, 3.5, 6 | (invalid), 55, 5, 0
PRED = torch.tensor([[1.0, 2.0, 3.0, 10.0], [0.0, 5.0, 105.0, 7.0]])
GT = torch.tensor([[1.5, 4.0, 6.5, 4.0], [0.0, 60.0, 100.0, 7.0]])
VALID = torch.tensor([[True, True, True, True], [False, True, True, True]])
OBJ = torch.tensor([[0, 0, 3, 3], [1, 2, 0, 0]])


def test_region_scores_by_hand():
    edge = torch.zeros(1, 2, 4)
    edge[0, 0, 3] = 1.0  # a boundary at (0, 3): band 1 holds (0, 2), (0, 3), (1, 3)
    sample = {"disparity": GT[None], "valid": VALID[None], "obj_map": (OBJ > 0)[None], "edge": edge}
    acc = RegionScores(band=1)
    row = {}
    acc.update(sample, {"disparity": PRED[None], "edge": None}, row)
    r = acc.result()["regions"]
    assert list(r) == ["bg", "fg", "all", "boundary"]
    assert (r["fg"]["count"], r["fg"]["d1"], r["fg"]["epe"]) == (3, pytest.approx(100.0), pytest.approx(64.5 / 3))
    assert (r["bg"]["count"], r["bg"]["d1"], r["bg"]["epe"]) == (4, pytest.approx(0.0), pytest.approx(7.5 / 4))
    assert r["all"]["d1"] == pytest.approx(100 * 3 / 7)
    assert r["boundary"]["count"] == 3 and r["boundary"]["epe"] == pytest.approx(9.5 / 3)
    assert row["fg_d1"] == pytest.approx(100.0) and row["boundary_epe"] == pytest.approx(9.5 / 3)
    # Without obj_map or band nothing is added; a band needs boundaries from somewhere.
    empty = RegionScores()
    empty.update({"disparity": GT[None], "valid": VALID[None]}, {"disparity": PRED[None], "edge": None}, {})
    assert empty.result() == {}
    with pytest.raises(ValueError, match="no edge ground truth and the model no edge branch"):
        RegionScores(band=2).update({"disparity": GT[None], "valid": VALID[None]},
                                    {"disparity": PRED[None], "edge": None}, {})


@pytest.fixture(scope="module")
def kitti2015(tmp_path_factory):
    """Two KITTI 2015 training pairs with dense ground truth and object maps."""
    root = tmp_path_factory.mktemp("kitti2015")
    rng = np.random.default_rng(0)
    for i in range(2):
        name = f"{i:06d}_10.png"
        for view in ("image_2", "image_3"):
            os.makedirs(root / "training" / view, exist_ok=True)
            write_image(root / "training" / view / name, rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
        d = rng.uniform(1, 8, (H, W))
        for gt in ("disp_occ_0", "disp_noc_0"):
            os.makedirs(root / "training" / gt, exist_ok=True)
            write_kitti_disparity(root / "training" / gt / name, d, d > 0)
        obj = np.zeros((H, W), np.uint8)
        obj[4:20, 10 + 5 * i:40] = 1 + i
        os.makedirs(root / "training" / "obj_map", exist_ok=True)
        from PIL import Image

        Image.fromarray(obj).save(root / "training" / "obj_map" / name)
    return root


def _predictions(checkpoint, samples):
    from edgestereo.api import load_model, outputs_at_input_size

    model = load_model(checkpoint)
    with torch.no_grad():
        return [outputs_at_input_size(model(s["left"][None], s["right"][None]), (H, W)) for s in samples]


def test_kitti2015_d1_by_object_map_and_near_boundaries(kitti2015, tiny_checkpoint, tmp_path, capsys):
    from edgestereo.data import KITTIStereo

    out = tmp_path / "eval"
    assert main(["evaluate", "--dataset", "kitti2015", "--split", "trainval", "--root", str(kitti2015),
                 "--checkpoint", str(tiny_checkpoint), "--boundary-band", "1", "-o", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "foreground (obj_map > 0)" in printed and "near boundaries" in printed and ">4px %" in printed
    m = json.loads((out / "metrics.json").read_text())
    assert m["settings"]["obj_map"] is True and m["settings"]["boundary_band"] == 1
    # The same numbers from the model's predictions, pooled over the two pairs by hand.
    samples = [s for s in KITTIStereo(kitti2015, 2015, "trainval", obj_map=True)]
    preds = _predictions(tiny_checkpoint, samples)
    pred = torch.stack([p["disparity"][0] for p in preds])
    gt = torch.stack([s["disparity"] for s in samples])
    valid = torch.stack([s["valid"] for s in samples])
    fg = torch.stack([s["obj_map"] for s in samples])
    near = torch.stack([boundary_band(p["edge"][0], 1) for p in preds])  # KITTI has no edges: the model's
    for name, mask in (("fg", fg), ("bg", ~fg), ("all", torch.ones_like(fg)), ("boundary", near)):
        want = disparity_metrics(pred, gt, valid & mask)
        got = m["regions"][name]
        assert got["count"] == want["count"] > 0, name
        for key in ("epe", "d1", "bad3"):
            assert got[key] == pytest.approx(want[key], rel=1e-6, abs=1e-9), (name, key)
    assert m["regions"]["all"]["d1"] == pytest.approx(m["metrics"]["d1"], rel=1e-9)
    assert "bad4" in m["metrics"]
    rows = list(csv.DictReader(open(out / "per_image.csv")))
    assert {"fg_d1", "bg_d1", "all_d1", "boundary_epe"} <= set(rows[0])
    # Without --boundary-band: the object-map regions only; KITTI 2012 has no object maps at all.
    plain = tmp_path / "plain"
    assert main(["evaluate", "--dataset", "kitti2015", "--split", "trainval", "--root", str(kitti2015),
                 "--checkpoint", str(tiny_checkpoint), "-o", str(plain), "--no-progress"]) == 0
    assert list(json.loads((plain / "metrics.json").read_text())["regions"]) == ["bg", "fg", "all"]
    with pytest.raises(SystemExit, match="--boundary-band: expected a distance >= 0"):
        main(["evaluate", "--dataset", "kitti2015", "--split", "trainval", "--root", str(kitti2015),
              "--checkpoint", str(tiny_checkpoint), "--boundary-band", "-1", "-o", str(plain)])


def test_edge_dataset_ods_ois(tmp_path, tiny_checkpoint, capsys):
    from edgestereo.api import load_model, outputs_at_input_size
    from edgestereo.data import EdgeDataset

    root = tmp_path / "edges"
    rng = np.random.default_rng(1)
    (root / "images").mkdir(parents=True)
    (root / "edges").mkdir()
    for name in ("a", "b"):
        write_image(root / "images" / f"{name}.png", rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
        e = np.zeros((H, W))
        e[rng.integers(0, H, 20), rng.integers(0, W, 20)] = 1.0
        write_edge_map(root / "edges" / f"{name}.png", e)
    out = tmp_path / "eval"
    assert main(["evaluate", "--dataset", "edges", "--root", str(root), "--checkpoint", str(tiny_checkpoint),
                 "--edge-thresholds", "9", "-o", str(out), "--no-progress"]) == 0
    assert "edges: 2 images" in capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    # The same ODS/OIS from the model's edge maps, computed here.
    model, want = load_model(tiny_checkpoint), EdgeMetrics(thresholds=9)
    for s in EdgeDataset(root, list_file=None):
        with torch.no_grad():
            e = model.forward_edge(s["image"][None])["edge"]
        want.update(outputs_at_input_size({"disparity": None, "edge": e}, (H, W))["edge"][0], s["edge"])
    for key, value in want.compute().items():
        assert m["edge_metrics"][key] == pytest.approx(value, rel=1e-9), key
    assert m["count"] == 2 and len(list(csv.DictReader(open(out / "per_image.csv")))) == 2
    with pytest.raises(SystemExit, match="--worst applies to stereo datasets"):
        main(["evaluate", "--dataset", "edges", "--root", str(root), "--checkpoint", str(tiny_checkpoint),
              "--worst", "1", "-o", str(out)])
    with pytest.raises(SystemExit, match="--boundary-band applies to"):
        main(["evaluate", "--dataset", "edges", "--root", str(root), "--checkpoint", str(tiny_checkpoint),
              "--boundary-band", "1", "-o", str(out)])
