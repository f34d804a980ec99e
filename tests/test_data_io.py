"""File formats: round trips, and the encodings checked against bytes and pixel values written by hand."""
import numpy as np
import pytest
from PIL import Image

from edgestereo.data import (
    read_cityscapes_disparity,
    read_edge_map,
    read_image,
    read_kitti_disparity,
    read_pfm,
    write_cityscapes_disparity,
    write_edge_map,
    write_image,
    write_kitti_disparity,
    write_pfm,
)


# ----------------------------------------------------------------------------- PFM


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("channels", [1, 3])
def test_pfm_round_trip(tmp_path, little_endian, channels):
    rng = np.random.default_rng(0)
    shape = (5, 7) if channels == 1 else (5, 7, 3)
    a = rng.normal(size=shape).astype(np.float32) * 100
    a[0, 0] = np.inf  # Middlebury's "no ground truth"
    path = tmp_path / "x.pfm"
    write_pfm(path, a, scale=2.5, little_endian=little_endian)
    b, scale = read_pfm(path, return_scale=True)
    assert b.dtype == np.float32 and b.shape == shape
    np.testing.assert_array_equal(a, b)
    assert scale == 2.5


def test_pfm_row_order_and_endianness_from_hand_written_bytes(tmp_path):
    # File rows are bottom to top: the first stored row is the image's last row.
    stored = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])  # stored[0] = bottom row
    little = tmp_path / "le.pfm"
    little.write_bytes(b"Pf\n3 2\n-1.0\n" + stored.astype("<f4").tobytes())
    big = tmp_path / "be.pfm"
    big.write_bytes(b"Pf\n3 2\n1.0\n" + stored.astype(">f4").tobytes())
    expected = np.array([[4.0, 5.0, 6.0], [1.0, 2.0, 3.0]], np.float32)
    np.testing.assert_array_equal(read_pfm(little), expected)
    np.testing.assert_array_equal(read_pfm(big), expected)
    # A header spread over more whitespace is the same file.
    spaced = tmp_path / "spaced.pfm"
    spaced.write_bytes(b"Pf\n3\n2\n-1.0\n" + stored.astype("<f4").tobytes())
    np.testing.assert_array_equal(read_pfm(spaced), expected)


def test_pfm_written_bytes(tmp_path):
    a = np.array([[1.0, 2.0], [3.0, 4.0]], np.float32)
    path = tmp_path / "w.pfm"
    write_pfm(path, a)
    raw = path.read_bytes()
    header = b"Pf\n2 2\n-1.0\n"
    assert raw[: len(header)] == header
    np.testing.assert_array_equal(np.frombuffer(raw[len(header) :], "<f4"), [3.0, 4.0, 1.0, 2.0])


def test_pfm_errors_name_the_file(tmp_path):
    missing = tmp_path / "missing.pfm"
    with pytest.raises(FileNotFoundError, match="missing.pfm"):
        read_pfm(missing)
    bad_magic = tmp_path / "magic.pfm"
    bad_magic.write_bytes(b"P6\n2 2\n255\n" + bytes(12))
    with pytest.raises(ValueError, match=r"magic.pfm: not a PFM file \(magic b'P6'"):
        read_pfm(bad_magic)
    truncated = tmp_path / "trunc.pfm"
    truncated.write_bytes(b"Pf\n4 4\n-1.0\n" + bytes(4 * 15))
    with pytest.raises(ValueError, match="trunc.pfm: PFM data truncated"):
        read_pfm(truncated)
    long = tmp_path / "long.pfm"
    long.write_bytes(b"Pf\n1 1\n-1.0\n" + bytes(8))
    with pytest.raises(ValueError, match="long.pfm: PFM data longer"):
        read_pfm(long)
    garbage = tmp_path / "garbage.pfm"
    garbage.write_bytes(b"Pf\nabc 2\n-1.0\n" + bytes(8))
    with pytest.raises(ValueError, match="garbage.pfm: malformed PFM header"):
        read_pfm(garbage)
    empty = tmp_path / "empty.pfm"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="empty.pfm: not a PFM file"):
        read_pfm(empty)


def test_pfm_write_rejects_bad_arrays(tmp_path):
    with pytest.raises(ValueError, match=r"array: expected shape \[H, W\]"):
        write_pfm(tmp_path / "x.pfm", np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="scale: expected a finite scale > 0"):
        write_pfm(tmp_path / "x.pfm", np.zeros((2, 2)), scale=-1.0)


# ----------------------------------------------------------------------------- KITTI / Cityscapes


def _raw_png(path):
    return np.asarray(Image.open(path))


def test_kitti_disparity_encoding_and_round_trip(tmp_path):
    d = np.array([[0.0, 1.5, 100.25], [255.99609375, 3.0, np.nan]])
    valid = np.array([[False, True, True], [True, True, True]])
    path = tmp_path / "000000_10.png"
    write_kitti_disparity(path, d, valid)
    img = Image.open(path)
    assert img.mode == "I;16"  # 16-bit greyscale on disk
    # p = 256 d; 0 = invalid (masked or NaN).
    np.testing.assert_array_equal(_raw_png(path), [[0, 384, 25664], [65535, 768, 0]])
    back, back_valid = read_kitti_disparity(path)
    assert back.dtype == np.float32 and back_valid.dtype == bool
    np.testing.assert_array_equal(back_valid, [[False, True, True], [True, True, False]])
    np.testing.assert_array_equal(back, [[0.0, 1.5, 100.25], [255.99609375, 3.0, 0.0]])


def test_kitti_disparity_reads_a_file_written_by_pillow_directly(tmp_path):
    p = np.array([[0, 1, 256], [512, 65535, 1000]], np.uint16)
    path = tmp_path / "raw.png"
    Image.fromarray(p).save(path)
    d, valid = read_kitti_disparity(path)
    np.testing.assert_array_equal(d, p / 256.0)
    np.testing.assert_array_equal(valid, p > 0)


def test_kitti_disparity_clips_valid_values(tmp_path):
    path = tmp_path / "clip.png"
    write_kitti_disparity(path, np.array([[-3.0, 0.0, 1e6]]))
    # A valid pixel never reads back as invalid, and nothing wraps around.
    np.testing.assert_array_equal(_raw_png(path), [[1, 1, 65535]])


def test_cityscapes_disparity_encoding_and_round_trip(tmp_path):
    d = np.array([[0.0, 2.5], [7.0, 1.0]])
    valid = np.array([[True, True], [False, True]])
    path = tmp_path / "disp.png"
    write_cityscapes_disparity(path, d, valid)
    np.testing.assert_array_equal(_raw_png(path), [[1, 641], [0, 257]])  # p = 256 d + 1, 0 invalid
    back, back_valid = read_cityscapes_disparity(path)
    np.testing.assert_array_equal(back_valid, valid)
    np.testing.assert_array_equal(back, [[0.0, 2.5], [0.0, 1.0]])


def test_sixteen_bit_readers_refuse_other_files(tmp_path):
    eight = tmp_path / "eight.png"
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(eight)
    with pytest.raises(ValueError, match="eight.png: expected a 16-bit greyscale PNG.*mode 'L'"):
        read_kitti_disparity(eight)
    with pytest.raises(ValueError, match="eight.png: expected a 16-bit greyscale PNG"):
        read_cityscapes_disparity(eight)
    with pytest.raises(FileNotFoundError, match="nothere.png"):
        read_kitti_disparity(tmp_path / "nothere.png")
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    with pytest.raises(ValueError, match="junk.png: cannot read KITTI disparity"):
        read_kitti_disparity(junk)


def test_32_bit_integer_mode_is_accepted_in_range(tmp_path):
    # Pillow < 10 opens 16-bit PNGs as mode "I"; a 32-bit TIFF reproduces that mode here.
    ok = tmp_path / "ok.tif"
    Image.fromarray(np.array([[0, 512], [65535, 3]], np.int32)).save(ok)
    assert Image.open(ok).mode == "I"
    d, valid = read_kitti_disparity(ok)
    np.testing.assert_array_equal(d, [[0.0, 2.0], [65535 / 256.0, 3 / 256.0]])
    bad = tmp_path / "bad.tif"
    Image.fromarray(np.array([[70000]], np.int32)).save(bad)
    with pytest.raises(ValueError, match="bad.tif: KITTI disparity values outside the 16-bit range"):
        read_kitti_disparity(bad)


# ----------------------------------------------------------------------------- edge maps and images


def test_edge_map_round_trip_and_encoding(tmp_path):
    e = np.array([[0.0, 1.0, 0.5], [0.2, 0.999, 0.0]])
    path = tmp_path / "edge.png"
    write_edge_map(path, e)
    assert Image.open(path).mode == "L"
    np.testing.assert_array_equal(_raw_png(path), [[0, 255, 128], [51, 255, 0]])  # round(255 e)
    back = read_edge_map(path)
    assert back.dtype == np.float32
    np.testing.assert_allclose(back, e, atol=0.5 / 255 + 1e-7)


def test_edge_map_from_colour_file(tmp_path):
    path = tmp_path / "edge_rgb.png"
    Image.fromarray(np.full((2, 3, 3), 255, np.uint8)).save(path)
    np.testing.assert_array_equal(read_edge_map(path), np.ones((2, 3), np.float32))
    with pytest.raises(ValueError, match=r"edge: expected shape \[H, W\]"):
        write_edge_map(tmp_path / "e.png", np.zeros((2, 2, 1)))


def test_image_round_trip_and_conversions(tmp_path):
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, size=(4, 5, 3), dtype=np.uint8)
    write_image(tmp_path / "rgb.png", rgb)
    np.testing.assert_array_equal(read_image(tmp_path / "rgb.png"), rgb)
    write_image(tmp_path / "float.png", rgb / 255.0)
    np.testing.assert_array_equal(read_image(tmp_path / "float.png"), rgb)
    grey = rgb[..., 0]
    Image.fromarray(grey).save(tmp_path / "grey.png")
    np.testing.assert_array_equal(read_image(tmp_path / "grey.png"), np.repeat(grey[..., None], 3, axis=2))
    rgba = np.concatenate([rgb, np.zeros((4, 5, 1), np.uint8)], axis=2)
    Image.fromarray(rgba).save(tmp_path / "rgba.png")
    np.testing.assert_array_equal(read_image(tmp_path / "rgba.png"), rgb)


def test_image_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="none.png: no such image file"):
        read_image(tmp_path / "none.png")
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"not an image")
    with pytest.raises(ValueError, match="bad.jpg: cannot read image"):
        read_image(bad)
    # A truncated PNG fails when decoded, still naming the file.
    good = tmp_path / "good.png"
    Image.fromarray(np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)).save(good)
    cut = tmp_path / "cut.png"
    cut.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ValueError, match="cut.png: cannot read image"):
        read_image(cut)
    with pytest.raises(ValueError, match=r"image: expected shape \[H, W, 3\]"):
        write_image(tmp_path / "x.png", np.zeros((2, 2)))
