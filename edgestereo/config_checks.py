"""The type and range of every config key (:data:`CHECKS`), and :func:`check_all`, which
:func:`edgestereo.config.validate` runs. An error names the key and says what was expected.

A check is a function ``(key, value) -> value`` (ints made floats where a number is expected,
lists made lists) that raises :class:`~edgestereo.config.ConfigError`. ``nullable(check)``
also accepts ``null``. A key added to :data:`edgestereo.config.DEFAULTS` needs its line here
(``tests/test_config.py`` fails without one; until then the default's type is checked).
"""
from __future__ import annotations

import math


def _error(key, expected, value):
    from .config import ConfigError

    return ConfigError(f"{key}: expected {expected}, got {value!r}")


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def integer(lo: int = 0):
    def check(key, v):
        if not _is_int(v) or v < lo:
            raise _error(key, f"an integer >= {lo}", v)
        return v
    return check


def number(lo: float = 0.0, strict: bool = False, hi: float | None = None, strict_hi: bool = False):
    """A number ``>= lo`` (``> lo`` if ``strict``), and ``<= hi`` (``< hi``) when ``hi`` is given."""
    ops = (">" if strict else ">=") + f" {lo:g}" + ("" if hi is None else f" and {'<' if strict_hi else '<='} {hi:g}")

    def check(key, v):
        if not _is_number(v) or not math.isfinite(v) or (v <= lo if strict else v < lo) or \
                (hi is not None and (v >= hi if strict_hi else v > hi)):
            raise _error(key, f"a number {ops}", v)
        return float(v)
    return check


def boolean(key, v):
    if not isinstance(v, bool):
        raise _error(key, "true or false", v)
    return v


def choice(*options):
    def check(key, v):
        if v not in options:
            raise _error(key, f"one of {', '.join(map(str, options))}", v)
        return v
    return check


def ints(n: int, lo: int = 1):
    """A list of ``n`` integers ``>= lo``."""
    def check(key, v):
        if not isinstance(v, (list, tuple)) or len(v) != n or not all(_is_int(x) and x >= lo for x in v):
            raise _error(key, f"a list of {n} integers >= {lo}", v)
        return list(v)
    return check


def numbers(lo: float = 0.0, n: int | None = None):
    """A non-empty list of numbers ``>= lo`` (of length ``n`` when given)."""
    def check(key, v):
        if not isinstance(v, (list, tuple)) or not v or (n is not None and len(v) != n) or \
                not all(_is_number(x) and x >= lo for x in v):
            raise _error(key, f"a list of {n or 'one or more'} numbers >= {lo:g}", v)
        return [float(x) for x in v]
    return check


def interval(lo: float = 0.0, strict: bool = True, closed: bool = True):
    """``[a, b]``, numbers ``> lo`` (``>= lo`` unless strict), ``a <= b`` (``a < b`` unless closed)."""
    def check(key, v):
        ok = isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_number(x) and (x > lo if strict else x >= lo)
                                                                  for x in v)
        if not ok or not (v[0] <= v[1] if closed else v[0] < v[1]):
            raise _error(key, f"[low, high] with {lo:g} {'<' if strict else '<='} low {'<=' if closed else '<'} high", v)
        return [float(x) for x in v]
    return check


def any_string(key, v):
    if not isinstance(v, str):
        raise _error(key, "a string", v)
    return v


def nullable(check):
    def nullable_check(key, v):
        return None if v is None else check(key, v)
    return nullable_check


def auto_or_boolean(key, v):
    if v != "auto" and not isinstance(v, bool):
        raise _error(key, "auto, true or false", v)
    return v


def path_string(key, v):
    if not isinstance(v, str) or not v:
        raise _error(key, "a file path", v)
    return v


def _stage_checks(k: int) -> dict:
    from .config import OPTIMIZERS
    from .schedule import SCHEDULES

    p = f"stage{k}"
    checks = {
        f"{p}.iterations": integer(0), f"{p}.batch_size": integer(1), f"{p}.optimizer": choice(*OPTIMIZERS),
        f"{p}.lr": number(0, strict=True), f"{p}.momentum": number(0, hi=1, strict_hi=True),
        f"{p}.weight_decay": number(0), f"{p}.schedule": choice(*SCHEDULES), f"{p}.power": number(0),
        f"{p}.step_size": integer(1), f"{p}.gamma": number(0, strict=True),
        f"{p}.clip_grad_norm": nullable(number(0, strict=True)), f"{p}.max_seconds": nullable(number(0, strict=True)),
        f"{p}.crop": nullable(ints(2, 1)), f"{p}.random_scale": boolean, f"{p}.photometric": boolean,
        f"{p}.freeze_stem": auto_or_boolean,
    }
    if k == 1:
        checks[f"{p}.pad"] = boolean
    return checks


def checks() -> dict:
    """Dotted key -> check, for every key of :data:`edgestereo.config.DEFAULTS` outside the
    dataset sections (whose keys the dataset classes check)."""
    from .config import MODEL_PRESETS
    from .losses import SMOOTHNESS
    from .model.edgestereo import CORR_NORMS, INPUT_NORMS, PYRAMIDS, STEMS

    table = {
        "seed": integer(0),
        "model.preset": choice(*MODEL_PRESETS), "model.pyramid": nullable(choice(*PYRAMIDS)),
        "model.max_disp": nullable(integer(0)), "model.use_edge": nullable(boolean),
        "model.width": nullable(number(0, strict=True)), "model.blocks": nullable(ints(4, 1)),
        "model.embed_edge": nullable(boolean), "model.stem": nullable(choice(*STEMS)),
        "model.input_norm": nullable(choice(*INPUT_NORMS)), "model.head_relu": nullable(boolean),
        "model.corr_norm": nullable(choice(*CORR_NORMS)), "model.coarse_prior": nullable(boolean),
        "model.pretrained_stem": nullable(path_string),
        "data.crop": nullable(ints(2, 1)), "data.scale_range": nullable(interval()),
        "data.color_shift": number(0), "data.contrast_range": nullable(interval()),
        "data.workers": integer(0), "data.constant_pairs": integer(1),
        "loss.weights_r": numbers(0), "loss.weights_sm": numbers(0), "loss.beta": number(0),
        "loss.smoothness": choice(*SMOOTHNESS), "loss.charbonnier_alpha": number(0, strict=True),
        "loss.charbonnier_eps": number(0, strict=True), "loss.second_order_beta": number(0), "loss.edge_eta": number(0, hi=1), "loss.edge_lambda": number(0),
        "loss.edge_side_weight": number(0), "loss.edge_fuse_weight": number(0),
        "loss.volume_weight": number(0), "loss.volume_temperature": number(0, strict=True),
        "stage3.edge_loss_weight": number(0),
        "train.micro_batches": integer(1), "train.log_every": integer(1), "train.checkpoint_every": integer(1),
        "train.threads": nullable(integer(1)), "train.zero_init_residual": boolean,
        "train.constant_init_coarse": boolean, "train.tensorboard": boolean,
        "train.init_from": nullable(path_string),
        "val.batch_size": integer(1), "val.max_pairs": nullable(integer(1)), "val.edge_thresholds": integer(1),
        "val.gt_range": nullable(interval(lo=float("-inf"), strict=True, closed=False)), "val.every": integer(0),
    }
    for k in (1, 2, 3):
        table.update(_stage_checks(k))
    return table


def leaf_keys(defaults: dict, prefix: str = "") -> list[str]:
    """The dotted keys of ``defaults``' values, the dataset sections left out."""
    from .config import OPEN_SECTIONS

    out = []
    for key, value in defaults.items():
        path = f"{prefix}{key}"
        if path in OPEN_SECTIONS:
            continue
        out += leaf_keys(value, path + ".") if isinstance(value, dict) else [path]
    return out


def check_all(config: dict, defaults: dict, fallback) -> None:
    """Checks (and normalises) every key of ``config`` in place; ``fallback(key, value, default)``
    for a key without a line in :func:`checks`. The dataset sections must be mappings with a name."""
    from .config import ConfigError

    table = checks()
    for key in leaf_keys(defaults):
        *parents, last = key.split(".")
        node, default = config, defaults
        for p in parents:
            node, default = node[p], default[p]
        check = table.get(key)
        node[last] = check(key, node[last]) if check else fallback(key, node[last], default[last])
    for name in ("stereo", "edge", "val"):
        spec = config["data"][name]
        if not isinstance(spec, dict) or not isinstance(spec.get("name"), str):
            raise ConfigError(f"data.{name}: expected a mapping with a dataset 'name', got {spec!r}")
