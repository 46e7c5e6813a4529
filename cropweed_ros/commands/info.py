"""``cropweed info MODEL``: print an artifact's metadata (read from the archive without torch).

Models are named by their file name and short sha256
(:func:`~cropweed_ros.model.metadata.file_sha256`), never by a path: ``models/X.pt`` may later hold
another model, and a run folder is not shipped.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..model import default_model_path

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", nargs="?", help="model artifact (default: the shipped model)")
    p.add_argument("--json", action="store_true", help="print the raw metadata JSON")


def run(args: argparse.Namespace) -> int:
    from ..model.metadata import blob_model_note, file_sha256, read_metadata
    path = args.model or default_model_path()
    meta = read_metadata(path)
    if args.json:
        print(meta.to_json())
        return 0
    net = meta.network
    kind = f"sequential (S={net.seq_len})" if net.sequential else "baseline (single image)"
    print(f"model:        {path}")
    print(f"sha256:       {file_sha256(path)} (names this model in the training records of models made from it)")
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
    parent = t.get("init_from_model") or cfg.get("init_from")
    if parent:
        lines.append(f"              started from {model_label(parent)}")
    a = t.get("adaptation")
    if isinstance(a, dict):
        pl = a.get("pseudo_labels") or {}
        crops = sum(int(v.get("crop_plants", 0)) for v in pl.values())
        weeds = sum(int(v.get("weed_plants", 0)) for v in pl.values())
        lines.append(f"adapted:      cropweed adapt, {a.get('steps')} steps on {', '.join(a.get('drives', []))} "
                     f"(unlabelled; pseudo-labels {crops} crop / {weeds} weed plants) from "
                     f"{model_label(a.get('from_model_ref') or a.get('from_model'))}")
    return lines


def _shipped_hashes() -> dict[str, str]:
    """Short sha256 -> name of the models shipped with the package (empty when none is found)."""
    from ..model import DEFAULT_MODEL_NAME
    from ..model.metadata import file_sha256
    try:
        folder = default_model_path(DEFAULT_MODEL_NAME).parent
    except Exception:  # no shipped models: the labels go without "shipped"
        return {}
    return {file_sha256(f): f.name for f in sorted(folder.glob("*.pt"))}


def model_label(ref: Any, shipped: dict[str, str] | None = None) -> str:
    """A parent model as a person can check it: ``NAME (sha256 H)``, with ``shipped as X`` when a
    shipped file has that hash. Older records hold a path only: its file name is shown, marked as
    unverified, since the file at that path may have been replaced since."""
    if isinstance(ref, dict) and ref.get("sha256"):
        h = str(ref["sha256"])
        ships = (_shipped_hashes() if shipped is None else shipped).get(h[:12])
        where = f", shipped as {ships}" if ships else ", not a shipped model"
        return f"{ref.get('name', '?')} (sha256 {h[:12]}{where})"
    if isinstance(ref, dict):
        ref = ref.get("name") or "?"
    if not ref:
        return "n/a"
    name = Path(str(ref)).name
    shipped_names = set((_shipped_hashes() if shipped is None else shipped).values())
    if Path(str(ref)).parent.name == "models" and name in shipped_names:
        return f"a model then named {name} (no hash recorded; that name may hold a later model now)"
    return f"an unshipped model {name} (no hash recorded)"
