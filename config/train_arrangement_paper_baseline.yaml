# Paper Sec. IV-F / Table VI: the paper's baseline (the encoder-decoder without the
# sequential module; 1x1 convs in its place, parameters matched) on the same data.
# Recipe (the defaults, not repeated below): weighted CE (1, 10, 10), Adam lr 1e-3 with 50
# warm-up steps and a cosine decay in steps, gradient clipping 5, He init, B=2 sequences of S=5
# (the paper's RMSprop 0.01 cut per epoch and dropout 1/3 did not learn here: docs/experiments.md).
# cropweed train --config config/train_arrangement_paper_baseline.yaml --out runs/train_arrangement_paper_baseline
name: arrangement_paper-baseline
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
  sequential: false
  encoder_layers: [4, 4]
  decoder_layers: [4, 4]
  baseline_context: pointwise   # the paper's baseline: 1x1 convs in the module's place, no spatial reach of their own
augment: {vflip: false, brightness: 0.0, contrast: 0.0}
