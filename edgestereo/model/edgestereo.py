"""EdgeStereo (Song et al.): the whole network, layer names as in the paper's Table 1.

Data flow (channels at ``width = 1``, resolution relative to the input)::

    left, right [B, 3, H, W] --replicate pad--> multiple of 8
      stem (shared, both views in one batch): conv1_1 (1/2, 64), conv1_2 (64), conv1_3 (128)
      edge branch (left only): ... -> conv_edge (128, 1/2) -> edge_score -> edge_map
      matching: conv_trans, corr_1d (97), pool_corr (225, 1/4), conv_edge_trans (64) -> 289
      encoder: res2_* .. res5_*, disp_conv5_4 (512, 1/8)
      decoder: disp_deconv* -> disp_conv6 -> disp_{s0}   (s0 = 2, 4, 8 for RP_2, RP_4, RP_8;
               no_RP and cascade: disp_deconv1..3 -> disp_1, Table 3's "3 deconvolutional
               blocks and 1 convolutional layer")
      residual pyramid: rp{s} for s = s0 / 2 .. 1: disp_{s} = up(disp_{2s}) + disp_res_{s}
      cascade only: a second network on the full-size disparity (see :mod:`.cascade`)

Choices where the paper is silent (each explained where it is made):

- Padding: the input is padded on the bottom and right to a multiple of 8 (the encoder's
  1/8), by replicating the last row/column, and every output is cropped back. Padding
  only the bottom/right keeps pixel coordinates, so a disparity (a difference of x
  coordinates) is unchanged, and every pixel x of the left image still finds its
  match x - d (d >= 0) inside the original right image. Replication rather than zeros
  puts no artificial step at the border for the edge branch to fire on.
- ``pool_corr`` is a 3x3 stride-2 average pool (see :mod:`.matching`).
- The 1/2 and 1/4 features of the residual steps come from conv1_3 (see :mod:`.pyramid`).
- no_RP's ``disp_deconv3`` has 32 output channels and the cascaded network of ``cascade``
  is ours (see :mod:`.encoder_decoder` and :mod:`.cascade`): Table 3 describes both in one
  sentence each.
- Both views go through the shared stem as one batch, so BatchNorm normalises them
  with the same statistics and the correlation compares like with like.
- Every resize follows the strided convolutions' pixel grid (see :mod:`.layers`).

Output shapes for an input ``[B, 3, H, W]`` (any H, W >= 1): the disparity at scale 1/s
is ``[B, 1, ceil(H / s), ceil(W / s)]``, in pixels of that scale; the edge map and its
logits are ``[B, 1, ceil(H / 2), ceil(W / 2)]``.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from edgestereo_ops import registry
from edgestereo_ops._module import OpModule

from .edge_branch import EdgeBranch
from .encoder_decoder import Decoder, Encoder
from .layers import ConvBlock, scaled
from .matching import MatchingModule, volume_prior
from .cascade import CascadeRefinement
from .pyramid import ResidualStep

# Pyramid -> the scale of the decoder's initial disparity (1/s). no_RP and cascade are Table 3's
# models without a residual pyramid: the decoder goes to full size; cascade adds a second
# network that predicts a full-size residual (see :mod:`.cascade`).
PYRAMIDS = {"RP_2": 2, "RP_4": 4, "RP_8": 8, "no_RP": 1, "cascade": 1}
PAD_MULTIPLE = 8  # the encoder's coarsest resolution, 1/8

# A network small enough for tests, demos and CI: 1/8 of the channels, one bottleneck per
# ResNet stage, the correlation range of the paper. Every layer of the full model is there.
TINY = dict(pyramid="RP_4", max_disp=96, use_edge=True, width=0.125, blocks=(1, 1, 1, 1))

# The preset of the shipped weights (edgestereo/weights/): a network that trains through the
# three stages in about an hour on 2 CPU cores. A quarter of the channels, a second
# bottleneck in res4 (the deepest full-width stage: +10 % parameters, +4 % step time measured),
# displacements 0..48 at 1/2 resolution, i.e. disparities up to 96 px at full resolution.
# 1,555,088 parameters; one training step at 256 x 512 in the benchmark report. ``head_relu=False``:
# its 8-channel coarse head without the ReLU that capped it (see :mod:`.encoder_decoder`).
# ``corr_norm="cosine"``: its cost volume of cosines; ``coarse_prior``: its coarse head a residual
# over the volume's soft argmax (see :mod:`.matching`).
SMALL = dict(pyramid="RP_4", max_disp=48, use_edge=True, width=0.25, blocks=(1, 1, 2, 1), head_relu=False,
             corr_norm="cosine", coarse_prior=True)
PRESETS = {"tiny": TINY, "small": SMALL}


def preset_config(name: str, **overrides) -> dict:
    """The keyword arguments of preset ``name`` (:data:`PRESETS`: "tiny", "small"), with ``overrides``."""
    if name not in PRESETS:
        raise ValueError(f"preset: expected one of {sorted(PRESETS)}, got {name!r}")
    import inspect

    unknown = set(overrides) - set(inspect.signature(EdgeStereo.__init__).parameters) - {"self"}
    if unknown:
        raise TypeError(f"{name}_config: unknown argument(s) {sorted(unknown)}")
    return {**PRESETS[name], **overrides}


def tiny_config(**overrides) -> dict:
    """The keyword arguments of the ``tiny`` preset (see :data:`TINY`), with ``overrides``."""
    return preset_config("tiny", **overrides)


def small_config(**overrides) -> dict:
    """The keyword arguments of the ``small`` preset (see :data:`SMALL`), with ``overrides``."""
    return preset_config("small", **overrides)


STEMS = ("deep", "resnet")
INPUT_NORMS = ("none", "imagenet")
CORR_NORMS = ("none", "cosine")
# torchvision's ImageNet statistics (RGB in [0, 1]); the PSPNet deep-stem ports use the same.
IMAGENET_MEAN, IMAGENET_STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)


class Stem(nn.Module):
    """Shared feature extraction at 1/2, both views: ``Tensor[N, 3, H, W] -> Tensor[N, C, H / 2, W / 2]``.

    ``kind="deep"`` is Table 1's (PSPNet's deep-stem ResNet-50): ``conv1_1`` 3x3 stride 2 3/64,
    ``conv1_2`` 3x3 64/64, ``conv1_3`` 3x3 64/128 (``C = 128 w``). ``kind="resnet"`` is
    torchvision's ResNet-50 stem, so that its ImageNet weights can be used: ``conv1`` 7x7 stride 2
    3/64 (``C = 64 w``); not the paper's network (see :mod:`edgestereo.model.imagenet`).
    """

    def __init__(self, width: float = 1.0, kind: str = "deep"):
        super().__init__()
        s = lambda c: scaled(c, width)  # noqa: E731
        self.kind = kind
        if kind == "deep":
            self.conv1_1 = ConvBlock(3, s(64), stride=2)
            self.conv1_2 = ConvBlock(s(64), s(64))
            self.conv1_3 = ConvBlock(s(64), s(128))
            self.names, self.out_channels = ["conv1_1", "conv1_2", "conv1_3"], s(128)
        else:
            self.conv1 = ConvBlock(3, s(64), kernel=7, stride=2)
            self.names, self.out_channels = ["conv1"], s(64)

    @property
    def tap(self) -> str:
        """The name of the last layer (the first edge side branch starts from it)."""
        return self.names[-1]

    def forward(self, x):
        for name in self.names:
            x = getattr(self, name)(x)
        return x


def _check_config(pyramid, max_disp, use_edge, width, blocks, embed_edge, stem, input_norm, head_relu=True,
                  corr_norm="none", coarse_prior=False):
    if corr_norm not in CORR_NORMS:
        raise ValueError(f"corr_norm: expected one of {CORR_NORMS}, got {corr_norm!r}")
    if not isinstance(coarse_prior, bool):
        raise TypeError(f"coarse_prior: expected a bool, got {type(coarse_prior).__name__}")
    if coarse_prior and corr_norm != "cosine":
        raise ValueError("coarse_prior: the soft argmax needs the cosine volume (corr_norm='cosine'), "
                         f"got corr_norm={corr_norm!r}")
    if coarse_prior and pyramid not in ("RP_2", "RP_4", "RP_8"):
        raise ValueError(f"coarse_prior: needs a residual pyramid (RP_2, RP_4, RP_8), got pyramid={pyramid!r}")
    if not isinstance(head_relu, bool):
        raise TypeError(f"head_relu: expected a bool, got {type(head_relu).__name__}")
    if pyramid not in PYRAMIDS:
        raise ValueError(f"pyramid: expected one of {tuple(PYRAMIDS)}, got {pyramid!r}")
    if isinstance(max_disp, bool) or not isinstance(max_disp, int) or max_disp < 0:
        raise ValueError(f"max_disp: expected an int >= 0, got {max_disp!r}")
    for name, value in (("use_edge", use_edge), ("embed_edge", embed_edge)):
        if not isinstance(value, bool):
            raise TypeError(f"{name}: expected a bool, got {type(value).__name__}")
    if embed_edge and not use_edge:
        raise ValueError("embed_edge: the edge feature embedding needs the edge branch (use_edge=True)")
    if isinstance(width, bool) or not isinstance(width, (int, float)) or not width > 0:
        raise ValueError(f"width: expected a number > 0, got {width!r}")
    blocks = tuple(blocks)
    if len(blocks) != 4 or any(isinstance(n, bool) or not isinstance(n, int) or n < 1
                               for n in blocks):
        raise ValueError(f"blocks: expected 4 ints >= 1 (res2..res5), got {blocks!r}")
    if stem not in STEMS:
        raise ValueError(f"stem: expected one of {STEMS}, got {stem!r}")
    if input_norm not in INPUT_NORMS:
        raise ValueError(f"input_norm: expected one of {INPUT_NORMS}, got {input_norm!r}")
    return blocks


def full_config(config: dict) -> dict:
    """A model configuration (e.g. a checkpoint's) with every argument of :class:`EdgeStereo`,
    the defaults filled in (checkpoints written before an argument existed lack it) and
    ``embed_edge`` resolved; ``ops`` dropped."""
    import inspect

    sig = inspect.signature(EdgeStereo.__init__)
    out = {k: p.default for k, p in sig.parameters.items() if k not in ("self", "ops")}
    out.update({k: v for k, v in config.items() if k != "ops"})
    if out["embed_edge"] is None:
        out["embed_edge"] = bool(out["use_edge"])
    out["blocks"] = tuple(out["blocks"])
    return out


def _check_images(left, right):
    for name, t in (("left", left), ("right", right))[: 1 if right is None else 2]:
        if not isinstance(t, torch.Tensor):
            raise TypeError(f"{name}: expected a torch.Tensor, got {type(t).__name__}")
        if t.dim() != 4 or t.shape[1] != 3:
            raise ValueError(f"{name}: expected an image batch [B, 3, H, W], got shape "
                             f"{tuple(t.shape)}")
        if not t.dtype.is_floating_point:
            raise TypeError(f"{name}: expected a floating-point tensor, got {t.dtype}")
        if t.shape[0] == 0 or t.shape[2] == 0 or t.shape[3] == 0:
            raise ValueError(f"{name}: expected B, H, W >= 1, got shape {tuple(t.shape)}")
    if right is not None and right.shape != left.shape:
        raise ValueError(f"right: expected the shape of left {tuple(left.shape)}, "
                         f"got {tuple(right.shape)}")
    if right is not None and (right.dtype != left.dtype or right.device != left.device):
        raise TypeError(f"right: expected the dtype and device of left ({left.dtype}, "
                        f"{left.device}), got ({right.dtype}, {right.device})")


def _pad(x):
    h, w = x.shape[-2:]
    ph, pw = -h % PAD_MULTIPLE, -w % PAD_MULTIPLE
    return F.pad(x, (0, pw, 0, ph), mode="replicate") if ph or pw else x


def _crop(x, h, w, scale):
    return x[..., : -(-h // scale), : -(-w // scale)]


class EdgeStereo(nn.Module):
    """EdgeStereo with a residual pyramid ``pyramid`` ("RP_2", "RP_4" = the paper's final
    model, "RP_8"; "no_RP" and "cascade", Table 3's models without one), correlation
    displacements ``0..max_disp`` at 1/2, the edge branch (``use_edge``) and the edge feature
    embedding (``embed_edge``, default ``use_edge``; ``use_edge=False`` is the paper's baseline,
    ``use_edge=True, embed_edge=False`` Table 2's baseline with the edge-aware smoothness loss
    only; without the embedding the hybrid feature has 225 channels), channels scaled by
    ``width`` (never below 1), ``blocks`` bottlenecks per ResNet stage (res2..res5; the edge
    branch's conv2..conv4 use the first three), the ``stem`` ("deep", Table 1's, or "resnet",
    torchvision's, see :class:`Stem`), ``input_norm`` ("none": images in [0, 1] go in as they
    are; "imagenet": ``(x - mean) / std`` with ImageNet's statistics, what ImageNet weights
    expect), ``head_relu`` (the ReLU of the coarse head's ``disp_conv6``, Table 1's; ``False`` in
    the ``small`` preset, see :mod:`.encoder_decoder`; checkpoints written before the argument
    existed had it), ``corr_norm`` (the 1/2-resolution cost volume of dot products, "none", the
    paper's, or of cosines, "cosine", the ``small`` preset's, see :mod:`.matching`),
    ``coarse_prior`` (the coarse head adds its output to the soft argmax of the cosine volume,
    :func:`.matching.volume_prior`; the ``small`` preset's; not the paper's) and
    correlation/warping through ``ops`` ("native" kernels or "reference" pure torch).

    ``forward(left, right)``: ``Tensor[B, 3, H, W]`` x 2 (any H, W) -> dict:

    - ``disparities``: list coarse -> fine of ``Tensor[B, 1, ceil(H/s), ceil(W/s)]``, each in
      pixels of its own scale 1/s; ``scales``: the list of s (e.g. ``[4, 2, 1]`` for RP_4,
      ``[1]`` for no_RP, ``[1, 1]`` for cascade: before and after the cascaded network);
      the model's ``output_names`` name them (``s4``, ``s2``, ``s1``; ``s1``, ``cascade``), for
      the loss's logged terms (not in the dict: ``torch.export`` saves no strings);
    - ``disparity``: the full-resolution one (``disparities[-1]``, ``Tensor[B, 1, H, W]``);
    - ``edge``: sigmoid edge map ``Tensor[B, 1, ceil(H/2), ceil(W/2)]``, ``edge_logits`` its
      logits, ``edge_side_logits`` the four side outputs' logits (same shape), for RCF deep
      supervision; all ``None`` when ``use_edge=False``.

    The same dict is returned in train and eval mode. ``forward(left, right, return_volume=True)``
    adds ``cost_volume``, ``corr_1d`` ``Tensor[B, max_disp + 1, ceil(H/2), ceil(W/2)]`` (channel
    k: displacement k at 1/2), for :class:`edgestereo.losses.VolumeLoss`.
    """

    def __init__(self, pyramid: str = "RP_4", max_disp: int = 96, use_edge: bool = True,
                 width: float = 1.0, blocks=(3, 4, 6, 3), embed_edge: bool | None = None,
                 stem: str = "deep", input_norm: str = "none", head_relu: bool = True, corr_norm: str = "none",
                 coarse_prior: bool = False, ops: str = "native"):
        super().__init__()
        embed_edge = use_edge if embed_edge is None else embed_edge
        blocks = _check_config(pyramid, max_disp, use_edge, width, blocks, embed_edge, stem, input_norm, head_relu,
                               corr_norm, coarse_prior)
        self.config = dict(pyramid=pyramid, max_disp=max_disp, use_edge=use_edge, width=width,
                           blocks=blocks, embed_edge=embed_edge, stem=stem, input_norm=input_norm,
                           head_relu=head_relu, corr_norm=corr_norm, coarse_prior=coarse_prior)
        self._ops = registry.check_backend(ops)
        coarsest = PYRAMIDS[pyramid]
        self.scales = [coarsest >> i for i in range(coarsest.bit_length())]  # e.g. [4, 2, 1]
        self.output_names = [f"s{s}" for s in self.scales]
        if pyramid == "cascade":
            self.scales, self.output_names = [1, 1], ["s1", "cascade"]
        mean, std = (IMAGENET_MEAN, IMAGENET_STD) if input_norm == "imagenet" else ((0.0,) * 3, (1.0,) * 3)
        self.register_buffer("input_mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("input_std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)

        self.stem = Stem(width, stem)
        c = self.stem.out_channels
        self.edge = EdgeBranch(width, blocks[:3], c, self.stem.tap) if use_edge else None
        self.matching = MatchingModule(ops, max_disp, embed_edge, width, in_channels=c, norm=corr_norm)
        self.encoder = Encoder(self.matching.out_channels, width, blocks)
        self.decoder = Decoder(coarsest, width, head_relu)
        for s in self.residual_scales:
            self.add_module(f"rp{s}", ResidualStep(s, ops, width, in_channels=c))
        self.cascade = CascadeRefinement(ops, width, in_channels=c) if pyramid == "cascade" else None
        self._init_weights()

    @property
    def residual_scales(self) -> list[int]:
        """The scales with a residual-pyramid step ``rp{s}`` (none for no_RP and cascade)."""
        return [] if self.config["pyramid"] in ("no_RP", "cascade") else self.scales[1:]

    @classmethod
    def tiny(cls, **overrides) -> "EdgeStereo":
        """The ``tiny`` preset (:data:`TINY`: RP_4, width 1/8, one bottleneck per stage)."""
        return cls(**tiny_config(**overrides))

    @classmethod
    def small(cls, **overrides) -> "EdgeStereo":
        """The ``small`` preset (:data:`SMALL`: RP_4, width 1/4, displacements 0..48), the shipped weights' model."""
        return cls(**small_config(**overrides))

    def _init_weights(self):
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    # -- op backend ------------------------------------------------------------------
    @property
    def ops(self) -> str:
        """The op backend: "native" (our kernels) or "reference" (pure torch)."""
        return self._ops

    def set_ops(self, ops: str) -> "EdgeStereo":
        """Switches every op of the model to another backend (same weights)."""
        self._ops = registry.check_backend(ops)
        for m in self.modules():
            if isinstance(m, OpModule):
                m.ops = ops
        return self

    # -- parameter groups for the three training stages ---------------------------------
    def stem_modules(self) -> list[nn.Module]:
        return [self.stem]

    def edge_modules(self) -> list[nn.Module]:
        """The edge branch (empty without it). ``conv_edge_trans``, the edge feature
        embedding, belongs to the disparity branch: it is trained with it in stage 2."""
        return [] if self.edge is None else [self.edge]

    def disparity_modules(self) -> list[nn.Module]:
        return [self.matching, self.encoder, self.decoder] + [
            getattr(self, f"rp{s}") for s in self.residual_scales] + (
            [] if self.cascade is None else [self.cascade])

    def stem_parameters(self) -> list[nn.Parameter]:
        return [p for m in self.stem_modules() for p in m.parameters()]

    def edge_parameters(self) -> list[nn.Parameter]:
        return [p for m in self.edge_modules() for p in m.parameters()]

    def disparity_parameters(self) -> list[nn.Parameter]:
        return [p for m in self.disparity_modules() for p in m.parameters()]

    # -- forward ---------------------------------------------------------------------
    def _prepare(self, x):
        """Normalised (``input_norm``) and padded to a multiple of 8."""
        if self.config["input_norm"] != "none":
            x = (x - self.input_mean.to(x.dtype)) / self.input_std.to(x.dtype)
        return _pad(x)

    def _edge_outputs(self, stem_left, h, w):
        if self.edge is None:
            return {"edge": None, "edge_logits": None, "edge_side_logits": None}, None
        e = self.edge(stem_left)
        return {
            "edge": _crop(e["edge"], h, w, 2),
            "edge_logits": _crop(e["logits"], h, w, 2),
            "edge_side_logits": [_crop(t, h, w, 2) for t in e["side_logits"]],
        }, e["features"]

    def forward_edge(self, left: torch.Tensor) -> dict:
        """Stem + edge branch only (training stage 1): ``Tensor[B, 3, H, W]`` -> dict with
        ``edge``, ``edge_logits``, ``edge_side_logits`` as in :meth:`forward`."""
        _check_images(left, None)
        if self.edge is None:
            raise RuntimeError("forward_edge: this model was built with use_edge=False")
        h, w = left.shape[-2:]
        out, _ = self._edge_outputs(self.stem(self._prepare(left)), h, w)
        return out

    def forward(self, left: torch.Tensor, right: torch.Tensor, return_volume: bool = False) -> dict:
        _check_images(left, right)
        h, w = left.shape[-2:]
        feats = self.stem(torch.cat([self._prepare(left), self._prepare(right)]))  # [2B, C, Hp/2, Wp/2]
        out, conv_edge = self._edge_outputs(feats[: left.shape[0]], h, w)
        prior = self.config["coarse_prior"]
        hybrid, volume = self.matching(feats, conv_edge, return_volume=True)
        if return_volume:
            out["cost_volume"] = _crop(volume, h, w, 2)
        disp = self.decoder(self.encoder(hybrid))
        if prior:
            disp = disp + volume_prior(volume, self.scales[0])
        disparities = [disp]
        for s in self.residual_scales:
            disp = getattr(self, f"rp{s}")(feats, disp)
            disparities.append(disp)
        if self.cascade is not None:
            disparities.append(self.cascade(feats, disp))
        disparities = [_crop(d, h, w, s) for d, s in zip(disparities, self.scales)]
        out.update(disparities=disparities, scales=list(self.scales),
                   disparity=disparities[-1])
        return out

    def extra_repr(self):
        c = self.config
        extra = "".join(f", {k}={c[k]!r}" for k, default in (("embed_edge", c["use_edge"]), ("stem", "deep"),
                                                              ("input_norm", "none"), ("head_relu", True),
                                                              ("corr_norm", "none"), ("coarse_prior", False))
                        if c[k] != default)
        return (f"pyramid={c['pyramid']!r}, max_disp={c['max_disp']}, use_edge={c['use_edge']}, "
                f"width={c['width']}, blocks={c['blocks']}{extra}, ops={self.ops!r}")


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
