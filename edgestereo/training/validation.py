"""Validation during training: the model's disparity (and edge) metrics on the held-out
set against the constant prediction."""
from __future__ import annotations

import torch
from torch.utils.data import DataLoader

from ..config import ConfigError
from ..losses import resize_to_scale
from ..metrics import DisparityMetrics, EdgeMetrics
from ..model import EdgeStereo


@torch.no_grad()
def evaluate(model: EdgeStereo, dataset, constant: float, cfg: dict) -> dict:
    """Disparity metrics of ``model`` (eval mode) and of the constant prediction over ``dataset``,
    plus edge ODS/OIS when the samples have edge ground truth and the model an edge branch."""
    modes = {m: m.training for m in model.modules()}
    model.eval()
    v = cfg["val"]
    rng = None if v["gt_range"] is None else tuple(v["gt_range"])
    ours, const = DisparityMetrics(rng), DisparityMetrics(rng)
    edges = None
    if v["max_pairs"] is not None and v["max_pairs"] < len(dataset):
        dataset = torch.utils.data.Subset(dataset, range(v["max_pairs"]))
    loader = DataLoader(dataset, batch_size=v["batch_size"], shuffle=False, num_workers=0)
    try:
        for batch in loader:
            out = model(batch["left"], batch["right"])
            gt, valid = batch["disparity"], batch["valid"]
            ours.update(out["disparity"], gt, valid)
            const.update(torch.full_like(gt, constant), gt, valid)
            if out.get("edge") is not None and "edge" in batch:
                if edges is None:
                    edges = EdgeMetrics(thresholds=v["edge_thresholds"])
                edges.update(resize_to_scale(out["edge"], 2, 1, tuple(gt.shape[-2:])), batch["edge"])
    finally:
        for m, training in modes.items():
            m.training = training
    a, c = ours.compute(), const.compute()
    res = {"val_epe": a["epe"], "val_d3": a["bad3"], "val_bad1": a["bad1"], "val_d1": a["d1"],
           "const_epe": c["epe"], "const_d3": c["bad3"], "val_pairs": len(dataset), "val_pixels": a["count"]}
    if edges is not None:
        e = edges.compute()
        res.update(edge_ods=e["ods"], edge_ois=e["ois"])
    return res


def mean_disparity(dataset, pairs: int) -> float:
    """The mean valid ground-truth disparity of the first ``pairs`` samples (no augmentation)."""
    total, count = 0.0, 0
    for i in range(min(pairs, len(dataset))):
        s = dataset[i]
        d, v = s["disparity"], s["valid"].bool()
        total += float(d[v].double().sum())
        count += int(v.sum())
    if count == 0:
        raise ConfigError(f"data.stereo: no valid ground truth in the first {pairs} pairs")
    return total / count

