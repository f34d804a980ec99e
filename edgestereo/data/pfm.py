"""PFM (portable float map) reading and writing: SceneFlow and Middlebury disparities.

The format, as the SceneFlow and Middlebury tools write it::

    PF | Pf            "PF": 3 channels (RGB), "Pf": 1 channel (greyscale)
    W H                width and height, decimal
    S                  scale; its sign is the byte order: S < 0 little-endian, S > 0 big-endian
    <data>             H * W * C float32, rows stored bottom to top, channels interleaved

The header is three whitespace-terminated lines; the data starts right after the single
whitespace byte that ends the scale. Middlebury marks pixels without ground truth with
``inf``; they are kept as ``inf`` here (the datasets turn them into a validity mask).
"""
from __future__ import annotations

import os

import numpy as np

__all__ = ["read_pfm", "write_pfm"]

_MAX_HEADER = 256  # bytes; a real header is ~20, so anything longer is not a PFM file


def _header_tokens(f, path) -> list[bytes]:
    """The four header tokens (magic, W, H, scale), consuming exactly one byte after the last."""
    tokens, cur, n = [], b"", 0
    while len(tokens) < 4:
        c = f.read(1)
        n += 1
        if not c or n > _MAX_HEADER:
            raise ValueError(f"{path}: not a PFM file (incomplete header {b' '.join(tokens + [cur])!r})")
        if c.isspace():
            if cur:
                tokens.append(cur)
                cur = b""
        else:
            cur += c
    return tokens


def read_pfm(path, return_scale: bool = False):
    """Read a PFM file as ``np.ndarray[H, W]`` (``Pf``) or ``[H, W, 3]`` (``PF``), float32.

    Rows are returned top to bottom (the file stores them bottom to top) in the native byte
    order. With ``return_scale=True`` returns ``(array, abs(scale))``. A missing file raises
    ``FileNotFoundError``, a malformed or truncated one ``ValueError``; both name the file.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such PFM file")
    with open(path, "rb") as f:
        magic, w, h, scale = _header_tokens(f, path)
        if magic not in (b"PF", b"Pf"):
            raise ValueError(f"{path}: not a PFM file (magic {magic!r}, expected b'PF' or b'Pf')")
        try:
            width, height, scale = int(w), int(h), float(scale)
        except ValueError:
            raise ValueError(f"{path}: malformed PFM header (size {w!r} x {h!r}, scale {scale!r})") from None
        if width <= 0 or height <= 0 or scale == 0 or not np.isfinite(scale):
            raise ValueError(f"{path}: malformed PFM header (size {width} x {height}, scale {scale})")
        channels = 3 if magic == b"PF" else 1
        dtype = np.dtype("<f4") if scale < 0 else np.dtype(">f4")
        expected = width * height * channels * 4
        data = f.read(expected + 1)
    if len(data) != expected:
        what = "truncated" if len(data) < expected else "longer than its header says"
        raise ValueError(f"{path}: PFM data {what} (expected {expected} bytes for {width} x {height} x {channels})")
    arr = np.frombuffer(data, dtype=dtype).reshape(height, width, channels)
    arr = np.ascontiguousarray(arr[::-1]).astype(np.float32)  # bottom-to-top -> top-to-bottom, native order
    if channels == 1:
        arr = arr[..., 0]
    return (arr, abs(scale)) if return_scale else arr


def write_pfm(path, array, scale: float = 1.0, little_endian: bool = True) -> None:
    """Write ``array`` (``[H, W]`` or ``[H, W, 1]`` -> ``Pf``, ``[H, W, 3]`` -> ``PF``) as float32 PFM.

    ``scale`` (> 0) is stored with the sign of the byte order (negative: little-endian).
    Non-finite values (Middlebury's ``inf`` for "no ground truth") are written as they are.
    """
    arr = np.asarray(array)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)):
        raise ValueError(f"array: expected shape [H, W], [H, W, 1] or [H, W, 3], got {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"array: expected a non-empty image, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
        raise TypeError(f"array: expected a numeric array, got dtype {arr.dtype}")
    if not (scale > 0 and np.isfinite(scale)):
        raise ValueError(f"scale: expected a finite scale > 0, got {scale}")
    dtype = np.dtype("<f4") if little_endian else np.dtype(">f4")
    magic = b"Pf" if arr.ndim == 2 else b"PF"
    height, width = arr.shape[:2]
    signed = -scale if little_endian else scale
    data = np.ascontiguousarray(arr[::-1], dtype=dtype).tobytes()
    with open(os.fspath(path), "wb") as f:
        f.write(magic + b"\n" + f"{width} {height}\n{signed!r}\n".encode("ascii") + data)
