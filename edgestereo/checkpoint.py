"""Checkpoint files: written atomically, checked on load.

A checkpoint is a ``torch.save`` of a dict with a format tag, the model configuration
(the keyword arguments of :class:`edgestereo.model.EdgeStereo`), the model weights and,
for training, whatever state ``--resume`` needs (optimizer, schedule, iteration, random
states). A truncated file or a file that is not an edgestereo checkpoint gives a
:class:`CheckpointError` naming the file; nothing is ever written over a file that is not
one of ours.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch

FORMAT = "edgestereo-checkpoint"
VERSION = 1


class CheckpointError(RuntimeError):
    """The file is missing, truncated, foreign, or of another model configuration."""


def is_checkpoint(path: str | os.PathLike) -> bool:
    try:
        load_checkpoint(path)
    except CheckpointError:
        return False
    return True


def save_checkpoint(path: str | os.PathLike, state: dict) -> Path:
    """Writes ``state`` (must hold "config" and "model") to ``path`` atomically.

    The data goes to a temporary file in the same folder, is flushed to disk, then
    renamed over ``path``: a crash mid-write leaves the previous checkpoint intact.
    Refuses to replace an existing file that is not an edgestereo checkpoint.
    """
    path = Path(path)
    for key in ("config", "model"):
        if key not in state:
            raise ValueError(f"state: expected a {key!r} entry, got keys {sorted(state)}")
    if path.exists() and not is_checkpoint(path):
        raise CheckpointError(f"{path}: exists and is not an edgestereo checkpoint; not overwriting it")
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT, "version": VERSION, **state}
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def load_checkpoint(path: str | os.PathLike, expected_config: dict | None = None) -> dict:
    """Reads a checkpoint written by :func:`save_checkpoint`.

    Args:
        path: the file.
        expected_config: if given, the checkpoint's model configuration must equal it.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        # weights_only: a checkpoint is data; never run code from a file.
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated zip, pickle garbage, a PNG renamed .pt, ...
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an edgestereo checkpoint (no {FORMAT!r} tag)")
    if state.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {state.get('version')}, expected {VERSION}")
    for key in ("config", "model"):
        if key not in state:
            raise CheckpointError(f"{path}: checkpoint has no {key!r} entry")
    if expected_config is not None:
        check_config(path, state["config"], expected_config)
    return state


def check_config(path, got: dict, expected: dict) -> None:
    """A clear error when a checkpoint was trained with another model configuration. Arguments a
    configuration does not name (a checkpoint older than them) count as their defaults."""
    from .model import full_config

    norm = lambda c: {k: (tuple(v) if isinstance(v, list) else v) for k, v in full_config(c).items()}  # noqa: E731
    a, b = norm(got), norm(expected)
    if a != b:
        diff = {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}
        details = ", ".join(f"{k}: checkpoint {x!r} vs requested {y!r}" for k, (x, y) in diff.items())
        raise CheckpointError(f"{path}: checkpoint of another model configuration ({details})")
