# The tiny model on synthetic scenes: all three stages in a few minutes on a 2-core CPU.
# Everything here is OUR choice, tuned for that budget (not the paper's); keys not listed
# are the paper defaults of configs/paper.yaml.
#
#   edgestereo train --config tiny_synthetic -o runs/tiny

model:
  preset: tiny                    # width 1/8, one bottleneck per ResNet stage, RP_4
  max_disp: 24                    # at 1/2 resolution: 48 px at full resolution, above the scenes' 32

data:
  stereo:                         # seeded scenes, generated on the fly (edgestereo.data.SyntheticStereo)
    name: synthetic
    length: 4000
    height: 96
    width: 192
    seed: 1
    disparity_range: [2.0, 32.0]
  edge:                           # stage 1: the same scenes' left images and object edges
    name: synthetic
    length: 4000
    height: 96
    width: 192
    seed: 1
    disparity_range: [2.0, 32.0]
  val:                            # held out: another seed
    name: synthetic
    length: 16
    height: 96
    width: 192
    seed: 2
    disparity_range: [2.0, 32.0]
  crop: [64, 128]
  scale_range: null               # no rescaling (it would also rescale disparities past max_disp)
  workers: 0                      # scene generation is cheap; worker processes cost more on 2 cores

stage1:
  iterations: 150
  batch_size: 8
  lr: 0.01
stage2:
  iterations: 600
  batch_size: 4
  lr: 0.01
stage3:
  iterations: 200
  batch_size: 4
  lr: 0.003

train:
  log_every: 10
  checkpoint_every: 200

val:
  batch_size: 16
  edge_thresholds: 33
