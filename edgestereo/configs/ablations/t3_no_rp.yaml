# An ablation of the paper (see docs/ablations.md), over the paper's defaults (paper.yaml);
# only what the row changes is here.  [paper] the paper's value   [ours] our choice, with the reason
#
# Table 3, no_RP: no residual pyramid; the decoder "consists of 3 deconvolutional blocks and 1
# convolutional layer to produce a full-size disparity map" [paper].

model:
  pyramid: no_RP                  # [paper]; disp_deconv3's 32 channels are ours (not given)
loss:
  weights_r: [1.0]                # [ours] the one output at full size: the paper's full-size weights
  weights_sm: [0.1]
