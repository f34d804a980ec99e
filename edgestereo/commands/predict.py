"""``edgestereo predict``: disparity and edge maps for stereo pairs.

Input: two images (LEFT RIGHT), two folders (pairs matched by file name; in a KITTI folder only
the NNNNNN_10 frames unless --all-frames), or --list FILE of 'LEFT RIGHT' or 'LEFT RIGHT
DISPARITY' lines (GwcNet/AANet lists) relative to --root (default: the list's folder). Any
image size. Without --checkpoint the weights that ship with the package are used (when
this installation has them).

Writes into OUTPUT, for each pair under its NAME (the left image's path relative to the folder
common to all left images, without the suffix, e.g. Adirondack/im0: no two pairs share one):
  NAME_disp.png         disparity, KITTI 16-bit PNG (value x 256, 0 = none)     --formats png
  NAME_disp.pfm         disparity, float32 PFM                                  --formats pfm
  NAME_disp_color.png   colour-mapped disparity, 0 to the model's full range    --formats color
  NAME_edge.png         edge probability, 8-bit grey                            --formats edge
With --kitti-submission instead: OUTPUT/disp_0/NNNNNN_10.png, the benchmark's upload layout.
A pair that cannot be read stops the run, or with --skip-errors is reported and skipped
(listed in OUTPUT/errors.txt; exit status 1).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import OPS_BACKENDS, OPS_HELP

FORMATS = ("png", "pfm", "color", "edge")


def _formats(text: str) -> tuple[str, ...]:
    names = tuple(f.strip() for f in text.split(",") if f.strip())
    bad = [f for f in names if f not in FORMATS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated subset of {','.join(FORMATS)}, got {text!r}")
    return names


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("left", nargs="?", help="left image, or a folder of left images")
    p.add_argument("right", nargs="?", help="right image, or a folder of right images (same file names)")
    p.add_argument("--list", dest="pair_list", metavar="FILE",
                   help="a text file of 'LEFT RIGHT' or 'LEFT RIGHT DISPARITY' lines (instead of LEFT RIGHT)")
    p.add_argument("--root", metavar="DIR", help="the folder the --list paths are relative to (default: the list's)")
    p.add_argument("-o", "--output", default="predictions", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--checkpoint", metavar="FILE",
                   help="a checkpoint written by `edgestereo train` or `edgestereo demo` (default: the shipped weights)")
    p.add_argument("--formats", type=_formats, default=FORMATS, metavar="LIST",
                   help=f"what to write, a comma-separated subset of {','.join(FORMATS)} (default: all)")
    p.add_argument("--kitti-submission", action="store_true",
                   help="write only OUTPUT/disp_0/NNNNNN_10.png (16-bit PNG), the KITTI benchmark's layout")
    p.add_argument("--all-frames", action="store_true",
                   help="in a KITTI folder, also predict the NNNNNN_11 frames (skipped by default)")
    p.add_argument("--skip-errors", action="store_true",
                   help="report a pair that cannot be read or predicted and go on (exit status 1 at the end)")
    p.add_argument("--ops", choices=OPS_BACKENDS, default="native", help=OPS_HELP)
    p.add_argument("--threads", type=int, default=None, metavar="N", help="torch threads (default: torch's)")


def find_pairs(args):
    """(pairs, skipped KITTI frames) the arguments name."""
    import os

    from ..pairs import Pair, pairs_from_folders, pairs_from_list, unique_names

    if args.pair_list:
        if args.left or args.right:
            raise SystemExit("predict: give either LEFT RIGHT or --list, not both")
        return pairs_from_list(args.pair_list, args.root), []
    if args.root:
        raise SystemExit("predict: --root applies to --list paths only")
    if not args.left or not args.right:
        raise SystemExit("predict: give LEFT and RIGHT (files or folders), or --list FILE")
    if os.path.isdir(args.left) != os.path.isdir(args.right):
        raise SystemExit("predict: LEFT and RIGHT must both be files or both be folders")
    if os.path.isdir(args.left):
        return pairs_from_folders(args.left, args.right, args.all_frames)
    return [Pair(unique_names([args.left])[0], args.left, args.right, args.left)], []


def write_outputs(folder: Path, name: str, result: dict, formats, colour_max: float) -> list[Path]:
    """The files of one pair (see the module docstring); returns their paths."""
    import numpy as np

    from ..data import write_edge_map, write_image, write_kitti_disparity, write_pfm
    from ..viz import colorize

    disp = np.asarray(result["disparity"], dtype=np.float32)
    base = folder / name
    base.parent.mkdir(parents=True, exist_ok=True)
    written = []
    if "png" in formats:
        written.append(base.with_name(base.name + "_disp.png"))
        write_kitti_disparity(written[-1], disp)  # clipped to what a 16-bit PNG holds
    if "pfm" in formats:
        written.append(base.with_name(base.name + "_disp.pfm"))
        write_pfm(written[-1], disp)
    if "color" in formats:
        written.append(base.with_name(base.name + "_disp_color.png"))
        write_image(written[-1], colorize(disp, 0, colour_max))
    if "edge" in formats and result.get("edge") is not None:
        written.append(base.with_name(base.name + "_edge.png"))
        write_edge_map(written[-1], result["edge"])
    return written


def write_submission(folder: Path, name: str, result: dict) -> list[Path]:
    from ..data import write_kitti_disparity
    from ..pairs import kitti_submission_name

    path = folder / "disp_0" / f"{kitti_submission_name(name)}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_kitti_disparity(path, result["disparity"])
    return [path]


def predict_pair(model, pair) -> dict:
    """The prediction of one pair of files (``ValueError``/``OSError`` naming the file on bad input)."""
    from ..api import predict
    from ..data import read_image

    left, right = read_image(pair.left), read_image(pair.right)
    if left.shape != right.shape:
        raise ValueError(f"{pair.left} is {left.shape[1]}x{left.shape[0]} but {pair.right} is "
                         f"{right.shape[1]}x{right.shape[0]}; a stereo pair must have one size")
    return predict(model, left, right)


def run(args) -> int:
    import torch
    from tqdm import tqdm

    from ..api import disparity_range, load_checkpoint_model, shipped_checkpoint
    from ..checkpoint import CheckpointError
    from ..pairs import PairError

    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        pairs, skipped = find_pairs(args)
        if args.kitti_submission:
            from ..pairs import kitti_submission_name

            for p in pairs:
                kitti_submission_name(p.name)
    except (PairError, OSError) as exc:
        raise SystemExit(f"predict: {exc}") from None
    if skipped:
        print(f"predict: skipping {len(skipped)} KITTI _11 frame(s) (the benchmark scores the _10 frames; "
              f"--all-frames to predict them too)", file=sys.stderr)
    checkpoint = args.checkpoint or shipped_checkpoint("predict")
    try:
        model, state = load_checkpoint_model(checkpoint, args.ops)
    except CheckpointError as exc:
        raise SystemExit(f"predict: {exc}") from None
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    colour_max = disparity_range(state["config"])
    errors, files = [], []
    for pair in tqdm(pairs, desc="predict", unit="pair", disable=len(pairs) < 2):
        try:
            result = predict_pair(model, pair)
        except (OSError, ValueError) as exc:
            if not args.skip_errors:
                raise SystemExit(f"predict: {pair.where}: {exc}") from None
            errors.append(f"{pair.where}: {exc}")
            tqdm.write(f"predict: skipped {errors[-1]}", file=sys.stderr)
            continue
        if args.kitti_submission:
            files = write_submission(out, pair.name, result)
        else:
            files = write_outputs(out, pair.name, result, args.formats, colour_max)
    done = len(pairs) - len(errors)
    if len(pairs) == 1 and done == 1:
        print("wrote " + ", ".join(str(f) for f in files))
    else:
        where = out / "disp_0" if args.kitti_submission else out
        print(f"wrote {done} prediction(s) to {where}/")
    if errors:
        (out / "errors.txt").write_text("\n".join(errors) + "\n")
        print(f"predict: {len(errors)} of {len(pairs)} pair(s) failed; listed in {out / 'errors.txt'}",
              file=sys.stderr)
        return 1
    return 0
