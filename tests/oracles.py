"""Independent float64 oracles of the three ops: naive loops over every output element,
written from the definitions in the README (not from the vectorised references of
edgestereo_ops.reference, which are also the fallback, nor from the kernels).

Each takes float64 tensors (or anything convertible) and an incoming gradient of the
output, and returns ``(output, gradients)`` as float64 tensors. Slow: for small shapes.
"""
from __future__ import annotations

import math

import torch


def _lists(*tensors):
    return [t.detach().double().tolist() for t in tensors]


def correlation1d(left, right, max_disp, min_disp=0, stride=1, groups=1, grad=None):
    """out[b, g, i, y, x] = (1 / Cg) sum_{c in group g} left[b, c, y, x] right[b, c, y, x - d_i]."""
    b_, c_, h_, w_ = left.shape
    disps = list(range(min_disp, max_disp + 1, stride))
    cg = c_ // groups
    L, R = _lists(left, right)
    G = None if grad is None else _lists(grad.reshape(b_, groups, len(disps), h_, w_))[0]
    out = [[[[[0.0] * w_ for _ in range(h_)] for _ in disps] for _ in range(groups)] for _ in range(b_)]
    gl = [[[[0.0] * w_ for _ in range(h_)] for _ in range(c_)] for _ in range(b_)]
    gr = [[[[0.0] * w_ for _ in range(h_)] for _ in range(c_)] for _ in range(b_)]
    for b in range(b_):
        for g in range(groups):
            for i, d in enumerate(disps):
                for y in range(h_):
                    for x in range(w_):
                        xr = x - d
                        if not 0 <= xr < w_:
                            continue
                        acc = 0.0
                        for c in range(g * cg, (g + 1) * cg):
                            acc += L[b][c][y][x] * R[b][c][y][xr]
                            if G is not None:
                                gl[b][c][y][x] += G[b][g][i][y][x] * R[b][c][y][xr] / cg
                                gr[b][c][y][xr] += G[b][g][i][y][x] * L[b][c][y][x] / cg
                        out[b][g][i][y][x] = acc / cg
    out = torch.tensor(out, dtype=torch.float64).reshape(b_, groups, len(disps), h_, w_)
    out = out[:, 0] if groups == 1 else out
    grads = (torch.tensor(gl, dtype=torch.float64).reshape(left.shape),
             torch.tensor(gr, dtype=torch.float64).reshape(left.shape))
    return out, grads


def disparity_warp(features, disparity, padding_mode="zeros", grad=None):
    """Returns ``((out, mask), (grad_features, grad_disparity))``: linear interpolation of
    each row at x - disparity, taps outside the row 0 ("zeros"), or the position clamped
    to [0, W - 1] with no disparity gradient where clamped, the borders included ("border");
    a non-finite disparity samples nothing."""
    b_, c_, h_, w_ = features.shape
    disparity = disparity.reshape(b_, 1, h_, w_)
    F, D = _lists(features, disparity)
    G = None if grad is None else _lists(grad)[0]
    out = [[[[0.0] * w_ for _ in range(h_)] for _ in range(c_)] for _ in range(b_)]
    mask = [[[[0.0] * w_ for _ in range(h_)]] for _ in range(b_)]
    gf = [[[[0.0] * w_ for _ in range(h_)] for _ in range(c_)] for _ in range(b_)]
    gd = [[[[0.0] * w_ for _ in range(h_)]] for _ in range(b_)]
    for b in range(b_):
        for y in range(h_):
            for x in range(w_):
                xs = x - D[b][0][y][x]
                if not math.isfinite(xs):
                    continue
                slope_passes = True
                if padding_mode == "border":
                    slope_passes = 0 < xs < w_ - 1
                    xs = min(max(xs, 0.0), float(w_ - 1))
                mask[b][0][y][x] = 1.0 if 0 <= xs <= w_ - 1 else 0.0
                x0 = math.floor(xs)
                wt = xs - x0
                taps = [(x0, 1.0 - wt), (x0 + 1, wt)]
                for c in range(c_):
                    row = F[b][c][y]
                    val = lambda k: row[k] if 0 <= k < w_ else 0.0  # noqa: E731
                    out[b][c][y][x] = sum(weight * val(k) for k, weight in taps)
                    if G is None:
                        continue
                    g = G[b][c][y][x]
                    for k, weight in taps:
                        if 0 <= k < w_:
                            gf[b][c][y][k] += g * weight
                    if slope_passes:
                        gd[b][0][y][x] -= g * (val(x0 + 1) - val(x0))
    t = lambda v, shape: torch.tensor(v, dtype=torch.float64).reshape(shape)  # noqa: E731
    return ((t(out, features.shape), t(mask, (b_, 1, h_, w_))),
            (t(gf, features.shape), t(gd, (b_, 1, h_, w_))))


def edge_aware_smoothness(disparity, edge, beta=2.0, mask=None, reduction="mean", grad=None):
    """L = (1/N) sum over terms |d(p') - d(p)| exp(-beta |E(p') - E(p)|), p' the right and the
    lower neighbour of p, both pixels inside (and valid); N = B H W or the valid count."""
    b_, _, h_, w_ = disparity.shape
    D, E = _lists(disparity, edge)
    V = [[[[True] * w_ for _ in range(h_)]] for _ in range(b_)] if mask is None else \
        (mask.detach() != 0).tolist()
    per = [[[[0.0] * w_ for _ in range(h_)]] for _ in range(b_)]
    terms = []  # (b, y, x, y2, x2, |dd|, weight, sign dd, sign de)
    for b in range(b_):
        for y in range(h_):
            for x in range(w_):
                for y2, x2 in ((y, x + 1), (y + 1, x)):
                    if y2 >= h_ or x2 >= w_ or not (V[b][0][y][x] and V[b][0][y2][x2]):
                        continue
                    dd = D[b][0][y2][x2] - D[b][0][y][x]
                    de = E[b][0][y2][x2] - E[b][0][y][x]
                    weight = math.exp(-beta * abs(de))
                    per[b][0][y][x] += abs(dd) * weight
                    terms.append((b, y, x, y2, x2, abs(dd), weight, _sign(dd), _sign(de)))
    n = b_ * h_ * w_ if mask is None else sum(v for plane in V for row in plane[0] for v in row)
    per_t = torch.tensor(per, dtype=torch.float64).reshape(b_, 1, h_, w_)
    if reduction == "none":
        out = per_t
    else:
        out = per_t.sum()
        if reduction == "mean":
            out = out / n if n > 0 else torch.zeros((), dtype=torch.float64)
    if grad is None:
        return out, None
    scale = None
    if reduction != "none":
        scale = float(grad) / (n if reduction == "mean" and n > 0 else 1)
        if reduction == "mean" and n == 0:
            scale = 0.0
    G = None if reduction != "none" else _lists(grad)[0]
    gd = [[[[0.0] * w_ for _ in range(h_)]] for _ in range(b_)]
    ge = [[[[0.0] * w_ for _ in range(h_)]] for _ in range(b_)]
    for b, y, x, y2, x2, add, weight, sdd, sde in terms:
        g = scale if G is None else G[b][0][y][x]
        gd[b][0][y2][x2] += g * sdd * weight
        gd[b][0][y][x] -= g * sdd * weight
        de_grad = g * add * weight * (-beta) * sde
        ge[b][0][y2][x2] += de_grad
        ge[b][0][y][x] -= de_grad
    t = lambda v: torch.tensor(v, dtype=torch.float64).reshape(b_, 1, h_, w_)  # noqa: E731
    return out, (t(gd), t(ge))


def _sign(v: float) -> float:
    """The derivative of |v|: torch's, 0 at 0."""
    return 1.0 if v > 0 else -1.0 if v < 0 else 0.0
