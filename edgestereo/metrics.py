"""Evaluation metrics: disparity errors (EPE, bad-k, KITTI D1), errors by region (KITTI's
background / foreground, a band around boundaries) and edge ODS/OIS F-measures.

Disparity, over the valid pixels (optionally only those with ``lo <= gt < hi``), with
``e = |pred - gt|``, pooled over pixels (every valid pixel of every image counts once):

- ``epe``: mean of ``e`` (end-point error, pixels);
- ``bad1`` .. ``bad5``: % of pixels with ``e > k`` (the paper's ``> k px``; Table 9 uses 2-5);
- ``d1``: KITTI's D1, % of pixels with ``e > 3`` **and** ``e > 0.05 |gt|``.

Regions (:class:`RegionMetrics`): the same metrics over named masks ANDed with the valid
pixels, e.g. KITTI 2015's D1-bg / D1-fg / D1-all (Table 10: background and foreground as the
benchmark's ``obj_map`` says, :func:`kitti_regions`) and the pixels within ``band`` pixels of a
boundary (Table 6, :func:`boundary_band`).

Edges, BSDS-style, from a predicted edge-probability map per image and a ground-truth map
(``gt >= gt_threshold`` is an edge): at each threshold ``t`` the prediction ``pred >= t`` is
matched to the ground truth with a tolerance of ``r`` pixels. *Our matching* (an approximation
of BSDS's one-to-one bipartite matching, ``correspondPixels``): a predicted edge pixel is
correct when a ground-truth edge pixel lies within Chebyshev distance ``r`` (a square
``(2r+1) x (2r+1)`` window, computed as a max-pool dilation), and a ground-truth pixel is
recalled when a predicted edge pixel lies within ``r``. Without one-to-one matching, several
predicted pixels can be matched to one ground-truth pixel (thick predictions are not
penalised as BSDS penalises them; thin predictions with non-maximum suppression first for
figures comparable to published ones). The default ``r`` is BSDS's ``maxDist = 0.0075`` of the
image diagonal, rounded, at least 1. Then, with BSDS's conventions (0 / 0 = 0):

- precision ``P(t) = matched predicted / predicted``, recall ``R(t) = recalled gt / gt``,
  ``F = 2 P R / (P + R)``;
- ODS (optimal dataset scale): the counts summed over images per threshold, ``max_t F(t)``;
- OIS (optimal image scale): each image at its own best threshold, those counts summed, then F.

No interpolation between thresholds (BSDS interpolates; with 99 thresholds the difference is small).
"""
from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

__all__ = [
    "disparity_metrics",
    "DisparityMetrics",
    "RegionMetrics",
    "kitti_regions",
    "boundary_band",
    "edge_match_counts",
    "EdgeMetrics",
    "edge_ods_ois",
    "default_tolerance",
    "BAD_THRESHOLDS",
]

BAD_THRESHOLDS = (1, 2, 3, 4, 5)


def _as_tensor(name: str, x) -> torch.Tensor:
    if isinstance(x, np.ndarray):
        x = torch.from_numpy(x)
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor or numpy array, got {type(x).__name__}")
    return x


def _disparity_counts(pred, gt, valid=None, gt_range=None) -> dict:
    pred, gt = _as_tensor("pred", pred), _as_tensor("gt", gt)
    if pred.shape != gt.shape:
        raise ValueError(f"pred: expected the shape of gt {tuple(gt.shape)}, got {tuple(pred.shape)}")
    gt = gt.double()
    mask = torch.isfinite(gt)
    if valid is not None:
        valid = _as_tensor("valid", valid)
        if valid.shape != gt.shape:
            raise ValueError(f"valid: expected the shape of gt {tuple(gt.shape)}, got {tuple(valid.shape)}")
        mask &= valid.bool()
    if gt_range is not None:
        lo, hi = gt_range
        if not lo < hi:
            raise ValueError(f"gt_range: expected (lo, hi) with lo < hi, got {gt_range!r}")
        mask &= (gt >= lo) & (gt < hi)
    err = (pred.double() - gt)[mask].abs()
    counts = {"count": int(mask.sum()), "abs_sum": float(err.sum())}
    for k in BAD_THRESHOLDS:
        counts[f"bad{k}"] = int((err > k).sum())
    counts["d1"] = int(((err > 3) & (err > 0.05 * gt[mask].abs())).sum())
    return counts


def _finish(counts: dict) -> dict:
    n = counts["count"]
    out = {"epe": counts["abs_sum"] / n if n else float("nan")}
    for k in [f"bad{k}" for k in BAD_THRESHOLDS] + ["d1"]:
        out[k] = 100.0 * counts[k] / n if n else float("nan")
    out["count"] = n
    return out


def disparity_metrics(pred, gt, valid=None, gt_range=None) -> dict:
    """``{"epe", "bad1" .. "bad5", "d1", "count"}`` (bad-k and D1 in %) for same-shaped ``pred``, ``gt``.

    ``valid``: bool mask (default: finite ``gt``; it is always combined with finiteness);
    ``gt_range=(lo, hi)``: only pixels with ``lo <= gt < hi`` (e.g. ``(0, 192)``). With no pixel
    left the errors are NaN (not 0: there is nothing to score) and ``count`` is 0.
    """
    return _finish(_disparity_counts(pred, gt, valid, gt_range))


class DisparityMetrics:
    """Accumulates :func:`disparity_metrics` over batches, pooled over pixels: ``update(...)``, ``compute()``."""

    def __init__(self, gt_range=None):
        self.gt_range = gt_range
        self.reset()

    def reset(self) -> None:
        self.counts = {"count": 0, "abs_sum": 0.0, **{f"bad{k}": 0 for k in BAD_THRESHOLDS}, "d1": 0}

    def update(self, pred, gt, valid=None) -> dict:
        """Adds one batch; returns that batch's own metrics."""
        c = _disparity_counts(pred, gt, valid, self.gt_range)
        for k, v in c.items():
            self.counts[k] += v
        return _finish(c)

    def compute(self) -> dict:
        return _finish(self.counts)


class RegionMetrics:
    """:class:`DisparityMetrics` per named region, pooled over pixels: ``update(pred, gt, valid,
    regions)`` with ``regions`` a dict name -> bool mask of ``gt``'s shape (each ANDed with the
    valid pixels); ``compute()`` -> ``{name: metrics}``. A region never given counts 0 pixels."""

    def __init__(self, names, gt_range=None):
        self.metrics = {n: DisparityMetrics(gt_range) for n in names}

    def update(self, pred, gt, valid, regions: dict) -> dict:
        unknown = set(regions) - set(self.metrics)
        if unknown:
            raise ValueError(f"regions: unknown {sorted(unknown)}; expected some of {sorted(self.metrics)}")
        valid = torch.isfinite(_as_tensor("gt", gt)) if valid is None else _as_tensor("valid", valid).bool()
        out = {}
        for name, mask in regions.items():
            mask = _as_tensor(f"regions[{name!r}]", mask)
            if mask.shape != valid.shape:
                raise ValueError(f"regions[{name!r}]: expected the shape of gt {tuple(valid.shape)}, "
                                 f"got {tuple(mask.shape)}")
            out[name] = self.metrics[name].update(pred, gt, valid & mask.bool())
        return out

    def compute(self) -> dict:
        return {n: m.compute() for n, m in self.metrics.items()}


def kitti_regions(obj_map) -> dict:
    """KITTI 2015's regions from its ``obj_map`` (0 = background, > 0 = a foreground object):
    ``{"bg", "fg", "all"}`` bool masks, for D1-bg / D1-fg / D1-all (Table 10)."""
    fg = _as_tensor("obj_map", obj_map) > 0
    return {"bg": ~fg, "fg": fg, "all": torch.ones_like(fg)}


def boundary_band(edges, band: int, threshold: float = 0.5) -> torch.Tensor:
    """Pixels within Euclidean distance ``band`` of an edge pixel (``edges >= threshold``).

    ``edges`` ``[..., H, W]`` (an edge map, e.g. a model's edge prediction at full size, or a
    boundary mask); returns a bool mask of that shape. Table 6 scores disparities "near
    boundaries" with the edge predictions of a FlyingThings3D-trained EdgeStereo as the
    boundaries; the paper gives neither the band nor the threshold (``band=0``: the edge
    pixels themselves).
    """
    e = _as_tensor("edges", edges)
    if isinstance(band, bool) or not isinstance(band, int) or band < 0:
        raise ValueError(f"band: expected a distance >= 0 in pixels, got {band!r}")
    if e.dim() < 2:
        raise ValueError(f"edges: expected a map [..., H, W], got shape {tuple(e.shape)}")
    shape = e.shape
    x = (e.double() >= threshold).double().reshape(-1, 1, *shape[-2:])
    r = torch.arange(-band, band + 1, dtype=torch.float64)
    disk = ((r[:, None] ** 2 + r[None, :] ** 2) <= band * band).double()[None, None]
    near = F.conv2d(x, disk, padding=band) > 0
    return near.reshape(shape)


# ----------------------------------------------------------------------------- edges


def _thresholds(thresholds) -> torch.Tensor:
    if isinstance(thresholds, int) and not isinstance(thresholds, bool):
        if thresholds < 1:
            raise ValueError(f"thresholds: expected a count >= 1 or a sequence, got {thresholds}")
        n = thresholds
        return torch.linspace(1.0 / (n + 1), n / (n + 1.0), n, dtype=torch.float64)
    t = torch.as_tensor(thresholds, dtype=torch.float64).flatten()
    if t.numel() == 0:
        raise ValueError("thresholds: expected at least one threshold")
    return t


def default_tolerance(height: int, width: int) -> int:
    """BSDS's matching distance, 0.0075 of the image diagonal, in whole pixels (at least 1)."""
    return max(1, int(round(0.0075 * math.hypot(height, width))))


def _dilate(x: torch.Tensor, r: int) -> torch.Tensor:
    return F.max_pool2d(x, 2 * r + 1, stride=1, padding=r) if r > 0 else x


def edge_match_counts(pred, gt, thresholds=99, tolerance: int | None = None, gt_threshold: float = 0.5) -> dict:
    """Per-threshold counts for one image: ``pred``, ``gt`` ``[H, W]`` (or ``[1, H, W]``, ``[1, 1, H, W]``).

    Returns float64 tensors over thresholds: ``matched_pred`` (predicted edge pixels with a
    ground-truth pixel within ``tolerance``), ``n_pred``, ``matched_gt`` (ground-truth pixels with a
    prediction within ``tolerance``), ``n_gt`` (constant), and ``thresholds``.
    """
    pred, gt = _as_tensor("pred", pred).double(), _as_tensor("gt", gt).double()
    while pred.dim() > 2 and pred.shape[0] == 1:
        pred = pred[0]
    while gt.dim() > 2 and gt.shape[0] == 1:
        gt = gt[0]
    if pred.dim() != 2 or pred.shape != gt.shape:
        raise ValueError(f"pred, gt: expected one [H, W] map each, of one size; got {tuple(pred.shape)}, {tuple(gt.shape)}")
    t = _thresholds(thresholds)
    r = default_tolerance(*pred.shape) if tolerance is None else int(tolerance)
    if r < 0:
        raise ValueError(f"tolerance: expected a distance >= 0 in pixels, got {tolerance}")
    g = (gt >= gt_threshold).double()[None, None]
    near_gt = _dilate(g, r)[0, 0] > 0
    out = {k: torch.empty_like(t) for k in ("matched_pred", "n_pred", "matched_gt")}
    for start in range(0, t.numel(), 16):  # chunks of thresholds bound the memory
        tt = t[start : start + 16]
        p = (pred[None] >= tt[:, None, None]).double()  # [T, H, W]
        out["n_pred"][start : start + 16] = p.sum((1, 2))
        out["matched_pred"][start : start + 16] = (p * near_gt).sum((1, 2))
        near_p = _dilate(p[:, None], r)[:, 0]
        out["matched_gt"][start : start + 16] = (near_p * g[0, 0]).sum((1, 2))
    out["n_gt"] = torch.full_like(t, float(g.sum()))
    out["thresholds"] = t
    return out


def _ratio(a, b):
    return torch.where(b > 0, a / torch.where(b > 0, b, torch.ones_like(b)), torch.zeros_like(a))


def _f(p, r):
    return _ratio(2 * p * r, p + r)


class EdgeMetrics:
    """Accumulates :func:`edge_match_counts` image by image; ``compute()`` gives ODS and OIS.

    Streaming: it keeps the per-threshold sums (ODS) and the sums of each image's counts at its
    own best threshold (OIS), not the images' counts, so memory does not grow with the dataset."""

    KEYS = ("matched_pred", "n_pred", "matched_gt", "n_gt")

    def __init__(self, thresholds=99, tolerance: int | None = None, gt_threshold: float = 0.5):
        self.thresholds, self.tolerance, self.gt_threshold = _thresholds(thresholds), tolerance, gt_threshold
        self.totals = {k: torch.zeros_like(self.thresholds) for k in self.KEYS}
        self.ois = dict.fromkeys(self.KEYS, 0.0)
        self.images = 0

    def update(self, pred, gt) -> None:
        """One image, or a batch ``[B, 1, H, W]`` / ``[B, H, W]`` of images."""
        pred, gt = _as_tensor("pred", pred), _as_tensor("gt", gt)
        if pred.dim() == 4 or (pred.dim() == 3 and pred.shape[0] > 1):
            if pred.shape != gt.shape:
                raise ValueError(f"gt: expected the shape of pred {tuple(pred.shape)}, got {tuple(gt.shape)}")
            for p, g in zip(pred, gt):
                self.update(p, g)
            return
        c = edge_match_counts(pred, gt, self.thresholds, self.tolerance, self.gt_threshold)
        for k in self.KEYS:
            self.totals[k] += c[k]
        i = int(torch.argmax(_f(_ratio(c["matched_pred"], c["n_pred"]), _ratio(c["matched_gt"], c["n_gt"]))))
        for k in self.KEYS:
            self.ois[k] += float(c[k][i])
        self.images += 1

    def compute(self) -> dict:
        """``ods``, ``ods_threshold``, ``ods_precision``, ``ods_recall``, ``ois``, ``ois_precision``, ``ois_recall``."""
        if not self.images:
            raise ValueError("EdgeMetrics.compute: no image was added")
        total = self.totals
        p = _ratio(total["matched_pred"], total["n_pred"])
        r = _ratio(total["matched_gt"], total["n_gt"])
        f = _f(p, r)
        best = int(torch.argmax(f))  # the first (lowest) threshold among ties
        ois = self.ois
        op = ois["matched_pred"] / ois["n_pred"] if ois["n_pred"] else 0.0
        orc = ois["matched_gt"] / ois["n_gt"] if ois["n_gt"] else 0.0
        return {
            "ods": float(f[best]),
            "ods_threshold": float(self.thresholds[best]),
            "ods_precision": float(p[best]),
            "ods_recall": float(r[best]),
            "ois": 2 * op * orc / (op + orc) if op + orc else 0.0,
            "ois_precision": op,
            "ois_recall": orc,
        }


def edge_ods_ois(preds, gts, thresholds=99, tolerance: int | None = None, gt_threshold: float = 0.5) -> dict:
    """ODS and OIS (see :class:`EdgeMetrics.compute`) over paired sequences of ``[H, W]`` maps."""
    m = EdgeMetrics(thresholds, tolerance, gt_threshold)
    preds, gts = list(preds), list(gts)
    if len(preds) != len(gts):
        raise ValueError(f"gts: expected one ground truth per prediction ({len(preds)}), got {len(gts)}")
    for p, g in zip(preds, gts):
        m.update(p, g)
    return m.compute()
