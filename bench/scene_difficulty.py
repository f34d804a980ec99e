"""How hard the layered training scenes are for a local matcher, with and without their camera
effects (the figures of docs/training_small.md, "How hard the scenes are").

    python bench/scene_difficulty.py [--pairs 16] [--height 128 --width 256]

Winner-take-all on the 9 x 9 box-aggregated ``correlation1d`` volume
(:func:`edgestereo.untrained.winner_take_all_box`, d = 0..96) over the validation seed's scenes
(seed 2, the config's range and textures), scored on all pixels and on the non-occluded ones.
Synthetic scenes only: the held-out real pair is never used here.
"""
from __future__ import annotations

import argparse

import torch

from edgestereo.data.layered import make_layered_scene
from edgestereo.untrained import winner_take_all_box

VARIANTS = {
    "as trained (camera effects, vertical shift)": {},
    "no camera effects, no vertical shift": {"photometric_changes": False, "max_vertical_shift": 0.0},
    "no camera effects, vertical shift kept": {"photometric_changes": False},
    "camera effects, no vertical shift": {"max_vertical_shift": 0.0},
}


def score(pairs, h, w, kwargs, textures="natural", matcher=winner_take_all_box):
    """(EPE, bad-2 %) on all pixels, then on the non-occluded ones, of ``matcher(left, right, 96)``."""
    err_all, bad_all, err_noc, bad_noc, n_all, n_noc = 0.0, 0.0, 0.0, 0.0, 0, 0
    for i in range(pairs):
        s = make_layered_scene(h, w, seed=[2, i], disparity_range=(0.5, 96.0), textures=textures, **kwargs)
        left = torch.from_numpy(s["left"]).permute(2, 0, 1)[None].float()
        right = torch.from_numpy(s["right"]).permute(2, 0, 1)[None].float()
        gt = torch.from_numpy(s["disparity"]).float()
        noc = torch.from_numpy(s["noc"]).bool()
        err = (matcher(left, right, 96)[0, 0] - gt).abs()
        err_all += err.sum().item(); bad_all += (err > 2).sum().item(); n_all += err.numel()
        err_noc += err[noc].sum().item(); bad_noc += (err[noc] > 2).sum().item(); n_noc += int(noc.sum())
    return err_all / n_all, 100 * bad_all / n_all, err_noc / n_noc, 100 * bad_noc / n_noc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=16)
    ap.add_argument("--height", type=int, default=128)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--textures", default="natural", choices=("natural", "procedural"))
    a = ap.parse_args(argv)
    print(f"WTA 9x9 box, d = 0..96, {a.pairs} layered scenes of seed 2 at {a.height}x{a.width}")
    print("| scenes | EPE all / bad-2 % | EPE non-occluded / bad-2 % |\n|---|---|---|")
    for name, kw in VARIANTS.items():
        e, b, en, bn = score(a.pairs, a.height, a.width, kw, a.textures)
        print(f"| {name} | {e:.2f} / {b:.1f} | {en:.2f} / {bn:.1f} |")


if __name__ == "__main__":
    main()
