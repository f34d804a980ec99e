"""Overfit test of the disparity pipeline: train on a few fixed layered scenes and watch the training EPE.

A correct pipeline (model, loss, ops, stage-2 optimisation) drives the EPE on the pairs it trains on
far below the constant prediction's. Stage-2 set-up of configs/small_layered.yaml (AdamW, the stem
trained, the edge branch frozen, zero-init residual steps, constant-init coarse head), on ``--pairs``
fixed scenes, the whole batch every step, no augmentation.

    OMP_WAIT_POLICY=PASSIVE python bench/overfit.py --preset small --pairs 4 --iters 400
    ... --weights-r 1 0 0 --weights-sm 0 0 0 --diag            # the coarse head alone
    ... --clean / --linear-trans / --shift --pairs 8 --size 64 128   # the variants of docs/training_small.md

Prints every ``--every`` iterations the training-mode L1 of each scale and the eval-mode EPE on the
same pairs, both in full-resolution pixels (a scale-1/s error times s).
"""
from __future__ import annotations

import argparse
import time

import torch

from edgestereo.data import LayeredStereo
from edgestereo.losses import DisparityLoss, downsample_disparity
from edgestereo.model import EdgeStereo
from edgestereo.model.edgestereo import preset_config
from edgestereo.training.stages import constant_init_coarse, set_stage_mode, zero_init_residual


def batch(args):
    ds = LayeredStereo(args.pairs, height=args.size[0], width=args.size[1], seed=args.seed,
                       disparity_range=(0.5, args.max_disp), textures=args.textures,
                       photometric_changes=not args.clean, max_vertical_shift=0.0 if args.clean else 0.5)
    items = [ds[i] for i in range(args.pairs)]
    if args.shift:  # right = left shifted by one integer disparity per pair: only matching can tell it
        g = torch.Generator().manual_seed(args.seed)
        for it in items:
            d = int(torch.randint(2, int(args.max_disp) // 2, (1,), generator=g))
            it["right"] = torch.roll(it["left"], -d, dims=-1)  # right(x) = left(x + d)
            it["disparity"] = torch.full_like(it["disparity"], float(d))
            it["valid"] = (torch.arange(it["left"].shape[-1]) >= d).expand_as(it["valid"]).clone()
    return {k: torch.stack([it[k] for it in items]) for k in ("left", "right", "disparity", "valid")}


def epe(model, b):
    with torch.no_grad():
        out = model(b["left"], b["right"])
    res = {}
    for d, s, name in zip(out["disparities"], out["scales"], model.output_names):
        g, v = downsample_disparity(b["disparity"], b["valid"], s)
        res[name] = float((d - g).abs()[v].mean() * s)  # in full-resolution pixels
    return res


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="small", choices=("tiny", "small"))
    p.add_argument("--pyramid", default=None, help="override the preset's pyramid (e.g. no_RP)")
    p.add_argument("--pairs", type=int, default=4)
    p.add_argument("--iters", type=int, default=300)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--size", type=int, nargs=2, default=(128, 256))
    p.add_argument("--max-disp", type=float, default=96.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--textures", default="natural")
    p.add_argument("--shift", action="store_true", help="right = left shifted by a constant per pair")
    p.add_argument("--clean", action="store_true", help="no photometric changes, no vertical shift")
    p.add_argument("--ops", default="native", choices=("native", "reference"))
    p.add_argument("--no-edge", action="store_true", help="use_edge=False (the paper's baseline)")
    p.add_argument("--every", type=int, default=25)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--weights-r", type=float, nargs="+", default=None, help="loss weights, coarse to fine")
    p.add_argument("--weights-sm", type=float, nargs="+", default=None)
    p.add_argument("--linear-trans", action="store_true",
                   help="experiment: conv_trans without its ReLU (signed features into the correlation)")
    p.add_argument("--head-relu", action="store_true",
                   help="disp_conv6 with its ReLU (Table 1's; the small preset before 2026-12-17's fix)")
    p.add_argument("--diag", action="store_true", help="print per-part gradient norms and the coarse head's activity")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    over = {"ops": args.ops}
    if args.pyramid:
        over["pyramid"] = args.pyramid
    if args.no_edge:
        over["use_edge"] = False
    if args.head_relu:
        over["head_relu"] = True
    model = EdgeStereo(**preset_config(args.preset, **over))
    if args.linear_trans:
        model.matching.conv_trans[2] = torch.nn.Identity()
    b = batch(args)
    mean = float(b["disparity"][b["valid"]].mean())
    const = float((b["disparity"] - mean).abs()[b["valid"]].mean())
    zero_init_residual(model)
    constant_init_coarse(model, mean)
    params = set_stage_mode(model, 2, freeze_stem=False)
    opt = torch.optim.AdamW(params, lr=args.lr, betas=(0.9, 0.999), weight_decay=1e-4)
    lw = {k: tuple(v) for k, v in (("weights_r", args.weights_r), ("weights_sm", args.weights_sm)) if v}
    loss_fn = DisparityLoss(ops=args.ops, smoothness="edge_aware" if not args.no_edge else "charbonnier", **lw)
    act = {}
    if args.diag:
        if not hasattr(model.decoder, "disp_conv6"):
            raise SystemExit("--diag: needs a pyramid with a coarse head at 1/2..1/8 (RP_*)")
        model.decoder.disp_conv6.register_forward_hook(lambda m, i, o: act.__setitem__("conv6", o.detach()))
    print(f"{args}\nconstant (training mean {mean:.2f}): EPE {const:.2f} px on the {args.pairs} training pairs")
    t0 = time.perf_counter()
    for it in range(1, args.iters + 1):
        out = model(b["left"], b["right"])
        loss, terms = loss_fn(out, b["disparity"], b["valid"], image=b["left"], names=model.output_names)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if args.diag and (it % args.every == 0 or it == 1):
            parts = {"stem": model.stem, "matching": model.matching, "encoder": model.encoder, "decoder": model.decoder}
            parts.update({f"rp{s}": getattr(model, f"rp{s}") for s in model.residual_scales})
            norms = {k: sum(float(q.grad.pow(2).sum()) for q in m.parameters() if q.grad is not None) ** 0.5
                     for k, m in parts.items()}
            c6, s0, d0 = act["conv6"], model.scales[0], out["disparities"][0].detach()
            alive = int(((c6 > 0).flatten(2).float().mean(2) > 0.01).sum(1).float().mean())
            print("   grad norms " + " ".join(f"{k}={v:.3g}" for k, v in norms.items())
                  + f" | disp_conv6 alive channels {alive}/{c6.shape[1]}, coarse output std {float(d0.std()):.2f}"
                  f" (gt/{s0} std {float(b['disparity'].std() / s0):.2f}), across the batch: {float(d0.std(0).mean()):.2f}"
                  f" (gt/{s0} {float((b['disparity'] / s0).std(0).mean()):.2f})")
        gn = float(torch.nn.utils.clip_grad_norm_(params, 10.0))
        opt.step()
        if it % args.every == 0 or it == 1:
            l1 = " ".join(f"{k[3:]}={float(v) * int(k[4:] if k[4:].isdigit() else 1):.2f}"
                          for k, v in terms.items() if k.startswith("l1_"))
            model.eval()
            ev = epe(model, b)
            set_stage_mode(model, 2, freeze_stem=False)
            print(f"it {it:4d} {time.perf_counter() - t0:6.0f}s loss {float(loss.detach()):.3f} |g| {gn:.2f} "
                  f"train-mode L1 (full-res px) {l1} | eval-mode EPE " + " ".join(f"{k}={v:.2f}" for k, v in ev.items()),
                  flush=True)
    model.eval()
    hid = {}
    hook = model.decoder.disp_conv6.register_forward_hook(lambda m, i, o: hid.__setitem__("h", o.detach()))
    with torch.no_grad():
        out = model(b["left"], b["right"])
    hook.remove()
    d, s0 = out["disparities"][0], model.scales[0]
    g, v = downsample_disparity(b["disparity"], b["valid"], s0)
    for i in range(args.pairs):
        gi, di = g[i][v[i]] * s0, d[i][v[i]] * s0
        print(f"pair {i}: gt mean {float(gi.mean()):6.2f} | coarse output mean {float(di.mean()):6.2f} "
              f"std {float(di.std()):5.2f} EPE {float((gi - di).abs().mean()):5.2f} | final EPE "
              f"{float((out['disparity'][i] - b['disparity'][i]).abs()[b['valid'][i]].mean()):5.2f} (full-res px) | "
              f"disp_conv6 units > 0: {float((hid['h'][i] > 0).float().mean() * 100):5.1f} %")


if __name__ == "__main__":
    main()
