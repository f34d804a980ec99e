# The tiny model on synthetic scenes: all three stages in a few minutes on a 2-core CPU.
# Everything here is OUR choice, tuned for that budget (not the paper's); keys not listed
# are the paper defaults of configs/paper.yaml. The non-paper training choices are marked
# [ours] with the reason; the measurements behind them are in docs/training_tiny.md.
#
#   edgestereo train --config tiny_synthetic -o runs/tiny

model:
  preset: tiny                    # width 1/8, one bottleneck per ResNet stage, RP_4
  max_disp: 16                    # at 1/2 resolution: 32 px at full resolution, above the scenes' 16

data:
  stereo:                         # seeded scenes, generated on the fly (edgestereo.data.SyntheticStereo)
    name: synthetic
    length: 16000
    height: 64
    width: 128
    seed: 1
    disparity_range: [1.0, 16.0]
  edge:                           # stage 1: the same scenes' left images and object edges
    name: synthetic
    length: 16000
    height: 64
    width: 128
    seed: 1
    disparity_range: [1.0, 16.0]
  val:                            # held out: another seed
    name: synthetic
    length: 16
    height: 64
    width: 128
    seed: 2
    disparity_range: [1.0, 16.0]
  crop: [32, 128]
  scale_range: null               # no rescaling (it would also rescale disparities past max_disp)
  workers: 0                      # scene generation is cheap; worker processes cost more on 2 cores

stage1:
  iterations: 100
  batch_size: 8
  lr: 0.01
  schedule: poly                  # [ours] the paper's step schedule (x0.1 every 10K) is for 40K iterations
  crop: [48, 96]
  photometric: true               # [ours] colour shift and contrast as in stages 2-3 (the paper's stage 1 has none)
stage2:
  iterations: 1400
  batch_size: 8
  optimizer: adamw                # [ours] SGD (the paper) lets the 4-channel disp_conv6 of the tiny head die (all
                                  # ReLUs off within ~40 steps at lr 0.1, slower at 0.01), leaving the coarse
                                  # prediction a constant and the cost volume without gradient; AdamW keeps it alive
  lr: 0.003                       # [ours] AdamW's rate (0.001 reached 48 % of the constant's EPE, 0.003 38 %)
  freeze_stem: false              # [ours] the paper freezes the (ImageNet-pretrained) stem; ours has 100 edge
                                  # steps from random init and correlates badly (winner-take-all on its features
                                  # is worse than a constant): training it here took stage 2 from 38 % to 31 %
stage3:
  iterations: 300
  batch_size: 8
  optimizer: adamw                # [ours] as stage 2
  lr: 0.001                       # [ours]
  freeze_stem: false              # [ours] as stage 2

train:
  micro_batches: 1                # [ours] the whole batch of 8 at once (the paper's 16 in 8 shares of 2)
  log_every: 50
  checkpoint_every: 500
  zero_init_residual: true        # [ours] each residual step starts as the identity (see edgestereo.train)
  constant_init_coarse: true      # [ours] the coarse head starts as the constant prediction (see edgestereo.train)

val:
  batch_size: 16
  edge_thresholds: 33
