"""Convention checks of the disparity pipeline on layered scenes with known disparity (issue 18, "learn").

Prints, for a few LayeredStereo scenes: (a) WTA of correlation1d on the raw (mean-removed) images at
1/2 resolution against gt/2; (b) the warp of the right image by the gt disparity against the left
image on non-occluded pixels; (c) the loss's ground truth at each scale times s against the full
resolution gt at the pixels of the model's grid; (b) again without the camera effects. Run:
python bench/conventions_check.py (figures: docs/training_small.md, "Why the shipped network barely
matched").
"""
import torch
import torch.nn.functional as F

from edgestereo.data import LayeredStereo
from edgestereo.losses import downsample_disparity
from edgestereo_ops import correlation1d, disparity_warp


def normalise(x, k=9):
    m = F.avg_pool2d(x, k, 1, k // 2, count_include_pad=False)
    x = x - m
    s = F.avg_pool2d(x * x, k, 1, k // 2, count_include_pad=False).sqrt() + 1e-3
    return x / s


def main():
    ds = LayeredStereo(4, height=128, width=256, seed=2, disparity_range=(0.5, 96.0), textures="natural")
    clean = LayeredStereo(4, height=128, width=256, seed=2, disparity_range=(0.5, 96.0), textures="natural",
                          photometric_changes=False, max_vertical_shift=0.0)
    for i in range(len(ds)):
        s = ds[i]
        L, R, D, V = s["left"][None], s["right"][None], s["disparity"][None], s["valid"][None]
        noc = s["noc"][None] if "noc" in s else V
        # (a) WTA at 1/2 on raw images (box-aggregated normalised correlation)
        l2, r2 = F.avg_pool2d(L, 2), F.avg_pool2d(R, 2)
        cost = correlation1d(normalise(l2), normalise(r2), 48)
        cost = F.avg_pool2d(cost, 5, 1, 2, count_include_pad=False)
        wta = cost.argmax(1, keepdim=True).float()
        g2 = F.avg_pool2d(D, 2) / 2
        m2 = F.avg_pool2d(noc.float(), 2) == 1
        err = (wta - g2).abs()[m2]
        cost_neg = correlation1d(normalise(r2), normalise(l2), 48)  # the wrong sign
        wta_neg = F.avg_pool2d(cost_neg, 5, 1, 2, count_include_pad=False).argmax(1, keepdim=True).float()
        err_neg = (wta_neg - g2).abs()[m2]
        # (b) warp the right image by gt
        warped = disparity_warp(R, D)
        inside = (torch.arange(256).view(1, 1, 1, -1) - D) >= 0
        mb = noc & inside
        e_w = (warped - L).abs().mean(1, keepdim=True)[mb].mean()
        e_0 = (R - L).abs().mean(1, keepdim=True)[mb].mean()
        c = clean[i]
        e_c = (disparity_warp(c["right"][None], D) - c["left"][None]).abs().mean(1, keepdim=True)[mb].mean()
        e_c0 = (c["right"][None] - c["left"][None]).abs().mean(1, keepdim=True)[mb].mean()
        # (c) loss ground truth at each scale
        line = []
        for sc in (2, 4, 8):
            g, v = downsample_disparity(D, V, sc)
            ref = D[..., ::sc, ::sc]
            line.append(f"1/{sc}: max gt_s*s={float((g * sc).max()):.1f} (full {float(D.max()):.1f}), "
                        f"median |gt_s*s - gt[si,sj]|={float((g * sc - ref).abs().median()):.2f}")
        print(f"scene {i}: gt range {float(D[V].min()):.1f}..{float(D[V].max()):.1f}")
        print(f"  (a) WTA 1/2 vs gt/2 (noc): EPE {float(err.mean()):.2f} px@1/2, bad-1 {float((err > 1).float().mean() * 100):.1f} %;"
              f" swapped views: EPE {float(err_neg.mean()):.2f}")
        print(f"  (b) |warp(R, gt) - L| {float(e_w):.4f} vs |R - L| {float(e_0):.4f} (noc, inside); without the "
              f"camera effects {float(e_c):.4f} vs {float(e_c0):.4f}")
        print("  (c) " + "; ".join(line))


if __name__ == "__main__":
    main()
