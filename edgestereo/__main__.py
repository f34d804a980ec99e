"""``python -m edgestereo``: the ``edgestereo`` command line (:mod:`edgestereo.cli`)."""
import sys

from .cli import main

sys.exit(main())
