"""Resizing ground truth without inventing values.

Bilinear resizing of a disparity map averages across depth discontinuities (inventing depths
nobody measured) and, for sparse ground truth such as KITTI's, averages valid pixels with the
zeros of invalid ones. :func:`resize_disparity` instead gives every output pixel the value of
one valid input pixel (times the horizontal scale factor) or marks it invalid:

1. *footprint pick* (downscaling): input pixel ``(y, x)`` falls into output pixel
   ``(floor((y + 0.5) sy), floor((x + 0.5) sx))`` (``sy = H'/H``, ``sx = W'/W``); among the valid
   input pixels falling into an output pixel, the one whose centre is nearest the output pixel's
   centre wins (ties: the lowest flat index, so the result is deterministic);
2. *nearest* (upscaling, and output pixels no input centre falls into): the input pixel nearest
   the output pixel's centre, ``floor((i + 0.5) / s)``, if it is valid.

When downscaling, (1) keeps every output pixel whose footprint holds a valid input pixel
(plain nearest sampling would drop it whenever the one sampled pixel is invalid); when
upscaling, (2) is plain nearest-neighbour resizing.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["resize_disparity", "resize_edge", "resize_image", "resize_mask"]


def _nearest_index(n_out: int, n_in: int, device) -> torch.Tensor:
    i = torch.arange(n_out, device=device, dtype=torch.float64)
    return ((i + 0.5) * (n_in / n_out)).floor().long().clamp_(0, n_in - 1)


def resize_disparity(disparity: torch.Tensor, valid: torch.Tensor, size: tuple[int, int]):
    """``(disparity, valid)`` ``Tensor[..., H, W]`` -> ``Tensor[..., H', W']`` of ``size``, values x ``W'/W``.

    See the module docstring for the method. Invalid output pixels hold 0.
    """
    if disparity.shape != valid.shape:
        raise ValueError(f"valid: expected the shape of disparity {tuple(disparity.shape)}, got {tuple(valid.shape)}")
    if disparity.dim() < 2:
        raise ValueError(f"disparity: expected a tensor [..., H, W], got shape {tuple(disparity.shape)}")
    h, w = disparity.shape[-2:]
    oh, ow = int(size[0]), int(size[1])
    if oh < 1 or ow < 1 or h < 1 or w < 1:
        raise ValueError(f"size: expected a positive output size and a non-empty input, got {size} from {(h, w)}")
    lead = disparity.shape[:-2]
    d = disparity.reshape(-1, h * w)
    v = valid.reshape(-1, h * w).bool()
    dev = d.device
    # (2) nearest pixel for every output pixel.
    iy, ix = _nearest_index(oh, h, dev), _nearest_index(ow, w, dev)
    near = (iy[:, None] * w + ix[None, :]).reshape(-1)
    out_d, out_v = d[:, near], v[:, near]
    # (1) footprint pick among valid input pixels, where any falls into the output pixel.
    sy, sx = oh / h, ow / w
    yc = torch.arange(h, device=dev, dtype=torch.float64) + 0.5
    xc = torch.arange(w, device=dev, dtype=torch.float64) + 0.5
    ty, tx = (yc * sy).floor().long().clamp_(max=oh - 1), (xc * sx).floor().long().clamp_(max=ow - 1)
    dist = ((ty + 0.5) / sy - yc)[:, None] ** 2 + ((tx + 0.5) / sx - xc)[None, :] ** 2  # in input pixels^2
    target = (ty[:, None] * ow + tx[None, :]).reshape(-1)
    # One int64 key per input pixel, distance first and flat index second: the min is unique.
    key = (dist.reshape(-1) * 2**20).round().long() * (h * w) + torch.arange(h * w, device=dev)
    big = torch.iinfo(torch.long).max
    keys = torch.where(v, key.expand_as(d), torch.full_like(d, big, dtype=torch.long))
    best = torch.full((d.shape[0], oh * ow), big, dtype=torch.long, device=dev)
    best.scatter_reduce_(1, target.expand_as(keys), keys, reduce="amin")
    picked = best != big
    src = torch.where(picked, best % (h * w), torch.zeros_like(best))
    out_d = torch.where(picked, torch.gather(d, 1, src), out_d)
    out_v = picked | out_v
    out_d = torch.where(out_v, out_d * (ow / w), torch.zeros_like(out_d))
    return out_d.reshape(*lead, oh, ow), out_v.reshape(*lead, oh, ow)


def resize_image(image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear ``Tensor[C, H, W]`` resize, antialiased when shrinking."""
    h, w = image.shape[-2:]
    shrink = size[0] < h or size[1] < w
    return F.interpolate(image[None], size=size, mode="bilinear", align_corners=False, antialias=shrink)[0]


def resize_edge(edge: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Edge map ``Tensor[1, H, W]``: max over each output pixel's footprint when shrinking, nearest otherwise.

    The max keeps a one-pixel edge present after shrinking and keeps the label values as they are
    (a blur would create intermediate probabilities, which the edge loss ignores or mislabels).
    """
    h, w = edge.shape[-2:]
    if size[0] <= h and size[1] <= w:
        return F.adaptive_max_pool2d(edge[None], size)[0]
    return F.interpolate(edge[None], size=size, mode="nearest-exact")[0]


def resize_mask(mask: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bool ``Tensor[1, H, W]``, nearest neighbour."""
    return F.interpolate(mask[None].float(), size=size, mode="nearest-exact")[0] > 0.5
