# An ablation of the paper (see docs/ablations.md), over the paper's defaults (paper.yaml);
# only what the row changes is here.  [paper] the paper's value   [ours] our choice, with the reason
#
# Table 3, RP_2 (also Table 2's full model, "Baseline with edge feature and edge-aware smoothness
# loss"): the decoder's two deconvolutions reach 1/2, one residual step to full size (Table 1).

model:
  pyramid: RP_2                   # [paper]
loss:
  weights_r: [0.8, 1.0]           # [ours] RP_2 (scales 1/2, 1): the paper gives weights for RP_4 only;
  weights_sm: [0.08, 0.1]         #   these are its weights of the same scales
