"""``edgestereo demo``: the whole thing on a fresh machine, with no data and no network.

Generates synthetic stereo scenes, trains the tiny preset through the paper's three
stages with the native ops for a bounded time, evaluates on held-out synthetic pairs,
and writes into the output folder: a picture sheet per test pair, the training curves,
the checkpoint, and a short report (the network against a constant prediction and
against winner-take-all on the raw correlation volume; the op timings). Every figure in
the report is measured in this run, on this machine.
"""
from __future__ import annotations

import json
import platform
import shutil
import time
from pathlib import Path

import torch


def stage_caps(config: dict, minutes: float) -> dict:
    """Splits the time budget over the stages in proportion to their planned work (iterations x
    batch): {stage: seconds}. Stage 2 is most of the work; an even split (a third each) capped it
    at a third of the budget while stage 1 used a fraction of its own. Stages with no
    iterations get no entry."""
    work = {k: config[f"stage{k}"]["iterations"] * config[f"stage{k}"]["batch_size"] for k in (1, 2, 3)}
    total = sum(work.values())
    return {k: minutes * 60.0 * w / total for k, w in work.items() if w > 0}  # skipped stages: no cap


def op_timings(height: int, width: int, channels: int = 16) -> list[dict]:
    """Native vs reference forward+backward of the three ops at the demo's feature sizes."""
    import edgestereo_ops
    from edgestereo_ops import reference
    from edgestereo_ops.bench.timing import measure

    g = torch.Generator().manual_seed(0)
    h2, w2 = (height + 1) // 2, (width + 1) // 2
    feat = lambda h, w: torch.randn(1, channels, h, w, generator=g).requires_grad_()  # noqa: E731
    disp = (torch.rand(1, 1, height, width, generator=g) * 20).requires_grad_()
    edge = torch.rand(1, 1, height, width, generator=g).requires_grad_()
    l2, r2, f1 = feat(h2, w2), feat(h2, w2), feat(height, width)
    cases = [
        ("correlation1d d=0..96 (1/2 scale)", lambda m: m.correlation1d(l2, r2, 96), (l2, r2)),
        ("correlation1d d=-10..10 (full scale)", lambda m: m.correlation1d(f1, f1, 10, -10), (f1,)),
        ("disparity_warp (full scale)", lambda m: m.disparity_warp(f1, disp), (f1, disp)),
        ("edge_aware_smoothness (full scale)", lambda m: m.edge_aware_smoothness(disp, edge), (disp, edge)),
    ]
    rows = []
    for name, call, inputs in cases:
        def step(m, call=call, inputs=inputs):
            out = call(m)
            torch.autograd.grad(out.sum(), inputs)
        native, ref = (measure(lambda m=m: step(m), reps=5, warmup=1).median_ms for m in (edgestereo_ops, reference))
        rows.append({"op": name, "native_ms": native, "reference_ms": ref, "speedup": ref / native})
    return rows


def write_report(path: Path, info: dict) -> None:
    m, const, wta = info["network"], info["constant"], info["wta"]
    lines = [
        "# edgestereo demo report",
        "",
        f"Measured on {info['machine']} ({info['threads']} threads, SIMD path {info['simd']}), "
        f"torch {torch.__version__}, op backend `{info['ops']}`.",
        "",
        f"Training: tiny preset, config `{info['config_name']}`, {info['train_seconds']:.0f} s over three stages "
        f"on synthetic scenes ({info['train_size']}). Validation EPE after each stage: "
        + ", ".join(f"stage {s}: {v:.2f} px" for s, v in info["stage_epe"].items() if v is not None) + ".",
        "",
        f"Evaluation: {info['test_pairs']} held-out synthetic pairs ({info['test_size']}, seeds never used "
        "in training), all pixels with ground truth.",
        "",
        "| method | EPE (px) | > 3 px (%) |",
        "|---|---|---|",
        f"| EdgeStereo tiny (this run) | {m['epe']:.2f} | {m['bad3']:.1f} |",
        f"| constant prediction (mean training disparity, {info['gt_mean']:.1f} px) | {const['epe']:.2f} | {const['bad3']:.1f} |",
        f"| winner-take-all on the raw correlation volume (5x5 RGB patches, d = 0..{info['wta_max_disp']}) "
        f"| {wta['epe']:.2f} | {wta['bad3']:.1f} |",
        "",
    ]
    if info.get("ops_timings"):
        lines += ["Op timings (forward + backward, median of 5, this machine, this run):", "",
                  "| op | native ms | reference ms | speedup |", "|---|---|---|---|"]
        lines += [f"| {r['op']} | {r['native_ms']:.2f} | {r['reference_ms']:.2f} | {r['speedup']:.1f}x |"
                  for r in info["ops_timings"]]
        lines += ["", "The full benchmark report with machine limits: `edgestereo bench`.", ""]
    lines += ["Files: " + ", ".join(f"`{f}`" for f in info["files"]), ""]
    path.write_text("\n".join(lines))


def run(args) -> int:
    """The demo (the arguments: :mod:`edgestereo.commands.demo`)."""
    import edgestereo_ops

    from .untrained import constant_prediction, winner_take_all
    from .data import SyntheticStereo
    from .api import load_checkpoint_model, predict
    from .evaluate import evaluate_model
    from .metrics import DisparityMetrics
    from .config import load_config
    from .train import train
    from .viz import picture_sheet

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    config = load_config(args.config, args.overrides)
    for k, cap in stage_caps(config, args.minutes).items():  # a stage's own cap, if smaller, stays
        own = config[f"stage{k}"]["max_seconds"]
        config[f"stage{k}"]["max_seconds"] = cap if own is None else min(own, cap)
    print(f"edgestereo demo: training the tiny preset on synthetic scenes for at most {args.minutes:g} min "
          f"({args.ops} ops, {torch.get_num_threads()} threads) -> {out}/")
    t0 = time.perf_counter()
    # The demo owns its output folder: a second run replaces the first one's checkpoint.
    result = train(config, out / "train", ops=args.ops, overwrite=True)
    train_seconds = time.perf_counter() - t0

    model, state = load_checkpoint_model(result["checkpoint"], args.ops)
    val = config["data"]["val"]
    if val.get("name") != "synthetic":
        raise SystemExit(f"demo: the config's data.val must be synthetic, got {val.get('name')!r}")
    h, w = int(val["height"]), int(val["width"])
    scene = {k: v for k, v in val.items() if k not in ("name", "length", "height", "width", "seed")}
    # Held out: a seed that neither the training scenes nor the validation ones use.
    used = {config["data"][k].get("seed") for k in ("stereo", "edge", "val") if isinstance(config["data"].get(k), dict)}
    test_seed = max(s for s in used if isinstance(s, int)) + 1000
    test = SyntheticStereo(args.test_pairs, height=h, width=w, seed=test_seed, **scene)
    evaluation = evaluate_model(model, test, out / "evaluation", progress=False)

    # Baselines on the same pairs and pixels.
    gt_mean = float(result["constant_disparity"])
    wta_max_disp = int(scene.get("disparity_range", (0, 40))[1]) + 2
    const_m, wta_m = DisparityMetrics(), DisparityMetrics()
    sheets = []
    for i in range(len(test)):
        s = test[i]
        pred = predict(model, s["left"], s["right"])  # [H, W] tensors, the edge map on the model's grid
        with torch.no_grad():
            wta = winner_take_all(s["left"][None], s["right"][None], wta_max_disp, ops=args.ops)
        const_m.update(constant_prediction(gt_mean, s["disparity"]), s["disparity"], s["valid"])
        wta_m.update(wta[0], s["disparity"], s["valid"])
        gt = torch.where(s["valid"], s["disparity"], torch.full_like(s["disparity"], float("nan")))
        epe = evaluation["per_image"][i]["epe"]
        sheets.append(picture_sheet(out / "sheets" / f"pair_{i:02d}.png", s["left"], gt[0], pred["disparity"],
                                    pred.get("edge"), title=f"held-out pair {i}: EPE {epe:.2f} px"))

    shutil.copyfile(result["checkpoint"], out / "checkpoint.pt")
    if result.get("plot") and Path(result["plot"]).is_file():
        shutil.copyfile(result["plot"], out / "training_curves.png")
    timings = None if args.no_bench else op_timings(h, w)
    files = ["report.md", "report.json", "checkpoint.pt", "training_curves.png", "sheets/",
             "evaluation/metrics.json", "evaluation/per_image.csv", "train/"]
    info = {
        "machine": platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(),
        "simd": edgestereo_ops.cpu_capability(),
        "ops": args.ops,
        "config_name": args.config,
        "train_seconds": train_seconds,
        "train_size": f"{config['data']['stereo'].get('height')}x{config['data']['stereo'].get('width')} scenes, "
                      f"crops {config['data'].get('crop')}",
        "test_seed": test_seed,
        "stage_epe": {s: r.get("val_epe") for s, r in result["stages"].items()},
        "test_pairs": len(test),
        "test_size": f"{h}x{w}",
        "network": evaluation["metrics"],
        "constant": const_m.compute(),
        "wta": wta_m.compute(),
        "gt_mean": gt_mean,
        "wta_max_disp": wta_max_disp,
        "ops_timings": timings,
        "files": files,
    }
    write_report(out / "report.md", info)
    (out / "report.json").write_text(json.dumps(info, indent=1, default=str))
    m, c, wt = info["network"], info["constant"], info["wta"]
    print(f"\nHeld-out EPE: network {m['epe']:.2f} px, constant {c['epe']:.2f} px, winner-take-all {wt['epe']:.2f} px "
          f"(> 3 px: {m['bad3']:.1f} %, {c['bad3']:.1f} %, {wt['bad3']:.1f} %)")
    print(f"Wrote to {out}/:")
    print(f"  report.md              the short report (figures measured in this run)")
    print(f"  sheets/pair_*.png      {len(sheets)} picture sheets: left, ground truth, prediction, edges, error")
    print(f"  training_curves.png    the training curves")
    print(f"  checkpoint.pt          the trained tiny model (edgestereo predict L R --checkpoint {out}/checkpoint.pt)")
    print(f"  evaluation/            metrics.json, per_image.csv")
    return 0
