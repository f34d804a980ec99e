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
    from .api import load_model as _load

    return _load(checkpoint, ops)


def export_weights(run_dir, name: str = DEFAULT_WEIGHTS, weights_dir=None, **info) -> Path:
    """Writes ``<weights_dir>/<name>.pt`` from a training run's ``checkpoint.pt``: the model
    configuration, the weights and the training config, without the optimizer state (a few MB),
    and ``<name>.json`` with ``info`` plus the run's validation figures (``summary.json``).

    ``python -m edgestereo.pretrained RUN_DIR [key=value ...]`` does the same from a shell.
    """
    from .checkpoint import load_checkpoint, save_checkpoint

    run_dir = Path(run_dir)
    state = load_checkpoint(run_dir / "checkpoint.pt")
    if not state.get("stage_done") or state.get("stage") != 3:
        raise ValueError(f"{run_dir}: the run has not finished its three stages (at stage {state.get('stage')})")
    out = Path(weights_dir) if weights_dir is not None else WEIGHTS_DIR
    path = save_checkpoint(out / f"{name}.pt", {"config": state["config"], "model": state["model"],
                                                "train_config": state["train_config"]})
    summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").is_file() else {}
    validation = {str(k): {m: v.get(m) for m in ("val_epe", "val_d3", "val_bad1", "const_epe", "edge_ods",
                                                    "edge_ois", "iterations", "seconds") if m in v}
                  for k, v in summary.get("stages", {}).items()}
    (out / f"{name}.json").write_text(json.dumps({**info, "validation": validation,
                                                  "wall_seconds": summary.get("wall_seconds")}, indent=1) + "\n")
    return path


if __name__ == "__main__":
    import sys

    args = sys.argv[1:]
    if not args:
        sys.exit("usage: python -m edgestereo.pretrained RUN_DIR [key=value ...]")
    extra = dict(a.split("=", 1) for a in args[1:])
    print(export_weights(args[0], **extra))
