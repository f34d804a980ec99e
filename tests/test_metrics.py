"""Metrics against values computed by hand on small arrays."""
import numpy as np
import pytest
import torch

from edgestereo.metrics import (
    DisparityMetrics,
    EdgeMetrics,
    RegionMetrics,
    boundary_band,
    kitti_regions,
    default_tolerance,
    disparity_metrics,
    edge_match_counts,
    edge_ods_ois,
)

PRED = torch.tensor([[1.0, 2.0, 3.0, 10.0], [0.0, 5.0, 105.0, 7.0]])
GT = torch.tensor([[1.5, 4.0, 6.5, 4.0], [0.0, 60.0, 100.0, 7.0]])
VALID = torch.tensor([[True, True, True, True], [False, True, True, True]])
# errors over the 7 valid pixels: 0.5, 2, 3.5, 6 | 55, 5, 0
#   epe = 72 / 7; > 1: 5 of 7; > 2: 4 (2 is not > 2); > 3: 4; > 4: 3; > 5: 2 (5 is not > 5)
#   D1: e > 3 and e > 5 % of gt: 3.5 (> 0.325), 6 (> 0.2), 55 (> 3); e = 5 at gt 100 is not > 5 -> 3 of 7


def test_disparity_metrics_by_hand():
    m = disparity_metrics(PRED, GT, VALID)
    assert m["count"] == 7
    assert m["epe"] == pytest.approx(72 / 7)
    assert m["bad1"] == pytest.approx(100 * 5 / 7)
    assert m["bad2"] == pytest.approx(100 * 4 / 7)
    assert m["bad3"] == pytest.approx(100 * 4 / 7)
    assert m["bad4"] == pytest.approx(100 * 3 / 7)  # Table 9's > 4 px
    assert m["bad5"] == pytest.approx(100 * 2 / 7)
    assert m["d1"] == pytest.approx(100 * 3 / 7)


# KITTI 2015's object map over PRED / GT: foreground at (0, 2), (0, 3), (1, 1) and the invalid (1, 0).
OBJ = torch.tensor([[0, 0, 3, 3], [1, 2, 0, 0]], dtype=torch.uint8)
#   fg valid errors 3.5 (gt 6.5), 6 (gt 4), 55 (gt 60): all D1 outliers -> D1-fg 100 %, EPE 64.5 / 3
#   bg valid errors 0.5, 2, 5 (gt 100: 5 is not > 5 % of 100), 0 -> D1-bg 0 %, EPE 7.5 / 4


def test_kitti_d1_by_region_by_hand():
    regions = kitti_regions(OBJ)
    assert regions["fg"].tolist() == [[False, False, True, True], [True, True, False, False]]
    acc = RegionMetrics(["bg", "fg", "all"])
    acc.update(PRED[:1], GT[:1], VALID[:1], {k: v[:1] for k, v in regions.items()})
    acc.update(PRED[1:], GT[1:], VALID[1:], {k: v[1:] for k, v in regions.items()})
    m = acc.compute()
    assert (m["fg"]["count"], m["bg"]["count"], m["all"]["count"]) == (3, 4, 7)
    assert m["fg"]["d1"] == pytest.approx(100.0) and m["fg"]["epe"] == pytest.approx(64.5 / 3)
    assert m["bg"]["d1"] == pytest.approx(0.0) and m["bg"]["epe"] == pytest.approx(7.5 / 4)
    assert m["all"]["d1"] == pytest.approx(100 * 3 / 7)
    with pytest.raises(ValueError, match="unknown"):
        acc.update(PRED, GT, VALID, {"sky": regions["fg"]})
    with pytest.raises(ValueError, match=r"regions\['fg'\]: expected the shape of gt"):
        acc.update(PRED, GT, VALID, {"fg": regions["fg"][:1]})


def test_boundary_band_by_hand():
    e = torch.zeros(5, 5)
    e[2, 2] = 1.0
    assert boundary_band(e, 0).sum() == 1
    plus = boundary_band(e, 1)  # Euclidean distance <= 1: the pixel and its 4 neighbours
    assert plus.sum() == 5 and plus[1, 2] and plus[2, 1] and not plus[1, 1]
    assert boundary_band(e, 2).sum() == 13  # 1 + 4 at distance 1, 4 at sqrt(2), 4 at 2
    corner = torch.zeros(1, 1, 4, 4)
    corner[..., 0, 0] = 0.7
    corner[..., 3, 3] = 0.4  # below the threshold 0.5: not an edge
    band = boundary_band(corner, 1)
    assert band.shape == corner.shape and band.sum() == 3  # cut by the border
    assert boundary_band(corner, 1, threshold=0.3).sum() == 6
    # Scoring only near boundaries: PRED / GT with an edge at (0, 3): pixels (0, 2), (0, 3), (1, 3).
    edge = torch.zeros(2, 4)
    edge[0, 3] = 1
    m = disparity_metrics(PRED, GT, VALID & boundary_band(edge, 1))
    assert m["count"] == 3 and m["epe"] == pytest.approx((3.5 + 6 + 0) / 3)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="band"):
            boundary_band(e, bad)


def test_disparity_metrics_gt_range_and_invalid_values():
    # Only gt in [0, 50): drops gt 60 and 100 -> errors 0.5, 2, 3.5, 6, 0
    m = disparity_metrics(PRED, GT, VALID, gt_range=(0, 50))
    assert m["count"] == 5 and m["epe"] == pytest.approx(12 / 5)
    assert m["bad3"] == pytest.approx(40.0) and m["d1"] == pytest.approx(40.0)
    # The upper end is excluded: gt = 60 is out of [0, 60).
    assert disparity_metrics(PRED, GT, VALID, gt_range=(0, 60))["count"] == 5
    # Non-finite ground truth is never scored, whatever the mask says; numpy works too.
    gt = GT.clone()
    gt[1, 0] = float("inf")
    m2 = disparity_metrics(PRED.numpy(), gt.numpy())
    assert m2["count"] == 7 and m2["epe"] == pytest.approx(72 / 7)
    empty = disparity_metrics(PRED, GT, torch.zeros_like(VALID))
    assert empty["count"] == 0 and np.isnan(empty["epe"])


def test_disparity_accumulator_pools_pixels():
    acc = DisparityMetrics()
    first = acc.update(PRED[:1], GT[:1], VALID[:1])  # errors 0.5, 2, 3.5, 6
    assert first["epe"] == pytest.approx(12 / 4) and first["bad3"] == pytest.approx(50.0)
    acc.update(PRED[1:], GT[1:], VALID[1:])  # errors 55, 5, 0
    total = acc.compute()
    for k, v in disparity_metrics(PRED, GT, VALID).items():
        assert total[k] == pytest.approx(v)
    # Pooled over pixels, not the mean of the two batches' EPEs (3 and 20).
    assert total["epe"] != pytest.approx((3 + 20) / 2)
    with pytest.raises(ValueError, match="pred: expected the shape of gt"):
        acc.update(PRED, GT[:1])
    with pytest.raises(ValueError, match="gt_range: expected"):
        disparity_metrics(PRED, GT, gt_range=(5, 5))


def _image_a():
    """gt: column 2 of a 5 x 5 image. pred: column 3 at 0.9, (0, 0) at 0.6, (4, 2) at 0.3."""
    gt = torch.zeros(5, 5)
    gt[:, 2] = 1.0
    pred = torch.zeros(5, 5)
    pred[:, 3] = 0.9
    pred[0, 0] = 0.6
    pred[4, 2] = 0.3
    return pred, gt


def _image_b():
    """gt: row 0. pred: row 0 at 0.3."""
    gt = torch.zeros(5, 5)
    gt[0] = 1.0
    pred = torch.zeros(5, 5)
    pred[0] = 0.3
    return pred, gt


T = [0.25, 0.5, 0.75]


def test_edge_counts_by_hand():
    pred, gt = _image_a()
    c = edge_match_counts(pred, gt, T, tolerance=1)
    # t = .25: 7 predicted; column 3 (5) and (4, 2) lie within 1 px of column 2; (0, 0) is 2 px away.
    # t = .5: 6 predicted (col 3 + (0, 0)), 5 matched.  t = .75: column 3 only, all matched.
    assert c["n_pred"].tolist() == [7, 6, 5] and c["matched_pred"].tolist() == [6, 5, 5]
    # Every gt pixel of column 2 has column 3 next to it at every threshold.
    assert c["matched_gt"].tolist() == [5, 5, 5] and c["n_gt"].tolist() == [5, 5, 5]
    # Tolerance 0: only (4, 2) lies on the ground truth.
    c0 = edge_match_counts(pred, gt, T, tolerance=0)
    assert c0["matched_pred"].tolist() == [1, 0, 0] and c0["matched_gt"].tolist() == [1, 0, 0]


def test_edge_ods_ois_by_hand():
    a, b = _image_a(), _image_b()
    one = edge_ods_ois([a[0]], [a[1]], T, tolerance=1)
    # Image A alone: F(.25) = 2 (6/7) 1 / (6/7 + 1) = 12/13, F(.5) = 10/11, F(.75) = 1.
    assert one["ods"] == pytest.approx(1.0) and one["ods_threshold"] == 0.75
    assert one["ois"] == pytest.approx(1.0)
    both = edge_ods_ois([a[0], b[0]], [a[1], b[1]], T, tolerance=1)
    # Image B: t = .25 -> 5/5 matched both ways; t >= .5 -> nothing predicted (P = R = 0).
    # ODS sums counts per threshold:
    #   t = .25: P = (6 + 5) / (7 + 5) = 11/12, R = (5 + 5) / 10 = 1  -> F = 22/23
    #   t = .5:  P = 5/6, R = 5/10                                      -> F = 0.625
    #   t = .75: P = 5/5, R = 5/10                                      -> F = 2/3
    assert both["ods"] == pytest.approx(22 / 23) and both["ods_threshold"] == 0.25
    assert both["ods_precision"] == pytest.approx(11 / 12) and both["ods_recall"] == pytest.approx(1.0)
    # OIS: A at .75 (5, 5, 5, 5), B at .25 (5, 5, 5, 5) -> P = R = 1.
    assert both["ois"] == pytest.approx(1.0)
    # Tolerance 0 on A: F(.25) = 2 (1/7)(1/5) / (1/7 + 1/5) = 1/6, F = 0 above.
    zero = edge_ods_ois([a[0]], [a[1]], T, tolerance=0)
    assert zero["ods"] == pytest.approx(1 / 6) and zero["ods_threshold"] == 0.25


def test_edge_metrics_batches_and_defaults():
    a, b = _image_a(), _image_b()
    m = EdgeMetrics(T, tolerance=1)
    m.update(torch.stack([a[0], b[0]])[:, None], torch.stack([a[1], b[1]])[:, None])  # [B, 1, H, W]
    assert m.compute()["ods"] == pytest.approx(22 / 23)
    assert default_tolerance(321, 481) == 4 and default_tolerance(5, 5) == 1
    c = edge_match_counts(a[0], a[1])  # 99 thresholds 0.01 .. 0.99
    assert c["thresholds"].numel() == 99
    assert c["thresholds"][0].item() == pytest.approx(0.01) and c["thresholds"][-1].item() == pytest.approx(0.99)
    with pytest.raises(ValueError, match="no image was added"):
        EdgeMetrics().compute()
    with pytest.raises(ValueError, match="pred, gt: expected one"):
        edge_match_counts(torch.zeros(4, 4), torch.zeros(4, 5))
    with pytest.raises(ValueError, match="gts: expected one ground truth per prediction"):
        edge_ods_ois([a[0]], [])
