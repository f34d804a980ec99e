"""``edgestereo predict``: disparity and edge maps for stereo pairs, from a checkpoint."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
import torch

from .checkpoint import CheckpointError, load_checkpoint

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".ppm", ".bmp", ".tif", ".tiff")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("left", nargs="?", help="left image, or a folder of left images")
    p.add_argument("right", nargs="?", help="right image, or a folder of right images (same file names)")
    p.add_argument("--list", dest="pair_list", help="a text file of 'LEFT RIGHT' lines (instead of LEFT RIGHT)")
    p.add_argument("-o", "--output", default="predictions", help="output folder (default: %(default)s)")
    p.add_argument("--checkpoint", help="a checkpoint written by `edgestereo train` or `edgestereo demo` "
                                        "(default: the weights shipped in the package)")
    p.add_argument("--ops", choices=("native", "reference"), default="native",
                   help="op backend: our CPU kernels or the pure-torch references (default: %(default)s)")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")


def find_pairs(left, right, pair_list) -> list[tuple[str, str, str]]:
    """(name, left path, right path) for every pair the arguments name."""
    if pair_list:
        if left or right:
            raise SystemExit("predict: give either LEFT RIGHT or --list, not both")
        pairs = []
        for n, line in enumerate(Path(pair_list).read_text().splitlines(), 1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            parts = line.split()
            if len(parts) != 2:
                raise SystemExit(f"{pair_list}:{n}: expected 'LEFT RIGHT', got {line!r}")
            pairs.append((Path(parts[0]).stem, parts[0], parts[1]))
        return pairs
    if not left or not right:
        raise SystemExit("predict: give LEFT and RIGHT (files or folders), or --list FILE")
    if os.path.isdir(left) != os.path.isdir(right):
        raise SystemExit("predict: LEFT and RIGHT must both be files or both be folders")
    if not os.path.isdir(left):
        return [(Path(left).stem, left, right)]
    names = sorted(f for f in os.listdir(left) if f.lower().endswith(IMAGE_SUFFIXES))
    missing = [f for f in names if not os.path.isfile(os.path.join(right, f))]
    if missing:
        raise SystemExit(f"predict: {len(missing)} left image(s) have no right image of the same name in {right}, "
                         f"e.g. {missing[0]}")
    if not names:
        raise SystemExit(f"predict: no images in {left}")
    return [(Path(f).stem, os.path.join(left, f), os.path.join(right, f)) for f in names]


def load_model(checkpoint: str, ops: str):
    """The model a checkpoint describes, weights loaded, in eval mode."""
    from .model import EdgeStereo

    state = load_checkpoint(checkpoint)
    try:
        model = EdgeStereo(**state["config"], ops=ops)
        model.load_state_dict(state["model"])
    except (TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{checkpoint}: does not match the model it describes ({exc})") from None
    return model.eval(), state


def predict_pair(model, left: np.ndarray, right: np.ndarray) -> dict:
    """uint8 [H, W, 3] images -> float32 numpy disparity [H, W] and edge map [H, W]."""
    from .data.base import image_to_tensor

    l_t, r_t = image_to_tensor(left)[None], image_to_tensor(right)[None]
    with torch.no_grad():
        out = model(l_t, r_t)
    h, w = left.shape[:2]
    result = {"disparity": out["disparity"][0, 0].numpy()}
    if out.get("edge") is not None:
        # The edge map lives at 1/2 resolution; written at the input's size.
        edge = torch.nn.functional.interpolate(out["edge"], size=(h, w), mode="bilinear", align_corners=False)
        result["edge"] = edge[0, 0].clamp(0, 1).numpy()
    return result


def write_outputs(folder: Path, name: str, result: dict, max_disp: float) -> list[Path]:
    from .data import write_edge_map, write_image, write_kitti_disparity, write_pfm
    from .viz import colorize

    disp = result["disparity"].astype(np.float32)
    written = [folder / f"{name}_disp.png", folder / f"{name}_disp.pfm", folder / f"{name}_disp_color.png"]
    # KITTI 16-bit PNG stores value * 256 with 0 = invalid: clip to what it can hold.
    write_kitti_disparity(written[0], np.clip(disp, 0, 65535 / 256.0))
    write_pfm(written[1], disp)
    write_image(written[2], colorize(disp, 0, max_disp))
    if "edge" in result:
        written.append(folder / f"{name}_edge.png")
        write_edge_map(written[-1], result["edge"])
    return written


def _shipped_checkpoint() -> str:
    """The shipped weights (when no --checkpoint is given), said on stderr."""
    import sys

    from .pretrained import default_checkpoint, default_checkpoint_info

    try:
        path = default_checkpoint()
    except FileNotFoundError as exc:
        raise SystemExit(f"predict: no --checkpoint given and {exc}") from None
    about = default_checkpoint_info().get("summary", "")
    print(f"predict: no --checkpoint given: using the shipped weights {path}" + (f" ({about})" if about else ""),
          file=sys.stderr)
    return str(path)


def run(args) -> int:
    from tqdm import tqdm

    from .data import read_image

    if not args.checkpoint:
        args.checkpoint = _shipped_checkpoint()
    if args.threads:
        torch.set_num_threads(args.threads)
    pairs = find_pairs(args.left, args.right, args.pair_list)
    try:
        model, state = load_model(args.checkpoint, args.ops)
    except CheckpointError as exc:
        raise SystemExit(f"predict: {exc}") from None
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    max_disp = float(state["config"].get("max_disp", 96))
    for name, lp, rp in tqdm(pairs, desc="predict", unit="pair", disable=len(pairs) < 2):
        try:
            left, right = read_image(lp), read_image(rp)
        except (OSError, ValueError) as exc:
            raise SystemExit(f"predict: {exc}") from None
        if left.shape != right.shape:
            raise SystemExit(f"predict: {lp} is {left.shape[1]}x{left.shape[0]} but {rp} is "
                             f"{right.shape[1]}x{right.shape[0]}; a stereo pair must have one size")
        files = write_outputs(out, name, predict_pair(model, left, right), max_disp)
        if len(pairs) == 1:
            print("wrote " + ", ".join(str(f) for f in files))
    if len(pairs) > 1:
        print(f"wrote {len(pairs)} predictions to {out}/")
    return 0
