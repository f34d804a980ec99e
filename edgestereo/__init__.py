"""EdgeStereo: a multi-task stereo network (disparity + edges) on the ``edgestereo_ops`` kernels.

The Python API (:mod:`edgestereo.api`)::

    import edgestereo
    model = edgestereo.load_model("demo_output/checkpoint.pt")
    out = edgestereo.predict(model, left, right)   # out["disparity"], out["edge"]

Kept light on purpose: importing ``edgestereo`` loads nothing heavy (``load_model`` and
``predict`` import torch when first used), so ``edgestereo --version`` answers at once. The
network is in :mod:`edgestereo.model` (``from edgestereo.model import EdgeStereo``).
"""

__version__ = "0.1.0"

__all__ = ["load_model", "predict", "__version__"]

_API = ("load_model", "predict")


def __getattr__(name):
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'edgestereo' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_API))
