# The single-image baseline (train_bonn2016_baseline.yaml) at 256x192 (2.0 mm/px), started from the
# shipped 128x96 baseline: the comparison for train_bonn2016_256.yaml, the same data, steps and rate.
# Real textures from frames 0-2 only.
# cropweed train --config config/train_bonn2016_256_baseline.yaml --out runs/bonn2016_256_baseline   (add --resume)
name: bonn2016_baseline_256
data:
  vary:
    row_spacing: [0.3, 0.6]
    intra_row_spacing: [0.15, 0.25]
    weed_pressure: [0.3, 1.5]
    row_offset: [-0.3, 0.3]
    crop_size_scale: [0.1, 1.5]
    weed_size_scale: [0.3, 2.0]
    appearance: 0.6
    real_soil: 0.5
    real_plants: 0.3
    real_frames: [0, 1, 2]
    same_sizes: 0.5
  val_sequences: 24
input: {width: 256, height: 192}
network:
  sequential: false
  encoder_layers: [4, 4]
  decoder_layers: [4, 4]
  clip_sigma: 8.0
optim: {lr: 3.0e-4}
augment: {vflip: false}
init_from: models/cropweed_bonn2016_baseline.pt
steps_per_epoch: 100
epochs: 8
