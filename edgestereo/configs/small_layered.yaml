# The shipped weights (edgestereo/weights/small_layered.pt): the small preset on layered
# natural-texture scenes, all three stages (300 / 1650 / 360 iterations, batch 4): about 30 minutes
# of an idle 2-core CPU (from the measured exclusive step times, not a measured run) and 75 minutes
# (4475 s) on the development machine shared with two developers' builds, tests and timing runs
# (the shipped run, the fourth: docs/training_small.md).
# Iteration counts, not wall-clock caps: the result does not depend on how loaded the machine is. Keys not
# listed are the paper defaults of configs/paper.yaml; choices that are not the paper's are
# marked [ours]; the measurements behind them are in docs/training_small.md.
#
#   OMP_WAIT_POLICY=PASSIVE edgestereo train --config small_layered -o runs/small_layered
#   (needs scikit-image, in the train extra; PASSIVE: see docs/training_small.md, it changes no result)

seed: 0

model:
  preset: small                   # width 1/4, blocks (1, 1, 2, 1), RP_4, displacements 0..48 at 1/2 = 96 px,
                                  # head_relu false, corr_norm cosine [ours: a volume of cosines],
                                  # coarse_prior true [ours: the coarse head a residual over its soft argmax]

loss:
  volume_weight: 1.0              # [ours] cross-entropy of the cost volume against the ground truth in stages
                                  # 2-3 (losses.VolumeLoss): keeps the features matchable; 1,000 iterations of
                                  # stage 2 with it and the cosine volume: validation EPE 10.94 px against
                                  # 13.33 without either (docs/training_small.md)

data:
  stereo:                         # stages 2 and 3: seeded scenes generated on the fly (edgestereo.data.LayeredStereo)
    name: layered
    length: 200000                # more than the run draws: no scene is seen twice
    height: 128
    width: 256
    seed: 1
    disparity_range: [0.5, 96.0]  # the preset's whole range (96 px at full resolution)
    textures: natural             # scikit-image photographs; an error without them (not a silent fallback)
  edge:                           # stage 1: the same generator's left images and object edges
    name: layered
    length: 200000
    height: 128
    width: 256
    seed: 1
    disparity_range: [0.5, 96.0]
    textures: natural
  val:                            # held out: another seed
    name: layered
    length: 32
    height: 128
    width: 256
    seed: 2
    disparity_range: [0.5, 96.0]
    textures: natural
  crop: [128, 256]                # the whole scene (scenes are generated at the training size)
  scale_range: null               # no rescaling (it would also rescale disparities past the preset's range)
  workers: 1                      # [ours] scene generation overlaps the step; changes no result (data is a
                                  # function of the index); on the shared machine it sped the run up

stage1:
  iterations: 300
  batch_size: 4                   # [ours] batch 4 (the paper: 16): twice the iterations for the same compute
  lr: 0.01
  schedule: poly                  # [ours] the paper's step schedule (x0.1 every 10K) is for 40K iterations
  crop: null                      # [ours] data.crop: the whole scene (the paper's 513 x 513 is for its photographs)
  photometric: true               # [ours] colour shift and contrast as in stages 2-3 (the paper's stage 1 has none)
stage2:
  iterations: 1650
  batch_size: 4                   # [ours] as stage 1
  crop: [96, 192]                 # [ours] size curriculum: stage 2 on 96 x 192 crops (cheaper steps), stage 3 on
                                  # whole 128 x 256 scenes; at equal compute it matched whole scenes in EPE and
                                  # beat them in >3px (docs/training_small.md)
  optimizer: adamw                # [ours] as tiny_synthetic (docs/training_tiny.md): SGD lets the narrow heads die
  lr: 0.002                       # [ours]
  freeze_stem: false              # [ours] the stem is not ImageNet-pretrained here
  clip_grad_norm: 10.0            # [ours] a safety net against the rare huge step of a fresh head
stage3:
  iterations: 360
  batch_size: 4                   # [ours] as stage 1
  crop: [128, 256]
  optimizer: adamw                # [ours]
  lr: 0.0005                      # [ours]
  freeze_stem: false              # [ours]

train:
  micro_batches: 1                # [ours] the whole batch of 4 at once
  log_every: 50
  checkpoint_every: 200
  zero_init_residual: true        # [ours] each residual step starts as the identity
  constant_init_coarse: true      # [ours] the coarse head starts as the constant prediction

val:
  batch_size: 8
  edge_thresholds: 33
