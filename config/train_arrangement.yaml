# Paper Sec. IV-F / Table VI: sequential FCN on binary blob sequences (arrangement only).
# 128x96 = 4 mm/px with two encoder levels: a 32x24 code of 1.6 cm cells, as the paper's
# 512x384 at 1 mm/px with four. Row offset, spacings and weed pressure drawn per field.
# Recipe (the defaults, not repeated below): weighted CE (1, 10, 10), Adam lr 1e-3 with 50
# warm-up steps and a cosine decay in steps, gradient clipping 5, He init, B=2 sequences of S=5
# (the paper's RMSprop 0.01 cut per epoch and dropout 1/3 did not learn here: docs/experiments.md).
# cropweed train --config config/train_arrangement.yaml --out runs/train_arrangement
name: arrangement_sequential
data:
  mode: arrangement
  sequences_per_field: 1
  vary:
    row_spacing: [0.3, 0.6]
    intra_row_spacing: [0.15, 0.25]
    weed_pressure: [0.0, 2.0]
    row_offset: [-0.3, 0.3]
  val_sequences: 40
network:
  encoder_layers: [4, 4]
  decoder_layers: [4, 4]
augment: {vflip: false, brightness: 0.0, contrast: 0.0}
