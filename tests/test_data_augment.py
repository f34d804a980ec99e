"""Ground-truth resizing without invented values, and the paper's augmentation."""
import numpy as np
import pytest
import torch

from edgestereo.data import AugmentedDataset, StereoAugment, SyntheticStereo, resize_disparity
from edgestereo.data.resize import resize_edge


def test_resize_disparity_downscale_by_hand():
    nan = float("nan")
    d = torch.tensor(
        [
            [1.0, 2.0, nan, nan],
            [3.0, 4.0, nan, 8.0],
            [nan, nan, 10.0, 20.0],
            [nan, 6.0, 30.0, 40.0],
        ]
    )
    valid = ~torch.isnan(d)
    out, ov = resize_disparity(torch.nan_to_num(d), valid, (2, 2))
    # In a 2 x 2 block every centre is equally far from the output centre: the lowest flat index wins
    # (top-left first). Values are halved (W'/W = 1/2). A block with one valid pixel keeps it.
    assert torch.equal(ov, torch.ones(2, 2, dtype=torch.bool))
    assert torch.equal(out, torch.tensor([[0.5, 4.0], [3.0, 5.0]]))
    empty = valid.clone()
    empty[:2, 2:] = False
    out, ov = resize_disparity(torch.nan_to_num(d), empty, (2, 2))
    assert torch.equal(ov, torch.tensor([[True, False], [True, True]]))
    assert out[0, 1] == 0


def test_resize_disparity_upscale_is_nearest():
    d = torch.tensor([[1.0, 0.0], [3.0, 4.0]])
    valid = torch.tensor([[True, False], [True, True]])
    out, ov = resize_disparity(d, valid, (4, 4))
    expected = torch.tensor([[1.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0], [3.0, 3.0, 4.0, 4.0], [3.0, 3.0, 4.0, 4.0]]) * 2
    assert torch.equal(out, expected)
    assert torch.equal(ov, expected > 0)


@pytest.mark.parametrize("size", [(7, 9), (13, 17), (20, 29), (11, 40)])
def test_resize_disparity_never_invents_values(size):
    g = torch.Generator().manual_seed(0)
    d = torch.rand(2, 1, 12, 16, generator=g) * 50
    valid = torch.rand(2, 1, 12, 16, generator=g) < 0.3  # KITTI-like sparsity
    out, ov = resize_disparity(d, valid, size)
    assert out.shape == (2, 1) + size and ov.shape == (2, 1) + size
    factor = size[1] / 16
    for b in range(2):
        allowed = set((d[b][valid[b]] * factor).tolist())
        assert set(out[b][ov[b]].tolist()) <= allowed
    assert torch.all(out[~ov] == 0)


def test_resize_disparity_downscale_keeps_every_block_with_ground_truth():
    g = torch.Generator().manual_seed(1)
    valid = torch.rand(1, 12, 18, generator=g) < 0.1
    out, ov = resize_disparity(torch.ones(1, 12, 18), valid, (4, 6))
    blocks = valid.reshape(1, 4, 3, 6, 3).any(dim=4).any(dim=2)
    assert torch.equal(ov, blocks)
    assert torch.all(out[ov] == 1.0 / 3)


def test_resize_edge_keeps_thin_edges():
    e = torch.zeros(1, 8, 8)
    e[0, 3, :] = 1.0
    small = resize_edge(e, (4, 4))
    assert torch.equal(small[0, 1], torch.ones(4)) and small.sum() == 4
    big = resize_edge(e, (16, 16))
    assert set(big.unique().tolist()) == {0.0, 1.0} and big.sum() == 32


def _coordinate_sample(h=40, w=60):
    """Maps that encode their own coordinates, so that a crop's window can be read back."""
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    left = torch.stack([ys / h, xs / w, torch.full_like(xs, 0.5)])
    return {
        "left": left,
        "right": left.flip(0),
        "disparity": xs[None] + 1000 * ys[None],
        "valid": torch.ones(1, h, w, dtype=torch.bool),
        "edge": (xs[None] % 7 == 0).float(),
        "noc": (ys[None] % 2 == 0),
        "name": "coords",
    }


def test_crop_takes_the_same_window_for_every_key():
    aug = StereoAugment(crop_size=(16, 24), scale_range=None, color_shift=0.0, contrast_range=None)
    s = aug(_coordinate_sample(), np.random.default_rng(3))
    assert s["left"].shape == (3, 16, 24) and s["disparity"].shape == (1, 16, 24)
    top, left = int(s["disparity"][0, 0, 0] // 1000), int(s["disparity"][0, 0, 0] % 1000)
    ref = _coordinate_sample()
    win = (..., slice(top, top + 16), slice(left, left + 24))
    for k in ("left", "right", "disparity", "valid", "edge", "noc"):
        assert torch.equal(s[k], ref[k][win]), k
    assert s["name"] == "coords"


def test_scaling_scales_disparity_values_and_size():
    h, w = 40, 60
    sample = {
        "left": torch.rand(3, h, w),
        "right": torch.rand(3, h, w),
        "disparity": torch.full((1, h, w), 10.0),
        "valid": torch.ones(1, h, w, dtype=torch.bool),
    }
    aug = StereoAugment(crop_size=None, scale_range=(0.5, 2.0), color_shift=0.0, contrast_range=None)
    rng = np.random.default_rng(0)
    sizes = set()
    for _ in range(6):
        s = aug(dict(sample), rng)
        oh, ow = s["left"].shape[-2:]
        sizes.add((oh, ow))
        assert s["right"].shape[-2:] == (oh, ow) and s["disparity"].shape[-2:] == (oh, ow)
        assert 20 <= oh <= 80 and 30 <= ow <= 120  # scale in [0.5, 2]
        torch.testing.assert_close(s["disparity"], torch.full((1, oh, ow), 10.0 * ow / w))
        assert s["valid"].all()
    assert len(sizes) == 6


def test_scale_never_drops_below_the_crop():
    aug = StereoAugment(crop_size=(32, 48), scale_range=(0.5, 0.6), color_shift=0.0, contrast_range=None)
    sample = _coordinate_sample(40, 60)
    for seed in range(5):
        s = aug(dict(sample), np.random.default_rng(seed))
        assert s["left"].shape == (3, 32, 48)  # the scale was raised to >= 0.8 instead of padding


def test_photometric_same_draws_for_both_views():
    g = torch.Generator().manual_seed(0)
    left = 0.3 + 0.4 * torch.rand(3, 10, 12, generator=g)
    right = 0.3 + 0.4 * torch.rand(3, 10, 12, generator=g)
    shift = StereoAugment(crop_size=None, scale_range=None, color_shift=20 / 255, contrast_range=None)
    s = shift({"left": left, "right": right}, np.random.default_rng(5))
    dl, dr = s["left"] - left, s["right"] - right
    # A constant shift per channel, the same for both views, within +-20/255.
    for k in range(3):
        torch.testing.assert_close(dl[k], torch.full_like(dl[k], dl[k, 0, 0].item()))
    torch.testing.assert_close(dl, dr)
    assert dl.abs().max() <= 20 / 255 + 1e-6 and dl[:, 0, 0].abs().min() > 0
    contrast = StereoAugment(crop_size=None, scale_range=None, color_shift=0.0, contrast_range=(0.8, 1.2))
    s = contrast({"left": left, "right": right}, np.random.default_rng(6))
    cl = (s["left"] - left.mean()) / (left - left.mean())
    cr = (s["right"] - right.mean()) / (right - right.mean())
    c = cl.median()
    assert 0.8 <= c <= 1.2 and abs(c - 1) > 1e-3
    torch.testing.assert_close(cl, torch.full_like(cl, c.item()), atol=1e-3, rtol=0)
    torch.testing.assert_close(cr, torch.full_like(cr, c.item()), atol=1e-3, rtol=0)


def test_full_augmentation_on_sparse_ground_truth_is_seeded():
    g = torch.Generator().manual_seed(2)
    # Distinct values on a 1/4 grid, so that "is an input value" is an exact test.
    d = (torch.randperm(30 * 50, generator=g).float() * 0.25 + 1.0).view(1, 30, 50)
    valid = torch.rand(1, 30, 50, generator=g) < 0.4
    sample = {"left": torch.rand(3, 30, 50, generator=g), "right": torch.rand(3, 30, 50, generator=g),
              "disparity": torch.where(valid, d, torch.zeros_like(d)), "valid": valid}  # fmt: skip
    aug = StereoAugment(crop_size=(20, 32))
    a = aug(dict(sample), np.random.default_rng(11))
    b = aug(dict(sample), np.random.default_rng(11))
    c = aug(dict(sample), np.random.default_rng(12))
    for k in ("left", "right", "disparity", "valid"):
        assert torch.equal(a[k], b[k])
    assert not torch.equal(a["left"], c["left"])
    assert a["left"].min() >= 0 and a["left"].max() <= 1
    # Every valid output is some valid input times one common factor (the horizontal scale).
    vals = a["disparity"][a["valid"]].double()
    assert vals.numel() > 0 and torch.all(a["disparity"][~a["valid"]] == 0)
    inputs = d[valid].double()

    def explains_all(f):
        return torch.isin(torch.round(vals / f * 4), torch.round(inputs * 4)).all()

    assert sum(bool(explains_all(f)) for f in vals[0] / inputs) >= 1  # f among the first output's ratios
    assert not explains_all(1.01 * vals[0] / inputs[0])


def test_augmented_dataset_is_deterministic_per_epoch_and_index():
    base = SyntheticStereo(3, height=32, width=48, seed=1, num_objects=(1, 2))
    ds = AugmentedDataset(base, StereoAugment(crop_size=(24, 32)), seed=7)
    a = ds[1]
    assert a["left"].shape == (3, 24, 32) and a["edge"].shape == (1, 24, 32)
    assert torch.equal(ds[1]["left"], a["left"])
    ds.set_epoch(1)
    assert not torch.equal(ds[1]["left"], a["left"])
    ds.set_epoch(0)
    assert torch.equal(ds[1]["disparity"], a["disparity"])
    edge_view = AugmentedDataset(base.edge_view(), StereoAugment(crop_size=(24, 32)), seed=7)
    assert edge_view[0]["image"].shape == (3, 24, 32)


def test_augment_errors():
    with pytest.raises(ValueError, match="crop_size: expected"):
        StereoAugment(crop_size=(0, 5))
    with pytest.raises(ValueError, match="scale_range: expected 0 < lo <= hi"):
        StereoAugment(scale_range=(2.0, 1.0))
    with pytest.raises(ValueError, match="color_shift"):
        StereoAugment(color_shift=-1)
    aug = StereoAugment(crop_size=None)
    sample = _coordinate_sample()
    with pytest.raises(TypeError, match="rng: expected a numpy.random.Generator"):
        aug(sample, 3)
    with pytest.raises(ValueError, match=r"cannot augment tensors \['flow'\]"):
        aug({**sample, "flow": torch.zeros(2, 40, 60)}, np.random.default_rng())
    with pytest.raises(ValueError, match="'disparity' and 'valid' together"):
        aug({"left": sample["left"], "disparity": sample["disparity"]}, np.random.default_rng())
    with pytest.raises(ValueError, match=r"sample\['right'\]: expected size"):
        aug({"left": sample["left"], "right": torch.zeros(3, 5, 5)}, np.random.default_rng())
