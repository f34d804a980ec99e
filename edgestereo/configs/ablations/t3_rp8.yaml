# An ablation of the paper (see docs/ablations.md), over the paper's defaults (paper.yaml);
# only what the row changes is here.  [paper] the paper's value   [ours] our choice, with the reason
#
# Table 3, RP_8: no deconvolution, the initial disparity at 1/8, residual steps at 1/4, 1/2, 1.

model:
  pyramid: RP_8                   # [paper]
loss:
  weights_r: [0.4, 0.6, 0.8, 1.0] # [ours] the paper gives weights for RP_4 only: its weights for 1/4, 1/2,
  weights_sm: [0.04, 0.06, 0.08, 0.1] #   1, continued by the same step to 1/8
