"""EdgeStereo: a multi-task stereo network (disparity + edges) on the ``edgestereo_ops`` kernels.

Kept light on purpose: importing ``edgestereo`` loads nothing heavy. The network is in
:mod:`edgestereo.model` (``from edgestereo.model import EdgeStereo``); ``edgestereo.load_model()``
gives the network with the weights that ship in the package (:mod:`edgestereo.pretrained`).
"""

__version__ = "0.1.0"


def load_model(checkpoint=None, ops: str = "native"):
    """The EdgeStereo network of ``checkpoint``, or of the shipped weights when ``None``, in eval
    mode (see :func:`edgestereo.pretrained.load_model`)."""
    from .pretrained import load_model as _load

    return _load(checkpoint, ops)
