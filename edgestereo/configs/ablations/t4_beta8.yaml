# An ablation of the paper (see docs/ablations.md), over the paper's defaults (paper.yaml);
# only what the row changes is here.  [paper] the paper's value   [ours] our choice, with the reason
#
# Table 4, beta = 8: the intensity of the edge-aware smoothness loss (Eq. 2) on the final RP_4 model
# [paper; Table 4's beta = 2 column equals Table 3's RP_4 row, so its model is RP_4].

loss:
  beta: 8.0                      # [paper]
