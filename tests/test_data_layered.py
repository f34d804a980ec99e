"""The layered natural-texture scene generator: correspondence, occlusions, edges, cameras, determinism, sizes."""
import numpy as np
import pytest
import torch

from edgestereo.data import LayeredStereo, make_layered_scene
from edgestereo.data.layered import photometric
from edgestereo.data.textures import NATURAL_IMAGES, TextureBank, natural_available
from edgestereo_ops.reference import disparity_warp

H, W = 64, 128
SOURCES = ["procedural"] + (["natural"] if natural_available() else [])


def _warp(right, disparity):
    r = torch.from_numpy(right.transpose(2, 0, 1))[None].double()
    d = torch.from_numpy(disparity)[None, None].double()
    return disparity_warp(r, d)[0].numpy().transpose(1, 2, 0)


def _err(a, b, mask):
    return np.abs(a - b).max(axis=2)[mask]


@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize("seed", [0, 1])
def test_warping_the_right_view_by_the_ground_truth_gives_the_left_view(source, seed):
    s = make_layered_scene(H, W, seed, disparity_range=(0.5, 40.0), textures=source, photometric_changes=False,
                           max_vertical_shift=0.0)
    noc = s["noc"]
    assert noc.mean() > 0.5
    err = _err(_warp(s["right"], s["disparity"]), s["left"], noc)
    # Only the linear interpolation of the texture between right pixels separates the two.
    assert np.median(err) < 0.01 and err.mean() < 0.02
    # A disparity off by 1 px is far worse: the check can fail.
    wrong = _err(_warp(s["right"], s["disparity"] + 1.0), s["left"], noc)
    assert wrong.mean() > 2.5 * err.mean()


def test_each_view_is_its_camera_applied_to_the_clean_render():
    geo = make_layered_scene(H, W, 3, disparity_range=(0.5, 40.0), photometric_changes=False)
    s = make_layered_scene(H, W, 3, disparity_range=(0.5, 40.0))
    # The camera draws come after the geometry: same disparities, occlusions, layers and shift.
    for k in ("disparity", "layers", "noc"):
        np.testing.assert_array_equal(s[k], geo[k])
    cam = s["camera"]
    assert cam["dy"] == geo["camera"]["dy"] and 0 < abs(cam["dy"]) <= 0.5
    assert cam["left"] != cam["right"]
    for view in ("left", "right"):
        c = cam[view]
        noiseless = photometric(geo[view], {**c, "noise": 0.0}, np.random.default_rng(0))
        resid = s[view] - noiseless
        # What is left is the additive noise of that camera (clipping only shrinks it).
        assert abs(resid.std() - c["noise"]) < 0.25 * c["noise"] + 1e-3
        assert np.abs(resid.mean()) < 0.004
        assert np.abs(s[view] - geo[view]).mean() > 2 * resid.std()  # the camera did change the view


def test_vertical_misalignment_shifts_the_right_view_rows():
    base = dict(disparity_range=(0.5, 20.0), photometric_changes=False, num_objects=(0, 0), slant_prob=0.0)
    flat = make_layered_scene(H, W, 8, max_vertical_shift=0.0, **base)
    shifted = make_layered_scene(H, W, 8, max_vertical_shift=0.5, **base)
    dy = shifted["camera"]["dy"]
    assert abs(dy) > 0.05
    # Rows y of the shifted right view are rows y + dy of the unshifted one (linear in v).
    y = np.arange(1, H - 1)
    lo = np.floor(y + dy).astype(int)
    f = (y + dy - lo)[:, None, None]
    expected = (1 - f) * flat["right"][lo] + f * flat["right"][lo + 1]
    err = np.abs(shifted["right"][1:-1] - expected)
    assert np.median(err) < 0.01
    assert np.median(np.abs(shifted["right"][1:-1] - flat["right"][1:-1])) > 2 * np.median(err)


@pytest.mark.parametrize("seed", [4, 5])
def test_nearer_surfaces_occlude_in_both_views(seed):
    # Fronto-parallel objects (slant_prob=0): a layer's disparity is constant along a row.
    s = make_layered_scene(H, W, seed, num_objects=(8, 12), slant_prob=0.0, photometric_changes=False,
                           max_vertical_shift=0.0)
    d, dr = s["disparity"], s["disparity_right"]
    ys, xs = np.mgrid[0:H, 0:W]
    xr = xs - d
    inside = (xr >= 0) & (xr <= W - 1)
    y, x0, x1 = ys[inside], np.floor(xr[inside]).astype(int), np.ceil(xr[inside]).astype(int)
    # The right view around x - d shows that surface or a nearer one, never only farther ones
    # (up to slivers narrower than a pixel).
    seen = np.maximum(dr[y, x0], dr[y, x1])
    assert np.mean(seen >= d[inside] - 1e-3) > 0.999
    visible = s["noc"][inside]
    np.testing.assert_allclose(dr[y, x0][visible], d[inside][visible], atol=1e-3)
    occluded = ~visible
    assert occluded.sum() > 0.01 * H * W
    # Occluded pixels: a nearer surface is in front of them in the right view.
    assert np.mean(seen[occluded] > d[inside][occluded] + 0.5) > 0.95


def test_edges_are_object_boundaries_on_the_nearer_side():
    s = make_layered_scene(H, W, 6, photometric_changes=False)
    e, ids, d = s["edge"].astype(bool), s["layers"], s["disparity"]
    assert 0 < e.mean() < 0.2
    for y, x in zip(*np.nonzero(e)):
        nbrs = [(y + a, x + b) for a, b in ((0, 1), (0, -1), (1, 0), (-1, 0)) if 0 <= y + a < H and 0 <= x + b < W]
        assert any(ids[q] != ids[y, x] and d[q] <= d[y, x] for q in nbrs)
    # Every pixel next to a different, farther layer is an edge.
    differ = (ids[:, 1:] != ids[:, :-1]) & (d[:, 1:] < d[:, :-1])
    assert e[:, :-1][differ].all()


def test_slanted_surfaces_and_disparity_range():
    d = np.stack([make_layered_scene(H, W, i, disparity_range=(2.0, 50.0), slant_prob=1.0,
                                     photometric_changes=False)["disparity"] for i in range(6)])
    assert d.min() >= 2.0 - 1e-4 and d.max() <= 50.0 + 1e-4
    assert d.max() > 35.0  # the range is used
    # Slanted: disparity varies smoothly inside layers, not only at jumps.
    inner = np.abs(np.diff(d, axis=2))
    assert ((inner > 1e-3) & (inner < 0.5)).mean() > 0.3


def test_deterministic_and_seed_dependent():
    a = make_layered_scene(H, W, [7, 3])
    b = make_layered_scene(H, W, [7, 3])
    for k in ("left", "right", "disparity", "edge", "noc", "layers"):
        np.testing.assert_array_equal(a[k], b[k])
    c = make_layered_scene(H, W, [7, 4])
    assert not np.array_equal(a["left"], c["left"])


@pytest.mark.parametrize("size", [(2, 2), (17, 33), (40, 31), (96, 200)])
def test_any_output_size(size):
    s = make_layered_scene(*size, seed=1)
    assert s["left"].shape == s["right"].shape == size + (3,)
    for k in ("disparity", "edge", "noc", "layers"):
        assert s[k].shape == size
    assert s["left"].dtype == np.float32 and 0.0 <= s["left"].min() and s["left"].max() <= 1.0
    assert np.isfinite(s["disparity"]).all()


def test_dataset_items_and_edge_view():
    ds = LayeredStereo(3, 32, 48, seed=5, textures="procedural")
    x = ds[1]
    assert x["left"].shape == (3, 32, 48) and x["disparity"].shape == (1, 32, 48)
    assert x["name"] == "layered/5/1" and x["valid"].all()
    torch.testing.assert_close(ds[1]["right"], x["right"], rtol=0, atol=0)
    e = ds.edge_view()[1]
    torch.testing.assert_close(e["image"], x["left"], rtol=0, atol=0)
    assert e["edge"].shape == (1, 32, 48)


@pytest.mark.parametrize("kwargs, match", [
    ({"height": 1}, "height"), ({"disparity_range": (5.0, 5.0)}, "disparity_range"),
    ({"shapes": ("square",)}, "shapes"), ({"textures": "photos"}, "textures"),
    ({"max_slope": 0.7}, "max_slope"), ({"gain": (0.0, 1.0)}, "gain"), ({"num_objects": (3, 1)}, "num_objects"),
    ({"max_vertical_shift": -1.0}, "max_vertical_shift"),
])
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_layered_scene(**{"height": 16, "width": 16, **kwargs})
    if "height" not in kwargs:
        with pytest.raises(ValueError, match=match):
            LayeredStereo(2, 16, 16, **kwargs)


def test_natural_bank_excludes_the_held_out_pair():
    assert not any("motorcycle" in name for name in NATURAL_IMAGES)
    assert len(TextureBank("procedural")) > 4


@pytest.mark.skipif(not natural_available(), reason="scikit-image (the train extra) is not installed")
def test_natural_textures_come_from_the_photographs():
    bank = TextureBank("natural")
    assert bank.source == "natural" and len(bank) == len(NATURAL_IMAGES)
    nat = make_layered_scene(H, W, 2, textures="natural", photometric_changes=False)
    proc = make_layered_scene(H, W, 2, textures="procedural", photometric_changes=False)
    np.testing.assert_array_equal(nat["disparity"], proc["disparity"])  # the texture source changes no geometry
    assert not np.array_equal(nat["left"], proc["left"])
