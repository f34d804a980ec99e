"""Every ablation row of the paper's Tables 2-4 (edgestereo/configs/ablations/) trains from its config.

Each row's config is merged over tiny_synthetic and run for a handful of iterations per stage on
32 x 64 scenes: enough to show that the model, the loss and the stage plan the row asks for are
what gets built and trained (the row's numbers need the paper's data and months of CPU time).
The list below is the paper's, typed in here; a config added without a row here, or a row
missing from docs/ablations.md, fails.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from edgestereo.config import CONFIG_DIR, load_config
from edgestereo.train import LOG_NAME, train

REPO = Path(__file__).resolve().parents[1]

# name: (pyramid, use_edge, embed_edge, smoothness, output names coarse to fine, loss extra)
ROWS = {
    "t2_baseline": ("RP_2", False, False, "none", ["s2", "s1"], {}),
    "t2_edge_smoothness": ("RP_2", True, False, "edge_aware", ["s2", "s1"], {"beta": 2.0}),
    "t3_rp2": ("RP_2", True, True, "edge_aware", ["s2", "s1"], {}),
    "t2_charbonnier": ("RP_2", True, True, "charbonnier", ["s2", "s1"],
                       {"charbonnier_alpha": 0.45, "charbonnier_eps": 0.001}),
    "t2_second_order": ("RP_2", True, True, "second_order", ["s2", "s1"], {"second_order_beta": 1.0}),
    "t3_no_rp": ("no_RP", True, True, "edge_aware", ["s1"], {}),
    "t3_rp8": ("RP_8", True, True, "edge_aware", ["s8", "s4", "s2", "s1"], {}),
    "t3_rp4": ("RP_4", True, True, "edge_aware", ["s4", "s2", "s1"], {}),
    "t3_cascade": ("cascade", True, True, "edge_aware", ["s1", "cascade"], {}),
    **{f"t4_beta{b}": ("RP_4", True, True, "edge_aware", ["s4", "s2", "s1"], {"beta": float(b)})
       for b in (0, 1, 4, 8)},
}

SHORT = [
    "data.stereo={name: synthetic, length: 8, height: 32, width: 64, seed: 1, disparity_range: [1.0, 12.0]}",
    "data.edge={name: synthetic, length: 8, height: 32, width: 64, seed: 1, disparity_range: [1.0, 12.0]}",
    "data.val={name: synthetic, length: 2, height: 32, width: 64, seed: 2, disparity_range: [1.0, 12.0]}",
    "data.crop=[32,64]", "stage1.crop=null", "data.constant_pairs=2", "model.max_disp=8",
    "stage1.iterations=1", "stage2.iterations=2", "stage3.iterations=1",
    "stage1.batch_size=2", "stage2.batch_size=2", "stage3.batch_size=2",
    "train.log_every=1", "train.checkpoint_every=100", "val.batch_size=2", "val.edge_thresholds=3",
]


def test_every_shipped_ablation_has_a_row_here_and_in_the_docs():
    shipped = sorted(p.stem for p in (CONFIG_DIR / "ablations").glob("*.yaml"))
    assert shipped == sorted(ROWS)
    docs = (REPO / "docs/ablations.md").read_text()
    for name in shipped:
        assert f"-c ablations/{name}" in docs, f"docs/ablations.md has no command for {name}"


@pytest.mark.parametrize("name", sorted(ROWS))
def test_ablation_row_trains(tmp_path, name):
    pyramid, use_edge, embed, smoothness, outputs, loss_extra = ROWS[name]
    cfg = load_config(["tiny_synthetic", f"ablations/{name}"], SHORT)
    assert cfg["loss"]["smoothness"] == smoothness
    for key, value in loss_extra.items():
        assert cfg["loss"][key] == value
    res = train(cfg, tmp_path, ops="native", progress=False)
    model = res["model"]
    c = model.config
    assert (c["pyramid"], c["use_edge"], c["embed_edge"]) == (pyramid, use_edge, embed)
    assert model.output_names == outputs
    assert (model.edge is None) == (not use_edge)
    assert (model.cascade is not None) == (pyramid == "cascade")
    # 225 channels of hybrid feature without the edge embedding, 289 with it (Table 1, at width 1;
    # the tiny preset scales the embedded part).
    assert model.matching.use_edge == embed
    stages = res["stages"]
    if use_edge:
        assert stages[1]["iterations"] == 1
    else:
        assert "skipped" in stages[1]  # no edge branch: no edge pre-training
    for k in (2, 3):
        assert stages[k]["iterations"] == cfg[f"stage{k}"]["iterations"] and np.isfinite(stages[k]["val_epe"])
    with open(tmp_path / LOG_NAME, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["kind"] == "train" and r["stage"] in ("2", "3")]
    assert len(rows) == 3
    for n in outputs:  # one supervised term per output, a smoothness term unless the row has none
        assert all(np.isfinite(float(r[f"l1_{n}"])) for r in rows)
        assert all((r[f"smooth_{n}"] == "") == (smoothness == "none") for r in rows), n
