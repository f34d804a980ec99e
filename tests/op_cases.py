"""Per-op test data, keyed by the op's name in edgestereo_ops.registry: small valid
arguments for the public function, the dispatcher op and its backward, and the op's
float64 oracle. The registry-driven tests (test_dispatch.py, test_oracles.py) fail for
an op that has no entry here."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch

import oracles


@dataclass(frozen=True)
class Case:
    args: tuple  # arguments of the public function (tensors first)
    op_args: tuple  # arguments of the dispatcher op
    grad_inputs: tuple  # the indices of op_args that are differentiable
    oracle: Callable  # (*args, grad=...) -> (output(s), gradients)
    backward_args: Callable  # (grad_output, need_a, need_b) -> arguments of the backward op


def _gen(seed):
    return torch.Generator().manual_seed(seed)


def correlation1d(dtype, device="cpu", requires_grad=False, seed=0):
    g = _gen(seed)
    left = torch.randn(2, 6, 3, 11, generator=g, dtype=dtype)
    right = torch.randn(2, 6, 3, 11, generator=g, dtype=dtype)
    left, right = (t.to(device).requires_grad_(requires_grad) for t in (left, right))
    params = (5, -2, 1, 3)  # max_disp, min_disp, stride, groups
    return Case((left, right, *params), (left, right, *params), (0, 1), oracles.correlation1d,
                lambda grad, *need: (grad, left, right, *params, *need))


def disparity_warp(dtype, device="cpu", requires_grad=False, seed=0):
    g = _gen(seed)
    features = torch.randn(2, 3, 4, 13, generator=g, dtype=dtype)
    # Fractional parts away from 0: the slope jumps at integer sample positions.
    whole = torch.randint(-3, 8, (2, 1, 4, 13), generator=g).to(dtype)
    disparity = whole + 0.2 + 0.6 * torch.rand(2, 1, 4, 13, generator=g, dtype=dtype)
    features, disparity = (t.to(device).requires_grad_(requires_grad) for t in (features, disparity))
    return Case((features, disparity, "border"), (features, disparity, "border", True), (0, 1),
                oracles.disparity_warp, lambda grad, *need: (grad, features, disparity, "border", *need))


def edge_aware_smoothness(dtype, device="cpu", requires_grad=False, seed=0):
    g = _gen(seed)
    disparity = 4 * torch.randn(2, 1, 5, 9, generator=g, dtype=dtype)
    edge = torch.rand(2, 1, 5, 9, generator=g, dtype=dtype)
    mask = torch.rand(2, 1, 5, 9, generator=g) > 0.2
    disparity, edge = (t.to(device).requires_grad_(requires_grad) for t in (disparity, edge))
    mask = mask.to(device)
    args = (disparity, edge, 1.5, mask, "sum")
    return Case(args, args, (0, 1), oracles.edge_aware_smoothness, lambda grad, *need: (grad, *args, *need))


CASES: dict[str, Callable[..., Case]] = {
    "correlation1d": correlation1d,
    "disparity_warp": disparity_warp,
    "edge_aware_smoothness": edge_aware_smoothness,
}
