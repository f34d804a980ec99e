"""PNG-based formats, through Pillow: RGB images, KITTI and Cityscapes disparities, edge maps.

Encodings (one value ``p`` per pixel of a 16-bit greyscale PNG unless said otherwise):

- KITTI 2012/2015 disparity: ``d = p / 256``; ``p = 0`` means "no ground truth".
- Cityscapes disparity: ``d = (p - 1) / 256``; ``p = 0`` means "no ground truth".
- Edge map: 8-bit greyscale, edge probability ``p / 255``.

Pillow opens a 16-bit greyscale PNG as mode ``"I;16"`` (big-endian variants ``"I;16B"``, and
``"I"`` in Pillow < 10); all of them are read as exact uint16 values. A 16-bit *colour* PNG is
silently reduced to 8 bits by Pillow, so disparity readers refuse anything that is not 16-bit
greyscale rather than return wrong values. Missing or unreadable files raise errors naming the file.
"""
from __future__ import annotations

import os

import numpy as np
from PIL import Image, UnidentifiedImageError

__all__ = [
    "read_image",
    "write_image",
    "read_kitti_disparity",
    "write_kitti_disparity",
    "read_cityscapes_disparity",
    "write_cityscapes_disparity",
    "read_edge_map",
    "write_edge_map",
]

_SIXTEEN_BIT_MODES = ("I;16", "I;16B", "I;16L", "I;16N", "I")


def _open(path, what: str) -> Image.Image:
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such {what} file")
    try:
        img = Image.open(path)
        img.load()  # decode now, so that a truncated file fails here, naming the file
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise ValueError(f"{path}: cannot read {what} ({e})") from None
    return img


def read_image(path) -> np.ndarray:
    """An image as ``np.ndarray[H, W, 3]`` uint8 RGB (greyscale is replicated, alpha dropped)."""
    img = _open(path, "image")
    if img.mode in _SIXTEEN_BIT_MODES:
        raise ValueError(f"{os.fspath(path)}: expected an 8-bit image, got 16-bit mode {img.mode!r}")
    return np.asarray(img.convert("RGB"))


def write_image(path, image) -> None:
    """Write ``np.ndarray[H, W, 3]`` (uint8, or float in [0, 1]) as an 8-bit RGB image."""
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"image: expected shape [H, W, 3], got {arr.shape}")
    if arr.dtype != np.uint8:
        if not np.issubdtype(arr.dtype, np.floating):
            raise TypeError(f"image: expected uint8 or a float array in [0, 1], got dtype {arr.dtype}")
        arr = np.round(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8)
    Image.fromarray(arr).save(os.fspath(path))


def _read_uint16(path, what: str) -> np.ndarray:
    img = _open(path, what)
    if img.mode not in _SIXTEEN_BIT_MODES:
        raise ValueError(
            f"{os.fspath(path)}: expected a 16-bit greyscale PNG for a {what}, got mode {img.mode!r}"
        )
    arr = np.asarray(img)
    if arr.dtype != np.uint16:  # mode "I" (int32) from old Pillow versions
        if arr.min(initial=0) < 0 or arr.max(initial=0) > 65535:
            raise ValueError(f"{os.fspath(path)}: {what} values outside the 16-bit range")
        arr = arr.astype(np.uint16)
    return arr.astype(np.uint16, copy=False)


def _write_uint16(path, values: np.ndarray) -> None:
    # Little-endian uint16 gives Pillow mode "I;16", which its PNG writer stores as 16-bit grey.
    Image.fromarray(np.ascontiguousarray(values, dtype="<u2")).save(os.fspath(path), format="PNG")


def _disparity_and_valid(disparity, valid, name: str = "disparity"):
    d = np.asarray(disparity, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"{name}: expected shape [H, W], got {d.shape}")
    ok = np.isfinite(d)
    if valid is not None:
        v = np.asarray(valid)
        if v.shape != d.shape:
            raise ValueError(f"valid: expected the shape of {name} {d.shape}, got {v.shape}")
        ok &= v.astype(bool)
    return d, ok


def read_kitti_disparity(path) -> tuple[np.ndarray, np.ndarray]:
    """KITTI disparity PNG -> ``(disparity float32[H, W], valid bool[H, W])``; invalid pixels hold 0."""
    p = _read_uint16(path, "KITTI disparity")
    return (p.astype(np.float32) / 256.0), p > 0


def write_kitti_disparity(path, disparity, valid=None) -> None:
    """Write ``p = round(256 d)`` (0 where invalid or non-finite).

    Valid values are clipped to ``[1, 65535] / 256`` (so a valid pixel never reads back as
    invalid, and negative predictions do not wrap around); the round trip is exact for values
    on the 1/256 grid inside that range.
    """
    d, ok = _disparity_and_valid(disparity, valid)
    p = np.zeros(d.shape, np.uint16)
    p[ok] = np.clip(np.round(d[ok] * 256.0), 1, 65535).astype(np.uint16)
    _write_uint16(path, p)


def read_cityscapes_disparity(path) -> tuple[np.ndarray, np.ndarray]:
    """Cityscapes disparity PNG -> ``(disparity float32[H, W], valid bool[H, W])``, ``d = (p - 1) / 256``."""
    p = _read_uint16(path, "Cityscapes disparity")
    valid = p > 0
    d = np.where(valid, (p.astype(np.float32) - 1.0) / 256.0, 0.0).astype(np.float32)
    return d, valid


def write_cityscapes_disparity(path, disparity, valid=None) -> None:
    """Write ``p = round(256 d) + 1`` (0 where invalid); valid ``d`` clipped to ``[0, 65534 / 256]``."""
    d, ok = _disparity_and_valid(disparity, valid)
    p = np.zeros(d.shape, np.uint16)
    p[ok] = (np.clip(np.round(d[ok] * 256.0), 0, 65534) + 1).astype(np.uint16)
    _write_uint16(path, p)


def read_edge_map(path) -> np.ndarray:
    """An 8-bit edge map -> probabilities ``float32[H, W]`` in [0, 1] (``p / 255``).

    Colour or palette files are converted to greyscale; a 16-bit greyscale file is read as ``p / 65535``.
    """
    img = _open(path, "edge map")
    if img.mode in _SIXTEEN_BIT_MODES:
        return _read_uint16(path, "edge map").astype(np.float32) / 65535.0
    return np.asarray(img.convert("L"), dtype=np.float32) / 255.0


def write_edge_map(path, edge) -> None:
    """Write probabilities ``float[H, W]`` in [0, 1] as an 8-bit PNG, ``p = round(255 e)``."""
    e = np.asarray(edge, dtype=np.float64)
    if e.ndim != 2:
        raise ValueError(f"edge: expected shape [H, W], got {e.shape}")
    if not np.isfinite(e).all():
        raise ValueError("edge: expected finite values in [0, 1], got NaN or inf")
    Image.fromarray(np.round(np.clip(e, 0.0, 1.0) * 255.0).astype(np.uint8)).save(
        os.fspath(path), format="PNG"
    )
