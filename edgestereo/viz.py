"""Pictures: colour-mapped disparities, error maps and picture sheets (matplotlib)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _as_numpy(a) -> np.ndarray:
    if hasattr(a, "detach"):
        a = a.detach().cpu().numpy()
    a = np.asarray(a, dtype=np.float64)
    while a.ndim > 2 and a.shape[0] == 1:
        a = a[0]
    return a


def colorize(values, vmin: float | None = None, vmax: float | None = None, cmap: str = "magma"):
    """``[H, W]`` values -> ``uint8 [H, W, 3]``; non-finite pixels are black."""
    import matplotlib

    v = _as_numpy(values)
    finite = np.isfinite(v)
    lo = float(np.min(v[finite])) if vmin is None and finite.any() else (vmin or 0.0)
    hi = float(np.max(v[finite])) if vmax is None and finite.any() else (vmax or 1.0)
    scaled = np.clip((np.where(finite, v, lo) - lo) / max(hi - lo, 1e-12), 0, 1)
    rgb = matplotlib.colormaps[cmap](scaled)[..., :3]
    rgb[~finite] = 0
    return (rgb * 255 + 0.5).astype(np.uint8)


def image_to_uint8(image) -> np.ndarray:
    """``[3, H, W]`` (0..1 or 0..255) or ``[H, W, 3]`` -> ``uint8 [H, W, 3]``."""
    a = _as_numpy(image)
    if a.ndim == 3 and a.shape[0] == 3:
        a = a.transpose(1, 2, 0)
    if a.max(initial=0) <= 1.0:
        a = a * 255
    return np.clip(a + 0.5, 0, 255).astype(np.uint8)


def picture_sheet(path, left, gt, pred, edge=None, title: str = "", max_disp: float | None = None):
    """One PNG: left image, ground truth, prediction, edge map, error map.

    Disparities share one colour scale (the ground truth's range unless ``max_disp``);
    the error map is |pred - gt| over valid ground truth (0 to 5 px, brighter is worse).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure  # no pyplot, no backend switch: a notebook's state stays as it was

    gt_a, pred_a = _as_numpy(gt), _as_numpy(pred)
    valid = np.isfinite(gt_a) & (gt_a > 0)
    vmax = max_disp if max_disp is not None else (float(gt_a[valid].max()) if valid.any() else float(pred_a.max()))
    err = np.where(valid, np.abs(pred_a - np.where(valid, gt_a, 0)), np.nan)
    panels = [("left image", image_to_uint8(left)),
              ("ground truth", colorize(np.where(valid, gt_a, np.nan), 0, vmax)),
              ("prediction", colorize(pred_a, 0, vmax))]
    if edge is not None:
        panels.append(("edge map", colorize(edge, 0, 1, cmap="gray")))
    panels.append(("|error| (0-5 px)", colorize(err, 0, 5, cmap="inferno")))
    fig = Figure(figsize=(3.2 * len(panels), 3.2 * gt_a.shape[0] / gt_a.shape[1] + 0.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels))
    for ax, (name, img) in zip(np.atleast_1d(axes), panels):
        ax.imshow(img)
        ax.set_title(name, fontsize=9)
        ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return Path(path)
