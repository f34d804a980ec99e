# Fine-tuning on Middlebury as the paper does ("Implementation Details"), over the paper's
# defaults (paper.yaml): the weights of a FlyingThings3D stage-3 model, a new optimizer and schedule.
#   [paper] the paper's value   [ours] not in the paper: our choice, with the reason
#
#   edgestereo train -c paper_middlebury --init-from runs/paper/checkpoint.pt -o runs/paper_middlebury \
#     --set data.stereo.root=/data/middlebury2014 --set data.val.root=/data/MiddEval3
#
# Differs from the paper: it fine-tunes on 35 pairs of the Middlebury 2003, 2005, 2006 and 2014
# datasets; this package reads the 2014 archives (<Scene>-perfect/im0.png, im1.png, disp0.pfm) and
# MiddEval3, not the 2003-2006 layouts, so data.stereo is the 2014 scenes you put under its root
# (leave out the 15 official training scenes, the validation set). For the submission the paper
# fine-tunes on all 50 pairs for 10K iterations.

data:
  stereo:                         # [paper: 35 pairs of 2003-2014; ours: the 2014 scenes under root]
    name: middlebury
    root: null
    split: training
    resolution: null              # the 2014 archive layout (one folder per scene)
  val:                            # [paper] the 15 pairs of the official training set, half size
    name: middlebury
    root: null
    split: training
    resolution: H
  # crop 513 x 321, scaling 0.5-2.0, colour shift 20, contrast 0.8-1.2 kept from pre-training
  # [ours: the paper says "powerful data augmentations" without details]

stage1:
  iterations: 0                   # [paper] from the stage-3 model
stage2:
  iterations: 0
stage3:                           # [ours] stage 3's layers (all but the stem): the paper does not say which
  iterations: 10000               # [paper] "maximum iterations to 10K"
  batch_size: 16                  # [paper]
  lr: 0.002                       # [paper]
  # SGD, momentum 0.9, weight decay 0.0001, poly 0.9 as stage 3 [ours: not restated]
