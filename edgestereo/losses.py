"""Training losses of EdgeStereo: multi-scale disparity regression with smoothness, and the edge loss.

Multi-scale disparity loss (the paper's deep supervision over the residual pyramid,
"Multi-stage Training Method and Objective Function": ``C = sum_s C_s`` with
``C_s = lambda_r^s L_r^s + lambda_sm^s L_sm^s``)::

    C = sum_s  lambda_r^s L_r^s  +  lambda_sm^s L_sm^s          s = coarse ... fine

- ``L_r^s = (1 / N_s) sum_{p valid at s} |d_s(p) - g_s(p)|``: the L1 regression loss (paper
  Eq. 3) against the ground truth brought to scale 1/s (:func:`downsample_disparity`), ``N_s``
  its valid pixels in the batch;
- ``L_sm^s``: the edge-aware smoothness (paper Eq. 2, the op ``edge_aware_smoothness`` of the
  selected backend through :mod:`edgestereo_ops.registry`, ``beta = 2``) of ``d_s`` with the edge map resized to scale 1/s
  (:func:`resize_to_scale`), or one of the two baselines of the paper's Table 2 ablation,
  :func:`charbonnier_smoothness` and :func:`second_order_smoothness`;
- the paper's weights for RP_4 (its only published ones), coarse to fine:
  ``lambda_r = (0.6, 0.8, 1.0)``, ``lambda_sm = (0.06, 0.08, 0.1)``.

The outputs need not be at distinct scales: Table 3's cascade model supervises its
full-size disparity before and after the cascaded network (``scales = [1, 1]``); the logged
terms are named after the model's output names (``l1_s4``, ..., ``l1_cascade``).

Edge loss (RCF): :func:`class_balanced_bce` on the fused edge logits and each side output.

Cost-volume loss [ours, not the paper's; off unless ``loss.volume_weight > 0``]:
:class:`VolumeLoss`, a cross-entropy of ``softmax(t * corr_1d)`` over the displacements against
the ground truth at 1/2. It trains the features to match directly, which the regression
losses, several layers further on, did not do in short CPU runs (docs/training_small.md).

Pixel grid: pixel ``i`` at scale 1/s sits on full-resolution pixel ``s i`` (the model's grid,
see :mod:`edgestereo.model.layers`), and every resize here follows it.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from .model.layers import upsample

__all__ = [
    "DisparityLoss",
    "EdgeLoss",
    "VolumeLoss",
    "class_balanced_bce",
    "charbonnier_smoothness",
    "second_order_smoothness",
    "downsample_disparity",
    "resize_to_scale",
    "PAPER_WEIGHTS_R",
    "PAPER_WEIGHTS_SM",
]

PAPER_WEIGHTS_R = (0.6, 0.8, 1.0)  # RP_4, coarse (1/4) to fine (1)
PAPER_WEIGHTS_SM = (0.06, 0.08, 0.1)
EDGE_SCALE = 2  # the edge map is at 1/2 (model output contract)
SMOOTHNESS = ("edge_aware", "charbonnier", "second_order", "none")


def _check_map(name: str, t, channels: int | None = 1) -> None:
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(t).__name__}")
    if t.dim() != 4 or (channels is not None and t.shape[1] != channels):
        c = "C" if channels is None else channels
        raise ValueError(f"{name}: expected a tensor [B, {c}, H, W], got shape {tuple(t.shape)}")


def _box_kernel(s: int, dtype, device) -> torch.Tensor:
    """``[1, 1, K, K]`` weights of a width-s box centred on a pixel: offsets ``|k| <= s/2``, half weight at ``|k| = s/2``."""
    r = s // 2
    w = torch.ones(2 * r + 1, dtype=dtype, device=device)
    if s % 2 == 0:
        w[0] = w[-1] = 0.5
    return (w[:, None] * w[None, :])[None, None]


def _box_down(x: torch.Tensor, weight: torch.Tensor, s: int) -> torch.Tensor:
    """Per-channel box sums ``Tensor[B, C, ceil(H/s), ceil(W/s)]`` centred on pixels ``(s i, s j)``."""
    c = x.shape[1]
    return F.conv2d(x, weight.expand(c, 1, -1, -1), stride=s, padding=s // 2, groups=c)


def downsample_disparity(disparity: torch.Tensor, valid: torch.Tensor, s: int):
    """Ground truth at scale 1/s: ``Tensor[B, 1, H, W]`` -> ``(g_s, valid_s)`` ``[B, 1, ceil(H/s), ceil(W/s)]``.

    ``g_s(i, j) = (1 / s) * sum_k w_k v_k d_k / sum_k w_k v_k`` over the full-resolution pixels ``k``
    of a width-s box centred on ``(s i, s j)`` (the model's grid; half weights on the box's border
    rows/columns when s is even), ``v`` the validity. Only valid pixels are averaged (an invalid
    pixel's value, even NaN, never enters); ``valid_s`` is where the box holds any valid pixel.
    Dense ground truth is thus a box filter (a coarse pixel sees a blend of the surfaces it
    covers, as its prediction does); ``s = 1`` returns the input.
    """
    _check_map("disparity", disparity)
    if valid.shape != disparity.shape:
        raise ValueError(f"valid: expected the shape of disparity {tuple(disparity.shape)}, got {tuple(valid.shape)}")
    if isinstance(s, bool) or not isinstance(s, int) or s < 1:
        raise ValueError(f"s: expected an int scale factor >= 1, got {s!r}")
    v = valid.bool()
    if s == 1:
        return torch.where(v, disparity, torch.zeros_like(disparity)), v
    k = _box_kernel(s, disparity.dtype, disparity.device)
    vf = v.to(disparity.dtype)
    num = _box_down(torch.where(v, disparity, torch.zeros_like(disparity)), k, s)
    den = _box_down(vf, k, s)
    valid_s = den > 0
    g = torch.where(valid_s, num / den.clamp_min(1e-12), torch.zeros_like(num)) / s
    return g, valid_s


def resize_to_scale(x: torch.Tensor, from_scale: int, to_scale: int, size: tuple[int, int]) -> torch.Tensor:
    """A map at scale 1/``from_scale`` brought to 1/``to_scale`` and cropped to ``size``, on the model's grid.

    Finer: the model's bilinear :func:`~edgestereo.model.layers.upsample` by ``from/to``.
    Coarser: the normalised width-``to/from`` box of :func:`downsample_disparity` (an area-like
    average, over pixels inside the image). Differentiable, so smoothness gradients reach the
    edge branch.
    """
    if from_scale == to_scale:
        out = x
    elif from_scale > to_scale:
        if from_scale % to_scale:
            raise ValueError(f"to_scale: expected a divisor of from_scale {from_scale}, got {to_scale}")
        out = upsample(x, from_scale // to_scale)
    else:
        if to_scale % from_scale:
            raise ValueError(f"to_scale: expected a multiple of from_scale {from_scale}, got {to_scale}")
        f = to_scale // from_scale
        k = _box_kernel(f, x.dtype, x.device)
        ones = torch.ones_like(x[:, :1])
        out = _box_down(x, k, f) / _box_down(ones, k, f)
    h, w = size
    if out.shape[-2] < h or out.shape[-1] < w:
        raise ValueError(f"size: {size} is larger than the resized map {tuple(out.shape[-2:])}")
    return out[..., :h, :w]


def charbonnier_smoothness(disparity: torch.Tensor, alpha: float = 0.45, eps: float = 1e-3) -> torch.Tensor:
    """Charbonnier smoothness (Table 2 baseline), ``Tensor[B, 1, H, W]`` -> scalar:

        L = (1 / N) sum rho(dx d) + rho(dy d),   rho(t) = (t^2 + eps^2)^alpha,   N = B H W

    with forward differences ``dx d(y, x) = d(y, x + 1) - d(y, x)`` (likewise ``dy``) over the
    pairs inside the image: the normalisation of the edge-aware loss, so weights compare.
    ``alpha = 0.45`` is the "generalised Charbonnier" of unsupervised flow (Sun et al.);
    ``alpha = 0.5`` is the classic one, a differentiable L1.
    """
    _check_map("disparity", disparity)
    if not (alpha > 0 and eps > 0):
        raise ValueError(f"alpha, eps: expected both > 0, got alpha={alpha}, eps={eps}")
    dx = disparity[..., :, 1:] - disparity[..., :, :-1]
    dy = disparity[..., 1:, :] - disparity[..., :-1, :]
    rho = lambda t: (t * t + eps * eps) ** alpha  # noqa: E731
    return (rho(dx).sum() + rho(dy).sum()) / max(disparity.numel(), 1)


def second_order_smoothness(disparity: torch.Tensor, image: torch.Tensor, beta: float = 1.0) -> torch.Tensor:
    """Second-order smoothness weighted by the image's second-order gradient (Table 2 baseline):

        L = (1 / N) sum |dxx d| exp(-beta |dxx I|) + |dyy d| exp(-beta |dyy I|),   N = B H W

    ``dxx f(y, x) = f(y, x - 1) - 2 f(y, x) + f(y, x + 1)`` for ``1 <= x <= W - 2`` (``dyy`` alike),
    ``|dxx I|`` the mean over the image's channels of the absolute value. It penalises changes of
    slope, so slanted planes are free, and relaxes where the image itself bends. ``disparity``
    ``Tensor[B, 1, H, W]``, ``image`` ``Tensor[B, C, H, W]`` in [0, 1]. ``beta = 1`` is the paper's
    formula (``exp(-|d2 I|)``, no factor; the paper does not say the image's range).
    """
    _check_map("disparity", disparity)
    _check_map("image", image, channels=None)
    if image.shape[0] != disparity.shape[0] or image.shape[-2:] != disparity.shape[-2:]:
        raise ValueError(
            f"image: expected batch and size of disparity {tuple(disparity.shape)}, got {tuple(image.shape)}"
        )
    if not beta >= 0:
        raise ValueError(f"beta: expected beta >= 0, got {beta}")
    dxx = lambda f: f[..., :, :-2] - 2 * f[..., :, 1:-1] + f[..., :, 2:]  # noqa: E731
    dyy = lambda f: f[..., :-2, :] - 2 * f[..., 1:-1, :] + f[..., 2:, :]  # noqa: E731
    wx = torch.exp(-beta * dxx(image).abs().mean(dim=1, keepdim=True))
    wy = torch.exp(-beta * dyy(image).abs().mean(dim=1, keepdim=True))
    total = (dxx(disparity).abs() * wx).sum() + (dyy(disparity).abs() * wy).sum()
    return total / max(disparity.numel(), 1)


def _weights(name: str, weights) -> tuple[float, ...]:
    try:
        w = tuple(float(x) for x in weights)
    except TypeError:
        raise TypeError(f"{name}: expected a sequence of floats, got {weights!r}") from None
    if not w or any(not x >= 0 for x in w):
        raise ValueError(f"{name}: expected one weight >= 0 per scale, got {weights!r}")
    return w


class DisparityLoss(nn.Module):
    """``C = sum_s lambda_r^s L_r^s + lambda_sm^s L_sm^s`` over the model's pyramid (module docstring).

    ``loss(outputs, gt, valid=None, image=None, names=None) -> (total, terms)``: ``outputs`` is the model's
    dict (``disparities`` coarse to fine, ``scales``, ``edge``); ``gt`` ``Tensor[B, 1, H, W]`` the
    full-resolution ground truth, ``valid`` its bool mask (default: finite pixels); ``image`` the
    left image ``Tensor[B, 3, H, W]``, needed by ``smoothness="second_order"``. ``terms`` maps
    ``l1_{name}``, ``smooth_{name}`` and ``disparity_loss`` to detached scalars, for logging:
    ``names`` the model's ``output_names`` (default ``s{s}`` per scale; the cascade model's two
    full-size outputs need its names, ``["s1", "cascade"]``). The names are not in ``outputs``, so
    that the model's outputs hold only tensors and ints (``torch.export`` cannot save strings).

    ``smoothness``: ``"edge_aware"`` (the paper; needs the edge map, through the ``ops``
    backend), ``"charbonnier"``, ``"second_order"`` or ``"none"``. ``weights_r``/``weights_sm``
    must have one weight per pyramid scale, coarse to fine.
    """

    def __init__(
        self,
        weights_r=PAPER_WEIGHTS_R,
        weights_sm=PAPER_WEIGHTS_SM,
        beta: float = 2.0,
        smoothness: str = "edge_aware",
        ops="native",
        charbonnier_alpha: float = 0.45,
        charbonnier_eps: float = 1e-3,
        second_order_beta: float = 1.0,
    ):
        super().__init__()
        self.weights_r = _weights("weights_r", weights_r)
        self.weights_sm = _weights("weights_sm", weights_sm)
        if len(self.weights_r) != len(self.weights_sm):
            raise ValueError(
                f"weights_sm: expected as many weights as weights_r ({len(self.weights_r)}), got {len(self.weights_sm)}"
            )
        if smoothness not in SMOOTHNESS:
            raise ValueError(f"smoothness: expected one of {SMOOTHNESS}, got {smoothness!r}")
        if not beta >= 0:
            raise ValueError(f"beta: expected beta >= 0, got {beta}")
        self.beta, self.smoothness = float(beta), smoothness
        from edgestereo_ops import registry

        # The op through the registry: its module, on the chosen backend.
        self.edge_smoothness = registry.get("edge_aware_smoothness").module(self.beta, "mean", ops=ops)
        self.charbonnier = (float(charbonnier_alpha), float(charbonnier_eps))
        self.second_order_beta = float(second_order_beta)

    def extra_repr(self) -> str:
        return (
            f"weights_r={self.weights_r}, weights_sm={self.weights_sm}, smoothness={self.smoothness!r}, "
            f"beta={self.beta}, ops={self.edge_smoothness.ops!r}"
        )

    def _pyramid(self, outputs, names) -> tuple[list, list, list]:
        try:
            disps, scales = list(outputs["disparities"]), list(outputs["scales"])
        except (KeyError, TypeError):
            raise ValueError("outputs: expected the model's dict with 'disparities' and 'scales'") from None
        if len(disps) != len(scales):
            raise ValueError(f"outputs: {len(disps)} disparities but {len(scales)} scales")
        names = list(names or [f"s{s}" for s in scales])
        if len(names) != len(scales) or len(set(names)) != len(names):
            raise ValueError(f"names: expected {len(scales)} distinct names (the model's output_names), got {names}")
        if len(self.weights_r) != len(scales):
            raise ValueError(
                f"weights_r: expected {len(scales)} weights (one per scale, coarse to fine: {scales}), "
                f"got {len(self.weights_r)}"
            )
        if any(a < b for a, b in zip(scales, scales[1:])):
            raise ValueError(f"outputs['scales']: expected coarse to fine (non-increasing), got {scales}")
        return disps, scales, names

    def _smoothness(self, d, s, outputs, image, size):
        if self.smoothness == "edge_aware":
            edge = outputs.get("edge")
            if edge is None:
                raise ValueError(
                    "outputs['edge']: smoothness='edge_aware' needs the edge map (a use_edge=False model "
                    "has none); use smoothness='charbonnier', 'second_order' or 'none', or weights_sm of 0"
                )
            e = resize_to_scale(edge, EDGE_SCALE, s, d.shape[-2:]).to(d.dtype)
            return self.edge_smoothness(d, e)
        if self.smoothness == "charbonnier":
            return charbonnier_smoothness(d, *self.charbonnier)
        if image is None:
            raise ValueError("image: smoothness='second_order' needs the left image [B, 3, H, W]")
        if tuple(image.shape[-2:]) != size:
            raise ValueError(f"image: expected size {size} (the ground truth's), got {tuple(image.shape[-2:])}")
        return second_order_smoothness(d, resize_to_scale(image.to(d.dtype), 1, s, d.shape[-2:]), self.second_order_beta)

    def forward(self, outputs: dict, gt: torch.Tensor, valid: torch.Tensor | None = None, image=None, names=None):
        disps, scales, names = self._pyramid(outputs, names)
        _check_map("gt", gt)
        valid = torch.isfinite(gt) if valid is None else valid
        if valid.shape != gt.shape:
            raise ValueError(f"valid: expected the shape of gt {tuple(gt.shape)}, got {tuple(valid.shape)}")
        h, w = gt.shape[-2:]
        total = gt.new_zeros(())
        terms = {}
        for i, (d, s, name, wr, wsm) in enumerate(zip(disps, scales, names, self.weights_r, self.weights_sm)):
            expected = (gt.shape[0], 1, -(-h // s), -(-w // s))
            if tuple(d.shape) != expected:
                raise ValueError(
                    f"outputs['disparities'][{i}]: expected shape {expected} at scale 1/{s} of gt "
                    f"{tuple(gt.shape)}, got {tuple(d.shape)}"
                )
            g, v = downsample_disparity(gt.to(d.dtype), valid, s)
            n = v.sum()
            # Mean over valid pixels; no valid pixel gives 0 (still connected to the graph).
            l1 = torch.where(v, (d - g).abs(), torch.zeros_like(d)).sum() / n.clamp_min(1).to(d.dtype)
            term = wr * l1
            terms[f"l1_{name}"] = l1.detach()
            if wsm > 0 and self.smoothness != "none":
                sm = self._smoothness(d, s, outputs, image, (h, w))
                term = term + wsm * sm
                terms[f"smooth_{name}"] = sm.detach()
            total = total + term
        terms["disparity_loss"] = total.detach()
        return total, terms


class VolumeLoss(nn.Module):
    """Cross-entropy of a cost volume against the ground truth at 1/2 [ours].

    ``loss(volume, gt, valid=None) -> Tensor[]``: ``volume`` ``Tensor[B, D, h, w]`` the model's
    ``cost_volume`` (channel k scores displacement k at 1/2; ``EdgeStereo(..., return_volume=True)``),
    ``gt`` ``Tensor[B, 1, H, W]`` full-resolution disparities with ``ceil(H/2) = h``, ``ceil(W/2) = w``
    and ``valid`` their mask (default: finite pixels). The target is the ground truth at 1/2
    (:func:`downsample_disparity`) as a distribution on the two nearest displacements, linear in
    between (so its expectation is the ground truth); the prediction ``log_softmax(t * volume)``
    over the D channels, ``t = temperature`` (cosine volumes lie in [-1, 1]: t = 10 lets one
    displacement take most of the mass). The mean over pixels whose ground truth lies in
    ``[0, D - 1]``; none gives 0 (still connected to the graph).
    """

    def __init__(self, temperature: float = 10.0):
        super().__init__()
        if not temperature > 0:
            raise ValueError(f"temperature: expected a number > 0, got {temperature}")
        self.temperature = float(temperature)

    def extra_repr(self) -> str:
        return f"temperature={self.temperature}"

    def forward(self, volume: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor | None = None):
        _check_map("volume", volume, channels=None)
        _check_map("gt", gt)
        valid = torch.isfinite(gt) if valid is None else valid
        if valid.shape != gt.shape:
            raise ValueError(f"valid: expected the shape of gt {tuple(gt.shape)}, got {tuple(valid.shape)}")
        b, d, h, w = volume.shape
        expected = (gt.shape[0], -(-gt.shape[-2] // 2), -(-gt.shape[-1] // 2))
        if (b, h, w) != expected:
            raise ValueError(f"volume: expected shape [{expected[0]}, D, {expected[1]}, {expected[2]}] "
                             f"(1/2 of gt {tuple(gt.shape)}), got {tuple(volume.shape)}")
        g, v = downsample_disparity(gt.to(volume.dtype), valid, 2)
        v = v & (g >= 0) & (g <= d - 1)
        g = torch.where(v, g, torch.zeros_like(g))  # never an index from a pixel without ground truth
        lo = g.floor()
        frac = g - lo
        lo_i = lo.long()  # in [0, D - 1]: g is, on every pixel, after the where above
        hi_i = (lo_i + 1).clamp_max(d - 1)
        logp = F.log_softmax(self.temperature * volume, dim=1)
        ce = -((1 - frac) * logp.gather(1, lo_i) + frac * logp.gather(1, hi_i))
        return torch.where(v, ce, torch.zeros_like(ce)).sum() / v.sum().clamp_min(1).to(ce.dtype)


def class_balanced_bce(
    logits: torch.Tensor, labels: torch.Tensor, eta: float = 0.5, lam: float = 1.1, reduction: str = "mean"
) -> torch.Tensor:
    """RCF's class-balanced binary cross-entropy. ``logits``, ``labels``: ``Tensor[B, 1, H, W]``.

    Labels are edge probabilities in [0, 1]. Per image: ``Y+ = {label >= eta}`` (target 1),
    ``Y- = {label = 0}`` (target 0), pixels with ``0 < label < eta`` are ignored. With
    ``|Y| = |Y+| + |Y-|``, positives weigh ``alpha = |Y-| / |Y|`` and negatives
    ``beta = lam |Y+| / |Y|`` (``lam = 1.1``)::

        l(b) = sum_{j in Y+} alpha BCE(x_j, 1) + sum_{j in Y-} beta BCE(x_j, 0)

    ``reduction="sum"``: ``sum_b l(b)`` (RCF's Caffe loss); ``"mean"``: ``mean_b l(b) / |Y(b)|``,
    independent of image size (an image without labelled pixels contributes 0).
    """
    _check_map("logits", logits)
    _check_map("labels", labels)
    if labels.shape != logits.shape:
        raise ValueError(f"labels: expected the shape of logits {tuple(logits.shape)}, got {tuple(labels.shape)}")
    if not 0 < eta <= 1:
        raise ValueError(f"eta: expected 0 < eta <= 1, got {eta}")
    if reduction not in ("mean", "sum"):
        raise ValueError(f"reduction: expected 'mean' or 'sum', got {reduction!r}")
    labels = labels.to(logits.dtype)
    pos, neg = labels >= eta, labels == 0
    n_pos = pos.flatten(1).sum(1).to(logits.dtype).view(-1, 1, 1, 1)
    n_neg = neg.flatten(1).sum(1).to(logits.dtype).view(-1, 1, 1, 1)
    n = (n_pos + n_neg).clamp_min(1)
    weight = torch.where(pos, n_neg / n, torch.where(neg, lam * n_pos / n, torch.zeros_like(labels)))
    bce = F.binary_cross_entropy_with_logits(logits, pos.to(logits.dtype), reduction="none")
    per_image = (weight * bce).flatten(1).sum(1)
    if reduction == "sum":
        return per_image.sum()
    return (per_image / n.flatten()).mean()


class EdgeLoss(nn.Module):
    """RCF-style deep supervision of the edge branch: ``fuse_weight * l(fused) + side_weight * sum_k l(side_k)``.

    ``loss(outputs, labels) -> (total, terms)``, with ``outputs`` the model's dict
    (``edge_logits`` and ``edge_side_logits`` at 1/2) and ``labels`` ``Tensor[B, 1, H, W]`` edge
    probabilities at full resolution. The logits are brought up to the labels (the model's
    bilinear upsampling, then cropped), so the labels are never resampled; logits already at the
    labels' size are used as they are. ``l`` is :func:`class_balanced_bce`.
    """

    def __init__(self, eta: float = 0.5, lam: float = 1.1, side_weight: float = 1.0, fuse_weight: float = 1.0,
                 reduction: str = "mean"):  # fmt: skip
        super().__init__()
        if not (side_weight >= 0 and fuse_weight >= 0):
            raise ValueError(f"side_weight, fuse_weight: expected >= 0, got {side_weight}, {fuse_weight}")
        class_balanced_bce(torch.zeros(1, 1, 1, 1), torch.zeros(1, 1, 1, 1), eta, lam, reduction)  # check now
        self.eta, self.lam, self.reduction = float(eta), float(lam), reduction
        self.side_weight, self.fuse_weight = float(side_weight), float(fuse_weight)

    def extra_repr(self) -> str:
        return f"eta={self.eta}, lam={self.lam}, side_weight={self.side_weight}, fuse_weight={self.fuse_weight}"

    def _to_labels(self, name: str, logits, labels) -> torch.Tensor:
        _check_map(name, logits)
        h, w = labels.shape[-2:]
        if logits.shape[-2:] == labels.shape[-2:]:
            return logits
        expected = (-(-h // EDGE_SCALE), -(-w // EDGE_SCALE))
        if tuple(logits.shape[-2:]) != expected:
            raise ValueError(
                f"{name}: expected size {(h, w)} or {expected} (1/{EDGE_SCALE} of labels), got {tuple(logits.shape[-2:])}"
            )
        return resize_to_scale(logits, EDGE_SCALE, 1, (h, w))

    def forward(self, outputs: dict, labels: torch.Tensor):
        _check_map("labels", labels)
        fused = outputs.get("edge_logits")
        if fused is None:
            raise ValueError("outputs['edge_logits']: expected the edge logits (a use_edge=False model has none)")
        sides = outputs.get("edge_side_logits") or []
        loss = lambda x: class_balanced_bce(x, labels, self.eta, self.lam, self.reduction)  # noqa: E731
        fuse = loss(self._to_labels("outputs['edge_logits']", fused, labels))
        total = self.fuse_weight * fuse
        terms = {"edge_fuse": fuse.detach()}
        for k, side in enumerate(sides):
            sl = loss(self._to_labels(f"outputs['edge_side_logits'][{k}]", side, labels))
            total = total + self.side_weight * sl
            terms[f"edge_side{k + 1}"] = sl.detach()
        terms["edge_loss"] = total.detach()
        return total, terms
