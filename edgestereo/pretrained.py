"""The weights that ship inside the package, and ``edgestereo.load_model()``.

``edgestereo/weights/small_layered.pt``: the ``small`` preset trained with
``configs/small_layered.yaml`` (three stages on layered natural-texture scenes, about an hour
on 2 CPU cores); ``small_layered.json`` beside it holds the training command, the wall time,
the machine and the validation figures. ``edgestereo predict`` and :func:`load_model` use it
when no checkpoint is given.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["DEFAULT_WEIGHTS", "default_checkpoint", "default_checkpoint_info", "load_model"]

WEIGHTS_DIR = Path(__file__).with_name("weights")
DEFAULT_WEIGHTS = "small_layered"


def default_checkpoint() -> Path:
    """The path of the shipped checkpoint (:data:`DEFAULT_WEIGHTS`); ``FileNotFoundError`` if
    this installation lacks it (a build that left out the package data)."""
    path = WEIGHTS_DIR / f"{DEFAULT_WEIGHTS}.pt"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: the shipped weights are missing from this installation; "
                                f"reinstall edgestereo, or pass a checkpoint of your own")
    return path


def default_checkpoint_info() -> dict:
    """What ``weights/<name>.json`` says about the shipped checkpoint (training command, figures)."""
    path = WEIGHTS_DIR / f"{DEFAULT_WEIGHTS}.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def load_model(checkpoint: "str | os.PathLike | None" = None, ops: str = "native"):
    """An :class:`~edgestereo.model.EdgeStereo` in eval mode with the weights of ``checkpoint``
    (a file written by ``edgestereo train``/``demo``), or the shipped weights when ``None``."""
    from .predict import load_model as _load

    model, _ = _load(os.fspath(default_checkpoint() if checkpoint is None else checkpoint), ops)
    return model
