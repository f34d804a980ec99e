"""Training configuration: YAML files over the paper's defaults, with ``--set key=value`` overrides.

``load_config(path_or_name="tiny_synthetic", overrides=())`` reads a YAML file (a path, or the
name of a file in ``edgestereo/configs/``: ``paper``, ``tiny_synthetic``), merges it over
:data:`DEFAULTS` and applies the overrides in order, e.g.
``["stage2.lr=0.01", "data.crop=[64,128]"]`` (values are parsed as YAML, so lists, ``null``,
``true`` and numbers work; ``1e-4`` is read as a number too). Every key is checked: an unknown
key, a value of the wrong type or out of range is an error naming the key
(:mod:`edgestereo.config_checks`).

Sections (see ``configs/paper.yaml`` for every key with a comment):

- ``seed``: seeds the model initialisation, the data order and the augmentation;
- ``model``: ``preset`` ("full", "tiny" or "small") and overrides of its keyword arguments
  (``pyramid``, ``max_disp``, ``use_edge``, ``width``, ``blocks``, ``embed_edge``, ``stem``,
  ``input_norm``, ``head_relu``, ``corr_norm``, ``coarse_prior``; ``null`` = the preset's, or the ``--init-from`` checkpoint's) and
  ``pretrained_stem`` (an ImageNet ResNet-50 file);
- ``data``: ``stereo`` (stages 2 and 3), ``edge`` (stage 1) and ``val`` datasets, each
  ``{name: ..., <keyword arguments of the dataset class>}``, replaced as a whole by a file
  (not merged key by key: another dataset has other arguments); augmentation (``crop``,
  ``scale_range``, ``color_shift`` in 0-255 units, ``contrast_range``); ``workers``;
  ``constant_pairs`` (training pairs averaged for the constant-prediction baseline);
- ``loss``: the weights of :class:`edgestereo.losses.DisparityLoss` and
  :class:`edgestereo.losses.EdgeLoss`, and ``volume_weight``/``volume_temperature`` of
  :class:`edgestereo.losses.VolumeLoss` [ours; weight 0, off, in the paper's recipe];
- ``stage1``, ``stage2``, ``stage3``: ``iterations``, ``batch_size`` (the global batch, over
  all processes), ``optimizer`` (``sgd``, the paper's, or ``adamw``), ``lr``, ``momentum`` (Adam's
  beta1), ``weight_decay``, ``schedule`` (``poly`` with ``power``, or ``step`` with ``step_size``
  and ``gamma``), ``clip_grad_norm`` (``null`` = no clipping, the paper's SGD; else the global
  gradient norm is clipped), ``max_seconds`` (a wall-clock cap; ``null`` = none), ``crop``
  (``null`` = ``data.crop``), ``random_scale`` and ``photometric`` (the augmentation),
  ``freeze_stem`` (``auto``: frozen once it holds trained weights, as the paper's ImageNet stem
  is in all three stages; ``true`` / ``false``); ``stage1`` also ``pad``, ``stage3``
  ``edge_loss_weight``;
- ``train``: ``micro_batches`` per process, ``log_every``, ``checkpoint_every`` (iterations),
  ``threads`` (torch intra-op threads per process; ``null`` = torch's default),
  ``zero_init_residual`` (start each residual-pyramid step as the identity), ``constant_init_coarse``
  (start the decoder's regression conv as the constant prediction; both in :mod:`edgestereo.train`),
  ``tensorboard`` (also log to ``OUTPUT/tensorboard``; needs the ``tensorboard`` package),
  ``init_from`` (fine-tuning: the weights of a checkpoint, ``--init-from``);
- ``val``: ``batch_size``, ``max_pairs`` (the first N pairs; ``null`` = all), ``edge_thresholds``
  (for ODS/OIS), ``gt_range``, ``every`` (also validate every N iterations of a stage; 0 = only at
  the end of each stage). ``data.val``'s defaults are the protocol ``edgestereo evaluate`` uses
  (:mod:`edgestereo.protocol`), so both give one checkpoint the same numbers.
"""
from __future__ import annotations

import copy
import difflib
import os
from pathlib import Path

import yaml

from .protocol import EDGE_THRESHOLDS, FLYINGTHINGS3D

__all__ = ["DEFAULTS", "CONFIG_DIR", "ConfigError", "load_config", "apply_override", "model_config",
           "config_names", "dump_config", "validate", "diff_configs"]

CONFIG_DIR = Path(__file__).with_name("configs")


class ConfigError(ValueError):
    """A config file or override that cannot be used (the message names the key)."""


def _stage(iterations, batch_size, lr, weight_decay, **extra):
    return {"iterations": iterations, "batch_size": batch_size, "optimizer": "sgd", "lr": lr, "momentum": 0.9,
            "weight_decay": weight_decay, "schedule": "poly", "power": 0.9, "step_size": 10000, "gamma": 0.1,
            "clip_grad_norm": None, "max_seconds": None, "crop": None, "random_scale": True, "photometric": True,
            "freeze_stem": "auto", **extra}


# The paper's recipe ("Implementation Details"); configs/paper.yaml is this dict with every
# value's provenance, [paper] or [ours], in a comment.
DEFAULTS: dict = {
    "seed": 0,
    "model": {"preset": "full", "pyramid": None, "max_disp": None, "use_edge": None, "width": None,
              "blocks": None, "embed_edge": None, "stem": None, "input_norm": None, "head_relu": None, "corr_norm": None, "coarse_prior": None,
              "pretrained_stem": None},
    "data": {
        "stereo": {"name": "flyingthings3d", "root": None, "split": "train", "pass_name": "clean"},
        "edge": {"name": "mix", "parts": {
            "multicue": {"root": None, "kind": "edges", "rotations": [0, 90, 180, 270], "flip": True},
            "pascal_context": {"root": None, "rotations": [0], "flip": True}}},
        "val": {"name": "flyingthings3d", "root": None, **FLYINGTHINGS3D},  # the protocol evaluate uses
        "crop": [321, 513],
        "scale_range": [0.5, 2.0],
        "color_shift": 20.0,
        "contrast_range": [0.8, 1.2],
        "workers": 2,
        "constant_pairs": 64,
    },
    "loss": {
        "weights_r": [0.6, 0.8, 1.0],
        "weights_sm": [0.06, 0.08, 0.1],
        "beta": 2.0,
        "smoothness": "edge_aware",
        "charbonnier_alpha": 0.45,
        "charbonnier_eps": 0.001,
        "second_order_beta": 1.0,
        "edge_eta": 0.5,
        "edge_lambda": 1.1,
        "edge_side_weight": 1.0,
        "edge_fuse_weight": 1.0,
        "volume_weight": 0.0,
        "volume_temperature": 10.0,
    },
    "stage1": _stage(40000, 16, 0.01, 0.0002, schedule="step", crop=[513, 513], random_scale=False,
                     photometric=False, pad=True),
    "stage2": _stage(200000, 16, 0.01, 0.0001),
    "stage3": _stage(200000, 16, 0.002, 0.0001, edge_loss_weight=1.0),
    "train": {"micro_batches": 8, "log_every": 20, "checkpoint_every": 1000, "threads": None,
              "zero_init_residual": False, "constant_init_coarse": False, "tensorboard": False, "init_from": None},
    "val": {"batch_size": 1, "max_pairs": None, "edge_thresholds": EDGE_THRESHOLDS, "gt_range": None, "every": 0},
}

# Sections replaced as a whole by a file (their keys are a dataset's keyword arguments).
OPEN_SECTIONS = ("data.stereo", "data.edge", "data.val")
MODEL_PRESETS = ("full", "tiny", "small")
OPTIMIZERS = ("sgd", "adamw")
MODEL_KEYS = ("pyramid", "max_disp", "use_edge", "width", "blocks", "embed_edge", "stem", "input_norm", "head_relu",
              "corr_norm", "coarse_prior")


def config_names() -> list[str]:
    """The names of the config files that ship with the package (``ablations/...`` included)."""
    return sorted(p.relative_to(CONFIG_DIR).with_suffix("").as_posix() for p in CONFIG_DIR.rglob("*.yaml"))


def _resolve_path(path_or_name) -> Path:
    p = Path(os.fspath(path_or_name))
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ConfigError(f"config: {p}: no such file")
        return p
    named = CONFIG_DIR / f"{p.as_posix()}.yaml"
    if not named.is_file():
        raise ConfigError(f"config: {path_or_name!r} is neither a file nor one of the shipped configs "
                          f"{config_names()}")
    return named


def _parse_scalar(text: str):
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"cannot parse value {text!r} as YAML ({e})") from None
    return _numberish(value)


def _numberish(value):
    """YAML 1.1 reads ``1e-4`` (no dot) as a string: accept it as the number it is."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _known(path: str, keys) -> str:
    close = difflib.get_close_matches(path.rsplit(".", 1)[-1], list(keys), n=3)
    return f" (did you mean {', '.join(close)}?)" if close else f" (known: {', '.join(sorted(keys))})"


def _merge(base: dict, update: dict, prefix: str = "") -> None:
    if not isinstance(update, dict):
        raise ConfigError(f"{prefix or 'config'}: expected a mapping, got {type(update).__name__}")
    for key, value in update.items():
        path = f"{prefix}{key}"
        if key not in base:
            raise ConfigError(f"config: unknown key {path!r}{_known(path, base)}")
        if path in OPEN_SECTIONS:
            if not isinstance(value, dict) or "name" not in value:
                raise ConfigError(f"{path}: expected a mapping with a 'name' (the dataset), got {value!r}")
            base[key] = dict(value)
        elif isinstance(base[key], dict):
            _merge(base[key], value, path + ".")
        else:
            base[key] = _numberish(value)


def apply_override(config: dict, override: str) -> None:
    """Applies one ``dotted.key=value`` override to ``config`` in place."""
    if "=" not in override:
        raise ConfigError(f"--set {override!r}: expected KEY=VALUE, e.g. stage2.lr=0.01")
    path, text = override.split("=", 1)
    path = path.strip()
    keys = path.split(".")
    node = config
    for i, key in enumerate(keys[:-1]):
        sub = ".".join(keys[: i + 1])
        if not isinstance(node, dict) or key not in node:
            raise ConfigError(f"--set {path}: unknown key {sub!r}{_known(sub, node if isinstance(node, dict) else {})}")
        node = node[key]
    last = keys[-1]
    parent = ".".join(keys[:-1])
    if not isinstance(node, dict):
        raise ConfigError(f"--set {path}: {parent!r} is not a section")
    value = _parse_scalar(text)
    if path in OPEN_SECTIONS:
        if not isinstance(value, dict) or "name" not in value:
            raise ConfigError(f"--set {path}: expected a mapping with a 'name', e.g. {{name: synthetic, length: 8}}")
        node[last] = value
    elif parent in OPEN_SECTIONS:
        node[last] = value  # any keyword argument of the dataset
    elif last not in node:
        raise ConfigError(f"--set {path}: unknown key{_known(path, node)}")
    elif isinstance(node[last], dict):
        if not isinstance(value, dict):
            raise ConfigError(f"--set {path}: is a section; set one of its keys {sorted(node[last])}")
        _merge(node[last], value, path + ".")
    else:
        node[last] = value


def _check_type(path: str, value, default):
    """``value`` made to the type of ``default`` (int -> float allowed); None when default is None."""
    if default is None or value is None:
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    if isinstance(default, list):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise ConfigError(f"{path}: expected a list of {len(default)} values, got {value!r}")
        return [_check_type(f"{path}[{i}]", v, d) for i, (v, d) in enumerate(zip(value, default))]
    return value


def validate(config: dict) -> dict:
    """Checks the type and range of every key in place (ints made floats where a number is
    expected; see :mod:`edgestereo.config_checks`) and the keys that exclude each other; returns
    ``config``."""
    from .config_checks import check_all

    check_all(config, DEFAULTS, _check_type)
    if config["model"]["pretrained_stem"] is not None and config["train"]["init_from"] is not None:
        raise ConfigError("model.pretrained_stem: train.init_from (--init-from) replaces every weight, the "
                          "ImageNet ones included; set only one of the two")
    return config


def load_config(path_or_name="tiny_synthetic", overrides=()) -> dict:
    """The defaults, merged with ``path_or_name`` (a YAML file: a path or a shipped config name;
    a list of them, merged in order; or a config dict, such as a checkpoint's; or ``None`` for the
    defaults alone), then ``overrides`` (``"key=value"`` strings), validated. Keys the dict lacks
    (a config written before they existed) get their defaults. ``["paper_kitti",
    "ablations/t3_rp8"]``: the KITTI fine-tuning with Table 3's RP_8 model."""
    config = copy.deepcopy(DEFAULTS)
    if isinstance(path_or_name, dict):
        _merge(config, copy.deepcopy(path_or_name))
    names = [] if path_or_name is None or isinstance(path_or_name, dict) else (
        list(path_or_name) if isinstance(path_or_name, (list, tuple)) else [path_or_name])
    for name in names:
        path = _resolve_path(name)
        try:
            with open(path) as f:
                data = yaml.safe_load(f)
        except yaml.YAMLError as e:
            raise ConfigError(f"{path}: not valid YAML ({e})") from None
        if data is not None:
            try:
                _merge(config, data)
            except ConfigError as e:
                raise ConfigError(f"{path}: {e}") from None
    if isinstance(overrides, str):
        overrides = [overrides]
    for o in overrides:
        apply_override(config, o)
    return validate(config)


def model_config(config: dict, base: dict | None = None) -> dict:
    """The :class:`~edgestereo.model.EdgeStereo` keyword arguments (without ``ops``) of ``config``.

    A ``model`` key set to ``null`` takes the preset's value, or with ``base`` (the model
    configuration of the ``train.init_from`` checkpoint) that checkpoint's, so that a
    fine-tuning config need not repeat the architecture it starts from. ``input_norm: null``
    is ``imagenet`` with ``model.pretrained_stem`` (what the ImageNet weights expect), else
    the preset's (``none``).
    """
    from .model import PRESETS, full_config, preset_config  # the model is imported only when needed

    m = config["model"]
    if m["preset"] in PRESETS:
        kwargs = full_config(preset_config(m["preset"]))
    else:
        kwargs = full_config({})
    if base is not None:
        kwargs.update({k: v for k, v in full_config(base).items() if k in MODEL_KEYS})
    elif m["pretrained_stem"] is not None:
        kwargs["input_norm"] = "imagenet"
    for key in MODEL_KEYS:
        if m[key] is not None:
            kwargs[key] = m[key]
    if m["embed_edge"] is None and (base is None or m["use_edge"] is not None):
        kwargs["embed_edge"] = kwargs["use_edge"]  # follows use_edge unless set
    kwargs["blocks"] = [int(b) for b in kwargs["blocks"]]
    return kwargs


def diff_configs(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two configs."""
    out = []
    for key in sorted(set(a) | set(b)):
        path = f"{prefix}{key}"
        x, y = a.get(key), b.get(key)
        if isinstance(x, dict) and isinstance(y, dict):
            out += diff_configs(x, y, path + ".")
        elif x != y:
            out.append(path)
    return out


def dump_config(config: dict) -> str:
    return yaml.safe_dump(config, sort_keys=False, default_flow_style=None)
