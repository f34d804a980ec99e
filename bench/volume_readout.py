"""Does the network's own cost volume match? Winner-take-all on the correlation volume the network
computes (``conv_trans`` features of both views, ``corr_1d`` at 1/2), beside the network's output
(the figures of docs/training_small.md, "What the network learned to match").

    python bench/volume_readout.py [--checkpoint FILE] [--pairs 16] [--height 128 --width 256]

For the checkpoint (default: the shipped weights) and for a freshly initialised network of the same
configuration (``torch.manual_seed(0)``): the network's disparity; winner-take-all over the
displacements of the dot-product volume of its features (the paper's volume, the network's own
unless ``corr_norm="cosine"``); the same on the cosine of the features (unit feature vectors: the
volume without the features' magnitude; the network's own with ``corr_norm="cosine"``); the
cosine volume averaged over a 5 x 5 box. Scored by ``scene_difficulty.score`` on the
validation seed's layered scenes (seed 2): EPE and bad-2 on all pixels and on the non-occluded
ones. Synthetic scenes only: the held-out real pair is never used here.
"""
from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import torch
import torch.nn.functional as F

import edgestereo_ops as eo

_spec = importlib.util.spec_from_file_location("scene_difficulty", Path(__file__).with_name("scene_difficulty.py"))
scene_difficulty = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(scene_difficulty)


def _features(model, left, right):
    """The two views' ``conv_trans`` features ``[1, C, H/2, W/2]`` (cropped to the images' half size)."""
    got = {}
    hook = model.matching.conv_trans.register_forward_hook(lambda m, i, o: got.__setitem__("t", o))
    try:
        with torch.no_grad():
            model(left, right)
    finally:
        hook.remove()
    a, b = got["t"].chunk(2)
    h, w = -(-left.shape[-2] // 2), -(-left.shape[-1] // 2)
    return a[..., :h, :w].contiguous(), b[..., :h, :w].contiguous()


def volume_matcher(model, cosine: bool, box: int = 1):
    """``matcher(left, right, max_disp)``: winner-take-all on the network's own volume at 1/2, in
    full-resolution pixels (nearest upsampling). ``max_disp`` is ignored: the network's range."""
    displacements = model.matching.corr_1d.num_displacements

    def match(left, right, max_disp):
        a, b = _features(model, left, right)
        if cosine:
            a, b = F.normalize(a, dim=1).contiguous(), F.normalize(b, dim=1).contiguous()
        vol = eo.correlation1d(a, b, displacements - 1)
        if box > 1:
            vol = F.avg_pool2d(vol, box, 1, box // 2, count_include_pad=False)
        d = vol.argmax(1, keepdim=True).to(left.dtype) * 2
        return F.interpolate(d, scale_factor=2, mode="nearest")[..., : left.shape[-2], : left.shape[-1]]

    return match


def network_matcher(model):
    def match(left, right, max_disp):
        with torch.no_grad():
            return model(left, right)["disparity"]

    return match


def methods(model) -> dict:
    return {
        "network": network_matcher(model),
        "WTA, dot product of its features": volume_matcher(model, cosine=False),
        "WTA, cosine of its features": volume_matcher(model, cosine=True),
        "WTA, cosine, 5x5 box": volume_matcher(model, cosine=True, box=5),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("--checkpoint", default=None, help="default: the shipped weights")
    ap.add_argument("--pairs", type=int, default=16)
    ap.add_argument("--height", type=int, default=128)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--textures", default="natural")
    args = ap.parse_args(argv)

    from edgestereo import load_model
    from edgestereo.model import EdgeStereo

    trained = load_model(args.checkpoint)
    torch.manual_seed(0)
    fresh = EdgeStereo(**trained.config).eval()
    print(f"{args.pairs} layered scenes of seed 2, {args.height} x {args.width}, textures {args.textures}")
    print("| network | method | all pixels: EPE / bad-2 % | non-occluded: EPE / bad-2 % |")
    print("|---|---|---|---|")
    for name, model in (("trained", trained), ("fresh initialisation", fresh)):
        for method, matcher in methods(model).items():
            e, b, en, bn = scene_difficulty.score(args.pairs, args.height, args.width, {}, args.textures, matcher)
            print(f"| {name} | {method} | {e:.2f} / {b:.1f} | {en:.2f} / {bn:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
