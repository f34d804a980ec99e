"""The synthetic scene generator: correspondence, occlusion order, edges, determinism, speed."""
import time

import numpy as np
import pytest
import torch

from edgestereo.data import SyntheticStereo, make_scene
from edgestereo_ops.reference import disparity_warp

H, W = 64, 128


def _noc_pixels(scene):
    ys, xs = np.nonzero(scene["noc"])
    return ys, xs


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_integer_fronto_parallel_correspondence_is_exact(seed):
    s = make_scene(H, W, seed, slant_prob=0.0, integer_disparity=True)
    d = s["disparity"]
    assert np.all(d == np.round(d))
    ys, xs = _noc_pixels(s)
    assert ys.size > 0.6 * H * W
    xr = (xs - d[ys, xs]).astype(np.int64)
    np.testing.assert_array_equal(s["left"][ys, xs], s["right"][ys, xr])
    # The two views differ elsewhere: the test above is not trivially true.
    assert np.abs(s["left"] - s["right"]).mean() > 0.02


def test_slanted_correspondence_by_warping():
    s = make_scene(H, W, 7, slant_prob=1.0, max_slope=0.15)
    d = s["disparity"]
    layers = s["layers"]
    # Slanted: disparity varies inside a layer (not just by jumps).
    inner = (layers[:, 1:] == layers[:, :-1]) & (np.abs(np.diff(d, axis=1)) > 1e-3)
    assert inner.sum() > 100
    right = torch.from_numpy(s["right"].transpose(2, 0, 1))[None].double()
    warped = disparity_warp(right, torch.from_numpy(d)[None, None].double())[0].numpy().transpose(1, 2, 0)
    err = np.abs(warped - s["left"]).max(axis=2)[s["noc"]]
    # Only the linear interpolation of the texture separates the two; a wrong disparity gives far more.
    assert np.percentile(err, 99) < 0.03 and err.mean() < 0.005
    wrong = disparity_warp(right, torch.from_numpy(d + 1.0)[None, None].double())[0].numpy().transpose(1, 2, 0)
    assert np.abs(wrong - s["left"]).max(axis=2)[s["noc"]].mean() > 5 * err.mean()


@pytest.mark.parametrize("seed", [3, 4])
def test_nearer_surfaces_occlude_in_both_views(seed):
    s = make_scene(H, W, seed, slant_prob=0.0, integer_disparity=True, num_objects=(5, 8))
    d, dr = s["disparity"], s["disparity_right"]
    ys, xs = np.mgrid[0:H, 0:W]
    # Left pixel x, seen in the right image at x - d: the right view shows that surface, or a nearer one.
    xr = xs - d.astype(np.int64)
    inside = xr >= 0
    seen = dr[ys[inside], xr[inside]]
    assert np.all(seen >= d[inside])
    occluded = inside & ~s["noc"]
    assert occluded.sum() > 0
    assert np.all(dr[ys[occluded], xr[occluded]] > d[occluded])  # occluded = a nearer surface in front
    np.testing.assert_array_equal(dr[ys[s["noc"]], xr[s["noc"]]], d[s["noc"]])
    # Right pixel xr, seen in the left image at xr + dr: the left view shows that surface or a nearer one.
    xl = xs + dr.astype(np.int64)
    inside = xl < W
    assert np.all(d[ys[inside], xl[inside]] >= dr[inside])
    assert np.any(d[ys[inside], xl[inside]] > dr[inside])


def test_noc_excludes_pixels_leaving_the_right_image():
    s = make_scene(H, W, 5)
    xs = np.arange(W)[None, :]
    assert not np.any(s["noc"] & (xs - s["disparity"] < 0))


def test_edges_lie_on_disparity_jumps():
    s = make_scene(H, W, 11, slant_prob=0.0, num_objects=(4, 6))
    d, e = s["disparity"], s["edge"] > 0
    assert set(np.unique(s["edge"])) <= {0.0, 1.0} and e.any()
    pad = np.pad(d, 1, mode="edge")
    neighbours = np.stack([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]])
    largest_drop = (d[None] - neighbours).max(axis=0)
    # Objects sit at least 10 % of the disparity range (3.9 px) above the background.
    assert np.all(largest_drop[e] > 0.5)
    # Every jump of more than half a pixel between 4-neighbours has an edge on its nearer side.
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        da, db = d[tuple(a)], d[tuple(b)]
        jump = np.abs(da - db) > 0.5
        nearer_edge = np.where(da > db, e[tuple(a)], e[tuple(b)])
        assert jump.any() and np.all(nearer_edge[jump])
    # And no edge in the middle of a layer.
    assert not np.any(e & (largest_drop <= 0))


def test_same_seed_same_scene_and_seeds_differ():
    a, b, c = make_scene(H, W, 42), make_scene(H, W, 42), make_scene(H, W, 43)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(a["left"], c["left"])
    g1, g2 = np.random.default_rng(9), np.random.default_rng(9)
    np.testing.assert_array_equal(make_scene(H, W, g1)["disparity"], make_scene(H, W, g2)["disparity"])


def test_outputs_and_ranges():
    s = make_scene(H, W, 0, disparity_range=(2.0, 30.0))
    assert s["left"].shape == (H, W, 3) and s["left"].dtype == np.float32
    assert s["disparity"].shape == (H, W) and s["disparity"].dtype == np.float32
    assert 0.0 <= s["left"].min() and s["left"].max() <= 1.0
    assert 2.0 - 1e-4 <= s["disparity"].min() and s["disparity"].max() <= 30.0 + 1e-4
    assert s["noc"].dtype == bool and s["layers"].dtype == np.int16


def test_bad_arguments():
    with pytest.raises(ValueError, match="height: expected an int >= 2"):
        make_scene(1, 8)
    with pytest.raises(ValueError, match="disparity_range: expected"):
        make_scene(8, 8, disparity_range=(5.0, 5.0))
    with pytest.raises(ValueError, match="num_objects: expected"):
        make_scene(8, 8, num_objects=(3, 1))
    with pytest.raises(ValueError, match="max_slope: expected"):
        make_scene(8, 8, max_slope=1.0)
    with pytest.raises(ValueError, match="length: expected an int >= 1"):
        SyntheticStereo(0)
    with pytest.raises(ValueError, match="slant_prob"):
        SyntheticStereo(3, slant_prob=2.0)


def test_fast_enough_for_training_on_the_fly():
    make_scene(128, 256, 0)
    t = time.process_time()
    for i in range(5):
        make_scene(128, 256, i)
    per_scene = (time.process_time() - t) / 5
    assert per_scene < 0.06, f"{per_scene * 1e3:.1f} ms CPU per 128 x 256 scene"


def test_dataset_and_edge_view():
    ds = SyntheticStereo(4, height=32, width=48, seed=5, num_objects=(1, 3))
    assert len(ds) == 4
    s = ds[2]
    assert s["left"].shape == (3, 32, 48) and s["left"].dtype == torch.float32
    assert s["disparity"].shape == (1, 32, 48) and s["valid"].all()
    assert s["noc"].dtype == torch.bool and s["edge"].shape == (1, 32, 48)
    assert s["name"] == "synthetic/5/2"
    again = ds[2]
    for k in ("left", "right", "disparity", "edge"):
        assert torch.equal(s[k], again[k])
    assert not torch.equal(ds[1]["left"], s["left"])
    assert not torch.equal(SyntheticStereo(4, 32, 48, seed=6, num_objects=(1, 3))[2]["left"], s["left"])
    edges = ds.edge_view()
    e = edges[2]
    assert set(e) == {"image", "edge", "name"}
    assert torch.equal(e["image"], s["left"]) and torch.equal(e["edge"], s["edge"])
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=2)))
    assert batch["left"].shape == (2, 3, 32, 48)
    with pytest.raises(IndexError):
        ds[4]
