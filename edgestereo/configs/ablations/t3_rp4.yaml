# An ablation of the paper (see docs/ablations.md), over the paper's defaults (paper.yaml);
# only what the row changes is here.  [paper] the paper's value   [ours] our choice, with the reason
#
# Table 3, RP_4: the paper's final model, which paper.yaml already is (also Table 4's beta = 2).

model:
  pyramid: RP_4                   # [paper]
