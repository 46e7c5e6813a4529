"""``cropweed export``: write a TorchScript artifact from a training checkpoint, from another artifact
(the same weights and metadata, scripted with this package's code), or with random weights."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..config import from_dict, load_yaml
from ..errors import ConfigError, ModelLoadError
from ..model.netconfig import NetworkConfig
from ..model.retired import drop_retired

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="artifact path to write (.pt)")
    p.add_argument("--checkpoint", help="training checkpoint (.ckpt with 'model' state and 'network' config)")
    p.add_argument("--artifact", help="an existing model artifact (.pt): write its weights and metadata again, "
                   "scripted with this version's code (the TorchScript graph of an artifact is the code it "
                   "was exported with; backend 'script' runs that graph)")
    p.add_argument("--network", help="NetworkConfig YAML (without --checkpoint: random He-initialised weights)")
    p.add_argument("--baseline", action="store_true", help="without --checkpoint: export the baseline")
    p.add_argument("--width", type=int, help="input width (default: the checkpoint's, else 512)")
    p.add_argument("--height", type=int, help="input height (default: the checkpoint's, else 384)")
    p.add_argument("--mm-per-px", type=float, help="ground resolution at the input size (default: the "
                   "checkpoint's, else 1.0)")


def run(args: argparse.Namespace) -> int:
    import torch

    from ..model.artifact import ModelMetadata, export_model
    from ..model.network import SequentialFCN, count_parameters
    if getattr(args, "artifact", None):  # callers may build the Namespace without it
        if args.checkpoint or args.network or args.baseline or args.width or args.height or args.mm_per_px:
            raise ConfigError("--artifact takes the network, size and metadata from the artifact; "
                              "give only --out with it")
        return _reexport(Path(args.artifact), Path(args.out))
    training: dict[str, object] = {"note": "random weights (untrained)"}
    size: dict[str, float] = {"width": 512, "height": 384, "ground_resolution_m": 0.001}
    if args.checkpoint:
        try:
            ckpt = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
            network = drop_retired(ckpt["network"], "network", f"{args.checkpoint}")
        except (OSError, RuntimeError, KeyError, TypeError) as err:
            raise ModelLoadError(f"{args.checkpoint}: not a cropweed_ros checkpoint ({err})") from err
        except ConfigError as err:
            raise ModelLoadError(str(err)) from err
        cfg = from_dict(NetworkConfig, network, f"{args.checkpoint}:network")
        net = SequentialFCN(cfg)
        net.load_state_dict(ckpt["model"], strict=True)
        training = dict(ckpt.get("provenance", {}))
        size.update(ckpt.get("input", {}))
    else:
        cfg = load_yaml(NetworkConfig, args.network) if args.network else NetworkConfig()
        if args.baseline:
            cfg = from_dict(NetworkConfig, {**_asdict(cfg), "sequential": False})
        net = SequentialFCN(cfg)
    meta = ModelMetadata(
        network=cfg, input_width=int(args.width or size["width"]), input_height=int(args.height or size["height"]),
        ground_resolution_m=args.mm_per_px / 1000.0 if args.mm_per_px else float(size["ground_resolution_m"]),
        training=training)
    out = export_model(net, meta, Path(args.out))
    print(f"wrote {out} ({count_parameters(net):,} parameters, {out.stat().st_size / 1e6:.2f} MB)")
    return 0


def _reexport(src: Path, out: Path) -> int:
    """``--artifact``: the weights and metadata of ``src``, scripted with this package's code; the
    metadata's ``training`` gains a ``reexported`` entry (date, version)."""
    import dataclasses
    import datetime

    from .. import __version__
    from ..model.artifact import export_model
    from ..model.inference import InferenceOptions, ModelRunner
    runner = ModelRunner.from_artifact(src, options=InferenceOptions(backend="eager"))
    net = runner.module.net
    meta = runner.meta
    stamp = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    training = {**meta.training, "reexported": f"{stamp}, cropweed_ros {__version__}, from {src.name}"}
    written = export_model(net, dataclasses.replace(meta, training=training), out)
    print(f"wrote {written}: the weights and metadata of {src}, scripted with this version's code")
    return 0


def _asdict(cfg: NetworkConfig) -> dict[str, object]:
    import dataclasses
    return dataclasses.asdict(cfg)
