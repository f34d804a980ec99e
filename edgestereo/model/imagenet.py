"""ImageNet ResNet-50 weights for the layers of Table 1 that are ResNet-50's.

The paper initialises the network from "the ResNet-50 model pre-trained on ImageNet". In
Table 1 the ResNet-50 layers are the shared stem (``conv1_1`` .. ``conv1_3``) and the edge
branch's backbone (``conv2_*`` .. ``conv4_*``); :func:`load_resnet50` copies those from a
PyTorch ResNet-50 state dict. The encoder's ``res2_*`` .. ``res5_*`` are other layers (their
first block reads the 289-channel hybrid feature) and keep their random initialisation; the
paper's Caffe model would have copied layers by name, which leaves them random too.

Two layouts of the file are read (found from the keys; a ``{"state_dict": ...}`` or
``{"model": ...}`` wrapper and a ``module.`` prefix are removed first):

- **deep stem**, as PSPNet's ResNet-50 (three 3x3 convolutions, 128 channels into
  ``layer1``; e.g. the ``resnet50_v2.pth`` of hszhao/semseg), for Table 1's stem
  (``stem="deep"``)::

      conv1, bn1  -> stem.conv1_1.0, stem.conv1_1.1      [64, 3, 3, 3]
      conv2, bn2  -> stem.conv1_2.0, stem.conv1_2.1      [64, 64, 3, 3]
      conv3, bn3  -> stem.conv1_3.0, stem.conv1_3.1      [128, 64, 3, 3]

- **torchvision** (``torchvision.models.resnet50``: one 7x7 convolution, 64 channels), for
  the ``stem="resnet"`` model (not Table 1's stem; the rest of the network is unchanged)::

      conv1, bn1  -> stem.conv1.0, stem.conv1.1           [64, 3, 7, 7]

and in both layouts, for block ``i`` (from 0) of ``layer1`` .. ``layer3``::

      layer{L}.{i}.conv1, bn1      -> edge.conv{L+1}_{i+1}.conv1.0, .conv1.1
      layer{L}.{i}.conv2, bn2      -> edge.conv{L+1}_{i+1}.conv2.0, .conv2.1
      layer{L}.{i}.conv3, bn3      -> edge.conv{L+1}_{i+1}.conv3.0, .conv3.1
      layer{L}.{i}.downsample.0, 1 -> edge.conv{L+1}_{i+1}.shortcut.0, .shortcut.1

(``bnK`` means ``weight``, ``bias``, ``running_mean``, ``running_var`` and, when the file has
it, ``num_batches_tracked``.) ``layer4`` (conv5) and ``fc`` have no place in the model and
are reported as unused, as are blocks beyond the model's ``blocks``. Both layouts put the
stride of a block on its 3x3 convolution, as our bottleneck does; ``layer3``'s stride 2 is a
dilation 2 here (PSPNet's dilated ResNet: conv4 stays at 1/8), which keeps the weights' shapes.

The weights expect ImageNet-normalised inputs: build the model with ``input_norm="imagenet"``
(the training config does so when ``model.pretrained_stem`` is set).
"""
from __future__ import annotations

import os

import torch

__all__ = ["PretrainedError", "load_resnet50", "resnet50_mapping", "detect_layout"]

_BN = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")
_STEMS = {"deep": [("conv1", "bn1", "conv1_1"), ("conv2", "bn2", "conv1_2"), ("conv3", "bn3", "conv1_3")],
          "torchvision": [("conv1", "bn1", "conv1")]}
_MODEL_STEM = {"deep": "deep", "torchvision": "resnet"}


class PretrainedError(ValueError):
    """A ResNet-50 file that cannot initialise this model (the message says why)."""


def _unwrap(state) -> dict:
    for key in ("state_dict", "model"):
        if isinstance(state, dict) and isinstance(state.get(key), dict):
            state = state[key]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise PretrainedError("expected a state dict of tensors (or {'state_dict': ...})")
    if state and all(k.startswith("module.") for k in state):
        state = {k[len("module."):]: v for k, v in state.items()}
    return state


def detect_layout(state: dict) -> str:
    """``"deep"`` (PSPNet's three-conv stem) or ``"torchvision"`` (one 7x7 conv) from the keys."""
    if "conv1.weight" not in state or "layer1.0.conv1.weight" not in state:
        raise PretrainedError("not a ResNet state dict: expected conv1.weight and layer1.0.conv1.weight "
                              f"(torchvision names); got keys like {sorted(state)[:4]}")
    if "conv2.weight" in state and "conv3.weight" in state:
        return "deep"
    return "torchvision"


def _conv_bn(src_conv: str, src_bn: str, dst: str, state: dict) -> list[tuple[str, str]]:
    pairs = [(f"{src_conv}.weight", f"{dst}.0.weight")]
    pairs += [(f"{src_bn}.{p}", f"{dst}.1.{p}") for p in _BN
              if p != "num_batches_tracked" or f"{src_bn}.{p}" in state]
    return pairs


def resnet50_mapping(model, state: dict, layout: str) -> list[tuple[str, str]]:
    """``(file key, model key)`` for every tensor :func:`load_resnet50` copies into ``model``."""
    pairs = []
    for conv, bn, name in _STEMS[layout]:
        pairs += _conv_bn(conv, bn, f"stem.{name}", state)
    if model.edge is None:
        return pairs
    for layer, names in enumerate(model.edge.stage_names, start=1):
        for i, block in enumerate(names):
            src, dst = f"layer{layer}.{i}", f"edge.{block}"
            for k in (1, 2, 3):
                pairs += _conv_bn(f"{src}.conv{k}", f"{src}.bn{k}", f"{dst}.conv{k}", state)
            if getattr(model.edge, block).shortcut is not None:
                pairs += _conv_bn(f"{src}.downsample.0", f"{src}.downsample.1", f"{dst}.shortcut", state)
    return pairs


def _read(path_or_state) -> tuple[dict, str]:
    if isinstance(path_or_state, (str, os.PathLike)):
        path = os.fspath(path_or_state)
        if not os.path.isfile(path):
            raise PretrainedError(f"{path}: no such file")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # a truncated or foreign file
            raise PretrainedError(f"{path}: not a readable PyTorch file ({type(exc).__name__}: {exc})") from None
        return state, path
    return path_or_state, "state dict"


def load_resnet50(model, path_or_state) -> dict:
    """Copies an ImageNet ResNet-50 (file or state dict) into ``model``'s stem and edge backbone.

    Every tensor is checked before any is copied: a key the mapping needs that the file lacks,
    a shape that differs (another width, another stem) or a layout that does not fit the
    model's stem raises :class:`PretrainedError` naming both keys. Returns ``{"layout",
    "loaded"`` (model keys), ``"unused"`` (file keys not copied)``}``.
    """
    state, what = _read(path_or_state)
    try:
        state = _unwrap(state)
        layout = detect_layout(state)
    except PretrainedError as exc:
        raise PretrainedError(f"{what}: {exc}") from None
    stem = model.config["stem"]
    if _MODEL_STEM[layout] != stem:
        raise PretrainedError(
            f"{what}: a {layout}-stem ResNet-50 ({'conv1 7x7, 64 channels' if layout == 'torchvision' else 'conv1..conv3 3x3, 128 channels'}) "
            f"cannot initialise a model with stem={stem!r}; build it with stem={_MODEL_STEM[layout]!r} "
            f"(model.stem in the config) or use a {'deep-stem (PSPNet)' if stem == 'deep' else 'torchvision'} file")
    own = model.state_dict()
    pairs = resnet50_mapping(model, state, layout)
    missing = [src for src, _ in pairs if src not in state]
    if missing:
        raise PretrainedError(f"{what}: missing {len(missing)} tensor(s) the model needs, e.g. {missing[:3]} "
                              f"(the model has blocks {model.config['blocks'][:3]} in conv2..conv4)")
    for src, dst in pairs:
        if tuple(state[src].shape) != tuple(own[dst].shape):
            raise PretrainedError(
                f"{what}: {src} has shape {list(state[src].shape)} but the model's {dst} is {list(own[dst].shape)} "
                f"(ImageNet ResNet-50 weights fit width=1.0; this model has width={model.config['width']})")
    with torch.no_grad():
        for src, dst in pairs:
            own[dst].copy_(state[src])
    used = {src for src, _ in pairs}
    return {"layout": layout, "loaded": [dst for _, dst in pairs], "unused": sorted(set(state) - used)}
