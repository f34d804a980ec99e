# EdgeStereo training as in the paper (Song et al.), the defaults of edgestereo.config.
#
# Provenance of each number:
#   [paper]  given by the paper (as quoted in our training issue)
#   [ours]   our choice: the paper's value was not at hand; not claimed to be the paper's
#
# Run: edgestereo train --config paper --set data.stereo.root=/data/FlyingThings3D \
#        --set data.val.root=/data/FlyingThings3D --set data.edge.root=/data/HED-BSDS -o runs/paper
#
# Run time: weeks on a 2-core CPU (about 18 s per stage-2 iteration estimated from the full
# model's forward time in the README, so about six weeks for stage 2 alone); each stage prints
# its own estimate from its first iterations. Use a GPU or many machines (torchrun, README).

seed: 0                           # [ours] model init, data order and augmentation draws

model:
  preset: full                    # EdgeStereo(): RP_4, max_disp 96 at 1/2, edge branch, ResNet-50 blocks
  pyramid: null                   # null = the preset's value
  max_disp: null
  use_edge: null
  width: null
  blocks: null

data:
  stereo:                         # stages 2 and 3 [paper: FlyingThings3D]
    name: flyingthings3d          # synthetic | flyingthings3d | kitti | middlebury
    root: null                    # set it: --set data.stereo.root=/path
    split: train
    pass_name: clean              # [ours]
  edge:                           # stage 1 [paper: an edge dataset, BSDS500 + PASCAL-Context as in RCF]
    name: edge                    # edge (EdgeDataset) | synthetic (the edge view of synthetic scenes)
    root: null
    list_file: train_pair.lst
  val:                            # evaluated after each stage (and every val.every iterations)
    name: flyingthings3d          # the defaults are edgestereo evaluate's (edgestereo/protocol.py): one number per checkpoint
    root: null
    split: test
    pass_name: final              # [ours] the pass the field reports
    protocol: 2                   # [ours] pixels with ground truth < 192 (the model's 2 x 96 range)
  crop: [321, 513]                # [paper] random crop, height x width
  scale_range: [0.5, 2.0]         # [paper] random scaling
  color_shift: 20.0               # [paper] per channel, 0-255 units
  contrast_range: [0.8, 1.2]      # [paper]
  workers: 2                      # [ours] DataLoader worker processes
  constant_pairs: 64              # [ours] training pairs averaged for the constant-prediction baseline

loss:
  weights_r: [0.6, 0.8, 1.0]      # [paper] lambda_r, coarse to fine (RP_4)
  weights_sm: [0.06, 0.08, 0.1]   # [paper] lambda_sm
  beta: 2.0                       # [paper] edge-aware smoothness
  smoothness: edge_aware          # edge_aware | charbonnier | second_order | none (Table 2 baselines)
  edge_eta: 0.5                   # [paper/RCF] labels in (0, eta) ignored
  edge_lambda: 1.1                # [paper/RCF] negative-class weight factor
  edge_side_weight: 1.0           # [ours] RCF weighs side outputs and the fused output equally
  edge_fuse_weight: 1.0

# Each stage: SGD with momentum, poly lr = lr * (1 - iter / iterations) ^ power.
# batch_size is the global batch (over all processes). max_seconds: wall-clock cap (null = none).
stage1:                           # edge branch + shared stem, edge loss
  iterations: 40000               # [ours]
  batch_size: 8                   # [ours]
  lr: 0.01                        # [ours] (our edge loss is a per-pixel mean, not RCF's sum)
  optimizer: sgd                  # [paper] SGD with momentum (adamw: AdamW, momentum as its beta1)
  momentum: 0.9                   # [paper]
  weight_decay: 0.0002            # [ours]
  power: 0.9                      # [paper]
  clip_grad_norm: null            # null = plain SGD (the paper); a number clips the global gradient norm
  max_seconds: null
  crop: null                      # null = data.crop
stage2:                           # disparity branch; stem and edge branch frozen (BatchNorm in eval mode)
  iterations: 200000              # [ours]
  batch_size: 4                   # [ours]
  lr: 0.01                        # [ours]
  optimizer: sgd                  # [paper] SGD with momentum (adamw: AdamW, momentum as its beta1)
  momentum: 0.9                   # [paper]
  weight_decay: 0.0001            # [ours]
  power: 0.9                      # [paper]
  clip_grad_norm: null            # null = plain SGD (the paper); a number clips the global gradient norm
  max_seconds: null
  crop: null
  freeze_stem: true               # [paper] the shared stem keeps its stage-1 weights
stage3:                           # everything but the shared stem, jointly
  iterations: 100000              # [ours]
  batch_size: 4                   # [ours]
  lr: 0.001                       # [ours]
  optimizer: sgd                  # [paper] SGD with momentum (adamw: AdamW, momentum as its beta1)
  momentum: 0.9                   # [paper]
  weight_decay: 0.0001            # [ours]
  power: 0.9                      # [paper]
  clip_grad_norm: null            # null = plain SGD (the paper); a number clips the global gradient norm
  max_seconds: null
  crop: null
  freeze_stem: true               # [paper]
  edge_loss_weight: 1.0           # [ours] edge loss added when the stereo data has edge ground truth

train:
  micro_batches: 1                # per process; > 1 emulates that many processes (see edgestereo.train)
  log_every: 20                   # iterations per CSV row
  checkpoint_every: 1000          # iterations between checkpoints (also at every stage end and on a signal)
  threads: null                   # torch threads per process (null = torch's default: the cores, or OMP_NUM_THREADS)
  zero_init_residual: false       # true: zero the last conv of each residual-pyramid step (starts as identity); false = default init
  constant_init_coarse: false     # true: the decoder's disp_{s0} starts as the constant prediction (zero weights, mean bias)
  tensorboard: false              # true: also log to OUTPUT/tensorboard (needs the tensorboard package)

val:
  batch_size: 1
  max_pairs: null                 # evaluate the first N pairs of data.val (null = all)
  edge_thresholds: 99             # thresholds of the edge ODS/OIS
  gt_range: null                  # [lo, hi]: score only pixels with lo <= gt < hi
  every: 0                        # also validate every N iterations of a stage (0: only at each stage's end)
