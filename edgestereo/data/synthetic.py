"""Seeded synthetic stereo scenes: a textured background plane and textured objects in front of it.

The scene is a stack of planar layers, each described in *left-image coordinates* ``(u, v)``:

- a shape (the background covers everything; objects are ellipses, rectangles or "blobs",
  ellipses with a few radial harmonics), rotated, anywhere in the image;
- a disparity plane ``d(u, v) = d0 + gx (u - cx) + gy (v - cy)``; fronto-parallel when
  ``gx = gy = 0``, slanted otherwise (``|gx| < 1``);
- a texture ``T(u, v)``: a base colour plus three octaves of bilinear value noise, a function
  of the surface point, so both views see the same surface texture.

Rendering is a z-buffer over layers, with the larger disparity (the nearer surface) winning, in
both views. The left view at pixel ``(x, y)`` shows the nearest layer containing ``(x, y)``. The
right view at pixel ``(xr, y)`` shows, for each layer, the surface point whose left coordinate
solves ``u - d(u, y) = xr``, i.e. ``u = (xr + d0 - gx cx + gy (y - cy)) / (1 - gx)``, and keeps
the nearest. So every non-occluded left pixel satisfies ``left[y, x] = right(y, x - d(x, y))``
(exactly, for integer disparities; up to the interpolation of the texture otherwise).

Outputs of :func:`make_scene` (numpy, float32 unless said):

- ``left``, ``right``: ``[H, W, 3]`` in [0, 1];
- ``disparity``: ``[H, W]`` left-view disparity in pixels (dense, every pixel valid);
- ``disparity_right``: ``[H, W]`` right-view disparity (right pixel ``xr`` sees left ``xr + d``);
- ``edge``: ``[H, W]`` in {0, 1}: object boundaries of the left view, one pixel thick, drawn on
  the nearer side (a pixel is an edge when a 4-neighbour shows another layer farther away);
- ``noc``: bool ``[H, W]``: left pixels also visible in the right view (both right pixels around
  ``x - d`` show the same layer and lie inside the image);
- ``layers``: int16 ``[H, W]``: the layer shown at each left pixel (0 = background).

Objects are always in front of the background (object disparities start above the background's
largest, with a gap), so every object/background boundary is a disparity jump.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch.utils.data import Dataset

from .base import map_to_tensor

__all__ = ["make_scene", "SyntheticStereo", "SyntheticEdges"]

_SHAPES = ("ellipse", "rectangle", "blob")
_OCTAVES = ((4.0, 0.16), (12.0, 0.16), (36.0, 0.2))  # (cell size in px, amplitude) of the value noise


@dataclass
class _Texture:
    """A texture sampled on the integer lattice ``u0 + i``, rows ``v0 + j``; linear in u between lattice points.

    Rows are always integers (the views are rectified), so only u needs interpolating; at integer u
    the lookup is exact.
    """

    image: np.ndarray  # [rows, cols, 3] float32
    u0: int
    v0: int

    def __call__(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Colours ``[N, 3]`` at the points ``(u, v)`` (1-D arrays, v integer-valued)."""
        rows = (v - self.v0).astype(np.int64)
        gu = np.clip(u - self.u0, 0.0, self.image.shape[1] - 1.0)
        iu = np.minimum(gu.astype(np.int64), self.image.shape[1] - 2)
        f = (gu - iu).astype(np.float32)[:, None]
        flat = self.image.reshape(-1, 3)
        idx = rows * self.image.shape[1] + iu
        a, b = np.take(flat, idx, axis=0), np.take(flat, idx + 1, axis=0)
        return a + f * (b - a)


def _lerp(values: np.ndarray, coords: np.ndarray, axis: int) -> np.ndarray:
    """Linear interpolation of ``values`` along ``axis`` at ``coords`` (in sample units, clamped)."""
    n = values.shape[axis]
    c = np.clip(coords, 0.0, n - 1.001)
    i = c.astype(np.int64)
    shape = [1] * values.ndim
    shape[axis] = -1
    f = (c - i).astype(np.float32).reshape(shape)
    a, b = np.take(values, i, axis=axis), np.take(values, i + 1, axis=axis)
    return a + f * (b - a)


def _texture(rng: np.random.Generator, u_range, v_range) -> _Texture:
    """A random texture on the integer lattice covering ``u_range`` x ``v_range``.

    Base colour plus value noise: per octave, a grid of uniform(-1, 1) colours every ``cell``
    pixels, bilinearly interpolated.
    """
    u0, v0 = int(np.floor(u_range[0])) - 1, int(np.floor(v_range[0]))
    us = np.arange(u0, int(np.ceil(u_range[1])) + 2, dtype=np.float64)
    vs = np.arange(v0, int(np.ceil(v_range[1])) + 1, dtype=np.float64)
    image = np.broadcast_to(rng.uniform(0.15, 0.85, size=3).astype(np.float32), (vs.size, us.size, 3)).copy()
    zoom = rng.uniform(0.7, 1.5)
    for cell, amp in _OCTAVES:
        cell *= zoom
        gu, gv = (us - us[0]) / cell + rng.random(), (vs - vs[0]) / cell + rng.random()  # random phase
        grid = rng.uniform(-amp, amp, size=(3, int(gv[-1]) + 2, int(gu[-1]) + 2)).astype(np.float32)
        # Separable bilinear interpolation with gathers (no BLAS: it is slow on tiny, busy machines).
        image += _lerp(_lerp(grid, gv, 1), gu, 2).transpose(1, 2, 0)
    return _Texture(np.clip(image, 0.0, 1.0), u0, v0)


@dataclass
class PlanarLayer:
    """A planar surface ``d(u, v) = d0 + gx (u - cx) + gy (v - cy)`` seen in the left view at
    ``(u, v)``, cut out by a shape rotated by ``angle`` with semi-axes ``rx``, ``ry``
    (``shape="background"``: the whole image). Subclasses say which shapes they draw
    (:meth:`_inside_shape`); the layered generator (:mod:`edgestereo.data.layered`) uses it too."""
    d0: float
    gx: float
    gy: float
    cx: float
    cy: float
    texture: object
    shape: str = "background"
    rx: float = 0.0
    ry: float = 0.0
    angle: float = 0.0
    params: list = field(default_factory=list)  # per-shape parameters (see the subclass)
    extent: float = 0.0  # radius of a disc around (cx, cy) that contains the shape

    def disparity(self, u, v):
        return self.d0 + self.gx * (u - self.cx) + self.gy * (v - self.cy)

    def left_coordinate(self, xr, v):
        """The left coordinate u of the surface point the right pixel xr (row v) sees."""
        return (xr + self.d0 - self.gx * self.cx + self.gy * (v - self.cy)) / (1.0 - self.gx)

    def inside(self, u, v) -> np.ndarray:
        if self.shape == "background":
            return np.ones(np.broadcast(u, v).shape, bool)
        c, s = np.cos(self.angle), np.sin(self.angle)
        du, dv = u - self.cx, v - self.cy
        return self._inside_shape((c * du + s * dv) / self.rx, (-s * du + c * dv) / self.ry)

    def _inside_shape(self, pu, pv) -> np.ndarray:
        raise NotImplementedError


class _Layer(PlanarLayer):
    """Rectangles, ellipses and blobs (``params``: ``[(k, amplitude, phase)]`` radial harmonics)."""

    def _inside_shape(self, pu, pv) -> np.ndarray:
        if self.shape == "rectangle":
            return (np.abs(pu) <= 1.0) & (np.abs(pv) <= 1.0)
        r2 = pu * pu + pv * pv
        if self.shape == "ellipse":
            return r2 <= 1.0
        phi = np.arctan2(pv, pu)
        radius = 1.0 + sum(a * np.cos(k * phi + p) for k, a, p in self.params)
        return r2 <= radius * radius


def _check_range(name, value, lo_ok=0.0):
    lo, hi = value
    if not (lo_ok <= lo < hi):
        raise ValueError(f"{name}: expected ({lo_ok} <=) lo < hi, got {value}")
    return float(lo), float(hi)


def _make_layers(rng, height, width, num_objects, disparity_range, slant_prob, max_slope, integer_disparity):
    dmin, dmax = disparity_range
    span = dmax - dmin
    bg_hi = dmin + 0.3 * span  # background disparities lie in [dmin, bg_hi]
    fg_lo = bg_hi + 0.1 * span  # objects in [fg_lo, dmax]: always a jump at their boundary
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0

    # Background: a plane whose extreme values over the image stay in [dmin, bg_hi].
    gx = gy = 0.0
    if rng.random() < slant_prob:
        gx = rng.uniform(-1, 1) * 0.4 * (bg_hi - dmin) / width
        gy = rng.uniform(-1, 1) * 0.4 * (bg_hi - dmin) / height
    half = abs(gx) * cx + abs(gy) * cy  # the plane's largest deviation from its centre value
    d0 = rng.uniform(dmin + half, bg_hi - half)
    if integer_disparity:
        d0 = float(np.round(d0))
    u_hi = width + bg_hi / (1.0 - abs(gx)) + 2.0
    layers = [_Layer(d0, gx, gy, cx, cy, _texture(rng, (-2.0, u_hi), (0.0, height - 1.0)))]

    n = int(rng.integers(num_objects[0], num_objects[1] + 1))
    small = min(height, width)
    for _ in range(n):
        shape = _SHAPES[int(rng.integers(len(_SHAPES)))]
        rx, ry = rng.uniform(0.08, 0.3, size=2) * small
        ocx, ocy = rng.uniform(-0.1, 1.1) * width, rng.uniform(-0.1, 1.1) * height
        d0 = rng.uniform(fg_lo, dmax)
        extent = 1.5 * max(rx, ry)
        gx = gy = 0.0
        if rng.random() < slant_prob:
            gx, gy = rng.uniform(-max_slope, max_slope, size=2)
            # Keep the object's disparity inside [fg_lo, dmax] over its extent.
            room = min(d0 - fg_lo, dmax - d0)
            spread = extent * (abs(gx) + abs(gy))
            if spread > room:
                gx, gy = gx * room / spread, gy * room / spread
        if integer_disparity:
            d0 = float(np.round(d0))
        harmonics = [(k, rng.uniform(-0.15, 0.15), rng.uniform(0, 2 * np.pi)) for k in (2, 3, 4)]
        rows = (max(ocy - extent, 0.0), min(ocy + extent, height - 1.0))  # views are rectified: rows inside
        texture = _texture(rng, (ocx - extent, ocx + extent), rows if rows[0] <= rows[1] else (0.0, 0.0))
        layers.append(
            _Layer(d0, gx, gy, ocx, ocy, texture, shape, rx, ry, rng.uniform(0, np.pi), harmonics, extent)
        )
    return layers


def _window(layer: PlanarLayer, height: int, width: int, view: str, dy: float = 0.0):
    """Row and column slices of the image that can show ``layer`` in ``view`` (the right view's
    rows are ``v - dy``)."""
    if layer.shape == "background":
        return slice(0, height), slice(0, width)
    e = layer.extent
    u_lo, u_hi, v_lo, v_hi = layer.cx - e, layer.cx + e, layer.cy - e, layer.cy + e
    if view == "right":  # x = u - d(u, v): shift by the extreme disparities over the box
        corners = [layer.disparity(u, v) for u in (u_lo, u_hi) for v in (v_lo, v_hi)]
        u_lo, u_hi = u_lo - max(corners), u_hi - min(corners)
        v_lo, v_hi = v_lo - dy - 1, v_hi - dy + 1
    rows = slice(max(int(np.floor(v_lo)), 0), min(int(np.ceil(v_hi)) + 1, height))
    cols = slice(max(int(np.floor(u_lo)), 0), min(int(np.ceil(u_hi)) + 1, width))
    return rows, cols


def render(layers, height: int, width: int, view: str, dy: float = 0.0):
    """Z-buffer render of one view of :class:`PlanarLayer` s: (image [H, W, 3], disparity
    [H, W], layer ids [H, W]); the right view's rows are offset by ``dy`` px."""
    zbuf = np.full((height, width), -np.inf)
    ids = np.full((height, width), -1, np.int16)
    ucoord = np.zeros((height, width))
    shift = 0.0 if view == "left" else dy
    for k, layer in enumerate(layers):
        rows, cols = _window(layer, height, width, view, dy)
        if rows.start >= rows.stop or cols.start >= cols.stop:
            continue
        v = np.arange(rows.start, rows.stop, dtype=np.float64)[:, None] + shift
        x = np.arange(cols.start, cols.stop, dtype=np.float64)[None, :]
        u = np.broadcast_to(x, (v.shape[0], x.shape[1])) if view == "left" else layer.left_coordinate(x, v)
        d = layer.disparity(u, v)
        nearer = layer.inside(u, v) & (d > zbuf[rows, cols])
        zbuf[rows, cols] = np.where(nearer, d, zbuf[rows, cols])
        ids[rows, cols] = np.where(nearer, k, ids[rows, cols])
        ucoord[rows, cols] = np.where(nearer, u, ucoord[rows, cols])
    image = np.empty((height, width, 3), np.float32)
    vcoord = np.broadcast_to(np.arange(height, dtype=np.float64)[:, None] + shift, (height, width))
    for k, layer in enumerate(layers):
        m = ids == k
        if m.any():
            image[m] = layer.texture(ucoord[m], vcoord[m])
    return image, zbuf.astype(np.float32), ids


def _edges(disparity: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """1-px boundaries on the nearer side: p is an edge if a 4-neighbour q shows another, farther layer.

    "Farther" is ``(d[q], id[q]) < (d[p], id[p])``, so each boundary is drawn on exactly one side.
    """
    edge = np.zeros(ids.shape, bool)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        a, b = tuple(a), tuple(b)
        differ = ids[a] != ids[b]
        a_front = (disparity[a] > disparity[b]) | ((disparity[a] == disparity[b]) & (ids[a] > ids[b]))
        edge[a] |= differ & a_front
        edge[b] |= differ & ~a_front
    return edge


def _visible_in_right(disparity: np.ndarray, ids: np.ndarray, right_ids: np.ndarray) -> np.ndarray:
    height, width = ids.shape
    xr = np.arange(width)[None, :] - disparity
    inside = (xr >= 0) & (xr <= width - 1)
    x0 = np.clip(np.floor(xr), 0, width - 1).astype(np.int64)
    x1 = np.clip(np.ceil(xr), 0, width - 1).astype(np.int64)
    rows = np.arange(height)[:, None]
    return inside & (right_ids[rows, x0] == ids) & (right_ids[rows, x1] == ids)


def make_scene(
    height: int = 128,
    width: int = 256,
    seed=0,
    num_objects=(3, 7),
    disparity_range=(1.0, 40.0),
    slant_prob: float = 0.5,
    max_slope: float = 0.15,
    integer_disparity: bool = False,
) -> dict:
    """Render one scene; the same ``seed`` (int, sequence of ints, or ``np.random.Generator``) gives the same scene.

    ``num_objects``: inclusive range of the number of objects. ``disparity_range``: ``(dmin, dmax)``
    in pixels, the background in the lowest 30 % of it. ``slant_prob``: the probability that a layer
    is slanted, with slopes up to ``max_slope`` px/px. ``integer_disparity``: round the layers'
    disparities (exact for fronto-parallel layers: then ``left[y, x] == right[y, x - d]`` exactly on
    non-occluded pixels). Returns the dict described in the module docstring.
    """
    for name, v in (("height", height), ("width", width)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 2:
            raise ValueError(f"{name}: expected an int >= 2, got {v!r}")
    lo, hi = num_objects
    if not (isinstance(lo, (int, np.integer)) and isinstance(hi, (int, np.integer)) and 0 <= lo <= hi):
        raise ValueError(f"num_objects: expected (lo, hi) ints with 0 <= lo <= hi, got {num_objects!r}")
    disparity_range = _check_range("disparity_range", disparity_range)
    if not 0.0 <= slant_prob <= 1.0:
        raise ValueError(f"slant_prob: expected a probability in [0, 1], got {slant_prob}")
    if not 0.0 <= max_slope < 0.5:
        raise ValueError(f"max_slope: expected 0 <= max_slope < 0.5 (px per px), got {max_slope}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    layers = _make_layers(
        rng, int(height), int(width), (int(lo), int(hi)), disparity_range, slant_prob, max_slope, integer_disparity
    )
    left, disparity, ids = render(layers, height, width, "left")
    right, disparity_right, right_ids = render(layers, height, width, "right")
    return {
        "left": left,
        "right": right,
        "disparity": disparity,
        "disparity_right": disparity_right,
        "edge": _edges(disparity, ids).astype(np.float32),
        "noc": _visible_in_right(disparity, ids, right_ids),
        "layers": ids,
    }


def _scene_tensors(scene: dict) -> dict:
    return {
        "left": torch.from_numpy(np.ascontiguousarray(scene["left"].transpose(2, 0, 1))),
        "right": torch.from_numpy(np.ascontiguousarray(scene["right"].transpose(2, 0, 1))),
        "disparity": map_to_tensor(scene["disparity"]),
        "valid": torch.ones((1,) + scene["disparity"].shape, dtype=torch.bool),
        "noc": map_to_tensor(scene["noc"], torch.bool),
        "edge": map_to_tensor(scene["edge"]),
    }


class SyntheticStereo(Dataset):
    """``length`` synthetic stereo samples (see :mod:`edgestereo.data.base` for the keys).

    Item ``i`` is the scene of seed ``(seed, i)``: the same at every access, in every worker
    process. Extra keyword arguments go to :func:`make_scene` (``generate``: subclasses render
    other scenes with the same dataset machinery, e.g. :class:`~edgestereo.data.layered.LayeredStereo`).
    """

    generate = staticmethod(make_scene)
    prefix = "synthetic"

    def __init__(self, length: int, height: int = 128, width: int = 256, seed: int = 0, **scene_kwargs):
        if isinstance(length, bool) or not isinstance(length, int) or length < 1:
            raise ValueError(f"length: expected an int >= 1, got {length!r}")
        self.length, self.height, self.width, self.seed = length, height, width, int(seed)
        self.scene_kwargs = scene_kwargs
        self.generate(8, 8, 0, **scene_kwargs)  # reject bad keyword arguments now, not in a worker

    def __len__(self) -> int:
        return self.length

    def scene(self, index: int) -> dict:
        if not 0 <= index < self.length:
            raise IndexError(f"index: expected 0 <= index < {self.length}, got {index}")
        return self.generate(self.height, self.width, [self.seed, index], **self.scene_kwargs)

    def __getitem__(self, index: int) -> dict:
        sample = _scene_tensors(self.scene(index))
        sample["name"] = f"{self.prefix}/{self.seed}/{index}"
        return sample

    def edge_view(self) -> "SyntheticEdges":
        """The same scenes as an edge dataset (left image + edges), for stage 1 of training."""
        return SyntheticEdges(self)


class SyntheticEdges(Dataset):
    """The left images and ground-truth object edges of a :class:`SyntheticStereo`: ``{"image", "edge", "name"}``."""

    def __init__(self, stereo: SyntheticStereo):
        self.stereo = stereo

    def __len__(self) -> int:
        return len(self.stereo)

    def __getitem__(self, index: int) -> dict:
        scene = self.stereo.scene(index)
        return {
            "image": torch.from_numpy(np.ascontiguousarray(scene["left"].transpose(2, 0, 1))),
            "edge": map_to_tensor(scene["edge"]),
            "name": f"{self.stereo.prefix}/{self.stereo.seed}/{index}",
        }
