"""The EdgeStereo network in pure PyTorch, layer names as in the paper's Table 1.

``EdgeStereo(pyramid="RP_4", max_disp=96, use_edge=True, width=1.0, blocks=(3, 4, 6, 3),
ops="native")``; ``EdgeStereo.tiny(**overrides)`` (or ``tiny_config()``) for the tests' and
demo's preset, ``EdgeStereo.small()`` for the shipped weights' one. The design choices the paper leaves open are documented in
:mod:`edgestereo.model.edgestereo`; ``python -m edgestereo.model --params`` prints the
parameter count.
"""
from .edgestereo import (PRESETS, PYRAMIDS, SMALL, TINY, EdgeStereo, count_parameters, full_config, preset_config,
                         small_config, tiny_config)

__all__ = ["EdgeStereo", "PRESETS", "PYRAMIDS", "SMALL", "TINY", "count_parameters", "full_config", "preset_config",
           "small_config", "tiny_config"]
