"""The ``small`` preset's matching [ours]: a cost volume of cosines (``corr_norm="cosine"``) and
the cross-entropy of that volume against the ground truth (:class:`edgestereo.losses.VolumeLoss`).

Each is checked against a direct computation written here (not the code under test), on
shapes with odd sizes, NaN ground truth and disparities outside the volume's range.
"""
import math

import pytest
import torch
import torch.nn.functional as F

from edgestereo.config import ConfigError, load_config
from edgestereo.losses import VolumeLoss, downsample_disparity
from edgestereo.model import EdgeStereo, full_config


def _images(b=2, h=37, w=70, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, 3, h, w, generator=g), torch.rand(b, 3, h, w, generator=g)


def test_cosine_volume_is_the_cosine_of_the_features():
    torch.manual_seed(0)
    model = EdgeStereo.tiny(max_disp=12, corr_norm="cosine").eval()
    left, right = _images()
    with torch.no_grad():
        out = model(left, right, return_volume=True)
        feats = model.stem(torch.cat([model._prepare(left), model._prepare(right)]))
        a, b = model.matching.conv_trans(feats).chunk(2)
    vol = out["cost_volume"]
    assert vol.shape == (2, 13, 19, 35)  # displacements 0..12 at ceil(37/2) x ceil(70/2)
    for k in (0, 5, 12):
        cos = F.cosine_similarity(a[..., k:], b[..., : b.shape[-1] - k], dim=1)
        got = vol[:, k, :, k:]
        torch.testing.assert_close(got, cos[:, : got.shape[1], : got.shape[2]], atol=1e-5, rtol=0)
    assert float(vol.abs().max()) <= 1 + 1e-5


def test_dot_product_volume_is_the_default_and_the_output_dict_is_unchanged():
    torch.manual_seed(0)
    model = EdgeStereo.tiny(max_disp=8).eval()
    assert model.config["corr_norm"] == "none"
    left, right = _images(1, 32, 48)
    with torch.no_grad():
        plain = model(left, right)
        with_volume = model(left, right, return_volume=True)
        feats = model.stem(torch.cat([model._prepare(left), model._prepare(right)]))
        a, b = model.matching.conv_trans(feats).chunk(2)
    assert "cost_volume" not in plain  # what export and ONNX see
    assert set(with_volume) - set(plain) == {"cost_volume"}
    torch.testing.assert_close(plain["disparity"], with_volume["disparity"], rtol=0, atol=0)
    # The paper's volume: the channel mean of the products, not normalised.
    vol = with_volume["cost_volume"]
    torch.testing.assert_close(vol[:, 3, :, 3:], (a[..., 3:] * b[..., :-3]).mean(1)[:, : vol.shape[2]],
                               atol=1e-6, rtol=1e-5)


def test_small_preset_uses_the_cosine_volume_and_old_checkpoints_the_dot_product():
    assert EdgeStereo.small().config["corr_norm"] == "cosine"
    assert EdgeStereo().config["corr_norm"] == "none"  # the paper's model
    old = {k: v for k, v in EdgeStereo.tiny().config.items() if k != "corr_norm"}
    assert full_config(old)["corr_norm"] == "none"
    assert "corr_norm='cosine'" in EdgeStereo.tiny(corr_norm="cosine").extra_repr()


def test_corr_norm_is_checked():
    with pytest.raises(ValueError, match="corr_norm: expected one of"):
        EdgeStereo.tiny(corr_norm="l2")
    with pytest.raises(ConfigError, match="model.corr_norm"):
        load_config("tiny_synthetic", overrides=["model.corr_norm=l2"])
    with pytest.raises(ConfigError, match="loss.volume_temperature"):
        load_config("tiny_synthetic", overrides=["loss.volume_temperature=0"])


def _direct_ce(volume, gt, t):
    """Per pixel, by loops: the two-bin target of the ground truth at 1/2 against log_softmax."""
    valid = torch.isfinite(gt)
    g, v = downsample_disparity(gt, valid, 2)
    b, d, h, w = volume.shape
    total, n = 0.0, 0
    for i in range(b):
        for y in range(h):
            for x in range(w):
                gv = float(g[i, 0, y, x])
                if not v[i, 0, y, x] or not 0 <= gv <= d - 1:
                    continue
                logp = torch.log_softmax(t * volume[i, :, y, x].double(), 0)
                lo = int(math.floor(gv))
                frac = gv - lo
                hi = min(lo + 1, d - 1)
                total += -((1 - frac) * float(logp[lo]) + frac * float(logp[hi]))
                n += 1
    return total / max(n, 1), n


def test_volume_loss_by_hand_with_nan_and_out_of_range_ground_truth():
    g = torch.Generator().manual_seed(1)
    volume = torch.rand(2, 9, 5, 7, generator=g, dtype=torch.float64) * 2 - 1
    gt = torch.rand(2, 1, 9, 13, generator=g, dtype=torch.float64) * 20 - 2  # 1/2: -1..9, range 0..8
    gt[0, 0, :3, :4] = float("nan")
    gt[1, 0, 4:, 6:] = float("inf")
    expected, n = _direct_ce(volume, gt, 10.0)
    assert 0 < n < 2 * 5 * 7  # some pixels left out by each rule
    got = VolumeLoss(10.0)(volume, gt)
    assert math.isfinite(float(got))
    assert float(got) == pytest.approx(expected, rel=1e-9)


def test_volume_loss_is_minimised_at_the_ground_truth_and_has_gradient():
    # A volume peaked at the right displacement scores lower than one peaked one off it.
    gt = torch.full((1, 1, 8, 8), 6.0)  # 3 at 1/2
    good = torch.full((1, 7, 4, 4), -1.0)
    good[:, 3] = 1.0
    bad = torch.full((1, 7, 4, 4), -1.0)
    bad[:, 5] = 1.0
    loss = VolumeLoss(10.0)
    assert float(loss(good, gt)) < 0.01 < float(loss(bad, gt))
    vol = torch.zeros(1, 7, 4, 4, requires_grad=True)
    loss(vol, gt).backward()
    # Uniform start: the gradient raises the score of displacement 3 and lowers the others.
    assert bool((vol.grad[:, 3] < 0).all()) and bool((vol.grad[:, [0, 1, 2, 4, 5, 6]] > 0).all())


def test_volume_loss_without_valid_pixels_is_zero_and_checks_shapes():
    vol = torch.zeros(1, 5, 4, 4, requires_grad=True)
    gt = torch.full((1, 1, 8, 8), float("nan"))
    out = VolumeLoss()(vol, gt)
    assert float(out.detach()) == 0.0 and out.requires_grad
    with pytest.raises(ValueError, match=r"volume: expected shape \[1, D, 4, 4\]"):
        VolumeLoss()(torch.zeros(1, 5, 3, 4), torch.zeros(1, 1, 8, 8))
    with pytest.raises(ValueError, match="temperature"):
        VolumeLoss(0.0)


def test_training_step_adds_the_volume_loss_only_when_weighted():
    from edgestereo.training.stages import Stepper
    from edgestereo import distributed as D

    torch.manual_seed(0)
    model = EdgeStereo.tiny(max_disp=8, corr_norm="cosine")
    left, right = _images(2, 32, 64)
    batch = {"left": left, "right": right, "disparity": torch.rand(2, 1, 32, 64) * 12,
             "valid": torch.ones(2, 1, 32, 64, dtype=torch.bool), "edge": torch.zeros(2, 1, 32, 64)}
    for weight in (0.0, 1.0):
        cfg = load_config("tiny_synthetic", overrides=[f"loss.volume_weight={weight}"])
        st = Stepper(model, 2, cfg, "native", D.DistInfo(), model.disparity_parameters(), False)
        terms = st.step(dict(batch))
        assert ("volume_ce" in terms) == (weight > 0)
        if weight > 0:
            assert terms["loss"] == pytest.approx(terms["disparity_loss"] + terms["volume_ce"], rel=1e-5)


def test_volume_prior_reads_the_peak_at_every_scale():
    from edgestereo.model.matching import volume_prior

    vol = torch.full((2, 13, 8, 12), -1.0, dtype=torch.float64)
    vol[0, 7] = 1.0  # every pixel of image 0 peaks at displacement 7 (1/2 pixels)
    vol[1, 2] = 1.0
    for scale in (2, 4, 8):
        d = volume_prior(vol, scale)
        assert d.shape == (2, 1, 8 // (scale // 2), 12 // (scale // 2))
        torch.testing.assert_close(d[0], torch.full_like(d[0], 7 * 2 / scale), atol=1e-6, rtol=0)
        torch.testing.assert_close(d[1], torch.full_like(d[1], 2 * 2 / scale), atol=1e-6, rtol=0)
    # Two equal peaks: the soft argmax is their mean (it is an expectation, not an argmax).
    vol[0, 3] = 1.0
    torch.testing.assert_close(volume_prior(vol, 2)[0], torch.full((1, 8, 12), 5.0, dtype=torch.float64))


def test_coarse_prior_starts_as_the_soft_argmax_of_the_volume():
    from edgestereo.model.matching import volume_prior
    from edgestereo.training.stages import constant_init_coarse

    torch.manual_seed(0)
    model = EdgeStereo.tiny(max_disp=16, corr_norm="cosine", coarse_prior=True).eval()
    constant_init_coarse(model, 40.0)  # with the prior: a zero head, whatever the mean
    left, right = _images(2, 32, 64)
    with torch.no_grad():
        out = model(left, right, return_volume=True)
    torch.testing.assert_close(out["disparities"][0], volume_prior(out["cost_volume"], 4), atol=1e-5, rtol=0)
    # Without the prior the same init is the constant prediction.
    plain = EdgeStereo.tiny(max_disp=16, corr_norm="cosine").eval()
    constant_init_coarse(plain, 40.0)
    with torch.no_grad():
        d0 = plain(left, right)["disparities"][0]
    torch.testing.assert_close(d0, torch.full_like(d0, 10.0))


def test_coarse_prior_is_checked():
    with pytest.raises(ValueError, match="coarse_prior: the soft argmax needs the cosine volume"):
        EdgeStereo.tiny(coarse_prior=True)
    with pytest.raises(ValueError, match="coarse_prior: needs a residual pyramid"):
        EdgeStereo.tiny(pyramid="no_RP", corr_norm="cosine", coarse_prior=True)
    with pytest.raises(TypeError, match="coarse_prior: expected a bool"):
        EdgeStereo.tiny(corr_norm="cosine", coarse_prior=1)
    assert EdgeStereo.small().config["coarse_prior"] is True and EdgeStereo().config["coarse_prior"] is False
    old = {k: v for k, v in EdgeStereo.tiny().config.items() if k != "coarse_prior"}
    assert full_config(old)["coarse_prior"] is False
