"""EdgeStereo: a multi-task stereo network (disparity + edges) on the ``edgestereo_ops`` kernels.

Kept light on purpose: importing ``edgestereo`` loads nothing heavy. The network is in
:mod:`edgestereo.model` (``from edgestereo.model import EdgeStereo``).
"""

__version__ = "0.1.0"
