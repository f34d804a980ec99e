"""Validation during training: the model's disparity (and edge) metrics on the held-out
set against the constant prediction, computed by the same streaming evaluation as
``edgestereo evaluate`` (:func:`edgestereo.evaluate.evaluate_model`), so that one checkpoint
gets the same numbers from both."""
from __future__ import annotations

from .. import accumulators as A
from ..config import ConfigError
from ..evaluate import evaluate_model
from ..model import EdgeStereo


def evaluate(model: EdgeStereo, dataset, constant: float, cfg: dict) -> dict:
    """Disparity metrics of ``model`` (eval mode; its modes are restored) and of the constant
    prediction over ``dataset``, plus edge ODS/OIS when the samples have edge ground truth and
    the model an edge branch."""
    v = cfg["val"]
    rng = None if v["gt_range"] is None else tuple(v["gt_range"])
    accs = A.standard(rng, v["edge_thresholds"]) + [A.ConstantBaseline(constant, rng)]
    r = evaluate_model(model, dataset, limit=v["max_pairs"], batch_size=v["batch_size"], accumulators=accs,
                       progress=False, keep_rows=False)
    a, c = r["metrics"], r["constant"]
    res = {"val_epe": a["epe"], "val_d3": a["bad3"], "val_bad1": a["bad1"], "val_d1": a["d1"],
           "val_epe_mean": r["per_image_mean"]["epe"], "const_epe": c["epe"], "const_d3": c["bad3"],
           "val_pairs": r["count"], "val_pixels": a["count"]}
    if "edge_metrics" in r:
        e = r["edge_metrics"]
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
