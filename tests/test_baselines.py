"""The non-learned baselines: constant prediction and the two winner-take-alls."""
import numpy as np
import pytest
import torch

from edgestereo.untrained import normalised_pixels, winner_take_all, winner_take_all_box
from edgestereo.data import make_scene


def _pair(seed=0, h=48, w=96):
    s = make_scene(h, w, seed, slant_prob=0.0, integer_disparity=True, disparity_range=(2.0, 14.0))
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1)))[None]  # noqa: E731
    return t(s["left"]), t(s["right"]), torch.from_numpy(s["disparity"])[None, None], torch.from_numpy(s["noc"])


def test_normalised_pixels_remove_gain_and_offset():
    x = torch.rand(2, 3, 20, 30, dtype=torch.float64)
    a, b = normalised_pixels(x), normalised_pixels(1.7 * x + 0.2)
    torch.testing.assert_close(a, b, atol=0.02, rtol=0.02)  # up to the 1e-2 floor on the deviation
    pad = 4
    m = a[..., pad:-pad, pad:-pad].mean(dim=(-1, -2))
    assert m.abs().max() < 0.2  # locally zero-mean


@pytest.mark.parametrize("fn", [winner_take_all, winner_take_all_box])
def test_winner_take_all_recovers_integer_disparities(fn):
    left, right, gt, noc = _pair()
    d = fn(left, right, 16)
    assert d.shape == gt.shape
    inner = noc.clone()
    inner[:, :16] = False  # leave the left border, where the match leaves the image
    close = ((d[0, 0] - gt[0, 0]).abs() <= 1)[inner].float().mean()
    assert close > 0.75  # the box fattens objects near their boundaries: not every pixel
    # A brightness and contrast change of one view hardly matters to either (normalised features).
    d2 = fn(left, (0.6 * right + 0.2).clamp(0, 1), 16)
    assert (d2 == d).float().mean() > 0.9


def test_box_aggregation_beats_single_pixels_on_noise():
    left, right, gt, noc = _pair(seed=3)
    g = torch.Generator().manual_seed(0)
    noisy = lambda x: (x + 0.05 * torch.randn(x.shape, generator=g, dtype=x.dtype)).clamp(0, 1)  # noqa: E731
    l, r = noisy(left), noisy(right)
    box = (winner_take_all_box(l, r, 16) - gt).abs()[0, 0][noc].mean()
    single = (winner_take_all_box(l, r, 16, window=1) - gt).abs()[0, 0][noc].mean()
    assert box < 0.5 * single
