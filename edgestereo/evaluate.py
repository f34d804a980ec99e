"""``edgestereo evaluate``: disparity (and edge) metrics of a checkpoint over a dataset.

Prints a table, writes ``metrics.json`` (pooled over pixels), ``per_image.csv`` (one row
per pair) and, with ``--worst K``, picture sheets of the K pairs with the largest EPE.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import torch

DATASETS = ("synthetic", "flyingthings3d", "kitti2012", "kitti2015", "middlebury")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", required=True, choices=DATASETS)
    p.add_argument("--root", help="the dataset's root folder (not needed for synthetic)")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--split", help="dataset split (default: the benchmark's evaluation split)")
    p.add_argument("--protocol", type=int, choices=(1, 2),
                   help="FlyingThings3D test protocol: 1 drops pairs with > 25%% of GT above 300, "
                        "2 scores only GT < 192")
    p.add_argument("--gt-range", type=float, nargs=2, metavar=("LO", "HI"),
                   help="score only pixels with LO <= gt < HI")
    p.add_argument("--limit", type=int, help="evaluate only the first N pairs")
    p.add_argument("--num", type=int, default=16, help="synthetic: number of pairs (default: %(default)s)")
    p.add_argument("--seed", type=int, default=1000, help="synthetic: seed (default: %(default)s)")
    p.add_argument("--size", type=int, nargs=2, default=(96, 192), metavar=("H", "W"),
                   help="synthetic: image size (default: %(default)s)")
    p.add_argument("--worst", type=int, default=0, help="write picture sheets of the K worst pairs")
    p.add_argument("-o", "--output", default="evaluation", help="output folder (default: %(default)s)")
    p.add_argument("--ops", choices=("native", "reference"), default="native")


def make_dataset(args):
    from . import data

    name = args.dataset
    if name == "synthetic":
        h, w = args.size
        return data.SyntheticStereo(args.num, height=h, width=w, seed=args.seed)
    if not args.root:
        raise SystemExit(f"evaluate: --root is required for --dataset {name}")
    if name == "flyingthings3d":
        return data.FlyingThings3D(args.root, split=args.split or "test", protocol=args.protocol)
    if name in ("kitti2012", "kitti2015"):
        year = int(name[-4:])
        if year == 2015 and not args.split:
            raise SystemExit("evaluate: KITTI 2015 has no default validation split; pass --split trainval "
                             "(all 200 training pairs) or train a split with its indices")
        return data.KITTIStereo(args.root, year=year, split=args.split or "val")
    return data.Middlebury(args.root, split=args.split or "training")


def evaluate_model(model, dataset, output=None, worst: int = 0, gt_range=None, limit=None,
                   progress: bool = True) -> dict:
    """Runs ``model`` over ``dataset``; returns {"metrics", "edge_metrics", "per_image"}.

    Writes metrics.json, per_image.csv and the worst pictures into ``output`` if given.
    """
    from tqdm import tqdm

    from .metrics import DisparityMetrics, EdgeMetrics, disparity_metrics
    from .viz import picture_sheet

    n = len(dataset) if limit is None else min(limit, len(dataset))
    pooled = DisparityMetrics(gt_range=gt_range)
    edges = EdgeMetrics()
    rows, keep = [], []
    edge_images = 0
    model.eval()
    for i in tqdm(range(n), desc="evaluate", unit="pair", disable=not progress):
        sample = dataset[i]
        if "disparity" not in sample:
            raise SystemExit(f"evaluate: {sample.get('name', i)} has no ground truth (a test split?)")
        with torch.no_grad():
            out = model(sample["left"][None], sample["right"][None])
        pred = out["disparity"][0]
        pooled.update(pred, sample["disparity"], sample["valid"])
        row = {"name": sample["name"], **disparity_metrics(pred, sample["disparity"], sample["valid"], gt_range)}
        rows.append(row)
        edge = out.get("edge")
        if edge is not None:
            edge_full = torch.nn.functional.interpolate(edge, size=pred.shape[-2:], mode="bilinear",
                                                        align_corners=False)[0]
            if "edge" in sample:
                edges.update(edge_full, sample["edge"])
                edge_images += 1
        else:
            edge_full = None
        keep.append((row["epe"], i, pred, edge_full))
    result = {"metrics": pooled.compute(), "per_image": rows, "count": n}
    if edge_images:
        result["edge_metrics"] = edges.compute()
    if output is not None:
        out_dir = Path(output)
        out_dir.mkdir(parents=True, exist_ok=True)
        with open(out_dir / "metrics.json", "w") as f:
            json.dump({k: v for k, v in result.items() if k != "per_image"}, f, indent=1)
        with open(out_dir / "per_image.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["name"])
            writer.writeheader()
            writer.writerows(rows)
        ranked = sorted((k for k in keep if not math.isnan(k[0])), key=lambda k: -k[0])[:worst]
        for rank, (epe, i, pred, edge_full) in enumerate(ranked, 1):
            s = dataset[i]
            gt = torch.where(s["valid"], s["disparity"], torch.full_like(s["disparity"], float("nan")))
            picture_sheet(out_dir / f"worst_{rank:02d}.png", s["left"], gt[0], pred[0],
                          None if edge_full is None else edge_full[0],
                          title=f"{s['name']}: EPE {epe:.2f} px")
    return result


def format_metrics(m: dict) -> str:
    keys = [("epe", "EPE (px)", "{:.3f}"), ("bad1", ">1px %", "{:.2f}"), ("bad2", ">2px %", "{:.2f}"),
            ("bad3", ">3px %", "{:.2f}"), ("bad5", ">5px %", "{:.2f}"), ("d1", "D1 %", "{:.2f}"),
            ("count", "pixels", "{}")]
    head = "| " + " | ".join(t for _, t, _ in keys) + " |"
    sep = "|" + "|".join("---" for _ in keys) + "|"
    body = "| " + " | ".join(f.format(m[k]) for k, _, f in keys) + " |"
    return "\n".join([head, sep, body])


def run(args) -> int:
    from .checkpoint import CheckpointError
    from .predict import load_model

    try:
        model, _ = load_model(args.checkpoint, args.ops)
    except CheckpointError as exc:
        raise SystemExit(f"evaluate: {exc}") from None
    try:
        dataset = make_dataset(args)
    except (FileNotFoundError, ValueError) as exc:
        raise SystemExit(f"evaluate: {exc}") from None
    if len(dataset) == 0:
        raise SystemExit(f"evaluate: the {args.dataset} dataset at {args.root} holds no pairs")
    result = evaluate_model(model, dataset, args.output, worst=args.worst,
                            gt_range=tuple(args.gt_range) if args.gt_range else None, limit=args.limit)
    print(f"{args.dataset}: {result['count']} pairs")
    print(format_metrics(result["metrics"]))
    if "edge_metrics" in result:
        em = result["edge_metrics"]
        print("edges: " + ", ".join(f"{k} {v:.3f}" for k, v in em.items() if isinstance(v, float)))
    print(f"wrote {args.output}/metrics.json and {args.output}/per_image.csv"
          + (f" and {args.worst} picture sheets" if args.worst else ""))
    return 0
