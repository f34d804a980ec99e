# An ablation of the paper (see docs/ablations.md), over the paper's defaults (paper.yaml);
# only what the row changes is here.  [paper] the paper's value   [ours] our choice, with the reason
#
# Table 3, cascade: no_RP with "an additional network ... cascaded on no_RP to predict full-size
# residual signals", similar to iResNet [paper]; the cascaded network's layers are ours
# (edgestereo/model/cascade.py), the paper describes it in that one sentence.

model:
  pyramid: cascade                # [paper]
loss:
  weights_r: [1.0, 1.0]           # [ours] both full-size outputs (before and after the cascaded network)
  weights_sm: [0.1, 0.1]          #   with the paper's full-size weights
