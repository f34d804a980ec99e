# EdgeStereo's training recipe, as the paper gives it (Song et al., IJCV 2020, "Implementation
# Details" and "Multi-stage Training Method and Objective Function"); also the defaults of
# edgestereo.config: a config file lists only what it changes.
#
# Provenance of each value:
#   [paper]  the paper's value (the section is named where it is not "Implementation Details")
#   [ours]   not in the paper: our choice, with the reason
#
# Run (FlyingThings3D; the ImageNet ResNet-50 and the two edge datasets are needed too):
#   edgestereo train --config paper -o runs/paper \
#     --set model.pretrained_stem=resnet50_deepstem.pth \
#     --set data.edge.parts.multicue.root=/data/multicue \
#     --set data.edge.parts.pascal_context.root=/data/PASCAL \
#     --set data.stereo.root=/data/FlyingThings3D --set data.val.root=/data/FlyingThings3D
# Fine-tuning: paper_kitti.yaml, paper_middlebury.yaml. The ablations of Tables 2-4:
# configs/ablations/ and docs/ablations.md. The paper trained on eight GTX 1080 Ti GPUs (Caffe);
# on a CPU these 440K iterations of the full model take months (about 18 s per stage-2 iteration
# on a 2-core CPU, estimated from the full model's forward time in the README; each stage prints
# its own estimate from its first iterations). Use a GPU or many machines (torchrun, README).

seed: 0                           # [ours] model init, data order and augmentation draws

model:
  preset: full                    # [paper] Table 1, width 1, ResNet-50 blocks (3, 4, 6, 3)
  pyramid: null                   # null = RP_4, the paper's final model ("Comparison with Other Methods")
  max_disp: null                  # null = 96 at 1/2 resolution [paper, "Model Specifications"]
  use_edge: null                  # null = true: the edge branch [paper]
  width: null
  blocks: null
  embed_edge: null                # null = use_edge: the edge feature embedding [paper]
  stem: null                      # null = deep: conv1_1..conv1_3 of Table 1 (PSPNet's deep-stem ResNet-50)
  input_norm: null                # null = imagenet with pretrained_stem, else none [ours: what the
                                  # PyTorch ImageNet weights expect; the paper does not say]
  head_relu: null                 # null = the preset's: true (disp_conv6 with its ReLU, Table 1 [paper]);
                                  # false in small [ours: the ReLU capped its 8-channel coarse head]
  corr_norm: null                 # null = the preset's: none (dot products [paper]); cosine in small
                                  # [ours: a volume of cosines, see edgestereo/model/matching.py]
  coarse_prior: null              # null = the preset's: false (the coarse head regresses the disparity
                                  # [paper]); true in small [ours: a residual over the volume's soft argmax]
  pretrained_stem: null           # [paper: "the ResNet-50 model pre-trained on ImageNet"] a file you give:
                                  # a deep-stem ResNet-50 (e.g. hszhao/semseg's resnet50_v2.pth) for
                                  # conv1_1..conv4_6; torchvision's needs stem: resnet (not Table 1's).
                                  # Without it the stem starts random and stage 1 trains it [ours].

data:
  stereo:                         # stages 2 and 3 [paper: FlyingThings3D, 22,390 training pairs]
    name: flyingthings3d          # synthetic | flyingthings3d | kitti | middlebury
    root: null                    # set it: --set data.stereo.root=/path
    split: train
    pass_name: clean              # [ours] the paper does not say which render pass
  edge:                           # stage 1 [paper]: Multicue mixed with PASCAL VOC Context
    name: mix
    parts:
      multicue:                   # all 100 images [paper], "rotated to 0, 90, 180 and 270 degrees
        root: null                #   and flipped at each angle" [paper]: 800 samples
        kind: edges               # [ours] the paper does not say: edges or boundaries annotation
        rotations: [0, 90, 180, 270]
        flip: true
      pascal_context:             # RCF's PASCAL-Context edge maps, "flipped" [paper]: 2 samples each
        root: null
        rotations: [0]
        flip: true
  val:                            # evaluated after each stage (and every val.every iterations)
    name: flyingthings3d          # the defaults are edgestereo evaluate's (edgestereo/protocol.py): one number per checkpoint
    root: null
    split: test
    pass_name: final              # [ours] the pass the field reports; the paper does not say which
    protocol: 2                   # [paper] ground truth < 192: the FlyingThings3D protocol of Tables 2-3
  crop: [321, 513]                # [paper] stages 2-3 random crop, 513 x 321 (height x width here)
  scale_range: [0.5, 2.0]         # [paper] random scaling
  color_shift: 20.0               # [paper] maximum per-channel shift, 0-255 units
  contrast_range: [0.8, 1.2]      # [paper] contrast multiplier
  workers: 2                      # [ours] DataLoader worker processes
  constant_pairs: 64              # [ours] training pairs averaged for the constant-prediction baseline

loss:
  weights_r: [0.6, 0.8, 1.0]      # [paper, "Comparison with Other Methods"] lambda_r for RP_4, coarse to fine
  weights_sm: [0.06, 0.08, 0.1]   # [paper, idem] lambda_sm
  beta: 2.0                       # [paper, Table 4] edge-aware smoothness intensity (Eq. 2)
  smoothness: edge_aware          # [paper] edge_aware | charbonnier | second_order | none (Table 2 rows)
  charbonnier_alpha: 0.45         # [ours] Table 2's Charbonnier row: rho(t) = (t^2 + eps^2)^alpha; the paper
  charbonnier_eps: 0.001          #   cites the generalised Charbonnier without values (Sun et al.'s 0.45)
  second_order_beta: 1.0          # [paper, Table 2 text] exp(-|d2 I|): no factor; images in [0, 1] [ours]
  edge_eta: 0.5                   # [ours, RCF's value] labels in (0, eta) ignored; the paper cites RCF's loss
  edge_lambda: 1.1                # [ours, RCF's value] negative-class weight factor
  edge_side_weight: 1.0           # [ours] RCF weighs the side outputs and the fused output equally
  edge_fuse_weight: 1.0
  volume_weight: 0.0              # [ours] weight of a cross-entropy of the cost volume against the ground
  volume_temperature: 10.0        #   truth in stages 2-3 (losses.VolumeLoss); 0 = off, the paper's objective

# SGD with momentum [paper] in every stage; batch_size is the global batch (over all processes).
# max_seconds: wall-clock cap (null = none). freeze_stem: the shared stem conv1_1..conv1_3 is
# "fixed in all three stages" [paper, "Multi-stage Training"]; auto = frozen whenever it holds trained
# weights (ImageNet, --init-from, an earlier stage), trained while it is random [ours]; true | false force it.
stage1:                           # the edge branch, class-balanced BCE (RCF) [paper]
  iterations: 40000               # [paper]
  batch_size: 16                  # [paper] "a minibatch of 16 images"
  optimizer: sgd                  # [paper]
  lr: 0.01                        # [paper] on our edge loss, a mean over labelled pixels [ours: the paper
                                  #   does not say how its loss is normalised; RCF's Caffe loss is a sum]
  momentum: 0.9                   # [paper]
  weight_decay: 0.0002            # [paper]
  schedule: step                  # [paper] "divided by 10 every 10K iterations"
  power: 0.9                      #   (poly only)
  step_size: 10000                # [paper]
  gamma: 0.1                      # [paper]
  clip_grad_norm: null            # [paper] plain SGD
  max_seconds: null
  crop: [513, 513]                # [paper] random 513 x 513 crops
  random_scale: false             # [paper] stage 1 augments by rotation and flipping only
  photometric: false              # [paper]
  pad: true                       # [ours] PASCAL images (about 500 x 375) are smaller than the crop: padded
                                  #   with their mean colour, edge labels ignored there (Caffe-style)
  freeze_stem: auto
stage2:                           # the disparity branch; the edge branch fixed [paper]
  iterations: 200000              # [paper]
  batch_size: 16                  # [paper] "a minibatch of 16 stereo pairs"
  optimizer: sgd                  # [paper]
  lr: 0.01                        # [paper]
  momentum: 0.9                   # [paper]
  weight_decay: 0.0001            # [paper]
  schedule: poly                  # [paper]
  power: 0.9                      # [paper]
  step_size: 10000                #   (step only)
  gamma: 0.1
  clip_grad_norm: null            # [paper]
  max_seconds: null
  crop: null                      # null = data.crop [paper: 513 x 321]
  random_scale: true              # [paper] scaling, colour shift and contrast (data.*)
  photometric: true               # [paper]
  freeze_stem: auto
stage3:                           # all layers but the shared stem, jointly [paper]
  iterations: 200000              # [paper] "other hyper-parameters in the second stage are kept"
  batch_size: 16                  # [paper]
  optimizer: sgd                  # [paper]
  lr: 0.002                       # [paper]
  momentum: 0.9                   # [paper]
  weight_decay: 0.0001            # [paper]
  schedule: poly                  # [paper]
  power: 0.9                      # [paper]
  step_size: 10000
  gamma: 0.1
  clip_grad_norm: null            # [paper]
  max_seconds: null
  crop: null
  random_scale: true              # [paper]
  photometric: true               # [paper]
  freeze_stem: auto
  edge_loss_weight: 1.0           # [ours] edge loss added when the stereo data has edge ground truth
                                  #   (FlyingThings3D has none, so the paper's setting holds there)

train:
  micro_batches: 8                # [ours] the batch of 16 in 8 shares of 2 with gradient accumulation: the
                                  #   memory of 2 pairs, and BatchNorm over 2 pairs as on each of the paper's
                                  #   8 GPUs (if its BatchNorm was per GPU: the paper does not say). With P
                                  #   processes (torchrun) set 8 / P.
  log_every: 20                   # [ours] iterations per CSV row
  checkpoint_every: 1000          # [ours] iterations between checkpoints (also at every stage end and on a signal)
  threads: null                   # torch threads per process (null = torch's default: the cores, or OMP_NUM_THREADS)
  zero_init_residual: false       # [paper: not mentioned, so default init] true: each residual step starts as identity
  constant_init_coarse: false     # [paper: idem] true: the decoder's disp_{s0} starts as the constant prediction
  tensorboard: false              # true: also log to OUTPUT/tensorboard (needs the tensorboard package)
  init_from: null                 # weights of a checkpoint (--init-from): fine-tuning, see paper_kitti.yaml

val:
  batch_size: 1
  max_pairs: null                 # evaluate the first N pairs of data.val (null = all)
  edge_thresholds: 99             # thresholds of the edge ODS/OIS (BSDS's benchmark uses 99)
  gt_range: null                  # [lo, hi]: score only pixels with lo <= gt < hi
  every: 0                        # also validate every N iterations of a stage (0: only at each stage's end)
