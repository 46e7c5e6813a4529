"""``cropweed info MODEL``: print an artifact's metadata."""
from __future__ import annotations

import argparse
import json

from . import default_model_path
from .artifact import read_metadata

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", nargs="?", help="model artifact (default: the shipped model)")
    p.add_argument("--json", action="store_true", help="print the raw metadata JSON")


def run(args: argparse.Namespace) -> int:
    path = args.model or default_model_path()
    meta = read_metadata(path)
    if args.json:
        print(meta.to_json())
        return 0
    net = meta.network
    kind = f"sequential (S={net.seq_len})" if net.sequential else "baseline (single image)"
    print(f"model:        {path}")
    print(f"type:         {kind}, layer order {net.layer_order}")
    print(f"input:        {meta.input_width}x{meta.input_height} px, channels {', '.join(meta.channels)}, "
          f"{meta.ground_resolution_m * 1000:.2f} mm/px")
    print("classes:      " + ", ".join(f"{i} {c} {tuple(col)}" for i, (c, col)
                                        in enumerate(zip(meta.classes, meta.class_colours, strict=False))))
    print(f"architecture: levels {net.levels}, growth {net.growth}, encoder {list(net.encoder_layers)}, "
          f"decoder {list(net.decoder_layers)}, dropout {net.dropout:.3f}")
    print(f"preprocess:   {meta.preprocessing}")
    print(f"package:      cropweed_ros {meta.package_version}, created {meta.created}")
    if meta.training:
        print("training:     " + json.dumps(meta.training, indent=2, sort_keys=True).replace("\n", "\n              "))
    return 0
