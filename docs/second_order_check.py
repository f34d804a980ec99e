"""Checks the second-order formulas of docs/second_order.md numerically: each written as
plain torch code (and, where the formula is one, our native kernels), against
torch.autograd through edgestereo_ops.reference with create_graph=True, float64.

    python docs/second_order_check.py     # prints the largest difference of each term
"""
import torch
import edgestereo_ops as E
from edgestereo_ops import reference as R
torch.manual_seed(0)
dt = torch.float64
ops = torch.ops.edgestereo_ops

# ---- correlation: backward(G, L, R) -> (gL, gR); double backward given (ggL, ggR)
B, C, H, W = 2, 6, 3, 11; args = (5, -2, 1, 3)
L = torch.randn(B, C, H, W, dtype=dt, requires_grad=True); Rt = torch.randn(B, C, H, W, dtype=dt, requires_grad=True)
out = R.correlation1d(L, Rt, *args)
G = torch.randn_like(out, requires_grad=True)
gL, gR = torch.autograd.grad(out, (L, Rt), G, create_graph=True)
ggL, ggR = torch.randn_like(gL), torch.randn_like(gR)
want = torch.autograd.grad((gL * ggL).sum() + (gR * ggR).sum(), (G, L, Rt))
# formulas with the native ops: gG = corr(ggL, R) + corr(L, ggR); (dL, dR) = corr_backward(G, left=ggL, right=ggR)
G5 = G.detach().view(B, 3, -1, H, W)
gG = E.correlation1d(ggL, Rt.detach(), *args) + E.correlation1d(L.detach(), ggR, *args)
dL, dR = ops.correlation1d_backward(G5, ggL, ggR, *args, True, True)
print("corr gG", (gG - want[0]).abs().max().item(), "dL", (dL - want[1]).abs().max().item(), "dR", (dR - want[2]).abs().max().item())

# ---- warp
for mode in ("zeros", "border"):
    F_ = torch.randn(B, C, H, W, dtype=dt, requires_grad=True)
    whole = torch.randint(-3, 13, (B, 1, H, W)).to(dt)
    D = (whole + 0.2 + 0.6 * torch.rand(B, 1, H, W, dtype=dt)).requires_grad_()
    out = R.disparity_warp(F_, D, mode)
    G = torch.randn_like(out, requires_grad=True)
    gF, gD = torch.autograd.grad(out, (F_, D), G, create_graph=True)
    ggF, ggD = torch.randn_like(gF), torch.randn_like(gD)
    want = torch.autograd.grad((gF * ggF).sum() + (gD * ggD).sum(), (G, F_, D), allow_unused=True)
    Fd, Dd, Gd = F_.detach(), D.detach(), G.detach()
    x = torch.arange(W, dtype=dt)
    xs = x - Dd
    k = torch.ones_like(xs) if mode == "zeros" else ((xs > 0) & (xs < W - 1)).to(dt)  # position differentiable
    if mode == "border": xs = xs.clamp(0, W - 1)
    x0 = torch.floor(xs)
    m0 = ((x0 >= 0) & (x0 <= W - 1)).to(dt); m1 = ((x0 + 1 >= 0) & (x0 + 1 <= W - 1)).to(dt)
    tap = lambda T, xi: torch.gather(T, 3, xi.clamp(0, W - 1).long().expand_as(T))
    slope = lambda T: m1 * tap(T, x0 + 1) - m0 * tap(T, x0)   # d warp(T) / d xs, per channel
    # gG = warp(ggF, D) + ggD * d out/d D  (d out / d D = -k * slope(F))
    gG = E.disparity_warp(ggF, Dd, mode) - ggD * k * slope(Fd)
    # gF: scatter of G * ggD * k with weights +m0 at x0, -m1 at x0 + 1
    Hc = Gd * ggD * k
    gF2 = torch.zeros_like(Fd).scatter_add_(3, x0.clamp(0, W - 1).long().expand_as(Fd), Hc * m0) \
                              .scatter_add_(3, (x0 + 1).clamp(0, W - 1).long().expand_as(Fd), -Hc * m1)
    # gD: the disparity gradient of warp(ggF, D) for the incoming G (the native backward with features = ggF)
    _, gD2 = ops.disparity_warp_backward(Gd, ggF, Dd, mode, False, True)
    print("warp", mode, "gG", (gG - want[0]).abs().max().item(), "gF", (gF2 - want[1]).abs().max().item(),
          "gD", (gD2 - (want[2] if want[2] is not None else 0)).abs().max().item())

# ---- smoothness (mean, mask)
d = (4 * torch.randn(B, 1, 5, 9, dtype=dt)).requires_grad_(); e = torch.rand(B, 1, 5, 9, dtype=dt, requires_grad=True)
mask = torch.rand(B, 1, 5, 9) > 0.2; beta = 1.5
loss = R.edge_aware_smoothness(d, e, beta, mask, "mean")
G = torch.tensor(0.7, dtype=dt, requires_grad=True)
gd, ge = torch.autograd.grad(loss, (d, e), G, create_graph=True)
ggd, gge = torch.randn_like(gd), torch.randn_like(ge)
want = torch.autograd.grad((gd * ggd).sum() + (ge * gge).sum(), (G, d, e))
N = mask.sum().clamp(min=1).to(dt)
def terms(axis):
    a = d.detach().diff(dim=axis); b = e.detach().diff(dim=axis)
    v = (mask.narrow(axis, 1, mask.shape[axis] - 1) & mask.narrow(axis, 0, mask.shape[axis] - 1)).to(dt)
    return a, b, v
def adjoint(t, axis):  # D^T: pixel p gets -t[p] (as the first pixel of its term) + t[p-1] (as the second)
    pad = [0, 0] * (3 - axis) + [1, 1]
    tp = torch.nn.functional.pad(t, pad)
    return tp.narrow(axis, 0, tp.shape[axis] - 1) - tp.narrow(axis, 1, tp.shape[axis] - 1)
gG = (gd.detach() * ggd).sum() / G.detach() + (ge.detach() * gge).sum() / G.detach()
dd = torch.zeros_like(d); de = torch.zeros_like(e)
for axis in (3, 2):
    a, b, v = terms(axis)
    ex = torch.exp(-beta * b.abs())
    Dgd, Dge = ggd.diff(dim=axis), gge.diff(dim=axis)
    s = G.detach() / N * v
    dd += adjoint(s * (-beta) * a.sign() * b.sign() * ex * Dge, axis)
    de += adjoint(s * ((-beta) * a.sign() * b.sign() * ex * Dgd + beta**2 * a.abs() * b.sign()**2 * ex * Dge), axis)
print("smoothness gG", (gG - want[0]).abs().item(), "dd", (dd - want[1]).abs().max().item(), "de", (de - want[2]).abs().max().item())
