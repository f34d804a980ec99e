"""ONNX translations of the three ops, for ``torch.onnx.export(..., dynamo=True)``.

Each op is lowered to standard ONNX operators (opset 18 semantics, valid in any later
opset), so an exported model runs on any ONNX runtime without this package::

    from edgestereo_ops.onnx import export_onnx
    export_onnx(model, (left, right), "model.onnx")

or, with the exporter's own arguments::

    torch.onnx.export(model, args, "model.onnx", dynamo=True,
                      custom_translation_table=edgestereo_ops.onnx.translation_table())

The translations follow ``edgestereo_ops.reference`` formula for formula (see each
function); the tests compare them with the native kernels through onnxruntime. Shapes
may be dynamic (batch, height, width, channels); the parameters of each op (the
displacement range, the padding mode, ...) are fixed in the graph. Needs the ``onnx``
extra: ``pip install "edgestereo[onnx]"`` (onnx, onnxscript, onnxruntime).
"""
from __future__ import annotations

import os

import numpy as np
import torch

try:
    import onnx_ir as ir
    from onnxscript import opset18 as op
except ImportError as exc:  # pragma: no cover - only without the extra
    raise ImportError(
        "edgestereo_ops.onnx needs onnxscript (and onnx, onnxruntime to run the result): "
        'pip install "edgestereo[onnx]"'
    ) from exc

__all__ = ["translation_table", "export_onnx", "MIN_OPSET"]

MIN_OPSET = 18  # the opset the translations are written in (torch's own ONNX library's)
_INT64_MAX = 2**63 - 1
# Output columns per correlation MatMul tile. Per tile, T x (T + span) channel sums give
# T x D outputs: a small T computes fewer unused sums, a large one makes bigger products.
# onnxruntime, full network's sizes at 272x480, T = 16 / 32 / 64 / 128 / the whole row:
# main 70.5 / 64.1 / 68.7 / 68.3 / 64.6 ms, residual 44.1 / 41.4 / 44.1 / 56.3 / 67.4 ms
# (bench/onnx_report.py --variants, AMD EPYC, 2 threads); the whole row also needs
# H x W x W sums in memory at once (2 GB for the residual one at 544x960).
_TILE = 32


def _arange(x, axis: int):
    """0, 1, ..., x.shape[axis] - 1 as int64 (folded to a constant when the size is static)."""
    return op.Range(0, op.Squeeze(op.Shape(x, start=axis, end=axis + 1)), 1)


def _shift(x, axis: int, start: int, end: int):
    """x[..., start:end, ...] along `axis` (a negative end counts from the end)."""
    return op.Slice(x, [start], [end], [axis])


def _diff(x, axis: int):
    """Forward difference along `axis`: x[1:] - x[:-1]."""
    return op.Sub(_shift(x, axis, 1, _INT64_MAX), _shift(x, axis, 0, -1))


def _empty_like(x):
    return op.CastLike(op.Constant(value=ir.tensor(np.zeros((0,), np.float32))), x)


# --- the translations, one per op (arguments: those of the op's schema) ------------


def correlation1d(left, right, max_disp: int, min_disp: int, stride: int, groups: int):
    """``[B, G, D, H, W]`` by tiled matrix products: the columns are cut into tiles of
    ``_TILE``; tile t's left columns [tT, tT + T) meet the T + span right columns
    [tT - d_max, tT + T - d_min) they can be compared with (Gather of the zero-padded,
    channels-last right features), one MatMul per tile and row gives every such pair's
    channel sum, and GatherElements takes the band x - d of it; a division by C/G, then
    a Where zeroes every x whose partner x - d is off the row (so a non-finite left value
    there gives 0, as in the op)."""
    disps = np.arange(min_disp, max_disp + 1, stride, dtype=np.int64)
    d_lo, d_hi = int(disps[0]), int(disps[-1])
    span, t = d_hi - d_lo, _TILE
    # [B, C, H, W] -> [B, G, C/G, H, W]; allowzero: an empty dimension stays 0 (not "copy").
    per_group = op.Div(op.Shape(left, start=1, end=2), groups)
    shape5 = op.Concat(op.Shape(left, start=0, end=1), op.Constant(value_ints=[groups]), per_group,
                       op.Shape(left, start=2, end=4), axis=0)
    lg, rg = op.Reshape(left, shape5, allowzero=1), op.Reshape(right, shape5, allowzero=1)
    width = op.Shape(left, start=3, end=4)
    tiles = op.Div(op.Add(width, t - 1), t)
    tail = op.Sub(op.Mul(tiles, t), width)  # zero columns that complete the last tile
    # Left: [B, G, C/G, H, tiles * T] -> [B, G, H, tiles, C/G, T].
    lp = op.Pad(lg, op.Concat(op.Constant(value_ints=[0] * 9), tail, axis=0))
    lt = op.Reshape(lp, op.Concat(op.Shape(lg, start=0, end=4), tiles, op.Constant(value_ints=[t]), axis=0),
                    allowzero=1)
    lt = op.Transpose(lt, perm=[0, 1, 3, 4, 2, 5])
    # Right, channels last, padded so that padded column p is right column p - pad_lo.
    pad_lo, pad_hi = max(d_hi, 0), max(-d_lo, 0)
    rt = op.Transpose(rg, perm=[0, 1, 3, 4, 2])  # [B, G, H, W, C/G]
    rt = op.Pad(rt, op.Concat(op.Constant(value_ints=[0, 0, 0, pad_lo, 0, 0, 0, 0]),
                              op.Add(tail, pad_hi), op.Constant(value_ints=[0]), axis=0))
    # window[t, k] = padded column of right column tT + k - d_hi
    window = op.Add(op.Unsqueeze(op.Mul(op.Range(0, op.Squeeze(tiles), 1), t), [1]),
                    op.Constant(value=ir.tensor(np.arange(span + t, dtype=np.int64)[None] + pad_lo - d_hi)))
    pairs = op.MatMul(op.Gather(rt, window, axis=3), lt)  # [B, G, H, tiles, T + span, T]
    # Output column j of a tile, displacement d: window row j + d_hi - d.
    band = np.arange(t, dtype=np.int64)[None] + d_hi - disps[:, None]  # [D, T]
    band = op.Expand(op.Constant(value=ir.tensor(band)),
                     op.Concat(op.Shape(pairs, start=0, end=4), op.Constant(value_ints=[len(disps), t]), axis=0))
    volume = op.Transpose(op.GatherElements(pairs, band, axis=4), perm=[0, 1, 4, 2, 3, 5])  # [B, G, D, H, tiles, T]
    volume = op.Reshape(volume, op.Concat(op.Shape(lg, start=0, end=2), op.Constant(value_ints=[len(disps)]),
                                          op.Shape(lg, start=3, end=4), op.Mul(tiles, t), axis=0), allowzero=1)
    volume = op.Div(op.Slice(volume, [0], width, [4]), op.CastLike(per_group, left))
    partner = op.Sub(_arange(left, 3), op.Constant(value=ir.tensor(disps.reshape(-1, 1, 1))))
    inside = op.And(op.GreaterOrEqual(partner, 0), op.Less(partner, width))  # [D, 1, W]
    return op.Where(inside, volume, op.CastLike(0.0, left))


def disparity_warp(features, disparity, padding_mode: str, return_mask: bool):
    """The reference's gather, not ONNX GridSample: xs = x - disparity (clamped to
    [0, W - 1] for "border"); a non-finite xs is parked at -2 and any finite one clipped
    to [-2, W + 1], where it samples the same taps (none off the row), so no value becomes
    an index outside the row; then out = (1 - w) F[x0] + w F[x0 + 1] with GatherElements,
    each tap weighted 0 when off the row. ONNX GridSample normalises x to [-1, 1] and back
    in float32 (2.1e-4 off at W = 480, and 3x slower in onnxruntime: bench/onnx_report.py
    --variants), and at W = 1 its "zeros" mode samples at 0 whatever the position."""
    x = op.CastLike(_arange(features, 3), features)  # [W]
    width = op.CastLike(op.Shape(features, start=3, end=4), features)
    last = op.Squeeze(op.Sub(width, op.CastLike(1.0, features)))
    xs = op.Sub(x, disparity)  # [B, 1, H, W]
    finite = op.Not(op.Or(op.IsNaN(xs), op.IsInf(xs)))
    if padding_mode == "border":
        xs = op.Clip(xs, op.CastLike(0.0, features), last)
    parked = op.CastLike(-2.0, features)
    xs = op.Where(finite, op.Clip(xs, parked, op.Add(last, op.CastLike(2.0, features))), parked)
    x0f = op.Floor(xs)
    frac = op.Sub(xs, x0f)
    zero, one = op.CastLike(0.0, features), op.CastLike(1.0, features)
    w0 = op.Where(op.And(op.GreaterOrEqual(x0f, zero), op.LessOrEqual(x0f, last)), op.Sub(one, frac), zero)
    x1f = op.Add(x0f, one)
    w1 = op.Where(op.And(op.GreaterOrEqual(x1f, zero), op.LessOrEqual(x1f, last)), frac, zero)

    def tap(xf):  # F[b, c, y, clip(xf)] as [B, C, H, W]
        index = op.Cast(op.Clip(xf, zero, op.Max(last, zero)), to=ir.DataType.INT64)
        return op.GatherElements(features, op.Expand(index, op.Shape(features)), axis=3)

    out = op.Add(op.Mul(tap(x0f), w0), op.Mul(tap(x1f), w1))
    if not return_mask:
        return out, _empty_like(features)
    valid = op.And(finite, op.And(op.GreaterOrEqual(xs, zero), op.LessOrEqual(xs, last)))
    return out, op.CastLike(valid, features)


def edge_aware_smoothness(disparity, edge, beta: float, mask, reduction: str):
    """Forward differences (Slice, Sub), |dd| exp(-beta |dE|) (Abs, Mul, Exp), each pixel's
    x- and y-term (Pad, Add), then ReduceSum in double and a division by N (B H W, or the
    valid pixels), as the reference; with a mask, a Where drops the terms that span an
    invalid pixel (whatever it holds, NaN included: the reference also zeroes the
    differences first, which only matters for its gradient)."""
    ddx, dex, ddy, dey = _diff(disparity, 3), _diff(edge, 3), _diff(disparity, 2), _diff(edge, 2)
    zero = op.CastLike(0.0, disparity)
    if mask is not None:
        valid = op.Not(op.Equal(mask, op.CastLike(0, mask)))
        vx = op.And(_shift(valid, 3, 1, _INT64_MAX), _shift(valid, 3, 0, -1))
        vy = op.And(_shift(valid, 2, 1, _INT64_MAX), _shift(valid, 2, 0, -1))
    neg_beta = op.CastLike(-float(beta), disparity)
    tx = op.Mul(op.Abs(ddx), op.Exp(op.Mul(neg_beta, op.Abs(dex))))
    ty = op.Mul(op.Abs(ddy), op.Exp(op.Mul(neg_beta, op.Abs(dey))))
    if mask is not None:
        tx, ty = op.Where(vx, tx, zero), op.Where(vy, ty, zero)
    per_pixel = op.Add(op.Pad(tx, [0, 0, 0, 0, 0, 0, 0, 1]), op.Pad(ty, [0, 0, 0, 0, 0, 0, 1, 0]))
    if reduction == "none":
        return per_pixel
    total = op.ReduceSum(op.Cast(per_pixel, to=ir.DataType.DOUBLE), keepdims=0)
    if reduction == "mean":  # N = B H W or the valid pixels; none of them gives 0, not 0 / 0
        n = op.Size(disparity) if mask is None else op.ReduceSum(op.Cast(valid, to=ir.DataType.INT64), keepdims=0)
        n = op.Cast(op.Max(n, op.Constant(value=ir.tensor(1, ir.DataType.INT64))), to=ir.DataType.DOUBLE)
        total = op.Div(total, n)
    return op.CastLike(total, disparity)


# op name (edgestereo_ops.registry) -> its translation
TRANSLATIONS = {
    "correlation1d": correlation1d,
    "disparity_warp": disparity_warp,
    "edge_aware_smoothness": edge_aware_smoothness,
}


def translation_table() -> dict:
    """``{torch.ops.edgestereo_ops.<op>.default: translation}`` for every op of the
    registry: the ``custom_translation_table`` argument of ``torch.onnx.export``."""
    from .registry import OPS

    missing = sorted(set(OPS) - set(TRANSLATIONS))
    if missing:
        raise NotImplementedError(f"edgestereo_ops.onnx: no ONNX translation of {missing}; "
                                  "each op of the registry needs one in edgestereo_ops/onnx.py")
    return {getattr(torch.ops.edgestereo_ops, name).default: TRANSLATIONS[name] for name in OPS}


def export_onnx(model: torch.nn.Module, args: tuple, path: "str | os.PathLike", *,
                opset_version: int | None = None, custom_translation_table: dict | None = None,
                **kwargs):
    """``torch.onnx.export(model, args, path, dynamo=True)`` with our ops translated.

    ``kwargs`` go to ``torch.onnx.export`` (``input_names``, ``output_names``,
    ``dynamic_shapes``, ...); ``custom_translation_table`` entries of your own are added
    to ours. The weights are stored inside the file (``external_data=False``) unless
    you pass ``external_data=True`` (needed above 2 GB). Returns the ``ONNXProgram``.
    """
    if opset_version is not None and opset_version < MIN_OPSET:
        raise ValueError(f"opset_version: expected >= {MIN_OPSET}, got {opset_version}")
    table = {**translation_table(), **(custom_translation_table or {})}
    kwargs.setdefault("external_data", False)
    return torch.onnx.export(model, tuple(args), os.fspath(path), dynamo=True, opset_version=opset_version,
                             custom_translation_table=table, **kwargs)
