"""Accuracy of the shipped weights against the non-learned baselines (the figures in the README).

    python bench/shipped_accuracy.py [--checkpoint FILE] [-o out/accuracy] [--sheet docs/real_pairs_sheet.png]
    python bench/shipped_accuracy.py --held-out        # also the held-out Motorcycle pair (once, at the end)

Sets:

- ``synthetic``: the training config's validation scenes (layered natural-texture scenes of a seed
  never trained on, 128 x 256) and ``synthetic-512``: the same generator at 256 x 512 (seed 3),
  where the network meets a size it was not trained at;
- ``oakd``: 12 real 640 x 480 pairs of an OAK-D camera from the ``stereodemo`` package (no
  ground truth: picture sheet only, see ``--sheet``);
- ``motorcycle`` (``--held-out``): scikit-image's Middlebury 2014 Motorcycle pair, HELD OUT:
  never used to train or tune anything; measured once.

Methods, on the same pixels (every pixel with ground truth): the network; the constant
prediction (the median ground-truth disparity *of each image*: an oracle constant, generous to
the baseline); winner-take-all on the raw ``correlation1d`` volume of 5 x 5 normalised RGB
patches (:func:`edgestereo.untrained.winner_take_all`, as the demo); winner-take-all on the
``correlation1d`` volume of mean-removed, contrast-normalised pixels aggregated over a 9 x 9 box
(:func:`edgestereo.untrained.winner_take_all_box`). Both winner-take-alls search d = 0..96, the
preset's range. Prints a markdown table and writes ``metrics.json``.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from edgestereo.untrained import winner_take_all, winner_take_all_box
from edgestereo.data.base import image_to_tensor
from edgestereo.metrics import DisparityMetrics

METHODS = ("network", "constant (per-image median)", "WTA raw volume (5x5 patches)", "WTA 9x9 box")
WTA_MAX_DISP = 96


def predict_all(model, left: torch.Tensor, right: torch.Tensor, gt: torch.Tensor | None) -> dict:
    """Every method's disparity ``Tensor[1, 1, H, W]`` for one pair (images ``[1, 3, H, W]``)."""
    with torch.no_grad():
        out = model(left, right)
        preds = {"network": out["disparity"],
                 "WTA raw volume (5x5 patches)": winner_take_all(left, right, WTA_MAX_DISP),
                 "WTA 9x9 box": winner_take_all_box(left, right, WTA_MAX_DISP)}
    if gt is not None:
        valid = gt > 0
        median = float(gt[valid].median()) if valid.any() else 0.0
        preds["constant (per-image median)"] = torch.full_like(gt, median)
    preds["_edge"] = out.get("edge")
    return preds


def evaluate_pairs(model, pairs) -> dict:
    """{method: metrics dict} over ``pairs`` (dicts with uint8 ``left``/``right``, float ``disparity``,
    bool ``valid``), plus ``seconds`` (the network's forward time)."""
    metrics = {m: DisparityMetrics() for m in METHODS}
    seconds = 0.0
    for p in pairs:
        left, right = image_to_tensor(p["left"])[None], image_to_tensor(p["right"])[None]
        gt = torch.from_numpy(p["disparity"])[None, None]
        valid = torch.from_numpy(p["valid"])[None, None]
        t0 = time.perf_counter()
        preds = predict_all(model, left, right, gt)
        seconds += time.perf_counter() - t0
        for m in METHODS:
            metrics[m].update(preds[m], gt, valid)
    return {**{m: metrics[m].compute() for m in METHODS}, "pairs": len(pairs)}


def synthetic_pairs(spec: dict, n: int) -> list[dict]:
    from edgestereo.data import LayeredStereo

    kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in spec.items() if k not in ("name", "length")}
    ds = LayeredStereo(n, **kwargs)
    out = []
    for i in range(n):
        s = ds.scene(i)
        u8 = lambda x: np.round(np.clip(x, 0, 1) * 255).astype(np.uint8)  # noqa: E731 (as a PNG would store it)
        out.append({"name": f"layered/{ds.seed}/{i}", "left": u8(s["left"]), "right": u8(s["right"]),
                    "disparity": s["disparity"], "valid": np.ones(s["disparity"].shape, bool)})
    return out


def real_sheet(model, pairs, path: Path, max_disp: float = 64.0) -> Path:
    """One PNG: per pair (rows), the left image, the network's disparity, its edge map and the
    9 x 9 box winner-take-all (the better baseline), one colour scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from edgestereo.api import outputs_at_input_size  # the edge map on the model's grid, as predict
    from edgestereo.viz import colorize, image_to_uint8

    fig, axes = plt.subplots(len(pairs), 4, figsize=(13, 2.55 * len(pairs)), squeeze=False)
    for row, p in zip(axes, pairs):
        left, right = image_to_tensor(p["left"])[None], image_to_tensor(p["right"])[None]
        preds = predict_all(model, left, right, None)
        edge = outputs_at_input_size({"disparity": None, "edge": preds["_edge"]}, left.shape[-2:])["edge"][0, 0]
        panels = [(p["name"] + ": left", image_to_uint8(left[0])),
                  ("network disparity (0-%g px)" % max_disp, colorize(preds["network"][0, 0], 0, max_disp)),
                  ("network edge map", colorize(edge, 0, 1, cmap="gray")),
                  ("WTA 9x9 box", colorize(preds["WTA 9x9 box"][0, 0], 0, max_disp))]
        for ax, (title, img) in zip(row, panels):
            ax.imshow(img)
            ax.set_title(title, fontsize=9)
            ax.axis("off")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def table(results: dict) -> str:
    lines = ["| set | pairs | " + " | ".join(f"{m}: EPE / bad-2 %" for m in METHODS) + " |",
             "|---|---|" + "---|" * len(METHODS)]
    for name, r in results.items():
        cells = [f"{r[m]['epe']:.2f} / {r[m]['bad2']:.1f}" for m in METHODS]
        lines.append(f"| {name} | {r['pairs']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("--checkpoint", default=None, help="default: the shipped weights")
    ap.add_argument("-o", "--output", default="out/accuracy")
    ap.add_argument("--synthetic-pairs", type=int, default=32)
    ap.add_argument("--sheet", default=None, metavar="PNG", help="write the real-pair picture sheet there")
    ap.add_argument("--sheet-pairs", default="desk,living_room,stairs",
                    help="OAK-D pairs of the sheet (comma-separated names)")
    ap.add_argument("--held-out", action="store_true", help="also the held-out Motorcycle pair")
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)

    import edgestereo
    from edgestereo.checkpoint import load_checkpoint
    from edgestereo.config import load_config
    from edgestereo.pretrained import default_checkpoint

    ckpt = args.checkpoint or str(default_checkpoint())
    model = edgestereo.load_model(ckpt)
    state = load_checkpoint(ckpt)
    train_cfg = state.get("train_config") or load_config("small_layered")
    val = dict(train_cfg["data"]["val"])
    results = {"synthetic (val scenes, 128x256)": evaluate_pairs(model, synthetic_pairs(val, args.synthetic_pairs))}
    big = {**val, "height": 256, "width": 512, "seed": 3}
    results["synthetic 256x512 (seed 3)"] = evaluate_pairs(model, synthetic_pairs(big, max(args.synthetic_pairs // 4, 1)))
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    if args.sheet:
        from edgestereo.data.packaged import oakd_pairs

        wanted = args.sheet_pairs.split(",")
        pairs = [p for p in oakd_pairs() if p["name"].split("/")[-1] in wanted]
        print(f"wrote {real_sheet(model, pairs, Path(args.sheet))}")
    if args.held_out:
        from edgestereo.data.packaged import motorcycle

        results["HELD OUT: Motorcycle (skimage, 500x741)"] = evaluate_pairs(model, [motorcycle()])
    info = {"checkpoint": ckpt, "machine": platform.processor() or platform.machine(),
            "threads": torch.get_num_threads(), "torch": torch.__version__, "wta_max_disp": WTA_MAX_DISP,
            "results": results}
    (out / "metrics.json").write_text(json.dumps(info, indent=1))
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
