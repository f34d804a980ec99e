"""``edgestereo evaluate``: disparity (and edge) metrics of a checkpoint over a dataset.

Datasets in their published layouts: synthetic (generated), flyingthings3d (--pass, --protocol),
kitti2012 / kitti2015 (--gt noc|occ; KITTI 2015's obj_map, where the root has it, adds D1-bg /
D1-fg / D1-all), middlebury (MiddEval3: --resolution, --nocc), edges (images with edge maps:
ODS/OIS of the edge branch, the paper's Table 5; root/images + root/edges, or --split LIST for
a HED/RCF pair list such as BSDS500's test_pair.lst). --boundary-band PX also scores the pixels
within PX of a boundary (Table 6): the dataset's edge ground truth, else the model's edge map. The
defaults are the protocol training validation uses too (edgestereo.protocol): FlyingThings3D
TEST, final pass, protocol 2; KITTI val, occ; Middlebury trainingQ, all pixels. Streaming:
memory does not grow with the dataset (only the --worst K predictions are kept).

Prints a table (EPE pooled over pixels and the mean of the per-pair EPEs, >1/2/3/4/5 px, D1;
the regions: background / foreground / all, near boundaries; edge ODS/OIS where the data has
edge ground truth).

Writes into OUTPUT:
  metrics.json     the results, and every setting that decided them (dataset, root, split, pass,
                   protocol, resolution, checkpoint and its SHA-256, model, ops, threads, versions)
  per_image.csv    one row per pair (written as the pairs are scored)
  worst_NN.png     with --worst K: picture sheets of the K pairs of largest EPE
"""
from __future__ import annotations

import argparse
import sys

from . import OPS_BACKENDS, OPS_HELP
from .. import protocol as P

STEREO_DATASETS = ("synthetic", "flyingthings3d", "kitti2012", "kitti2015", "middlebury")
DATASETS = STEREO_DATASETS + ("edges",)
# Options that apply to one dataset only: option -> (dataset(s), attribute).
ONLY_FOR = {"--pass": (("flyingthings3d",), "pass_name"), "--protocol": (("flyingthings3d",), "protocol"),
            "--gt": (("kitti2012", "kitti2015"), "gt"), "--resolution": (("middlebury",), "resolution"),
            "--nocc": (("middlebury",), "nocc"), "--boundary-band": (STEREO_DATASETS, "boundary_band")}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", required=True, choices=DATASETS, help="the dataset (see above)")
    p.add_argument("--root", metavar="DIR", help="the dataset's root folder (not needed for synthetic)")
    p.add_argument("--checkpoint", metavar="FILE",
                   help="a checkpoint written by `edgestereo train` or `demo` (default: the shipped weights)")
    p.add_argument("--split", help="dataset split (default: the benchmark's evaluation split: flyingthings3d test, "
                                   "kitti val, middlebury training)")
    p.add_argument("--pass", dest="pass_name", choices=("clean", "final"), default=None,
                   help=f"flyingthings3d: rendering pass (default: {P.FLYINGTHINGS3D['pass_name']})")
    p.add_argument("--protocol", choices=("1", "2", "none"), default=None,
                   help="flyingthings3d test protocol: 1 drops pairs with > 25%% of GT above 300 (reads every GT "
                        "first), 2 scores only GT < 192, none scores everything "
                        f"(default: {P.FLYINGTHINGS3D['protocol']}, as training validation)")
    p.add_argument("--gt", choices=("occ", "noc"), default=None,
                   help=f"kitti: ground truth of all pixels (occ) or the non-occluded ones (noc) "
                        f"(default: {P.KITTI['gt']})")
    p.add_argument("--resolution", choices=("F", "H", "Q"), default=None,
                   help=f"middlebury: MiddEval3 full, half or quarter resolution (default: {P.MIDDLEBURY['resolution']})")
    p.add_argument("--nocc", action="store_true", default=None,
                   help="middlebury: score only non-occluded pixels (mask0nocc.png)")
    p.add_argument("--gt-range", type=float, nargs=2, metavar=("LO", "HI"),
                   help="score only pixels with LO <= gt < HI")
    p.add_argument("--boundary-band", type=int, default=None, metavar="PX",
                   help="also score the pixels within PX of a boundary (the dataset's edge ground truth, else the "
                        "model's edge map >= 0.5; the paper's Table 6 gives no band)")
    p.add_argument("--limit", type=int, metavar="N", help="evaluate only the first N pairs")
    p.add_argument("--num", type=int, default=16, metavar="N", help="synthetic: number of pairs (default: %(default)s)")
    p.add_argument("--seed", type=int, default=1000, help="synthetic: seed (default: %(default)s)")
    p.add_argument("--size", type=int, nargs=2, default=(96, 192), metavar=("H", "W"),
                   help="synthetic: image size (default: %(default)s)")
    p.add_argument("--worst", type=int, default=0, metavar="K", help="write picture sheets of the K worst pairs")
    p.add_argument("--batch-size", type=int, default=1, metavar="N",
                   help="pairs per forward pass; > 1 needs pairs of one size (default: %(default)s)")
    p.add_argument("--edge-thresholds", type=int, default=P.EDGE_THRESHOLDS, metavar="N",
                   help="thresholds of the edge ODS/OIS (default: %(default)s)")
    p.add_argument("-o", "--output", default="evaluation", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--ops", choices=OPS_BACKENDS, default="native", help=OPS_HELP)
    p.add_argument("--threads", type=int, default=None, metavar="N", help="torch threads (default: torch's)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_options(args) -> None:
    """An option given for a dataset it does not apply to is an error (not silently ignored)."""
    for option, (datasets, attr) in ONLY_FOR.items():
        value = getattr(args, attr)
        if value is not None and args.dataset not in datasets:
            raise SystemExit(f"evaluate: {option} applies to {' and '.join(datasets)}, not {args.dataset}")
    for name in ("limit", "batch_size", "edge_thresholds", "num", "threads"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise SystemExit(f"evaluate: --{name.replace('_', '-')}: expected a number >= 1, got {v}")
    if args.worst < 0:
        raise SystemExit(f"evaluate: --worst: expected a number >= 0, got {args.worst}")
    if args.boundary_band is not None and args.boundary_band < 0:
        raise SystemExit(f"evaluate: --boundary-band: expected a distance >= 0 in pixels, got {args.boundary_band}")
    if args.gt_range and not args.gt_range[0] < args.gt_range[1]:
        raise SystemExit(f"evaluate: --gt-range: expected LO < HI, got {args.gt_range}")


def make_dataset(args, progress: bool = True):
    """``(dataset, settings)``: the dataset the arguments name and what defines it (for metrics.json)."""
    import os

    from .. import data

    name = args.dataset
    if name == "synthetic":
        h, w = args.size
        return (data.SyntheticStereo(args.num, height=h, width=w, seed=args.seed),
                {"dataset": name, "num": args.num, "seed": args.seed, "size": [h, w]})
    if not args.root:
        raise SystemExit(f"evaluate: --root is required for --dataset {name}")
    settings = {"dataset": name, "root": os.path.abspath(args.root)}
    if name == "edges":
        return data.EdgeDataset(args.root, list_file=args.split), {**settings, "list_file": args.split}
    if name == "flyingthings3d":
        kw = {**P.FLYINGTHINGS3D, **({"split": args.split} if args.split else {}),
              **({"pass_name": args.pass_name} if args.pass_name else {}),
              **({"protocol": None if args.protocol == "none" else int(args.protocol)} if args.protocol else {})}
        if kw["protocol"] == 1 and progress:
            from tqdm import tqdm

            print("evaluate: protocol 1 reads every ground truth of the split first, to drop the pairs with more "
                  "than 25 % of their disparities above 300", file=sys.stderr)
            kw["progress"] = lambda records: tqdm(records, desc="protocol 1 scan", unit="file", file=sys.stderr)
        ds = data.FlyingThings3D(args.root, **kw)
        kw.pop("progress", None)
        return ds, {**settings, **kw, "protocol1_dropped": len(ds.dropped)}
    if name in ("kitti2012", "kitti2015"):
        year = int(name[-4:])
        if year == 2015 and not args.split:
            raise SystemExit("evaluate: KITTI 2015 has no default validation split; pass --split trainval "
                             "(all 200 training pairs)")
        kw = {"split": args.split or P.KITTI["split"], "gt": args.gt or P.KITTI["gt"]}
        # KITTI 2015's object maps, where the archive has them: D1-bg / D1-fg / D1-all (Table 10).
        kw["obj_map"] = year == 2015 and kw["split"] != "test" and os.path.isdir(
            os.path.join(args.root, "training", "obj_map"))
        return data.KITTIStereo(args.root, year=year, **kw), {**settings, "year": year, **kw}
    kw = {"split": args.split or P.MIDDLEBURY["split"], "resolution": args.resolution or P.MIDDLEBURY["resolution"],
          "nocc": bool(args.nocc)}
    return data.Middlebury(args.root, **kw), {**settings, **kw}


def format_metrics(m: dict, mean: dict | None = None) -> str:
    keys = [("epe", "EPE (px)", "{:.3f}"), ("bad1", ">1px %", "{:.2f}"), ("bad2", ">2px %", "{:.2f}"),
            ("bad3", ">3px %", "{:.2f}"), ("bad4", ">4px %", "{:.2f}"), ("bad5", ">5px %", "{:.2f}"),
            ("d1", "D1 %", "{:.2f}")]
    head = "| | " + " | ".join(t for _, t, _ in keys) + " |"
    sep = "|---|" + "|".join("---" for _ in keys) + "|"
    lines = [head, sep, f"| pooled over {m['count']} pixels | " + " | ".join(f.format(m[k]) for k, _, f in keys) + " |"]
    if mean is not None:
        lines.append(f"| mean over {mean['pairs']} pairs | " + " | ".join(f.format(mean[k]) for k, _, f in keys) + " |")
    return "\n".join(lines)


REGION_TITLES = {"bg": "background (obj_map 0)", "fg": "foreground (obj_map > 0)", "all": "all (obj_map)",
                 "boundary": "near boundaries"}


def format_regions(regions: dict) -> str:
    lines = ["| region | pixels | EPE (px) | >3px % | D1 % |", "|---|---|---|---|---|"]
    for name, m in regions.items():
        lines.append(f"| {REGION_TITLES.get(name, name)} | {m['count']} | {m['epe']:.3f} | {m['bad3']:.2f} | "
                     f"{m['d1']:.2f} |")
    return "\n".join(lines)


def run(args) -> int:
    import torch

    from ..api import load_checkpoint_model, shipped_checkpoint
    from ..checkpoint import CheckpointError
    from ..evaluate import METRICS_NAME, PER_IMAGE_NAME, evaluate_model, run_settings

    check_options(args)
    if args.threads:
        torch.set_num_threads(args.threads)
    checkpoint = str(args.checkpoint or shipped_checkpoint("evaluate"))
    try:
        model, state = load_checkpoint_model(checkpoint, args.ops)
    except CheckpointError as exc:
        raise SystemExit(f"evaluate: {exc}") from None
    try:
        dataset, data_settings = make_dataset(args, progress=not args.no_progress)
    except (FileNotFoundError, ValueError) as exc:
        raise SystemExit(f"evaluate: {exc}") from None
    settings = run_settings(args, data_settings, checkpoint, state["config"])
    if args.dataset == "edges":
        return _run_edges(args, model, dataset, settings)
    settings["boundary_band"] = args.boundary_band
    try:
        result = evaluate_model(model, dataset, args.output, worst=args.worst,
                                gt_range=tuple(args.gt_range) if args.gt_range else None, limit=args.limit,
                                edge_thresholds=args.edge_thresholds, batch_size=args.batch_size,
                                progress=not args.no_progress, settings=settings, keep_rows=False,
                                band=args.boundary_band)
    except (ValueError, RuntimeError, OSError) as exc:
        raise SystemExit(f"evaluate: {exc}") from None
    print(f"{args.dataset}: {result['count']} pairs")
    print(format_metrics(result["metrics"], result.get("per_image_mean")))
    if "regions" in result:
        print(format_regions(result["regions"]))
    if "edge_metrics" in result:
        em = result["edge_metrics"]
        print("edges: " + ", ".join(f"{k} {v:.3f}" for k, v in em.items() if isinstance(v, float)))
    print(f"wrote {args.output}/{METRICS_NAME} and {args.output}/{PER_IMAGE_NAME}"
          + (f" and {min(args.worst, result['count'])} picture sheet(s)" if args.worst else ""))
    return 0


def _run_edges(args, model, dataset, settings) -> int:
    from ..evaluate import METRICS_NAME, PER_IMAGE_NAME, evaluate_edges

    for option, given in (("--worst", args.worst), ("--gt-range", args.gt_range), ("--batch-size", args.batch_size > 1)):
        if given:
            raise SystemExit(f"evaluate: {option} applies to stereo datasets, not edges")
    try:
        result = evaluate_edges(model, dataset, args.output, edge_thresholds=args.edge_thresholds, limit=args.limit,
                                progress=not args.no_progress, settings=settings)
    except (ValueError, RuntimeError, OSError) as exc:
        raise SystemExit(f"evaluate: {exc}") from None
    em = result["edge_metrics"]
    print(f"edges: {result['count']} images")
    print("edges: " + ", ".join(f"{k} {v:.3f}" for k, v in em.items() if isinstance(v, float)))
    print(f"wrote {args.output}/{METRICS_NAME} and {args.output}/{PER_IMAGE_NAME}")
    return 0
