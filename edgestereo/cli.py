"""The ``edgestereo`` command line: demo, train, evaluate, predict, bench, export."""
from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__

# name -> (module with add_arguments(parser) and run(args), one-line help)
COMMANDS = {
    "demo": ("edgestereo.demo", "train the tiny model on synthetic scenes, evaluate it, write pictures and a report"),
    "train": ("edgestereo.train", "train EdgeStereo (the paper's three stages) from a config file"),
    "evaluate": ("edgestereo.evaluate", "metrics of a checkpoint over a dataset (table, JSON, CSV, pictures)"),
    "predict": ("edgestereo.predict", "disparity and edge maps for stereo pairs"),
    "bench": ("edgestereo.bench", "the op benchmark report (our kernels against the references)"),
    "export": ("edgestereo.export", "the network as an ONNX file (standard operators only) or a torch.export program"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="edgestereo",
        description="EdgeStereo stereo matching on fast CPU ops. Run `edgestereo COMMAND --help` for each command.",
    )
    parser.add_argument("--version", action="version", version=f"edgestereo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, help_text) in COMMANDS.items():
        mod = importlib.import_module(module)
        p = sub.add_parser(name, help=help_text, description=(mod.__doc__ or help_text).strip().splitlines()[0])
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args._run(args)


if __name__ == "__main__":
    sys.exit(main())
