"""The ``edgestereo`` command line (also ``python -m edgestereo``).

Start-up is kept short: ``edgestereo --help`` and ``--version`` import nothing but
argparse, and a command's module is imported only when that command runs (or shows its
own ``--help``). A command is a module with ``add_arguments(parser)``, ``run(args)`` and
a docstring (the help page: what the command does and which files it writes); adding
one is a module plus one line in :data:`COMMANDS`. The modules of
:mod:`edgestereo.commands` import torch only inside ``run``, so their ``--help`` is fast too.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__

# name -> (module with add_arguments(parser) and run(args), one-line help)
COMMANDS = {
    "demo": ("edgestereo.commands.demo", "train the tiny model on synthetic scenes, evaluate it, write pictures and a report"),
    "train": ("edgestereo.commands.train", "train EdgeStereo (the paper's three stages) from a config file"),
    "evaluate": ("edgestereo.commands.evaluate", "metrics of a checkpoint over a dataset (table, JSON, CSV, pictures)"),
    "predict": ("edgestereo.commands.predict", "disparity and edge maps for stereo pairs"),
    "bench": ("edgestereo.bench", "the op benchmark report (our kernels against the references)"),
    "export": ("edgestereo.commands.export", "the network as an ONNX file (standard operators only) or a torch.export program"),
}


def _formatter(prog):
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; only ``command``'s module is imported (``None``: no command's)."""
    parser = argparse.ArgumentParser(
        prog="edgestereo", formatter_class=_formatter,
        description="EdgeStereo stereo matching on fast CPU ops. Run `edgestereo COMMAND --help` for each "
                    "command: its options and the files it writes.")
    parser.add_argument("--version", action="version", version=f"edgestereo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, help_text) in COMMANDS.items():
        if name != command:
            sub.add_parser(name, help=help_text, add_help=False)
            continue
        mod = importlib.import_module(module)
        p = sub.add_parser(name, help=help_text, description=(mod.__doc__ or help_text).replace("``", "").strip(),
                           formatter_class=_formatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _command(argv: list[str]) -> str | None:
    """The command named in ``argv``: its first word that is not an option."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(_command(argv)).parse_args(argv)
    return args._run(args)


if __name__ == "__main__":
    sys.exit(main())
