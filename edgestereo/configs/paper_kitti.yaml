# Fine-tuning on KITTI as the paper does ("Implementation Details"), over the paper's defaults
# (paper.yaml): the weights of a stage-3 model, a new optimizer and schedule, stage 3's layers.
#   [paper] the paper's value   [ours] not in the paper: our choice, with the reason
#
#   edgestereo train -c paper_kitti --init-from runs/paper/checkpoint.pt -o runs/paper_kitti2012 \
#     --set data.stereo.root=/data/kitti2012 --set data.val.root=/data/kitti2012
# KITTI 2015: --set data.stereo.year=2015 --set data.val.year=2015 and the 40 validation indices
# (--set data.stereo.val_indices=[...] --set data.val.val_indices=[...]): the paper follows the
# split of Luo et al. (2016), whose indices neither paper lists (their code draws a random
# permutation), so they must be given. Benchmark submissions: split trainval (all training pairs),
# after a stage 2 prolonged to 500K iterations [paper] (--set stage2.iterations=500000 on paper.yaml).
#
# Differs from the paper: it fine-tunes the "collaboratively pretrained" model (FlyingThings3D +
# the 19,997 CityScapes pairs with SGM disparities); this package has no CityScapes reader yet, so
# the starting point is a FlyingThings3D model.

data:
  stereo:                         # [paper] KITTI 2012: 160 training pairs (the paper's split)
    name: kitti
    root: null
    year: 2012
    split: train                  # trainval: all 194 pairs (submissions)
    gt: occ                       # [ours] all pixels with ground truth; invalid ones are left out of the loss [paper]
  val:                            # [paper] the 34 validation pairs of the paper's footnote
    name: kitti
    root: null
    year: 2012
    split: val
    gt: occ
  # crop 513 x 321, scaling 0.5-2.0, colour shift 20, contrast 0.8-1.2 kept from pre-training [ours:
  # the paper gives no fine-tuning augmentation]

stage1:
  iterations: 0                   # [paper] fine-tuning starts from the stage-3 model: no edge pre-training
stage2:
  iterations: 0
stage3:                           # [ours] stage 3's layers (all but the stem): the paper does not say which
  iterations: 50000               # [paper] "maximum iteration to 50K"
  lr: 0.002                       # [paper] "base learning rate to 0.002"
  # batch 16, SGD, momentum 0.9, weight decay 0.0001, poly 0.9 as stage 3 [ours: not restated for
  # fine-tuning; the Middlebury fine-tuning's batch is 16]
