"""Losses against values computed by hand on small arrays, and the op-backend paths."""
import math

import pytest
import torch

from edgestereo.losses import (
    PAPER_WEIGHTS_R,
    PAPER_WEIGHTS_SM,
    DisparityLoss,
    EdgeLoss,
    charbonnier_smoothness,
    class_balanced_bce,
    downsample_disparity,
    resize_to_scale,
    second_order_smoothness,
)
from edgestereo_ops.reference import edge_aware_smoothness as reference_smoothness


def _native_smoothness():
    try:
        import edgestereo_ops
    except ImportError as e:
        pytest.skip(f"edgestereo_ops does not import: {e}")
    fn = getattr(edgestereo_ops, "edge_aware_smoothness", None)
    if fn is None:
        pytest.skip("edgestereo_ops.edge_aware_smoothness is not provided yet")
    return fn


# ----------------------------------------------------------------------------- ground truth at a scale


def test_downsample_disparity_by_hand():
    # s = 2: coarse pixel (i, j) averages a 3 x 3 box centred on full-res (2i, 2j), weights
    # (0.5, 1, 0.5) per axis, over valid pixels only, then divides by 2.
    nan = float("nan")
    d = torch.tensor(
        [
            [2.0, 4.0, 6.0, 8.0],
            [2.0, 4.0, nan, 8.0],
            [2.0, 4.0, 6.0, 8.0],
            [2.0, 4.0, 6.0, 8.0],
        ]
    )[None, None]
    valid = ~torch.isnan(d)
    g, v = downsample_disparity(d, valid, 2)
    assert g.shape == (1, 1, 2, 2) and v.all()
    # (0, 0): rows 0 (w 1), 1 (w .5); cols 0 (w 1), 1 (w .5); all valid:
    #   num = 1*(1*2 + .5*4) + .5*(1*2 + .5*4) = 6, den = 1.5 * 1.5 = 2.25
    g00 = 6 / 2.25 / 2
    # (0, 1): centre col 2; cols 1 (.5), 2 (1), 3 (.5); rows 0 (1), 1 (.5); pixel (1, 2) invalid:
    #   num = 1*(.5*4 + 1*6 + .5*8) + .5*(.5*4 + .5*8) = 12 + 3 = 15, den = 2 + .5*1 = 2.5
    g01 = 15 / 2.5 / 2
    # (1, 0): centre row 2; rows 1 (.5), 2 (1), 3 (.5); cols 0 (1), 1 (.5): num = 2 * 4 = 8, den = 2 * 1.5
    g10 = 8 / 3 / 2
    # (1, 1): rows 1 (.5), 2 (1), 3 (.5); cols 1 (.5), 2 (1), 3 (.5), (1, 2) invalid:
    #   row 1: .5*(.5*4 + .5*8) = 3 (w .5 * 1 = .5);  rows 2, 3: (1 + .5)*(.5*4 + 6 + .5*8) = 18 (w 1.5*2)
    g11 = (3 + 18) / (0.5 + 3) / 2
    torch.testing.assert_close(g, torch.tensor([[[[g00, g01], [g10, g11]]]]))


def test_downsample_disparity_sits_on_the_model_grid():
    # A linear ramp d(x) = x: coarse pixel j sits on full-res 4 j, so (interior) g = 4 j / 4 = j.
    h, w = 12, 24
    d = torch.arange(w, dtype=torch.float64).expand(1, 1, h, w)
    g, v = downsample_disparity(d, torch.ones_like(d, dtype=torch.bool), 4)
    assert g.shape == (1, 1, 3, 6)
    torch.testing.assert_close(g[..., 1:-1], torch.arange(1, 5, dtype=torch.float64).expand(1, 1, 3, 4))


def test_downsample_disparity_sparse_and_empty_boxes():
    d = torch.full((1, 1, 8, 8), 12.0)
    valid = torch.zeros_like(d, dtype=torch.bool)
    valid[0, 0, 0, 0] = True  # only pixel (0, 0): the box of coarse (0, 0) at s = 4 (rows/cols 0..2)
    g, v = downsample_disparity(d, valid, 4)
    assert torch.equal(v[0, 0], torch.tensor([[True, False], [False, False]]))
    assert g[0, 0, 0, 0] == 3.0 and torch.all(g[~v] == 0)
    with pytest.raises(ValueError, match="s: expected an int scale factor >= 1"):
        downsample_disparity(d, valid, 0)


def test_resize_to_scale_of_a_constant_and_the_grid():
    e = torch.full((2, 1, 5, 7), 0.25)
    for s in (1, 2, 4, 8):
        size = (-(-10 // s), -(-13 // s))
        out = resize_to_scale(e, 2, s, size)
        assert out.shape == (2, 1) + size
        torch.testing.assert_close(out, torch.full_like(out, 0.25))
    ramp = torch.arange(7, dtype=torch.float64).expand(1, 1, 5, 7)  # value = coarse x at 1/2
    up = resize_to_scale(ramp, 2, 1, (10, 13))
    torch.testing.assert_close(up[0, 0, 0, :13], torch.tensor([x / 2 for x in range(13)], dtype=torch.float64))


# ----------------------------------------------------------------------------- the multi-scale loss


def _outputs(d2, d1, edge=None):
    return {"disparities": [d2, d1], "scales": [2, 1], "disparity": d1, "edge": edge}


def test_disparity_loss_l1_by_hand():
    gt = torch.tensor([[4.0, 4.0, 8.0, 8.0], [4.0, 4.0, 8.0, 8.0]])[None, None]
    valid = torch.tensor([[True, True, True, False], [False, True, True, True]])[None, None]
    d1 = torch.tensor([[5.0, 4.0, 6.0, 100.0], [0.0, 4.0, 8.0, 9.0]])[None, None]
    # L1 at full res over the 6 valid pixels: |5-4| + 0 + |6-8| + 0 + 0 + |9-8| = 4 -> 4 / 6
    l1_s1 = 4 / 6
    # At 1/2: coarse (0, 0) box rows 0 (1), 1 (.5), cols 0 (1), 1 (.5):
    #   valid (0,0) w1 4, (0,1) w.5 4, (1,1) w.25 4 -> 4 / 2 = 2;
    # coarse (0, 1) box rows 0 (1), 1 (.5), cols 1 (.5), 2 (1), 3 (.5):
    #   (0,1) .5*4, (0,2) 1*8, (1,1) .25*4, (1,2) .5*8, (1,3) .25*8 -> (2+8+1+4+2)/2.5 = 6.8 -> 3.4
    d2 = torch.tensor([[3.0, 3.0]])[None, None]
    l1_s2 = (abs(3 - 2) + abs(3 - 3.4)) / 2
    loss = DisparityLoss(weights_r=(0.5, 2.0), weights_sm=(0.0, 0.0), ops="reference")
    total, terms = loss(_outputs(d2, d1), gt, valid)
    torch.testing.assert_close(terms["l1_s1"], torch.tensor(l1_s1))
    torch.testing.assert_close(terms["l1_s2"], torch.tensor(l1_s2))
    torch.testing.assert_close(total, torch.tensor(0.5 * l1_s2 + 2.0 * l1_s1))
    assert "smooth_s1" not in terms
    # Invalid pixels never matter, even as NaN.
    gt_nan = torch.where(valid, gt, torch.full_like(gt, float("nan")))
    torch.testing.assert_close(loss(_outputs(d2, d1), gt_nan, valid)[0], total)
    # Without a mask, the finite pixels are valid.
    torch.testing.assert_close(loss(_outputs(d2, d1), gt_nan)[0], total)


def test_disparity_loss_edge_aware_smoothness_by_hand():
    # A constant edge map resizes to a constant, and exp(-beta |d E|) = 1: plain L1 smoothness.
    d1 = torch.tensor([[0.0, 1.0, 3.0], [0.0, 0.0, 3.0]])[None, None]
    d2 = torch.tensor([[0.0, 2.0]])[None, None]
    edge = torch.full((1, 1, 1, 2), 0.7, requires_grad=True)
    gt = torch.zeros(1, 1, 2, 3)
    # full res: dx terms |1| + |2| + 0 + |3|, dy terms 0 + |1| + 0 -> 7 / 6 pixels
    sm1 = 7 / 6
    sm2 = 2 / 2  # one dx term |2 - 0| over 2 pixels
    loss = DisparityLoss(weights_r=(0.0, 0.0), weights_sm=(0.3, 0.5), ops="reference")
    total, terms = loss(_outputs(d2, d1, edge), gt)
    torch.testing.assert_close(terms["smooth_s1"], torch.tensor(sm1))
    torch.testing.assert_close(terms["smooth_s2"], torch.tensor(sm2))
    torch.testing.assert_close(total, torch.tensor(0.3 * sm2 + 0.5 * sm1))


def test_smoothness_goes_through_the_backend_and_reaches_the_edge_map():
    g = torch.Generator().manual_seed(0)
    d2 = torch.rand(2, 1, 4, 5, generator=g, dtype=torch.float64) * 8
    d1 = torch.rand(2, 1, 7, 10, generator=g, dtype=torch.float64) * 16
    edge = torch.rand(2, 1, 4, 5, generator=g, dtype=torch.float64).requires_grad_()
    gt = torch.rand(2, 1, 7, 10, generator=g, dtype=torch.float64) * 16
    total, terms = DisparityLoss(weights_r=(0.6, 1.0), weights_sm=(0.08, 0.1), ops="reference")(
        _outputs(d2, d1, edge), gt
    )
    # The same terms by hand: the reference op on the edge map brought to each scale.
    e1 = resize_to_scale(edge, 2, 1, (7, 10))
    torch.testing.assert_close(terms["smooth_s2"], reference_smoothness(d2, edge, 2.0).detach())
    torch.testing.assert_close(terms["smooth_s1"], reference_smoothness(d1, e1, 2.0).detach())
    total.backward()
    assert edge.grad is not None and edge.grad.abs().sum() > 0


def test_native_backend_matches_reference():
    _native_smoothness()
    g = torch.Generator().manual_seed(1)
    d2 = torch.rand(2, 1, 4, 5, generator=g, dtype=torch.float64).requires_grad_()
    d1 = torch.rand(2, 1, 7, 10, generator=g, dtype=torch.float64).requires_grad_()
    edge = torch.rand(2, 1, 4, 5, generator=g, dtype=torch.float64).requires_grad_()
    gt = torch.rand(2, 1, 7, 10, generator=g, dtype=torch.float64)
    results = []
    for ops in ("reference", "native"):
        total, _ = DisparityLoss(weights_r=(0.6, 1.0), weights_sm=(0.08, 0.1), ops=ops)(_outputs(d2, d1, edge), gt)
        grads = torch.autograd.grad(total, (d2, d1, edge))
        results.append((total, grads))
    torch.testing.assert_close(results[0][0], results[1][0])
    for a, b in zip(results[0][1], results[1][1]):
        torch.testing.assert_close(a, b)


def test_paper_weights_and_scale_checks():
    assert PAPER_WEIGHTS_R == (0.6, 0.8, 1.0) and PAPER_WEIGHTS_SM == (0.06, 0.08, 0.1)
    loss = DisparityLoss(ops="reference")
    gt = torch.ones(1, 1, 8, 8)
    three = {"disparities": [torch.ones(1, 1, 2, 2), torch.ones(1, 1, 4, 4), torch.ones(1, 1, 8, 8)],
             "scales": [4, 2, 1], "edge": torch.zeros(1, 1, 4, 4)}  # fmt: skip
    total, terms = loss(three, gt)
    assert set(terms) == {"l1_s4", "l1_s2", "l1_s1", "smooth_s4", "smooth_s2", "smooth_s1", "disparity_loss"}
    assert total.item() == pytest.approx(0.6 * 0.75 + 0.8 * 0.5 + 0.0)  # 1/4 and 1/2 of a constant 1
    with pytest.raises(ValueError, match=r"weights_r: expected 2 weights \(one per scale, coarse to fine: \[2, 1\]\), got 3"):
        loss(_outputs(torch.ones(1, 1, 4, 4), gt), gt)
    with pytest.raises(ValueError, match=r"outputs\['disparities'\]\[1\]: expected shape \(1, 1, 4, 4\)"):
        loss({**three, "disparities": [three["disparities"][0]] * 3}, gt)
    with pytest.raises(ValueError, match="weights_sm: expected as many weights as weights_r"):
        DisparityLoss(weights_r=(1.0, 1.0), weights_sm=(0.1,))
    with pytest.raises(ValueError, match="smoothness: expected one of"):
        DisparityLoss(smoothness="tv")
    with pytest.raises(ValueError, match="ops: expected one of"):
        DisparityLoss(ops="cuda")
    with pytest.raises(ValueError, match=r"outputs\['edge'\]: smoothness='edge_aware' needs the edge map"):
        loss({**three, "edge": None}, gt)
    with pytest.raises(ValueError, match="image: smoothness='second_order' needs the left image"):
        DisparityLoss(smoothness="second_order", ops="reference")(three, gt)
    with pytest.raises(ValueError, match=r"outputs\['scales'\]: expected coarse to fine"):
        DisparityLoss(weights_r=(1, 1), weights_sm=(0, 0))({"disparities": [gt, gt], "scales": [1, 2]}, gt)


def test_no_valid_pixel_gives_zero_not_nan():
    d = torch.ones(1, 1, 4, 4, requires_grad=True)
    total, _ = DisparityLoss(weights_r=(1.0,), weights_sm=(0.0,), ops="reference")(
        {"disparities": [d], "scales": [1]}, torch.zeros(1, 1, 4, 4), torch.zeros(1, 1, 4, 4, dtype=torch.bool)
    )
    assert total.item() == 0.0
    total.backward()
    assert torch.all(d.grad == 0)


def test_ablation_smoothness_options_in_the_loss():
    g = torch.Generator().manual_seed(2)
    d1 = torch.rand(1, 1, 6, 8, generator=g)
    d2 = torch.rand(1, 1, 3, 4, generator=g)
    image = torch.rand(1, 3, 6, 8, generator=g)
    gt = torch.zeros(1, 1, 6, 8)
    _, t = DisparityLoss(weights_r=(1, 1), weights_sm=(1, 1), smoothness="charbonnier", ops="reference")(
        _outputs(d2, d1), gt
    )
    torch.testing.assert_close(t["smooth_s1"], charbonnier_smoothness(d1))
    _, t = DisparityLoss(weights_r=(1, 1), weights_sm=(1, 1), smoothness="second_order", ops="reference")(
        _outputs(d2, d1), gt, image=image
    )
    torch.testing.assert_close(t["smooth_s1"], second_order_smoothness(d1, image))
    torch.testing.assert_close(t["smooth_s2"], second_order_smoothness(d2, resize_to_scale(image, 1, 2, (3, 4))))
    _, t = DisparityLoss(weights_r=(1, 1), weights_sm=(1, 1), smoothness="none", ops="reference")(_outputs(d2, d1), gt)
    assert "smooth_s1" not in t


# ----------------------------------------------------------------------------- the ablation baselines


def test_charbonnier_by_hand():
    d = torch.tensor([[0.0, 1.0], [3.0, 3.0]], dtype=torch.float64)[None, None]
    eps = 1e-3
    # dx: 1 (row 0), 0 (row 1); dy: 3 (col 0), 2 (col 1); rho(t) = (t^2 + eps^2)^alpha; N = 4
    for alpha in (0.5, 0.45):
        rho = lambda t: (t * t + eps * eps) ** alpha  # noqa: E731
        expected = (rho(1.0) + rho(0.0) + rho(3.0) + rho(2.0)) / 4
        assert charbonnier_smoothness(d, alpha, eps).item() == pytest.approx(expected, rel=1e-12)


def test_second_order_by_hand():
    d = torch.tensor([[[[0.0, 1.0, 4.0]]]], dtype=torch.float64)
    image = torch.tensor([[[[0.0, 0.5, 0.5]], [[0.0, 0.5, 1.5]]]], dtype=torch.float64)  # 2 channels
    # One x-term at x = 1: dxx d = 0 - 2 + 4 = 2; dxx I = (-0.5, 0.5) -> mean |.| = 0.5. No y-term (H = 1).
    beta = 3.0
    assert second_order_smoothness(d, image, beta).item() == pytest.approx(2 * math.exp(-beta * 0.5) / 3)
    # A slanted plane costs nothing, whatever the image.
    ys, xs = torch.meshgrid(torch.arange(5.0), torch.arange(6.0), indexing="ij")
    plane = (2 + 0.3 * xs - 0.7 * ys)[None, None]
    assert second_order_smoothness(plane, torch.rand(1, 3, 5, 6)).item() == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="image: expected batch and size of disparity"):
        second_order_smoothness(plane, torch.rand(1, 3, 4, 6))


# ----------------------------------------------------------------------------- edge loss


def test_class_balanced_bce_by_hand():
    labels = torch.tensor([1.0, 0.0, 0.0, 0.3]).view(1, 1, 1, 4)
    logits = torch.tensor([0.0, 0.0, 2.0, 5.0]).view(1, 1, 1, 4).requires_grad_()
    # Y+ = {0}, Y- = {1, 2}, pixel 3 (0 < 0.3 < eta) ignored; |Y| = 3.
    # positives weigh |Y-|/|Y| = 2/3, negatives 1.1 |Y+|/|Y| = 1.1/3.
    l = 2 / 3 * math.log(2) + 1.1 / 3 * (math.log(2) + math.log(1 + math.e**2))
    assert class_balanced_bce(logits, labels, reduction="sum").item() == pytest.approx(l, rel=1e-6)
    loss = class_balanced_bce(logits, labels)
    assert loss.item() == pytest.approx(l / 3, rel=1e-6)
    loss.backward()
    assert logits.grad[0, 0, 0, 3] == 0 and torch.all(logits.grad[0, 0, 0, :3] != 0)
    # With eta below 0.3 the same pixel becomes a positive.
    two_pos = class_balanced_bce(logits.detach(), labels, eta=0.25, reduction="sum").item()
    # Y+ = {0, 3}, Y- = {1, 2}: weights 2/4 (pos) and 1.1 * 2/4 (neg)
    expected = 0.5 * (math.log(2) + math.log(1 + math.exp(-5))) + 0.55 * (math.log(2) + math.log(1 + math.e**2))
    assert two_pos == pytest.approx(expected, rel=1e-6)


def test_class_balanced_bce_per_image_and_errors():
    labels = torch.zeros(2, 1, 2, 2)
    labels[0, 0, 0, 0] = 1.0
    logits = torch.zeros(2, 1, 2, 2)
    # Image 0: 1 positive (w 3/4), 3 negatives (w 1.1/4): l = ln2 (3/4 + 3 * 1.1/4); image 1: no positive -> 0.
    l0 = math.log(2) * (0.75 + 3 * 1.1 / 4)
    assert class_balanced_bce(logits, labels).item() == pytest.approx((l0 / 4 + 0) / 2, rel=1e-6)
    with pytest.raises(ValueError, match="eta: expected 0 < eta <= 1"):
        class_balanced_bce(logits, labels, eta=0)
    with pytest.raises(ValueError, match="labels: expected the shape of logits"):
        class_balanced_bce(logits, labels[:, :, :1])


def test_edge_loss_on_model_outputs():
    g = torch.Generator().manual_seed(3)
    labels = (torch.rand(2, 1, 7, 9, generator=g) > 0.8).float()
    fused = torch.full((2, 1, 4, 5), -1.0, requires_grad=True)  # 1/2 of 7 x 9, rounded up
    sides = [torch.full((2, 1, 4, 5), float(k)) for k in range(4)]
    total, terms = EdgeLoss(side_weight=0.5)({"edge_logits": fused, "edge_side_logits": sides}, labels)
    # Constant logits upsample to the same constant at full resolution.
    full = lambda v: torch.full((2, 1, 7, 9), v)  # noqa: E731
    expected_fuse = class_balanced_bce(full(-1.0), labels)
    torch.testing.assert_close(terms["edge_fuse"], expected_fuse)
    side_sum = sum(class_balanced_bce(full(float(k)), labels) for k in range(4))
    torch.testing.assert_close(total.detach(), expected_fuse + 0.5 * side_sum)
    assert set(terms) == {"edge_fuse", "edge_side1", "edge_side2", "edge_side3", "edge_side4", "edge_loss"}
    total.backward()
    assert fused.grad.abs().sum() > 0
    with pytest.raises(ValueError, match=r"outputs\['edge_logits'\]: expected size"):
        EdgeLoss()({"edge_logits": torch.zeros(2, 1, 3, 5)}, labels)
    with pytest.raises(ValueError, match=r"outputs\['edge_logits'\]: expected the edge logits"):
        EdgeLoss()({"edge_logits": None}, labels)


def test_losses_on_the_tiny_model():
    from edgestereo.data import SyntheticStereo
    from edgestereo.model import EdgeStereo

    torch.manual_seed(0)
    model = EdgeStereo.tiny(ops="reference")
    s = SyntheticStereo(2, height=32, width=48, seed=0, num_objects=(1, 2))
    batch = torch.utils.data.default_collate([s[0], s[1]])
    out = model(batch["left"], batch["right"])
    total, terms = DisparityLoss(ops="reference")(out, batch["disparity"], batch["valid"])
    edge_total, _ = EdgeLoss()(out, batch["edge"])
    (total + edge_total).backward()
    assert torch.isfinite(total) and set(terms) >= {"l1_s4", "l1_s2", "l1_s1", "smooth_s1"}
    assert all(p.grad is not None for p in model.parameters() if p.requires_grad)
