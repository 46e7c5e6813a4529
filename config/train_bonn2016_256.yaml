# The generalisation recipe (train_bonn2016.yaml) at 256x192 (2.0 mm/px), started from the shipped
# 128x96 sequential model (same network: two encoder levels, so the code is 64x48 cells of 0.8 cm)
# and fine-tuned at the rate of the real-texture fine-tune. Real textures from frames 0-2 only, so
# frames 3-5 stay held out for weak truth.
# cropweed train --config config/train_bonn2016_256.yaml --out runs/bonn2016_256   (add --resume)
name: bonn2016_seq_256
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
  encoder_layers: [4, 4]
  decoder_layers: [4, 4]
  clip_sigma: 8.0
optim: {lr: 3.0e-4}
augment: {vflip: false}
init_from: models/cropweed_bonn2016_seq.pt
steps_per_epoch: 100
epochs: 8
