"""Benchmark datasets on tiny fake directory trees with each benchmark's real layout."""
import os

import numpy as np
import pytest
import torch

from PIL import Image

from edgestereo.data import (
    KITTI2012_VAL_INDICES,
    EdgeDataset,
    EdgeMix,
    EdgeVariants,
    MulticueEdges,
    PascalContextEdges,
    FlyingThings3D,
    KITTIStereo,
    Middlebury,
    write_edge_map,
    write_image,
    write_kitti_disparity,
    write_pfm,
)

H, W = 6, 8


def _image(path, value):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    write_image(path, np.full((H, W, 3), value, np.uint8))


def _edge(path, edge):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    write_edge_map(path, edge)


def _pfm(path, disp):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    write_pfm(path, disp)


def _check_sample(s, left_value, right_value):
    assert s["left"].shape == (3, H, W) and s["left"].dtype == torch.float32
    assert torch.all(s["left"] == left_value / 255.0) and torch.all(s["right"] == right_value / 255.0)
    if "disparity" in s:
        assert s["disparity"].shape == (1, H, W) and s["disparity"].dtype == torch.float32
        assert s["valid"].shape == (1, H, W) and s["valid"].dtype == torch.bool
        assert torch.all(s["disparity"][~s["valid"]] == 0)


# ----------------------------------------------------------------------------- FlyingThings3D


def _things(root, split, pairs):
    """pairs: {(letter, seq, frame): disparity}; images hold the frame number, right = +1."""
    for (letter, seq, frame), disp in pairs.items():
        for view, value in (("left", frame), ("right", frame + 1)):
            _image(f"{root}/frames_cleanpass/{split}/{letter}/{seq:04d}/{view}/{frame:04d}.png", value)
        _pfm(f"{root}/disparity/{split}/{letter}/{seq:04d}/left/{frame:04d}.pfm", disp)


def test_flyingthings3d_layout(tmp_path):
    d1 = np.arange(H * W, dtype=np.float32).reshape(H, W)
    d2 = np.full((H, W), 7.5, np.float32)
    d2[0, 0] = np.inf
    _things(tmp_path, "TRAIN", {("A", 0, 6): d1, ("B", 3, 10): d2})
    ds = FlyingThings3D(tmp_path, split="train")
    assert len(ds) == 2
    assert [r.name for r in ds.records] == ["TRAIN/A/0000/0006", "TRAIN/B/0003/0010"]
    s0, s1 = ds[0], ds[1]
    _check_sample(s0, 6, 7)
    _check_sample(s1, 10, 11)
    torch.testing.assert_close(s0["disparity"][0], torch.from_numpy(d1))
    assert s0["valid"].all()
    assert not s1["valid"][0, 0, 0] and s1["valid"].sum() == H * W - 1  # inf -> invalid
    assert s1["name"] == "TRAIN/B/0003/0010"
    with pytest.raises(FileNotFoundError, match="frames_finalpass"):
        FlyingThings3D(tmp_path, split="train", pass_name="final")
    with pytest.raises(ValueError, match="split: expected one of"):
        FlyingThings3D(tmp_path, split="val")


def test_flyingthings3d_protocols(tmp_path):
    n = H * W
    flat = np.full(n, 10.0, np.float32)
    over = flat.copy()
    over[: int(0.3 * n)] = 350.0  # 30 % above 300: protocol 1 drops it
    under = flat.copy()
    under[: int(0.2 * n)] = 350.0  # 20 %: kept
    mixed = np.full((H, W), 100.0, np.float32)
    mixed[:, :3] = 191.9
    mixed[:, 3:5] = 192.0  # not below 192: invalid under protocol 2
    _things(
        tmp_path,
        "TEST",
        {("A", 0, 6): over.reshape(H, W), ("A", 0, 7): under.reshape(H, W), ("A", 1, 6): mixed},
    )
    p1 = FlyingThings3D(tmp_path, split="test", protocol=1)
    assert [r.name for r in p1.records] == ["TEST/A/0000/0007", "TEST/A/0001/0006"]
    assert p1.dropped == ["TEST/A/0000/0006"]
    assert p1[0]["valid"].all()  # protocol 1 removes pairs, not pixels
    p2 = FlyingThings3D(tmp_path, split="test", protocol=2)
    assert len(p2) == 3
    s = p2[2]
    expected = torch.from_numpy(mixed < 192)[None]
    assert torch.equal(s["valid"], expected)
    assert torch.all(s["disparity"][~expected] == 0)
    assert torch.equal(p2[1]["valid"][0], torch.from_numpy(under.reshape(H, W) < 192))
    with pytest.raises(ValueError, match="protocol: expected None, 1 or 2"):
        FlyingThings3D(tmp_path, split="test", protocol=3)


def test_flyingthings3d_missing_files_are_named(tmp_path):
    _things(tmp_path, "TRAIN", {("A", 0, 6): np.zeros((H, W), np.float32)})
    os.remove(tmp_path / "frames_cleanpass/TRAIN/A/0000/right/0006.png")
    with pytest.raises(FileNotFoundError, match=r"TRAIN/A/0000/right/0006.png: missing file"):
        FlyingThings3D(tmp_path)
    with pytest.raises(FileNotFoundError, match="nowhere"):
        FlyingThings3D(tmp_path / "nowhere")


def test_malformed_ground_truth_is_named_when_read(tmp_path):
    _things(tmp_path, "TRAIN", {("A", 0, 6): np.zeros((H, W), np.float32)})
    gt = tmp_path / "disparity/TRAIN/A/0000/left/0006.pfm"
    gt.write_bytes(gt.read_bytes()[:-4])
    ds = FlyingThings3D(tmp_path)
    with pytest.raises(ValueError, match="0006.pfm: PFM data truncated"):
        ds[0]
    _pfm(str(gt), np.zeros((H + 1, W), np.float32))
    with pytest.raises(ValueError, match="0006.pfm: ground truth size"):
        ds[0]


# ----------------------------------------------------------------------------- KITTI


def _kitti(root, year, indices, part="training", with_gt=True):
    dirs = {2012: ("colored_0", "colored_1", "disp_occ", "disp_noc"), 2015: ("image_2", "image_3", "disp_occ_0", "disp_noc_0")}
    left, right, occ, noc = dirs[year]
    for i in indices:
        name = f"{i:06d}_10.png"
        _image(f"{root}/{part}/{left}/{name}", i % 250)
        _image(f"{root}/{part}/{right}/{name}", i % 250 + 1)
        _image(f"{root}/{part}/{left}/{i:06d}_11.png", 0)  # the other frame of the flow pair: not a stereo sample
        if with_gt:
            d = np.zeros((H, W))
            d[0, :] = i + 0.5  # sparse: only the top row has ground truth in "occ"
            os.makedirs(f"{root}/{part}/{occ}", exist_ok=True)
            os.makedirs(f"{root}/{part}/{noc}", exist_ok=True)
            write_kitti_disparity(f"{root}/{part}/{occ}/{name}", d, d > 0)
            d2 = d.copy()
            d2[0, :2] = 0  # noc has fewer valid pixels
            write_kitti_disparity(f"{root}/{part}/{noc}/{name}", d2, d2 > 0)


def test_kitti2012_paper_validation_split():
    assert KITTI2012_VAL_INDICES == (
        3, 15, 33, 34, 36, 45, 59, 60, 69, 71, 72, 80, 85, 88, 104, 108, 115, 146, 149, 150,
        159, 161, 162, 163, 170, 172, 173, 175, 178, 179, 181, 185, 187, 188,
    )  # fmt: skip


def test_kitti2012_layout_and_splits(tmp_path):
    _kitti(tmp_path, 2012, range(0, 6))
    _kitti(tmp_path, 2012, range(0, 3), part="testing", with_gt=False)
    val = [1, 4]
    tr = KITTIStereo(tmp_path, 2012, "train", val_indices=val)
    va = KITTIStereo(tmp_path, 2012, "val", val_indices=val)
    both = KITTIStereo(tmp_path, 2012, "trainval")
    assert [r.name for r in tr.records] == ["000000_10", "000002_10", "000003_10", "000005_10"]
    assert [r.name for r in va.records] == ["000001_10", "000004_10"]
    assert len(both) == 6
    s = va[1]
    _check_sample(s, 4, 5)
    assert torch.equal(s["valid"][0, 0], torch.ones(W, dtype=torch.bool)) and s["valid"].sum() == W
    assert torch.all(s["disparity"][0, 0] == 4.5)
    noc = KITTIStereo(tmp_path, 2012, "val", gt="noc", val_indices=val)[1]
    assert noc["valid"].sum() == W - 2
    test = KITTIStereo(tmp_path, 2012, "test")
    assert len(test) == 3 and "disparity" not in test[0] and "valid" not in test[0]
    # Of the paper's validation pairs only 3 is in this tree (0..5): an error naming the first missing one.
    with pytest.raises(FileNotFoundError, match="colored_0/000015_10.png: missing validation pair"):
        KITTIStereo(tmp_path, 2012, "val")


def test_kitti2015_layout_and_errors(tmp_path):
    _kitti(tmp_path, 2015, range(0, 3))
    ds = KITTIStereo(tmp_path, 2015, "trainval")
    assert len(ds) == 3
    _check_sample(ds[2], 2, 3)
    assert torch.all(ds[2]["disparity"][0, 0] == 2.5)
    with pytest.raises(ValueError, match="val_indices: KITTI 2015 has no default validation split"):
        KITTIStereo(tmp_path, 2015, "val")
    assert len(KITTIStereo(tmp_path, 2015, "val", val_indices=[0])) == 1
    with pytest.raises(ValueError, match="year: expected 2012 or 2015"):
        KITTIStereo(tmp_path, 2014)
    os.remove(tmp_path / "training/disp_occ_0/000001_10.png")
    with pytest.raises(FileNotFoundError, match="disp_occ_0/000001_10.png: missing file"):
        KITTIStereo(tmp_path, 2015)
    with pytest.raises(FileNotFoundError, match="colored_0"):
        KITTIStereo(tmp_path, 2012)


def test_kitti2015_object_maps(tmp_path):
    _kitti(tmp_path, 2015, range(0, 2))
    os.makedirs(tmp_path / "training/obj_map")
    for i in range(2):
        obj = np.zeros((H, W), np.uint8)
        obj[1:3, 2 + i:5] = 1 + i  # object indices: any value > 0 is foreground
        Image.fromarray(obj).save(tmp_path / f"training/obj_map/{i:06d}_10.png")
    ds = KITTIStereo(tmp_path, 2015, "trainval", obj_map=True)
    s = ds[1]
    assert s["obj_map"].dtype == torch.bool and s["obj_map"].shape == (1, H, W)
    assert s["obj_map"].sum() == 2 * 2 and bool(s["obj_map"][0, 1, 3]) and not bool(s["obj_map"][0, 1, 2])
    assert "obj_map" not in KITTIStereo(tmp_path, 2015, "trainval")[0]
    with pytest.raises(ValueError, match="only KITTI 2015 training pairs have object maps"):
        KITTIStereo(tmp_path, 2012, "trainval", obj_map=True)
    os.remove(tmp_path / "training/obj_map/000001_10.png")
    with pytest.raises(FileNotFoundError, match="obj_map/000001_10.png: missing file"):
        KITTIStereo(tmp_path, 2015, "trainval", obj_map=True)


# ----------------------------------------------------------------------------- Middlebury


def test_middlebury_evaluation_layout(tmp_path):
    for k, scene in enumerate(["Adirondack", "Motorcycle"]):
        d = f"{tmp_path}/trainingQ/{scene}"
        _image(f"{d}/im0.png", 10 + k)
        _image(f"{d}/im1.png", 20 + k)
        disp = np.full((H, W), 30.0 + k, np.float32)
        disp[1, 1] = np.inf  # no ground truth
        _pfm(f"{d}/disp0GT.pfm", disp)
        mask = np.full((H, W), 1.0)
        mask[2, :] = 128 / 255  # occluded
        mask[3, 0] = 0.0  # invalid
        _edge(f"{d}/mask0nocc.png", mask)
    _image(f"{tmp_path}/testQ/Australia/im0.png", 1)
    _image(f"{tmp_path}/testQ/Australia/im1.png", 2)
    ds = Middlebury(tmp_path, "training", "Q")
    assert [r.name for r in ds.records] == ["Adirondack", "Motorcycle"]
    s = ds[1]
    _check_sample(s, 11, 21)
    assert not s["valid"][0, 1, 1] and s["valid"].sum() == H * W - 1
    assert torch.all(s["disparity"][s["valid"]] == 31.0)
    nocc = Middlebury(tmp_path, "training", "Q", nocc=True)[0]
    assert nocc["valid"].sum() == H * W - 1 - W - 1
    assert not nocc["valid"][0, 2].any() and not nocc["valid"][0, 3, 0]
    test = Middlebury(tmp_path, "test", "Q")
    assert len(test) == 1 and "disparity" not in test[0]
    with pytest.raises(FileNotFoundError, match="trainingH"):
        Middlebury(tmp_path, "training", "H")
    os.remove(f"{tmp_path}/trainingQ/Motorcycle/disp0GT.pfm")
    with pytest.raises(FileNotFoundError, match="Motorcycle/disp0GT.pfm: missing file"):
        Middlebury(tmp_path, "training", "Q")


def test_middlebury_2014_layout(tmp_path):
    d = f"{tmp_path}/Piano-perfect"
    _image(f"{d}/im0.png", 5)
    _image(f"{d}/im1.png", 6)
    _pfm(f"{d}/disp0.pfm", np.full((H, W), 12.0, np.float32))
    ds = Middlebury(tmp_path, "training", resolution=None)
    assert len(ds) == 1 and ds[0]["name"] == "Piano-perfect"
    assert torch.all(ds[0]["disparity"] == 12.0)


# ----------------------------------------------------------------------------- edge dataset


def test_edge_dataset_pair_list(tmp_path):
    _image(f"{tmp_path}/train/aug_data/0.0_1_0/1.jpg", 9)
    e = np.zeros((H, W))
    e[2, :] = 1.0
    e[3, :] = 0.4
    _edge(f"{tmp_path}/train/aug_gt/0.0_1_0/1.png", e)
    (tmp_path / "train_pair.lst").write_text("train/aug_data/0.0_1_0/1.jpg train/aug_gt/0.0_1_0/1.png\n\n")
    (tmp_path / "test.lst").write_text("train/aug_data/0.0_1_0/1.jpg\n")
    ds = EdgeDataset(tmp_path)
    assert len(ds) == 1
    s = ds[0]
    assert s["image"].shape == (3, H, W) and s["edge"].shape == (1, H, W)
    assert s["name"] == "train/aug_data/0.0_1_0/1.jpg"
    torch.testing.assert_close(s["edge"][0], torch.from_numpy(e).float(), atol=0.5 / 255, rtol=0)
    assert "edge" not in EdgeDataset(tmp_path, "test.lst")[0]
    (tmp_path / "bad.lst").write_text("a b c\n")
    with pytest.raises(ValueError, match=r"bad.lst:1: expected '<image> \[<edge map>\]'"):
        EdgeDataset(tmp_path, "bad.lst")
    (tmp_path / "gone.lst").write_text("train/aug_data/0.0_1_0/1.jpg train/aug_gt/nope.png\n")
    with pytest.raises(FileNotFoundError, match="aug_gt/nope.png: missing file"):
        EdgeDataset(tmp_path, "gone.lst")


def test_edge_dataset_directories(tmp_path):
    _image(f"{tmp_path}/images/a.png", 3)
    _image(f"{tmp_path}/images/b.jpg", 4)
    _edge(f"{tmp_path}/edges/a.png", np.ones((H, W)))
    _edge(f"{tmp_path}/edges/b.png", np.zeros((H, W)))
    ds = EdgeDataset(tmp_path, list_file=None)
    assert [ds[i]["name"] for i in range(2)] == ["images/a.png", "images/b.jpg"]
    assert torch.all(ds[0]["edge"] == 1) and torch.all(ds[1]["edge"] == 0)
    _edge(f"{tmp_path}/edges/a.png", np.ones((H + 1, W)))
    with pytest.raises(ValueError, match="a.png: edge map size"):
        ds[0]


# ----------------------------------------------------------------------------- the paper's stage-1 data


def _multicue(root):
    """Two annotated frames as the Multicue archive lays them out: 6 annotators' edge maps (16-bit
    PNGs, 0 / 65535, as the archive stores them), 5 boundary maps (8-bit), unannotated frames."""
    for scene, value in (("0001", 10), ("0002", 20)):
        for frame in (1, 10):
            _image(f"{root}/multicue/images/{scene}_left_{frame:04d}.png", value + frame)
            _image(f"{root}/multicue/images/{scene}_right_{frame:04d}.png", value + frame + 1)
        for k in range(1, 7):
            m = np.zeros((H, W), np.uint16)
            m[2, : k] = 65535  # annotator k marks the first k pixels of row 2
            path = f"{root}/multicue/ground-truth/images/edges/{scene}_left_0010.{k}.png"
            os.makedirs(os.path.dirname(path), exist_ok=True)
            Image.fromarray(m).save(path)
        for k in range(1, 6):
            b = np.zeros((H, W))
            b[4, :] = 1.0
            _edge(f"{root}/multicue/ground-truth/images/boundaries/{scene}_left_0010.{k}.png", b)


def test_multicue_layout(tmp_path):
    _multicue(tmp_path)
    ds = MulticueEdges(tmp_path)  # the parent of multicue/ works, as does multicue/ itself
    assert len(ds) == 2 and len(MulticueEdges(tmp_path / "multicue")) == 2
    s = ds[1]
    assert s["name"] == "0002_left_0010" and s["image"].shape == (3, H, W)
    assert torch.all(s["image"] == 30 / 255.0)  # the annotated (last) left frame
    # The fraction of the 6 annotators marking each pixel of row 2: pixel j is marked by 6 - j.
    expected = torch.zeros(H, W)
    expected[2, :6] = torch.tensor([6, 5, 4, 3, 2, 1]) / 6.0
    torch.testing.assert_close(s["edge"][0], expected)
    b = MulticueEdges(tmp_path, kind="boundaries")[0]["edge"][0]
    assert torch.all(b[4] == 1) and b.sum() == W
    with pytest.raises(ValueError, match="kind: expected 'edges' or 'boundaries'"):
        MulticueEdges(tmp_path, kind="contours")
    os.remove(tmp_path / "multicue/images/0001_left_0010.png")
    with pytest.raises(FileNotFoundError, match="0001_left_0010.png: missing file"):
        MulticueEdges(tmp_path)


def _pascal(root, names=("2008_000002", "2008_000003")):
    for i, name in enumerate(names):
        for folder in ("0.0_0", "0.0_1"):
            _image(f"{root}/aug_data/{folder}/{name}.jpg", 40 + i)
            e = np.zeros((H, W))
            e[:, 1 + i] = 1.0
            _edge(f"{root}/aug_gt/{folder}/{name}.png", e if folder == "0.0_0" else e[:, ::-1])


def test_pascal_context_layout(tmp_path):
    _pascal(tmp_path)
    ds = PascalContextEdges(tmp_path)
    assert len(ds) == 2 and ds[1]["name"] == "0.0_0/2008_000003"
    assert torch.all(ds[1]["edge"][0, :, 2] == 1) and ds[1]["edge"].sum() == H
    both = PascalContextEdges(tmp_path, folders=("0.0_0", "0.0_1"))
    assert len(both) == 4
    # RCF's 0.0_1 is the flip of 0.0_0: EdgeVariants' flip makes the same map from 0.0_0.
    flipped = EdgeVariants(ds, flip=True)[1]
    torch.testing.assert_close(flipped["edge"], both[2]["edge"])
    os.remove(tmp_path / "aug_gt/0.0_0/2008_000002.png")
    with pytest.raises(FileNotFoundError, match="aug_gt/0.0_0/2008_000002.png: missing file"):
        PascalContextEdges(tmp_path)


def test_rotations_and_flips_are_exact_and_ordered(tmp_path):
    _multicue(tmp_path)
    base = MulticueEdges(tmp_path)
    ds = EdgeVariants(base, rotations=(0, 90, 180, 270), flip=True)
    assert len(ds) == 2 * 8  # the paper's 4 angles x (as is, flipped)
    names = [ds[i]["name"] for i in range(8)]
    assert names == [f"0001_left_0010@{a}{f}" for a in (0, 90, 180, 270) for f in ("", "f")]
    img, edge = base[0]["image"], base[0]["edge"]
    r90 = ds[2]
    assert r90["image"].shape == (3, W, H) and torch.equal(r90["edge"], torch.rot90(edge, 1, (1, 2)))
    # Counter-clockwise: the top-right pixel goes to the top-left.
    assert r90["edge"][0, 0, 0] == edge[0, 0, W - 1]
    assert torch.equal(ds[5]["image"], torch.flip(torch.rot90(img, 2, (1, 2)), (2,)))  # 180, flipped
    assert torch.equal(ds[8]["edge"], base[1]["edge"])  # sample 1, variant 0
    for bad in ((45,), (0, 0), ()):
        with pytest.raises(ValueError, match="rotations: expected distinct angles"):
            EdgeVariants(base, rotations=bad)


def test_edge_mix_of_the_paper(tmp_path):
    _multicue(tmp_path / "mc")
    _pascal(tmp_path / "pascal")
    mix = EdgeMix({"multicue": EdgeVariants(MulticueEdges(tmp_path / "mc"), (0, 90, 180, 270), True),
                   "pascal_context": EdgeVariants(PascalContextEdges(tmp_path / "pascal"), flip=True)})
    assert len(mix) == 2 * 8 + 2 * 2 and mix.names == ["multicue", "pascal_context"]
    assert mix[16]["name"] == "0.0_0/2008_000002@0" and mix[17]["name"] == "0.0_0/2008_000002@0f"
