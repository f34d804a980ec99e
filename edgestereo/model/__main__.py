"""``python -m edgestereo.model --params [--pyramid RP_4] [--no-edge] [--tiny | --small]``."""
from __future__ import annotations

import argparse
import sys

import torch

from .edgestereo import PYRAMIDS, EdgeStereo, count_parameters, preset_config


def parameter_report(pyramid: str = "RP_4", use_edge: bool = True, tiny: bool = False, preset: str | None = None) -> dict:
    """Parameter counts of a model (built on the meta device: no memory, no init time);
    ``preset`` ("tiny", "small"; ``tiny=True`` is ``preset="tiny"``) or the full width."""
    preset = "tiny" if tiny else preset
    kwargs = preset_config(preset, pyramid=pyramid, use_edge=use_edge) if preset else dict(
        pyramid=pyramid, use_edge=use_edge)
    with torch.device("meta"):
        model = EdgeStereo(ops="reference", **kwargs)
    groups = {
        "stem": model.stem_parameters(),
        "edge": model.edge_parameters(),
        "disparity": model.disparity_parameters(),
    }
    report = {name: sum(p.numel() for p in ps) for name, ps in groups.items()}
    report["total"] = count_parameters(model)
    return report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m edgestereo.model", description=__doc__)
    ap.add_argument("--params", action="store_true", help="print the parameter count")
    ap.add_argument("--pyramid", default="RP_4", choices=sorted(PYRAMIDS))
    ap.add_argument("--no-edge", action="store_true", help="the baseline without edge branch")
    ap.add_argument("--tiny", action="store_true", help="the tiny preset")
    ap.add_argument("--small", action="store_true", help="the small preset (the shipped weights' model)")
    args = ap.parse_args(argv)
    if not args.params:
        ap.print_help()
        return 2
    preset = "tiny" if args.tiny else ("small" if args.small else None)
    r = parameter_report(args.pyramid, not args.no_edge, preset=preset)
    name = f"EdgeStereo({preset + ', ' if preset else ''}{args.pyramid}, use_edge={not args.no_edge})"
    print(f"{name}: {r['total']:,} parameters "
          f"(stem {r['stem']:,}, edge branch {r['edge']:,}, disparity branch {r['disparity']:,})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
