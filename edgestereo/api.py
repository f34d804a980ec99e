"""The Python API: :func:`load_model` and :func:`predict` (exported as ``edgestereo.load_model``
and ``edgestereo.predict``)::

    import edgestereo
    model = edgestereo.load_model("demo_output/checkpoint.pt")   # None: the shipped weights
    out = edgestereo.predict(model, left, right)                 # numpy, torch or PIL images
    out["disparity"]                                             # [H, W] (or [B, H, W]) in pixels

The outputs are at the input's size: the disparity as the network computes it (in pixels of
the input), the edge map brought from the network's 1/2 scale to the input's size on the
network's own pixel grid (:func:`outputs_at_input_size`, the one resize that ``predict``,
``evaluate``, the demo and training validation all use).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from .checkpoint import CheckpointError, load_checkpoint

__all__ = ["load_model", "predict", "default_checkpoint", "shipped_checkpoint", "load_checkpoint_model", "outputs_at_input_size",
           "disparity_range", "to_batch"]

EDGE_SCALE = 2  # the edge map is at 1/2 of the input (edgestereo.model.EdgeStereo.forward)


def default_checkpoint() -> Path:
    """The checkpoint that ships with the package (used when none is given): see
    :mod:`edgestereo.pretrained`; ``FileNotFoundError`` when this installation lacks it."""
    from .pretrained import default_checkpoint as shipped

    return shipped()


def shipped_checkpoint(command: str) -> Path:
    """``default_checkpoint()`` for a command run without ``--checkpoint``: says so on stderr
    (with what the weights are), or exits with a message naming the missing file."""
    import sys

    from .pretrained import default_checkpoint_info

    try:
        path = default_checkpoint()
    except FileNotFoundError as exc:
        raise SystemExit(f"{command}: no --checkpoint given and {exc}") from None
    about = default_checkpoint_info().get("summary", "")
    print(f"{command}: no --checkpoint given: using the shipped weights {path}" + (f" ({about})" if about else ""),
          file=sys.stderr)
    return path


def load_checkpoint_model(path, ops: str = "native"):
    """``(model in eval mode, checkpoint dict)`` of a checkpoint file (``None``: the shipped one)."""
    from .model import EdgeStereo

    path = default_checkpoint() if path is None else Path(os.fspath(path))
    state = load_checkpoint(path)
    try:
        model = EdgeStereo(**state["config"], ops=ops)
        model.load_state_dict(state["model"])
    except (TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: does not match the model it describes ({exc})") from None
    return model.eval(), state


def load_model(path=None, ops: str = "native"):
    """The :class:`~edgestereo.model.EdgeStereo` of a checkpoint written by ``edgestereo train`` or
    ``edgestereo demo`` (``None``: the weights that ship with the package), in eval mode.

    Args:
        path: the checkpoint file, or ``None``.
        ops: ``"native"`` (our CPU kernels) or ``"reference"`` (the pure-torch ops).

    Raises :class:`~edgestereo.checkpoint.CheckpointError` for a file that is missing, truncated,
    foreign or whose weights do not fit its configuration.
    """
    return load_checkpoint_model(path, ops)[0]


def disparity_range(model_config: dict) -> float:
    """The largest disparity the network can output at the input's resolution, in pixels: its
    correlation runs at 1/2 resolution over ``0..max_disp``, so twice that (the colour range)."""
    return 2.0 * float(model_config.get("max_disp", 96))


def outputs_at_input_size(out: dict, size: tuple[int, int]) -> dict:
    """The network's outputs at the input size: ``{"disparity": Tensor[B, 1, H, W], "edge":
    Tensor[B, 1, H, W] in [0, 1] or None}``. The edge map is upsampled from 1/2 on the network's
    grid (the resize its residual pyramid and the training losses use), never with
    ``F.interpolate``'s half-pixel grid."""
    from .losses import resize_to_scale

    edge = out.get("edge")
    if edge is not None:
        edge = resize_to_scale(edge, EDGE_SCALE, 1, tuple(size)).clamp(0, 1)
    return {"disparity": out["disparity"], "edge": edge}


# ----------------------------------------------------------------------------- inputs


def _pil_to_numpy(image) -> np.ndarray:
    return np.asarray(image.convert("RGB"))


def _is_pil(x) -> bool:
    return type(x).__module__.startswith("PIL.")


def _float_range_check(name: str, t: torch.Tensor) -> None:
    if t.numel() == 0:
        return
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"{name}: the image holds NaN or infinite values")
    lo, hi = float(t.min()), float(t.max())
    if lo < 0 or hi > 1:
        raise ValueError(f"{name}: a float image must hold values in [0, 1], got {lo:g}..{hi:g} "
                         f"(divide 8-bit values by 255, or pass uint8; the network normalises itself)")


def to_batch(image, name: str = "image") -> tuple[torch.Tensor, bool]:
    """An image or a batch of images -> ``(float32 Tensor[B, 3, H, W] in [0, 1], was_batched)``.

    numpy and PIL images are channels-last (``[H, W]``, ``[H, W, C]``, batches ``[B, H, W, C]``),
    torch tensors channels-first (``[H, W]``, ``[C, H, W]``, ``[B, C, H, W]``), with C = 1 (grey,
    replicated), 3 (RGB) or 4 (RGBA, alpha dropped); uint8 values are 0..255, float values 0..1.
    """
    if _is_pil(image):
        image = _pil_to_numpy(image)
    if isinstance(image, np.ndarray):
        if image.ndim not in (2, 3, 4):
            raise ValueError(f"{name}: expected a numpy image [H, W], [H, W, C] or a batch [B, H, W, C], "
                             f"got shape {image.shape}")
        batched = image.ndim == 4
        a = image[..., None] if image.ndim == 2 else image
        a = a if batched else a[None]
        t = torch.from_numpy(np.require(a, requirements=["C", "W"])).permute(0, 3, 1, 2)  # PIL's arrays are read-only
        layout = "[H, W, C] (numpy is channels-last)"
    elif isinstance(image, torch.Tensor):
        if image.dim() not in (2, 3, 4):
            raise ValueError(f"{name}: expected a tensor [H, W], [C, H, W] or a batch [B, C, H, W], "
                             f"got shape {tuple(image.shape)}")
        batched = image.dim() == 4
        t = image[None] if image.dim() == 2 else image
        t = t if batched else t[None]
        layout = "[C, H, W] (tensors are channels-first)"
    else:
        raise TypeError(f"{name}: expected a numpy array, a torch tensor or a PIL image, got {type(image).__name__}")
    if t.shape[1] not in (1, 3, 4):
        raise ValueError(f"{name}: expected 1, 3 or 4 channels in {layout}, got shape {tuple(image.shape)}")
    if t.shape[-2] == 0 or t.shape[-1] == 0 or t.shape[0] == 0:
        raise ValueError(f"{name}: expected a non-empty image, got shape {tuple(image.shape)}")
    if t.dtype == torch.uint8:
        t = t.float() / 255.0
    elif t.is_floating_point():
        _float_range_check(name, t)
        t = t.float()
    else:
        raise TypeError(f"{name}: expected uint8 (0..255) or float (0..1) values, got {t.dtype}")
    if t.shape[1] == 1:
        t = t.expand(-1, 3, -1, -1)
    return t[:, :3].contiguous(), batched


# ----------------------------------------------------------------------------- predict


def predict(model, left, right) -> dict:
    """Disparity (and edge map) of stereo pairs with ``model`` (any :class:`~edgestereo.model.EdgeStereo`).

    Args:
        model: e.g. from :func:`load_model`; run in eval mode (its mode is restored after).
        left, right: one rectified pair or a batch of pairs of one size, any size: numpy arrays
            (uint8 0..255 or float 0..1, ``[H, W, 3]``, grey ``[H, W]``, batch ``[B, H, W, 3]``),
            PIL images, or torch tensors (``[3, H, W]``, batch ``[B, 3, H, W]``); see :func:`to_batch`.

    Returns ``{"disparity": ..., "edge": ...}``: the left-view disparity in pixels and the edge
    probability in [0, 1] (absent without an edge branch), each ``[H, W]`` for one pair and
    ``[B, H, W]`` for a batch; float32 torch tensors on the input's device for tensor input,
    float32 numpy arrays otherwise.
    """
    l, batched = to_batch(left, "left")
    r, r_batched = to_batch(right, "right")
    if l.shape != r.shape or batched != r_batched:
        raise ValueError(f"right: expected the shape of left {tuple(l.shape)}, got {tuple(r.shape)} "
                         f"(a stereo pair has one size)")
    param = next(model.parameters(), None)
    device = param.device if param is not None else torch.device("cpu")
    modes = {m: m.training for m in model.modules()}
    model.eval()
    try:
        with torch.no_grad():
            out = outputs_at_input_size(model(l.to(device), r.to(device)), l.shape[-2:])
    finally:
        for m, training in modes.items():
            m.training = training
    as_tensor = isinstance(left, torch.Tensor)
    result = {}
    for key in ("disparity", "edge"):
        v = out[key]
        if v is None:
            continue
        v = v[:, 0] if batched else v[0, 0]
        result[key] = v.to(left.device) if as_tensor else v.cpu().numpy()
    return result
