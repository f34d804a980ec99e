# An ablation of the paper (see docs/ablations.md), over the paper's defaults (paper.yaml);
# only what the row changes is here.  [paper] the paper's value   [ours] our choice, with the reason
#
# Table 2, "EdgeStereo with Charbonnier smoothness loss" (SegStereo's): the full model with
# L_sm = (1/N) sum rho(d_ij - d_i+1,j) + rho(d_ij - d_i,j+1), rho the generalised Charbonnier.
# Table 2's models are RP_2: its full-model row (FlyingThings3D 3.940 / 0.751, KITTI 2012
# 2.385 / 0.555) is Table 3's RP_2 row, and Table 1 defines EdgeStereo_RP_2.

model:
  pyramid: RP_2                   # [paper, inferred from the numbers above]
loss:
  weights_r: [0.8, 1.0]           # [ours] RP_2 (scales 1/2, 1): the paper gives weights for RP_4 only;
  weights_sm: [0.08, 0.1]         #   these are its weights of the same scales
  smoothness: charbonnier         # [paper]
  charbonnier_alpha: 0.45         # [ours] rho(t) = (t^2 + eps^2)^alpha: the paper gives no parameters;
  charbonnier_eps: 0.001          #   Sun et al.'s generalised Charbonnier exponent
