"""Surface textures for the layered scenes: natural photographs, or procedural noise.

Natural textures are photographs that ship inside scikit-image (``skimage.data``; the
``textures`` extra installs it). Only images whose docstring states a free licence are used
(:data:`NATURAL_IMAGES`, licences as stated there and in the README). The Motorcycle stereo
pair is deliberately not among them: it is a held-out real test pair.

Without scikit-image (or with ``source="procedural"``) the bank holds fractal value-noise
images instead, made from a fixed seed, so the scenes stay seeded and deterministic either way.

A :class:`Texture` maps a surface point ``(u, v)`` (left-image coordinates of a layer) to a
colour: ``p = A (u, v) + t`` in a photograph's pixel grid, bilinear interpolation, mirrored
at the image borders, then a colour transform ``M c + b``. Minifying maps (more than one
source pixel per scene pixel) read a 2x-downsampled pyramid level, so the texture stays
band-limited and the interpolation between scene pixels stays accurate.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

__all__ = ["NATURAL_IMAGES", "TextureBank", "Texture", "texture_bank", "natural_available"]

# skimage.data functions and the licence their docstring states (scikit-image 0.26).
NATURAL_IMAGES = {
    "astronaut": "public domain (NASA)",
    "brick": "CC0 (CC0Textures)",
    "camera": "CC0 (Lav Varshney)",
    "chelsea": "CC0 (Stefan van der Walt)",
    "clock": "public domain (Stefan van der Walt)",
    "coffee": "CC0 (Rachel Michetti)",
    "coins": "no known copyright restrictions",
    "cell": "CC0",
    "grass": "CC0 (CC0Textures)",
    "gravel": "CC0 (CC0Textures)",
    "hubble_deep_field": "public domain (NASA)",
    "immunohistochemistry": "no known copyright restrictions",
    "retina": "CC0 (Mikael Häggström)",
    "rocket": "public domain (SpaceX)",
    "text": "public domain",
}
SOURCES = ("auto", "natural", "procedural")
_LEVELS = 4  # pyramid levels: 1, 1/2, 1/4, 1/8


def natural_available() -> bool:
    try:
        import skimage.data  # noqa: F401
    except ImportError:
        return False
    return True


def _downsample(img: np.ndarray) -> np.ndarray:
    """2x2 box average (odd trailing row/column dropped)."""
    h, w = img.shape[0] // 2 * 2, img.shape[1] // 2 * 2
    img = img[:h, :w]
    return 0.25 * (img[0::2, 0::2] + img[1::2, 0::2] + img[0::2, 1::2] + img[1::2, 1::2])


def _pyramid(img: np.ndarray) -> list:
    levels = [np.ascontiguousarray(img, dtype=np.float32)]
    while len(levels) < _LEVELS and min(levels[-1].shape[:2]) >= 32:
        levels.append(_downsample(levels[-1]))
    return levels


def _value_noise(rng: np.random.Generator, size: int) -> np.ndarray:
    """A ``[size, size, 3]`` fractal value-noise image in [0, 1] (5 octaves, random colours)."""
    img = np.zeros((size, size, 3), np.float32)
    ys = np.arange(size, dtype=np.float64)
    amp_total = 0.0
    for octave in range(5):
        cell = size / (4 * 2 ** octave)
        amp = 0.6 ** octave
        n = int(np.ceil(size / cell)) + 2
        grid = rng.uniform(-1, 1, size=(n, n, 3)).astype(np.float32)
        c = ys / cell
        i = c.astype(np.int64)
        f = (c - i).astype(np.float32)
        rows = grid[i] * (1 - f)[:, None, None] + grid[i + 1] * f[:, None, None]  # [size, n, 3]
        img += amp * (rows[:, i] * (1 - f)[None, :, None] + rows[:, i + 1] * f[None, :, None])
        amp_total += amp
    img = img / amp_total
    lo, hi = img.min(axis=(0, 1)), img.max(axis=(0, 1))
    return (img - lo) / np.maximum(hi - lo, 1e-6)


@functools.lru_cache(maxsize=None)
def _natural_images() -> tuple:
    import skimage.data

    out = []
    for name in NATURAL_IMAGES:
        img = np.asarray(getattr(skimage.data, name)())
        img = img.astype(np.float32) / (255.0 if img.dtype == np.uint8 else max(float(img.max()), 1.0))
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        out.append((name, _pyramid(img[..., :3])))
    return tuple(out)


@functools.lru_cache(maxsize=None)
def _procedural_images(count: int = 12, size: int = 384) -> tuple:
    rng = np.random.default_rng(20240518)  # fixed: the fallback bank is the same everywhere
    return tuple((f"noise{i}", _pyramid(_value_noise(rng, size))) for i in range(count))


def _mirror(x: np.ndarray, n: int) -> np.ndarray:
    period = 2 * (n - 1)
    m = np.mod(x, period)
    return np.where(m > n - 1, period - m, m)


@dataclass
class Texture:
    """Colour at surface points ``(u, v)``: see the module docstring."""

    image: np.ndarray  # [h, w, 3] float32, one pyramid level
    matrix: np.ndarray  # [2, 2]: (u, v) -> (col, row) in ``image``
    offset: np.ndarray  # [2]
    color: np.ndarray  # [3, 3] colour transform
    bias: np.ndarray  # [3]
    name: str = ""

    def __call__(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Colours ``[N, 3]`` (float32, not clipped) at 1-D arrays of points."""
        h, w = self.image.shape[:2]
        # float32 is ample here (coordinates < 2^13 px: steps of 1e-3 px at worst) and halves the work.
        u, v = np.asarray(u, np.float32), np.asarray(v, np.float32)
        m, t = self.matrix.astype(np.float32), self.offset.astype(np.float32)
        col = m[0, 0] * u + m[0, 1] * v + t[0]
        row = m[1, 0] * u + m[1, 1] * v + t[1]
        # Mirror at the borders (period 2 (n - 1)): continuous, so no seams inside a surface.
        col = _mirror(col, w)
        row = _mirror(row, h)
        c0 = np.minimum(col.astype(np.int64), w - 2)
        r0 = np.minimum(row.astype(np.int64), h - 2)
        fc = (col - c0)[:, None]
        fr = (row - r0)[:, None]
        flat = self.image.reshape(-1, 3)
        i00 = r0 * w + c0
        a = flat[i00] + fc * (flat[i00 + 1] - flat[i00])
        b = flat[i00 + w] + fc * (flat[i00 + w + 1] - flat[i00 + w])
        rgb = a + fr * (b - a)
        return rgb @ self.color.T + self.bias


class TextureBank:
    """Images to texture surfaces with; :meth:`sample` draws one :class:`Texture`."""

    def __init__(self, source: str = "auto"):
        if source not in SOURCES:
            raise ValueError(f"textures: expected one of {SOURCES}, got {source!r}")
        if source == "natural" and not natural_available():
            raise ImportError("textures='natural' needs scikit-image (its skimage.data photographs): "
                              "pip install 'edgestereo[textures]', or use textures='procedural'")
        if source == "auto":
            source = "natural" if natural_available() else "procedural"
        self.source = source
        self.images = _natural_images() if source == "natural" else _procedural_images()
        self.means = {name: levels[-1].reshape(-1, 3).mean(axis=0) for name, levels in self.images}

    def __len__(self) -> int:
        return len(self.images)

    def sample(self, rng: np.random.Generator, zoom_range=(0.5, 3.0), contrast_range=(0.15, 1.2)) -> Texture:
        """A random texture: a random image, rotation, zoom (source pixels per scene pixel,
        log-uniform), anisotropy, colour mix and contrast."""
        name, levels = self.images[int(rng.integers(len(self.images)))]
        mean = self.means[name]
        zoom = float(np.exp(rng.uniform(np.log(zoom_range[0]), np.log(zoom_range[1]))))
        level = min(max(int(np.floor(np.log2(zoom))), 0), len(levels) - 1)
        scale = zoom / 2 ** level
        image = levels[level]
        angle = rng.uniform(0, 2 * np.pi)
        aniso = float(np.exp(rng.uniform(-0.25, 0.25)))
        c, s = np.cos(angle), np.sin(angle)
        matrix = scale * np.array([[c * aniso, -s / aniso], [s * aniso, c / aniso]])
        offset = rng.uniform(0, 1, size=2) * np.array(image.shape[1::-1], dtype=np.float64)
        # Colour: a random mix near the identity (tints grey images), a random contrast about
        # the image's mean level, a random brightness.
        mix = np.eye(3) + rng.normal(0, 0.15, size=(3, 3))
        mix /= np.maximum(mix.sum(axis=1, keepdims=True), 0.3)
        contrast = rng.uniform(*contrast_range)
        color = contrast * mix
        bias = rng.uniform(0.2, 0.8, size=3) - color @ mean
        return Texture(image, matrix, offset, color.astype(np.float32), bias.astype(np.float32), name)


@functools.lru_cache(maxsize=None)
def texture_bank(source: str = "auto") -> TextureBank:
    """The shared (cached) bank of a source."""
    return TextureBank(source)
