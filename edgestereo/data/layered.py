"""Layered stereo scenes with natural textures, in the spirit of FlyingThings3D.

A scene is a stack of planar layers in *left-image coordinates* ``(u, v)``: a background
that covers everything, and objects in front of it (polygons, ellipses, blobs), each with

- a disparity plane ``d(u, v) = d0 + gx (u - cx) + gy (v - cy)``: fronto-parallel when
  ``gx = gy = 0``, slanted otherwise; the background is always a (possibly strongly) slanted
  plane, e.g. a floor whose disparity grows towards the bottom;
- a texture ``T(u, v)`` (:mod:`edgestereo.data.textures`): a rotated, zoomed, colour-mixed
  crop of a natural photograph (or procedural noise), a function of the surface point, so both
  views see the same surface.

Rendering is a z-buffer over the layers, the larger disparity (the nearer surface) winning,
in both views. The left pixel ``(x, y)`` shows the surface point ``(x, y)`` of the nearest
layer containing it. The right view is rendered at rows ``v = y + dy`` (``dy``: the vertical
misalignment) and shows, of each layer, the point with ``u - d(u, v) = xr``, i.e.
``u = (xr + d0 - gx cx + gy (v - cy)) / (1 - gx)``. Occlusions are therefore exact, and every
non-occluded left pixel satisfies ``left(x, y) = right(x - d(x, y), y)`` before the
photometric changes (up to the linear interpolation of the texture between right pixels, and
``dy``).

Then each view gets its own camera: Gaussian blur, a gain per channel, a gamma, additive
Gaussian noise, clipping to [0, 1] (:func:`photometric`); some scenes are monochrome (both views).

Outputs of :func:`make_layered_scene` (numpy, float32 unless said), as
:func:`edgestereo.data.synthetic.make_scene`: ``left``, ``right`` ``[H, W, 3]``,
``disparity`` (left view, dense), ``disparity_right``, ``edge`` (object boundaries of the left
view, 1 px, on the nearer side), ``noc`` (bool: left pixels visible in the right view),
``layers`` (int16 layer ids, 0 = background), plus ``camera``: the photometric draws of both
views and ``dy``.
"""
from __future__ import annotations


import numpy as np

from .synthetic import PlanarLayer, SyntheticStereo, _edges, _visible_in_right, render
from .textures import SOURCES, Texture, texture_bank

__all__ = ["make_layered_scene", "LayeredStereo", "photometric", "SHAPES"]

SHAPES = ("polygon", "ellipse", "blob")


class _Layer(PlanarLayer):
    """Polygons, ellipses and blobs. ``params``: blob ``[(k, amplitude, phase)]`` radial
    harmonics; polygon vertices ``[(angle, radius)]``."""

    def _inside_shape(self, pu, pv) -> np.ndarray:
        r2 = pu * pu + pv * pv
        if self.shape == "ellipse":
            return r2 <= 1.0
        phi = np.arctan2(pv, pu)
        if self.shape == "blob":
            radius = 1.0 + sum(a * np.cos(k * phi + p) for k, a, p in self.params)
            return r2 <= radius * radius
        # Star-shaped polygon: vertices at increasing angles; the boundary's radius along the
        # ray at phi is where the ray crosses the edge between the two vertices around phi.
        ang = np.array([a for a, _ in self.params])
        rad = np.array([r for _, r in self.params])
        px, py = rad * np.cos(ang), rad * np.sin(ang)
        phi = np.mod(phi - ang[0], 2 * np.pi) + ang[0]
        j = np.searchsorted(ang, phi, side="right") - 1  # edge j: vertex j -> j + 1 (cyclic)
        k = (j + 1) % len(ang)
        ex, ey = px[k] - px[j], py[k] - py[j]
        cross_pp = px[j] * py[k] - py[j] * px[k]
        cross_de = np.cos(phi) * ey - np.sin(phi) * ex
        boundary = cross_pp / np.where(np.abs(cross_de) < 1e-12, 1e-12, cross_de)
        return r2 <= boundary * boundary


def _shape_params(rng, shape):
    if shape == "blob":
        return [(k, rng.uniform(-0.18, 0.18), rng.uniform(0, 2 * np.pi)) for k in (2, 3, 4, 5)]
    if shape == "polygon":
        n = int(rng.integers(3, 9))
        gaps = rng.uniform(0.5, 1.5, size=n)
        ang = np.cumsum(gaps) / gaps.sum() * 2 * np.pi
        ang = ang - ang[0] - np.pi  # in [-pi, pi)
        rad = rng.uniform(0.55, 1.0, size=n) if n > 3 else np.ones(n)
        return list(zip(ang.tolist(), rad.tolist()))
    return []


def _make_layers(rng, height, width, num_objects, disparity_range, slant_prob, max_slope, shapes, bank,
                 size_range):
    dmin, dmax = disparity_range
    # This scene's nearest disparity: anywhere from 40 % of the range to its top, so that small
    # disparities are common while the whole range is covered.
    top = dmin + (dmax - dmin) * rng.uniform(0.4, 1.0)
    bg_hi = dmin + (top - dmin) * rng.uniform(0.15, 0.5)  # background disparities in [dmin, bg_hi]
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0

    # Background: a plane whose values over the image (and the margin the right view sees) stay
    # in [dmin, bg_hi]; often strongly slanted vertically (a floor, a road), sometimes sideways.
    span = bg_hi - dmin
    gy = rng.uniform(0.2, 1.0) * span / height * rng.choice([-1.0, 1.0]) if rng.random() < 0.6 else 0.0
    gx = rng.uniform(-1, 1) * 0.5 * (span - abs(gy) * height) / width if rng.random() < slant_prob else 0.0
    half = abs(gx) * (cx + bg_hi + 2) + abs(gy) * cy
    d0 = rng.uniform(dmin + half, max(bg_hi - half, dmin + half))
    layers = [_Layer(d0, gx, gy, cx, cy, bank.sample(rng))]

    n = int(rng.integers(num_objects[0], num_objects[1] + 1))
    small = min(height, width)
    fg_lo = bg_hi + 0.05 * (dmax - dmin)
    for _ in range(n):
        shape = shapes[int(rng.integers(len(shapes)))]
        rx = rng.uniform(*size_range) * small
        ry = rx * float(np.exp(rng.uniform(-1.0, 1.0)))  # elongated objects too
        ocx, ocy = rng.uniform(-0.1, 1.1) * width, rng.uniform(-0.1, 1.1) * height
        d0 = rng.uniform(min(fg_lo, top), top)
        extent = 1.6 * max(rx, ry)
        ogx = ogy = 0.0
        if rng.random() < slant_prob:
            ogx, ogy = rng.uniform(-max_slope, max_slope, size=2)
            room = max(min(d0 - fg_lo, dmax - d0), 0.0)  # stay inside [fg_lo, dmax] over the extent
            spread = extent * (abs(ogx) + abs(ogy))
            if spread > room:
                ogx, ogy = ogx * room / spread, ogy * room / spread
        layers.append(_Layer(d0, ogx, ogy, ocx, ocy, bank.sample(rng, (1.0, 4.0)), shape, rx, ry, rng.uniform(0, np.pi),
                             _shape_params(rng, shape), extent))
    return layers


def _render(layers, height: int, width: int, view: str, dy: float = 0.0):
    """:func:`edgestereo.data.synthetic.render`, clipped to [0, 1] (the texture bank's crops
    are colour-mixed)."""
    image, disparity, ids = render(layers, height, width, view, dy)
    return np.clip(image, 0.0, 1.0), disparity, ids


def _blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian blur, borders replicated."""
    if sigma <= 0.05:
        return image
    r = max(int(np.ceil(3 * sigma)), 1)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k = (k / k.sum()).astype(np.float32)
    out = image
    for axis in (0, 1):
        pad = [(0, 0)] * 3
        pad[axis] = (r, r)
        p = np.pad(out, pad, mode="edge")
        n = out.shape[axis]
        acc = np.zeros_like(out)
        for i, w in enumerate(k):
            acc += w * (p[i:i + n] if axis == 0 else p[:, i:i + n])
        out = acc
    return out


def photometric(image: np.ndarray, camera: dict, rng: np.random.Generator) -> np.ndarray:
    """One view's camera: blur, gain per channel, gamma, additive noise, clip to [0, 1]."""
    out = _blur(image, camera["blur"]) * np.asarray(camera["gain"], np.float32)
    out = np.clip(out, 0.0, 1.0) ** np.float32(camera["gamma"])
    if camera["noise"] > 0:
        out = out + rng.normal(0.0, camera["noise"], size=out.shape).astype(np.float32)
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def _camera(rng, gain, gamma, noise, blur) -> dict:
    g = rng.uniform(*gain)
    return {"gain": (g * rng.uniform(0.95, 1.05, size=3)).tolist(), "gamma": float(np.exp(rng.uniform(*np.log(gamma)))),
            "noise": float(rng.uniform(*noise)), "blur": float(rng.uniform(*blur))}


def _pair_arg(name, value, lo_ok=0.0):
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a pair (lo, hi), got {value!r}") from None
    if not (lo_ok <= lo <= hi):
        raise ValueError(f"{name}: expected {lo_ok} <= lo <= hi, got {value!r}")
    return lo, hi


def make_layered_scene(
    height: int = 256,
    width: int = 512,
    seed=0,
    num_objects=(5, 12),
    disparity_range=(0.5, 96.0),
    slant_prob: float = 0.5,
    max_slope: float = 0.2,
    shapes=SHAPES,
    size_range=(0.06, 0.3),
    textures: str = "auto",
    photometric_changes: bool = True,
    gain=(0.8, 1.2),
    gamma=(0.8, 1.25),
    noise=(0.0, 0.02),
    blur=(0.0, 1.0),
    max_vertical_shift: float = 0.5,
    gray_prob: float = 0.2,
) -> dict:
    """Render one scene; the same ``seed`` (int, sequence of ints or ``np.random.Generator``),
    arguments and texture source give the same scene (see the module docstring).

    ``num_objects``: inclusive range of the object count. ``disparity_range``: ``(dmin, dmax)``
    in pixels; each scene's nearest surface lies between 40 % and all of the range.
    ``slant_prob``: the probability that a layer is slanted (objects up to ``max_slope`` px/px).
    ``shapes``: object shapes to draw from. ``size_range``: object radii as fractions of the
    smaller image side. ``textures``: ``"natural"`` (scikit-image photographs),
    ``"procedural"`` (noise) or ``"auto"`` (natural if scikit-image is installed).
    ``photometric_changes=False``: no camera effects (with ``max_vertical_shift=0`` too, the views
    agree exactly, up to the texture interpolation). ``gain``, ``gamma`` (per view), ``noise``
    (standard deviation, [0, 1] units), ``blur`` (Gaussian sigma in px): ranges drawn per view;
    ``max_vertical_shift``: the right view's rows are offset by ``dy ~ U(-m, m)`` px.
    ``gray_prob``: the probability that both cameras are monochrome (many stereo cameras are).
    """
    for name, v in (("height", height), ("width", width)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 2:
            raise ValueError(f"{name}: expected an int >= 2, got {v!r}")
    lo, hi = num_objects
    if not (isinstance(lo, (int, np.integer)) and isinstance(hi, (int, np.integer)) and 0 <= lo <= hi):
        raise ValueError(f"num_objects: expected (lo, hi) ints with 0 <= lo <= hi, got {num_objects!r}")
    dmin, dmax = _pair_arg("disparity_range", disparity_range)
    if not dmin < dmax:
        raise ValueError(f"disparity_range: expected lo < hi, got {disparity_range!r}")
    if not 0.0 <= slant_prob <= 1.0:
        raise ValueError(f"slant_prob: expected a probability in [0, 1], got {slant_prob}")
    if not 0.0 <= max_slope < 0.5:
        raise ValueError(f"max_slope: expected 0 <= max_slope < 0.5 (px per px), got {max_slope}")
    shapes = tuple(shapes)
    if not shapes or any(s not in SHAPES for s in shapes):
        raise ValueError(f"shapes: expected a non-empty subset of {SHAPES}, got {shapes!r}")
    size_range = _pair_arg("size_range", size_range)
    if not 0.0 < size_range[0]:
        raise ValueError(f"size_range: expected 0 < lo <= hi, got {size_range!r}")
    if textures not in SOURCES:
        raise ValueError(f"textures: expected one of {SOURCES}, got {textures!r}")
    gain, gamma = _pair_arg("gain", gain), _pair_arg("gamma", gamma)
    noise, blur = _pair_arg("noise", noise), _pair_arg("blur", blur)
    if gain[0] <= 0 or gamma[0] <= 0:
        raise ValueError(f"gain, gamma: expected positive ranges, got {gain!r}, {gamma!r}")
    if not 0.0 <= gray_prob <= 1.0:
        raise ValueError(f"gray_prob: expected a probability in [0, 1], got {gray_prob}")
    if not 0.0 <= max_vertical_shift <= 2.0:
        raise ValueError(f"max_vertical_shift: expected 0 <= shift <= 2 px, got {max_vertical_shift}")
    bank = texture_bank(textures)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    height, width = int(height), int(width)
    layers = _make_layers(rng, height, width, (int(lo), int(hi)), (dmin, dmax), slant_prob, max_slope, shapes,
                          bank, size_range)
    # Camera draws come after the scene's, so switching them off leaves the geometry unchanged.
    cams = [_camera(rng, gain, gamma, noise, blur) for _ in range(2)]
    dy = float(rng.uniform(-max_vertical_shift, max_vertical_shift))
    gray = bool(rng.random() < gray_prob)
    left, disparity, ids = _render(layers, height, width, "left")
    right, disparity_right, right_ids = _render(layers, height, width, "right", dy)
    if gray:  # a monochrome camera pair: luminance in all three channels
        luma = np.array([0.299, 0.587, 0.114], np.float32)
        left, right = (np.repeat((v @ luma)[..., None], 3, axis=2) for v in (left, right))
    if photometric_changes:
        left, right = photometric(left, cams[0], rng), photometric(right, cams[1], rng)
    return {
        "left": left,
        "right": right,
        "disparity": disparity,
        "disparity_right": disparity_right,
        "edge": _edges(disparity, ids).astype(np.float32),
        "noc": _visible_in_right(disparity, ids, right_ids),
        "layers": ids,
        "camera": {"left": cams[0] if photometric_changes else None, "right": cams[1] if photometric_changes else None,
                   "dy": dy, "gray": gray, "textures": bank.source},
    }


class LayeredStereo(SyntheticStereo):
    """``length`` layered natural-texture scenes (sample keys: :mod:`edgestereo.data.base`).

    Item ``i`` is the scene of seed ``(seed, i)``: the same at every access, in every worker.
    Extra keyword arguments go to :func:`make_layered_scene`; ``edge_view()`` gives the left
    images and object edges (training stage 1).
    """

    generate = staticmethod(make_layered_scene)
    prefix = "layered"

    def __init__(self, length: int, height: int = 256, width: int = 512, seed: int = 0, **scene_kwargs):
        super().__init__(length, height, width, seed, **scene_kwargs)
