name: arrangement-tight_sequential_intra2_b4
data:
  source: sim
  mode: arrangement
  preset: bonn2016
  seed: 4
  sequences_per_field: 1
  sequences_per_epoch: 400
  train_sequences: null
  vary:
    row_spacing:
    - 0.3
    - 0.6
    intra_row_spacing:
    - 0.15
    - 0.25
    weed_pressure:
    - 0.0
    - 2.0
    row_offset:
    - -0.3
    - 0.3
    crop_size_scale: null
    weed_size_scale: null
    appearance: 0.0
    real_soil: 0.0
    real_plants: 0.0
    real_frames: []
    position_noise:
    - 0.02
    - 0.026
    same_sizes: 0.0
  path: null
  val_sequences: 200
  val_seed: 1000003
  prefetch: 2
  mm_per_px: null
  val_fraction: null
input:
  width: 128
  height: 96
  ground_resolution_m: null
network:
  in_channels: 4
  num_classes: 3
  sequential: true
  seq_len: 5
  growth: 4
  first_filters: 32
  encoder_layers:
  - 4
  - 4
  code_layers: 4
  decoder_layers:
  - 4
  - 4
  seq_filters: 16
  seq_kernels:
  - 5
  - 7
  - 9
  seq_dilations:
  - 1
  - 2
  - 4
  seq_module: conv3d
  seq_gap: 0
  strip_aux: false
  seq_lattice: 0
  lattice_aux: false
  seq_periods:
  - 7.0
  - 19.0
  - 49
  baseline_context: module
  merge_filters: 12
  dropout: 0.0
  layer_order: paper
  blur_size: 5
  blur_sigma: 1.0
  clip_sigma: 3.0
optim:
  optimizer: adam
  lr: 0.0002
  alpha: 0.9
  eps: 1.0e-08
  momentum: 0.0
  weight_decay: 0.0
  schedule: cosine
  warmup_steps: 20
  min_lr_ratio: 0.05
  milestones: []
  gamma: 0.1
  class_weights:
  - 1.0
  - 10.0
  - 10.0
  intra_row_weight: 2.0
  strip_aux_weight: 0.0
  lattice_aux_weight: 0.0
  grad_clip: 5.0
augment:
  hflip: true
  vflip: false
  brightness: 0.0
  contrast: 0.0
batch_size: 4
epochs: 10
steps_per_epoch: null
seed: 1
threads: 2
device: auto
checkpoint_every: 1
export: best
select: avg_f1_intra
progress: false
past_frames: no_grad
init_from: docs/runs/arr_tight_intra2/selected/model.pt
