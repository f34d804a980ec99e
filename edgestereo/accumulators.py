"""Streaming accumulators of an evaluation: each sees one pair at a time and keeps only
what its result needs (sums and counts; the K worst pairs), so memory does not grow with
the dataset (:func:`edgestereo.evaluate.evaluate_model`).

An accumulator has ``update(sample, pred, row)`` and ``result()``:

- ``sample``: the dataset's sample dict (``left``, ``disparity``, ``valid``, optional ``edge``, ...);
- ``pred``: the model's outputs at the input size, ``{"disparity": Tensor[1, H, W],
  "edge": Tensor[1, H, W] or None}`` (the edge map on the model's grid,
  :func:`edgestereo.api.outputs_at_input_size`);
- ``row``: the pair's row of ``per_image.csv`` so far; ``update`` adds its columns to it (later
  accumulators may read the columns of earlier ones);
- ``result()``: the entries it adds to ``metrics.json``.

A new metric is a new class here and one line where the list is made (:func:`standard`).
"""
from __future__ import annotations

import heapq
import math

import torch

from .metrics import DisparityMetrics, EdgeMetrics, RegionMetrics, boundary_band, kitti_regions

DISPARITY_KEYS = ("epe", "bad1", "bad2", "bad3", "bad4", "bad5", "d1")


class PooledDisparity:
    """EPE, bad-k and D1 pooled over pixels (every valid pixel of every pair counts once); the
    pair's own values as its CSV columns."""

    def __init__(self, gt_range=None):
        self.metrics = DisparityMetrics(gt_range)

    def update(self, sample, pred, row) -> None:
        row.update(self.metrics.update(pred["disparity"], sample["disparity"], sample["valid"]))

    def result(self) -> dict:
        return {"metrics": self.metrics.compute()}


class MeanOverPairs:
    """The mean over pairs of each pair's EPE, bad-k and D1 (PSMNet's and GwcNet's average);
    pairs without a scored pixel are left out. Reads the columns :class:`PooledDisparity` wrote."""

    def __init__(self):
        self.sums = dict.fromkeys(DISPARITY_KEYS, 0.0)
        self.pairs = 0

    def update(self, sample, pred, row) -> None:
        if row["count"] == 0:
            return
        for k in DISPARITY_KEYS:
            self.sums[k] += row[k]
        self.pairs += 1

    def result(self) -> dict:
        n = self.pairs
        return {"per_image_mean": {**{k: (v / n if n else math.nan) for k, v in self.sums.items()}, "pairs": n}}


class EdgeScores:
    """Edge ODS/OIS over the pairs that have edge ground truth (when the model has an edge branch)."""

    def __init__(self, thresholds):
        self.metrics = EdgeMetrics(thresholds=thresholds)

    def update(self, sample, pred, row) -> None:
        if pred.get("edge") is not None and "edge" in sample:
            self.metrics.update(pred["edge"], sample["edge"])

    def result(self) -> dict:
        return {"edge_metrics": self.metrics.compute()} if self.metrics.images else {}


class RegionScores:
    """Disparity metrics over regions of each pair (:class:`edgestereo.metrics.RegionMetrics`):

    - ``bg`` / ``fg`` / ``all``: KITTI 2015's background and foreground objects, from the sample's
      ``obj_map`` (D1-bg / D1-fg / D1-all of the paper's Table 10); pairs without one add nothing;
    - ``boundary`` (with ``band``): the pixels within ``band`` px of a boundary (Table 6). The
      boundaries are the sample's edge ground truth where the dataset has one, else the model's
      own edge prediction (Table 6 takes EdgeStereo's edge predictions as KITTI's boundaries),
      thresholded at ``threshold``.

    Adds ``{region}_epe`` / ``{region}_d1`` / ``{region}_bad3`` columns to the pair's row and
    ``regions`` (region -> pooled metrics) to the results.
    """

    def __init__(self, band: int | None = None, gt_range=None, threshold: float = 0.5):
        self.band, self.threshold = band, threshold
        self.metrics = RegionMetrics(("bg", "fg", "all", "boundary"), gt_range)
        self.seen: list[str] = []

    def update(self, sample, pred, row) -> None:
        regions = dict(kitti_regions(sample["obj_map"])) if "obj_map" in sample else {}
        if self.band is not None:
            edges = sample["edge"] if "edge" in sample else pred.get("edge")
            if edges is None:
                raise ValueError("--boundary-band: the pair has no edge ground truth and the model no edge branch "
                                 "to take the boundaries from")
            regions["boundary"] = boundary_band(edges, self.band, self.threshold)
        if not regions:
            return
        scored = self.metrics.update(pred["disparity"], sample["disparity"], sample["valid"], regions)
        for name, m in scored.items():
            row.update({f"{name}_{k}": m[k] for k in ("epe", "bad3", "d1")})
            if name not in self.seen:
                self.seen.append(name)

    def result(self) -> dict:
        if not self.seen:
            return {}
        computed = self.metrics.compute()
        return {"regions": {name: computed[name] for name in self.seen}}


class ConstantBaseline:
    """The metrics of a constant prediction (``value`` px everywhere) on the same pixels."""

    def __init__(self, value: float, gt_range=None):
        self.value, self.gt_range = value, gt_range
        self.metrics = DisparityMetrics(gt_range)

    def update(self, sample, pred, row) -> None:
        gt = sample["disparity"]
        self.metrics.update(torch.full_like(gt, self.value), gt, sample["valid"])

    def result(self) -> dict:
        return {"constant": {**self.metrics.compute(), "value": self.value}}


class WorstPairs:
    """The ``k`` pairs of largest EPE, with their predictions (a heap of at most ``k``)."""

    def __init__(self, k: int):
        self.k = k
        self.heap: list = []  # (epe, -index, name, pred): the smallest EPE on top

    def update(self, sample, pred, row) -> None:
        if self.k <= 0 or math.isnan(row["epe"]):
            return
        # Ordered by (EPE, -index): among equal EPEs the earlier pair is kept.
        item = (row["epe"], -row["index"], row["name"], {key: v for key, v in pred.items() if v is not None})
        if len(self.heap) < self.k:
            heapq.heappush(self.heap, item)
        elif item[:2] > self.heap[0][:2]:
            heapq.heapreplace(self.heap, item)

    def worst(self) -> list[tuple[float, int, str, dict]]:
        """``(epe, index, name, pred)`` from the worst down."""
        return [(e, -i, n, p) for e, i, n, p in sorted(self.heap, key=lambda t: (-t[0], -t[1]))]

    def result(self) -> dict:
        return {"worst": [{"name": n, "index": i, "epe": e} for e, i, n, _ in self.worst()]}


def standard(gt_range=None, edge_thresholds=99, worst: int = 0, band: int | None = None) -> list:
    """The accumulators of ``edgestereo evaluate`` and of training validation (``band``: the
    boundary band of :class:`RegionScores`)."""
    accs = [PooledDisparity(gt_range), MeanOverPairs(), EdgeScores(edge_thresholds), RegionScores(band, gt_range)]
    return accs + ([WorstPairs(worst)] if worst > 0 else [])

