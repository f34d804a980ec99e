"""One module per ``edgestereo`` command: its help page (the docstring: what it does, which
files it writes), ``add_arguments(parser)`` and ``run(args)``. Nothing heavy is imported at
module level (torch, numpy, the model are imported inside ``run``), so that
``edgestereo COMMAND --help`` answers at once."""

OPS_BACKENDS = ("native", "reference")  # edgestereo_ops.registry.BACKENDS (a test keeps them equal)
OPS_HELP = "op backend: our CPU kernels (native) or the pure-torch references (default: %(default)s)"
