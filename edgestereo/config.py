"""Training configuration: YAML files over the paper's defaults, with ``--set key=value`` overrides.

``load_config(path_or_name="tiny_synthetic", overrides=())`` reads a YAML file (a path, or the
name of a file in ``edgestereo/configs/``: ``paper``, ``tiny_synthetic``), merges it over
:data:`DEFAULTS` and applies the overrides in order, e.g.
``["stage2.lr=0.01", "data.crop=[64,128]"]`` (values are parsed as YAML, so lists, ``null``,
``true`` and numbers work; ``1e-4`` is read as a number too). Every key is checked: an unknown
key or a value of the wrong type is an error naming the key.

Sections (see ``configs/paper.yaml`` for every key with a comment):

- ``seed``: seeds the model initialisation, the data order and the augmentation;
- ``model``: ``preset`` ("full", "tiny" or "small") and overrides of its keyword arguments
  (``pyramid``, ``max_disp``, ``use_edge``, ``width``, ``blocks``; ``null`` = the preset's);
- ``data``: ``stereo`` (stages 2 and 3), ``edge`` (stage 1) and ``val`` datasets, each
  ``{name: ..., <keyword arguments of the dataset class>}``, replaced as a whole by a file
  (not merged key by key: another dataset has other arguments); augmentation (``crop``,
  ``scale_range``, ``color_shift`` in 0-255 units, ``contrast_range``); ``workers``;
  ``constant_pairs`` (training pairs averaged for the constant-prediction baseline);
- ``loss``: the weights of :class:`edgestereo.losses.DisparityLoss` and
  :class:`edgestereo.losses.EdgeLoss`;
- ``stage1``, ``stage2``, ``stage3``: ``iterations``, ``batch_size`` (the global batch, over
  all processes), ``optimizer`` (``sgd``, the paper's, or ``adamw``), ``lr``, ``momentum`` (Adam's beta1), ``weight_decay``, ``power`` (poly), ``clip_grad_norm``
  (``null`` = no clipping, the paper's SGD; else the global gradient norm is clipped), ``max_seconds``
  (a wall-clock cap; ``null`` = none), ``crop`` (``null`` = ``data.crop``); ``stage2`` and
  ``stage3`` also ``freeze_stem`` (``true``, the paper: the shared stem keeps its stage-1 weights);
  ``stage3`` also ``edge_loss_weight``;
- ``train``: ``micro_batches`` per process, ``log_every``, ``checkpoint_every`` (iterations),
  ``threads`` (torch intra-op threads per process; ``null`` = torch's default),
  ``zero_init_residual`` (start each residual-pyramid step as the identity), ``constant_init_coarse``
  (start the decoder's regression conv as the constant prediction; both in :mod:`edgestereo.train`);
- ``val``: ``batch_size``, ``max_pairs`` (the first N pairs; ``null`` = all), ``edge_thresholds``
  (for ODS/OIS), ``gt_range``.
"""
from __future__ import annotations

import copy
import difflib
import os
from pathlib import Path

import yaml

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
              "blocks": None, "embed_edge": None, "stem": None, "input_norm": None, "pretrained_stem": None},
    "data": {
        "stereo": {"name": "flyingthings3d", "root": None, "split": "train", "pass_name": "clean"},
        "edge": {"name": "mix", "parts": {
            "multicue": {"root": None, "kind": "edges", "rotations": [0, 90, 180, 270], "flip": True},
            "pascal_context": {"root": None, "rotations": [0], "flip": True}}},
        "val": {"name": "flyingthings3d", "root": None, "split": "test", "pass_name": "clean", "protocol": 2},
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
    },
    "stage1": _stage(40000, 16, 0.01, 0.0002, schedule="step", crop=[513, 513], random_scale=False,
                     photometric=False, pad=True),
    "stage2": _stage(200000, 16, 0.01, 0.0001),
    "stage3": _stage(200000, 16, 0.002, 0.0001, edge_loss_weight=1.0),
    "train": {"micro_batches": 8, "log_every": 20, "checkpoint_every": 1000, "threads": None,
              "zero_init_residual": False, "constant_init_coarse": False, "init_from": None},
    "val": {"batch_size": 1, "max_pairs": None, "edge_thresholds": 99, "gt_range": None},
}

# Sections replaced as a whole by a file (their keys are a dataset's keyword arguments).
OPEN_SECTIONS = ("data.stereo", "data.edge", "data.val")
MODEL_PRESETS = ("full", "tiny", "small")
OPTIMIZERS = ("sgd", "adamw")
MODEL_KEYS = ("pyramid", "max_disp", "use_edge", "width", "blocks", "embed_edge", "stem", "input_norm")
# Lists of any length >= 1 (one loss weight per output of the model's pyramid).
FREE_LENGTH = ("loss.weights_r", "loss.weights_sm")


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
    if isinstance(default, list) and path in FREE_LENGTH:
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(f"{path}: expected a list of numbers (one per output of the pyramid), got {value!r}")
        return [_check_type(f"{path}[{i}]", v, default[0]) for i, v in enumerate(value)]
    if isinstance(default, list):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise ConfigError(f"{path}: expected a list of {len(default)} values, got {value!r}")
        return [_check_type(f"{path}[{i}]", v, d) for i, (v, d) in enumerate(zip(value, default))]
    return value


def _walk(config: dict, defaults: dict, prefix: str = "") -> None:
    for key, default in defaults.items():
        path = f"{prefix}{key}"
        if path in OPEN_SECTIONS or key == "freeze_stem":  # freeze_stem: "auto" or a bool, checked below
            continue
        if isinstance(default, dict):
            _walk(config[key], default, path + ".")
        else:
            config[key] = _check_type(path, config[key], default)


def _positive(path, value, allow_zero=False, kind=(int,)):
    ok = not isinstance(value, bool) and isinstance(value, kind) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ConfigError(f"{path}: expected a number {'>= 0' if allow_zero else '> 0'}, got {value!r}")


def validate(config: dict) -> dict:
    """Checks types and ranges in place (ints made floats where a float is expected); returns ``config``."""
    _walk(config, DEFAULTS)
    if config["model"]["preset"] not in MODEL_PRESETS:
        raise ConfigError(f"model.preset: expected one of {MODEL_PRESETS}, got {config['model']['preset']!r}")
    if not isinstance(config["seed"], int) or isinstance(config["seed"], bool) or config["seed"] < 0:
        raise ConfigError(f"seed: expected an int >= 0, got {config['seed']!r}")
    data = config["data"]
    for name in ("stereo", "edge", "val"):
        spec = data[name]
        if not isinstance(spec, dict) or not isinstance(spec.get("name"), str):
            raise ConfigError(f"data.{name}: expected a mapping with a dataset 'name', got {spec!r}")
    for key in ("crop",):
        c = data[key]
        if c is not None and (len(c) != 2 or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in c)):
            raise ConfigError(f"data.crop: expected [height, width] positive ints or null, got {c!r}")
    _positive("data.workers", data["workers"], allow_zero=True)
    _positive("data.constant_pairs", data["constant_pairs"])
    for k in (1, 2, 3):
        s = config[f"stage{k}"]
        p = f"stage{k}"
        _positive(f"{p}.iterations", s["iterations"], allow_zero=True)
        _positive(f"{p}.batch_size", s["batch_size"])
        for key in ("lr", "momentum", "weight_decay", "power"):
            _positive(f"{p}.{key}", s[key], allow_zero=key != "lr", kind=(int, float))
        if s["max_seconds"] is not None:
            _positive(f"{p}.max_seconds", s["max_seconds"], kind=(int, float))
        if s["optimizer"] not in OPTIMIZERS:
            raise ConfigError(f"{p}.optimizer: expected one of {OPTIMIZERS}, got {s['optimizer']!r}")
        if s["clip_grad_norm"] is not None:
            _positive(f"{p}.clip_grad_norm", s["clip_grad_norm"], kind=(int, float))
        c = s["crop"]
        if c is not None and (not isinstance(c, (list, tuple)) or len(c) != 2
                              or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in c)):
            raise ConfigError(f"{p}.crop: expected [height, width] positive ints or null, got {c!r}")
    _positive("stage3.edge_loss_weight", config["stage3"]["edge_loss_weight"], allow_zero=True, kind=(int, float))
    t = config["train"]
    for key in ("micro_batches", "log_every", "checkpoint_every"):
        _positive(f"train.{key}", t[key])
    if t["threads"] is not None:
        _positive("train.threads", t["threads"])
    _positive("val.batch_size", config["val"]["batch_size"])
    if config["val"]["max_pairs"] is not None:
        _positive("val.max_pairs", config["val"]["max_pairs"])
    _positive("val.edge_thresholds", config["val"]["edge_thresholds"])
    r = config["val"]["gt_range"]
    if r is not None and (not isinstance(r, (list, tuple)) or len(r) != 2 or not r[0] < r[1]):
        raise ConfigError(f"val.gt_range: expected [lo, hi] with lo < hi, or null, got {r!r}")
    _validate_recipe(config)
    return config


def _choice(path: str, value, choices) -> None:
    if value not in choices or isinstance(value, bool):
        raise ConfigError(f"{path}: expected one of {tuple(choices)}, got {value!r}")


def _validate_recipe(config: dict) -> None:
    """The keys of the schedules, the stem, the ablations and fine-tuning."""
    from .losses import SMOOTHNESS
    from .model.edgestereo import INPUT_NORMS, PYRAMIDS, STEMS
    from .schedule import SCHEDULES

    for k in (1, 2, 3):
        s, p = config[f"stage{k}"], f"stage{k}"
        _choice(f"{p}.schedule", s["schedule"], SCHEDULES)
        _positive(f"{p}.step_size", s["step_size"])
        _positive(f"{p}.gamma", s["gamma"], kind=(int, float))
        if not (s["freeze_stem"] == "auto" or isinstance(s["freeze_stem"], bool)):
            raise ConfigError(f"{p}.freeze_stem: expected auto, true or false, got {s['freeze_stem']!r}")
    m = config["model"]
    for key, choices in (("pyramid", PYRAMIDS), ("stem", STEMS), ("input_norm", INPUT_NORMS)):
        if m[key] is not None:
            _choice(f"model.{key}", m[key], choices)
    for key in ("use_edge", "embed_edge"):
        if m[key] is not None and not isinstance(m[key], bool):
            raise ConfigError(f"model.{key}: expected true, false or null, got {m[key]!r}")
    paths = [("model.pretrained_stem", m["pretrained_stem"]), ("train.init_from", config["train"]["init_from"])]
    for path, value in paths:
        if value is not None and not (isinstance(value, str) and value):
            raise ConfigError(f"{path}: expected a file path or null, got {value!r}")
    if all(v is not None for _, v in paths):
        raise ConfigError("model.pretrained_stem: train.init_from (--init-from) replaces every weight, the "
                          "ImageNet ones included; set only one of the two")
    L = config["loss"]
    _choice("loss.smoothness", L["smoothness"], SMOOTHNESS)
    for key in ("charbonnier_alpha", "charbonnier_eps"):
        _positive(f"loss.{key}", L[key], kind=(int, float))
    _positive("loss.second_order_beta", L["second_order_beta"], allow_zero=True, kind=(int, float))
    _positive("loss.beta", L["beta"], allow_zero=True, kind=(int, float))


def load_config(path_or_name="tiny_synthetic", overrides=()) -> dict:
    """The defaults, merged with the YAML file ``path_or_name`` (a path or a shipped config name,
    a list of them, merged in order, or ``None`` for the defaults alone), then ``overrides``
    (``"key=value"`` strings), validated. ``["paper_kitti", "ablations/t3_rp8"]``: the KITTI
    fine-tuning with Table 3's RP_8 model."""
    config = copy.deepcopy(DEFAULTS)
    names = [] if path_or_name is None else (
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
