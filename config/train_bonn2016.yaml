# Paper Sec. IV-C: sequential FCN trained on the simulated bonn2016 preset (tested on stuttgart, bonn2017).
# Recipe (the defaults, not repeated below): weighted CE (1, 10, 10), Adam lr 1e-3 with 50
# warm-up steps and a cosine decay in steps, gradient clipping 5, He init, B=2 sequences of S=5
# (the paper's RMSprop 0.01 cut per epoch and dropout 1/3 did not learn here: docs/experiments.md).
# cropweed train --config config/train_bonn2016.yaml --out runs/train_bonn2016
name: generalisation_sequential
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
    same_sizes: 0.5
  val_sequences: 40
network:
  encoder_layers: [4, 4]
  decoder_layers: [4, 4]
  clip_sigma: 8.0   # keeps NIR linear on plants (at 3 sigma it saturates most vegetation pixels)
augment: {vflip: false}
