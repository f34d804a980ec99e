"""The evaluation protocol: one set of defaults for ``edgestereo evaluate`` and for the
validation during training (``data.val`` of :mod:`edgestereo.config`), so that one
checkpoint gets one number on one dataset whichever of the two computes it.

- FlyingThings3D: the TEST split, the final pass (what the field reports), protocol 2 (only
  pixels with ground truth below 192, as PSMNet; the paper reports protocols 1 and 2);
- KITTI: the validation split, ``occ`` ground truth (all pixels with ground truth);
- Middlebury (MiddEval3): ``training`` at quarter resolution (``Q``, the size a CPU handles),
  all pixels with ground truth (``nocc=True``: the non-occluded ones);
- edges: ODS/OIS over 99 thresholds.

Nothing here imports torch: the command line reads it for its help text.
"""
from __future__ import annotations

FLYINGTHINGS3D = {"split": "test", "pass_name": "final", "protocol": 2}
KITTI = {"split": "val", "gt": "occ"}
MIDDLEBURY = {"split": "training", "resolution": "Q", "nocc": False}
EDGE_THRESHOLDS = 99
