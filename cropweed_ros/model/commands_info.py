"""``cropweed info MODEL``: print an artifact's metadata."""
from __future__ import annotations

import argparse
from typing import Any

from . import default_model_path

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", nargs="?", help="model artifact (default: the shipped model)")
    p.add_argument("--json", action="store_true", help="print the raw metadata JSON")


def run(args: argparse.Namespace) -> int:
    from .artifact import blob_model_note, read_metadata
    path = args.model or default_model_path()
    meta = read_metadata(path)
    if args.json:
        print(meta.to_json())
        return 0
    net = meta.network
    kind = f"sequential (S={net.seq_len})" if net.sequential else "baseline (single image)"
    print(f"model:        {path}")
    print(f"type:         {kind}")
    print(f"input:        {meta.input_width}x{meta.input_height} px, channels {', '.join(meta.channels)}, "
          f"{meta.ground_resolution_m * 1000:.2f} mm/px")
    note = blob_model_note(meta)
    if note:
        print(f"warning:      {note}")
    print("classes:      " + ", ".join(f"{i} {c} {tuple(col)}" for i, (c, col)
                                        in enumerate(zip(meta.classes, meta.class_colours, strict=False))))
    print(f"architecture: levels {net.levels}, growth {net.growth}, encoder {list(net.encoder_layers)}, "
          f"decoder {list(net.decoder_layers)}")
    if net.sequential:
        print(f"sequential:   codes stacked in time, 3D convs; {net.seq_filters} kernels, k {list(net.seq_kernels)}, "
              f"dilation {list(net.seq_dilations)}")
    elif net.baseline_context == "pointwise":
        print("context:      1x1 convs in the sequential module's place (the paper's baseline: no spatial "
              "reach beyond the encoder-decoder)")
    else:
        print(f"context:      the sequential module's convs in 2D on the current code, k {list(net.seq_kernels)}, "
              f"dilation {list(net.seq_dilations)} (its spatial reach, no time)")
    print(f"preprocess:   {meta.preprocessing}")
    print(f"package:      cropweed_ros {meta.package_version}, created {meta.created}")
    for line in training_summary(meta.training):
        print(line)
    print("(the full metadata, training config included: --json)")
    return 0


def training_summary(t: dict[str, Any]) -> list[str]:
    """A few human lines on how a model was trained (and adapted)."""
    if not t:
        return ["training:     n/a"]
    data: dict[str, Any] = t["data"] if isinstance(t.get("data"), dict) else {}
    cfg: dict[str, Any] = t["config"] if isinstance(t.get("config"), dict) else {}
    if data.get("source") == "sim":
        what = f"SYNTHETIC simulator, preset {data.get('preset')} ({data.get('mode')})"
        vary = data.get("vary") or {}
        if vary.get("real_soil") or vary.get("real_plants"):
            what += (f", real textures (soil on {100 * float(vary.get('real_soil', 0)):.0f} % of fields, "
                     f"{100 * float(vary.get('real_plants', 0)):.0f} % real plant cut-outs)")
    elif data.get("source") == "dataset":
        what = f"labelled folder {data.get('path')}"
    else:
        what = str(data or "n/a")
    val = t.get("best_val_avg_f1")
    lines = [f"training:     {what}",
             f"              {t.get('total_steps', '?')} steps, weights of step {t.get('steps', '?')}, "
             f"{float(t.get('wall_time_s', 0)) / 60:.0f} min on {t.get('device', '?')}; best validation avg F1 "
             + ("n/a" if val is None else f"{100 * float(val):.1f} %")]
    if cfg.get("init_from"):
        lines.append(f"              started from {cfg['init_from']}")
    a = t.get("adaptation")
    if isinstance(a, dict):
        pl = a.get("pseudo_labels") or {}
        crops = sum(int(v.get("crop_plants", 0)) for v in pl.values())
        weeds = sum(int(v.get("weed_plants", 0)) for v in pl.values())
        lines.append(f"adapted:      cropweed adapt, {a.get('steps')} steps on {', '.join(a.get('drives', []))} "
                     f"(unlabelled; pseudo-labels {crops} crop / {weeds} weed plants) from {a.get('from_model')}")
    return lines
