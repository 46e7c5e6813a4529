# The generalisation recipe (train_bonn2016.yaml) at the paper's ground resolution: 512x384 at
# ~1 mm/px with the paper's four encoder levels (the defaults; code 32x24 cells of 1.6 cm).
# On a CPU: past frames without gradients, and training on full-height half-width windows
# (256x384) of the rendered frames, two per sequence; validation on full frames. Real textures
# from frames 0-2 only, so frames 3-5 stay held out for weak truth.
# cropweed train --config config/train_bonn2016_512.yaml --out runs/bonn2016_512   (add --resume)
name: bonn2016_seq_512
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
input: {width: 512, height: 384}
network: {clip_sigma: 8.0}
augment: {vflip: false, crop: [256, 384], crops_per_sequence: 2}
past_frames: no_grad
steps_per_epoch: 100
epochs: 30
