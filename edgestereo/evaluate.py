"""Streaming evaluation of a model over a dataset: what ``edgestereo evaluate`` and the
validation during training both run (:func:`evaluate_model`), with one default protocol
(:mod:`edgestereo.protocol`).

Each pair is predicted, scored by the accumulators (:mod:`edgestereo.accumulators`: pooled and
per-pair-mean disparity metrics, edge ODS/OIS, the K worst pairs), written as a row of
``per_image.csv`` and dropped: memory does not grow with the dataset. Only the K worst
predictions are kept, for their picture sheets.
"""
from __future__ import annotations

import csv
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import torch

from . import __version__
from . import accumulators as A
from .api import outputs_at_input_size

METRICS_NAME, PER_IMAGE_NAME = "metrics.json", "per_image.csv"


class CsvRows:
    """``per_image.csv``, one row written per pair as it is scored (columns from the first row)."""

    def __init__(self, path: Path):
        self.path, self.file, self.writer = path, None, None

    def write(self, row: dict) -> None:
        if self.writer is None:
            self.file = open(self.path, "w", newline="")
            self.writer = csv.DictWriter(self.file, fieldnames=list(row), extrasaction="ignore")
            self.writer.writeheader()
        self.writer.writerow(row)  # floats in full (repr): a mean taken from the CSV is the JSON's

    def close(self) -> None:
        if self.file is None:  # no pair: a header-only file
            with open(self.path, "w", newline="") as f:
                f.write("name\n")
        else:
            self.file.close()


def _batches(dataset, batch_size: int):
    """Lists of up to ``batch_size`` samples, in order."""
    for start in range(0, len(dataset), batch_size):
        yield [dataset[i] for i in range(start, min(start + batch_size, len(dataset)))]


@torch.no_grad()
def evaluate_model(model, dataset, output=None, *, worst: int = 0, gt_range=None, limit=None,
                   edge_thresholds: int = 99, batch_size: int = 1, accumulators=None, progress: bool = True,
                   settings: dict | None = None, keep_rows: bool = True, band: int | None = None) -> dict:
    """Runs ``model`` (in eval mode; its modes are restored after) over ``dataset``.

    Args:
        output: folder for ``metrics.json`` (the results and ``settings``), ``per_image.csv`` and the
            ``worst_NN.png`` sheets; None writes nothing.
        worst: keep the ``worst`` pairs of largest EPE (their sheets are written with ``output``).
        gt_range: score only pixels with ``lo <= gt < hi``. limit: the first ``limit`` pairs.
        batch_size: pairs per forward pass (> 1 needs pairs of one size). accumulators: replaces
            :func:`edgestereo.accumulators.standard` (``gt_range``, ``edge_thresholds``, ``worst``, ``band``).
        band: also score the pixels within ``band`` px of a boundary (``regions.boundary``, the
            paper's Table 6; :class:`edgestereo.accumulators.RegionScores`).

        settings: what decided the numbers (dataset, protocol, checkpoint, ...), for ``metrics.json``.
        keep_rows: also return the CSV rows (``per_image``; a few hundred bytes per pair).

    Returns the accumulators' results merged (``metrics``, ``per_image_mean``, ``edge_metrics``,
    ``worst``, ...), plus ``count`` (pairs) and, with ``keep_rows``, ``per_image``.
    """
    n = len(dataset) if limit is None else min(limit, len(dataset))
    if n < len(dataset):
        dataset = torch.utils.data.Subset(dataset, range(n))
    accs = A.standard(gt_range, edge_thresholds, worst, band) if accumulators is None else list(accumulators)
    out_dir = None if output is None else Path(output)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    rows_file = CsvRows(out_dir / PER_IMAGE_NAME) if out_dir is not None else None
    rows, index = [], 0
    modes = {m: m.training for m in model.modules()}
    model.eval()
    from tqdm import tqdm

    bar = tqdm(total=n, desc="evaluate", unit="pair", disable=not progress, file=sys.stderr)
    try:
        for items in _batches(dataset, batch_size):
            left = torch.stack([s["left"] for s in items])
            right = torch.stack([s["right"] for s in items])
            if any("disparity" not in s for s in items):
                raise ValueError(f"{items[0].get('name', index)}: no ground truth (a test split?)")
            out = outputs_at_input_size(model(left, right), left.shape[-2:])
            for j, sample in enumerate(items):
                pred = {k: (None if v is None else v[j]) for k, v in out.items()}
                row = {"name": sample["name"], "index": index}
                for acc in accs:
                    acc.update(sample, pred, row)
                if keep_rows:
                    rows.append(row)
                if rows_file is not None:
                    rows_file.write(row)
                index += 1
            bar.update(len(items))
    finally:
        bar.close()
        if rows_file is not None:
            rows_file.close()
        for m, training in modes.items():
            m.training = training
    result = {"count": n}
    for acc in accs:
        result.update(acc.result())
    if keep_rows:
        result["per_image"] = rows
    if out_dir is not None:
        write_metrics(out_dir / METRICS_NAME, result, settings or {})
        for acc in accs:
            if isinstance(acc, A.WorstPairs):
                write_worst_sheets(out_dir, dataset, acc.worst())
    return result


@torch.no_grad()
def evaluate_edges(model, dataset, output=None, *, edge_thresholds: int = 99, limit=None, progress: bool = True,
                   settings: dict | None = None) -> dict:
    """Edge ODS/OIS of ``model``'s edge branch over an edge dataset (images with edge ground
    truth, :class:`edgestereo.data.EdgeDataset`; the paper's Table 5 on BSDS500). The edge map is
    brought from the network's 1/2 scale to the image's size as for stereo pairs
    (:func:`edgestereo.api.outputs_at_input_size`). Writes ``metrics.json`` and ``per_image.csv``
    (each image's best F-measure over the thresholds, ``f_ois``) into ``output`` if given;
    returns ``{"count", "edge_metrics", "per_image"}``."""
    from tqdm import tqdm

    from .metrics import EdgeMetrics

    if getattr(model, "edge", None) is None:
        raise ValueError("the model has no edge branch (use_edge=False): there is no edge map to score")
    n = len(dataset) if limit is None else min(limit, len(dataset))
    pooled, rows = EdgeMetrics(thresholds=edge_thresholds), []
    modes = {m: m.training for m in model.modules()}
    model.eval()
    try:
        for i in tqdm(range(n), desc="evaluate edges", unit="image", disable=not progress, file=sys.stderr):
            sample = dataset[i]
            if "edge" not in sample:
                raise ValueError(f"{sample.get('name', i)}: no edge ground truth (an image-only list such as test.lst?)")
            image = sample["image"][None]
            out = model.forward_edge(image)
            edge = outputs_at_input_size({"disparity": None, "edge": out["edge"]}, image.shape[-2:])["edge"][0]
            pooled.update(edge, sample["edge"])
            single = EdgeMetrics(thresholds=edge_thresholds)
            single.update(edge, sample["edge"])
            rows.append({"name": sample["name"], "index": i, "f_ois": single.compute()["ois"]})
    finally:
        for m, training in modes.items():
            m.training = training
    if n == 0:
        raise ValueError("the edge dataset holds no images")
    result = {"count": n, "edge_metrics": pooled.compute(), "per_image": rows}
    if output is not None:
        out_dir = Path(output)
        out_dir.mkdir(parents=True, exist_ok=True)
        csv_rows = CsvRows(out_dir / PER_IMAGE_NAME)
        for row in rows:
            csv_rows.write(row)
        csv_rows.close()
        write_metrics(out_dir / METRICS_NAME, result, settings or {})
    return result


def write_metrics(path: Path, result: dict, settings: dict) -> None:
    payload = {"settings": settings, **{k: v for k, v in result.items() if k != "per_image"}}
    path.write_text(json.dumps(payload, indent=1, default=str) + "\n")


def write_worst_sheets(out_dir: Path, dataset, worst) -> list[Path]:
    """``worst_01.png`` ...: a picture sheet of each kept pair (the images read again)."""
    from .viz import picture_sheet

    paths = []
    for rank, (epe, i, _, pred) in enumerate(worst, 1):
        s = dataset[i]
        gt = torch.where(s["valid"], s["disparity"], torch.full_like(s["disparity"], float("nan")))
        edge = pred.get("edge")
        paths.append(picture_sheet(out_dir / f"worst_{rank:02d}.png", s["left"], gt[0], pred["disparity"][0],
                                   None if edge is None else edge[0], title=f"{s['name']}: EPE {epe:.2f} px"))
    return paths


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def run_settings(args, dataset_settings: dict, checkpoint: str, model_config: dict) -> dict:
    """Everything that decides the numbers, for ``metrics.json``."""
    import edgestereo_ops

    return {
        **dataset_settings,
        "gt_range": list(args.gt_range) if args.gt_range else None, "limit": args.limit,
        "batch_size": args.batch_size, "edge_thresholds": args.edge_thresholds,
        "checkpoint": os.path.abspath(checkpoint), "checkpoint_sha256": file_sha256(checkpoint),
        "model": model_config, "ops": args.ops,
        "ops_native_available": edgestereo_ops.native_available(),
        "simd": edgestereo_ops.cpu_capability() if edgestereo_ops.native_available() else None,
        "threads": torch.get_num_threads(), "edgestereo": __version__, "torch": torch.__version__,
        "python": platform.python_version(), "machine": platform.machine(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "command": " ".join(sys.argv),
    }
