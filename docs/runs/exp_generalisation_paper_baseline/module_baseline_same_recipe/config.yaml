name: generalisation_baseline
data:
  source: sim
  mode: realistic
  preset: bonn2016
  seed: 0
  sequences_per_field: 4
  sequences_per_epoch: 200
  train_sequences: null
  vary:
    row_spacing:
    - 0.3
    - 0.6
    intra_row_spacing:
    - 0.15
    - 0.25
    weed_pressure:
    - 0.3
    - 1.5
    row_offset:
    - -0.3
    - 0.3
    crop_size_scale:
    - 0.1
    - 1.5
    weed_size_scale:
    - 0.3
    - 2.0
    appearance: 0.6
    real_soil: 0.5
    real_plants: 0.3
    real_frames: []
    position_noise: null
    same_sizes: 0.5
  path: null
  val_sequences: 40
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
  sequential: false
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
  clip_sigma: 8.0
optim:
  optimizer: adam
  lr: 0.001
  alpha: 0.9
  eps: 1.0e-08
  momentum: 0.0
  weight_decay: 0.0
  schedule: cosine
  warmup_steps: 50
  min_lr_ratio: 0.05
  milestones: []
  gamma: 0.1
  class_weights:
  - 1.0
  - 10.0
  - 10.0
  intra_row_weight: 1.0
  strip_aux_weight: 0.0
  lattice_aux_weight: 0.0
  grad_clip: 5.0
augment:
  hflip: true
  vflip: false
  brightness: 15.0
  contrast: 0.15
batch_size: 2
epochs: 40
steps_per_epoch: null
seed: 0
threads: 1
device: auto
checkpoint_every: 1
export: best
select: avg_f1
progress: false
past_frames: backprop
init_from: null
