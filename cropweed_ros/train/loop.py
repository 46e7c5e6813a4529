"""The training loop: seeded, resumable, validated every epoch, exported as a TorchScript artifact.

``out_dir`` receives ``config.yaml`` (the resolved config), ``log.csv`` (one row per epoch),
``last.ckpt`` / ``best.ckpt`` (checkpoints, best by validation avg. F1), ``model.pt`` (the
artifact, with the run's provenance in its metadata) and ``result.json``. TensorBoard event files
are written to ``out_dir/tb`` only when ``torch.utils.tensorboard`` is importable.

Determinism: model initialisation uses ``seed``; at the start of every epoch each rank reseeds
torch (dropout) from (seed, rank, epoch), and the data of an epoch depends only on
(data.seed, rank, epoch), so a run resumed from an epoch-boundary checkpoint continues exactly.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from torch import nn
from tqdm import tqdm

from .. import __version__
from ..config import from_dict
from ..errors import ConfigError, InputError, ModelLoadError
from ..eval.metric import MetricResult, ObjectMetric
from ..model.artifact import ModelMetadata, export_model
from ..model.network import NetworkConfig, SequentialFCN, count_parameters, split_sequence, strip_canvas
from . import distributed
from .config import TrainConfig
from .data import SeqSample, TrainStream, batch_offsets, field_seed, to_batch

__all__ = ["TrainResult", "train", "make_optimizer", "make_loss", "evaluate_samples", "git_commit",
           "load_checkpoint", "CSV_FIELDS"]

CSV_FIELDS = ("epoch", "step", "loss", "lr", "val_avg_f1", "val_pixel_iou", "seconds", "wall_s", "steps_per_s",
              "val_intra_recall")


@dataclass(frozen=True)
class TrainResult:
    """What a run produced (on rank 0; other ranks get ``model_path`` None)."""

    out_dir: Path
    model_path: Path | None
    epochs: int
    steps: int
    best_val_f1: float
    final_val: dict[str, Any]
    wall_s: float
    rank: int = 0
    world_size: int = 1
    #: how ``best_val_f1`` was scored (``avg_f1``, or ``avg_f1_intra``: the mean of avg F1 and
    #: intra-row weed recall), and the selected epoch's two figures
    select: str = "avg_f1"
    best_val_avg_f1: float | None = None
    best_val_intra_recall: float | None = None


def make_optimizer(cfg: TrainConfig, params: Any, total_steps: int | None = None
                   ) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LambdaLR]:
    """The optimiser and its learning-rate schedule, stepped once per optimiser step.

    ``total_steps`` (default: ``epochs`` x ``steps_per_epoch`` or 1,000 when unknown) sets the length
    of the cosine decay.
    """
    o = cfg.optim
    plist = list(params)
    opt: torch.optim.Optimizer
    if o.optimizer == "adam":
        opt = torch.optim.Adam(plist, lr=o.lr, eps=o.eps, weight_decay=o.weight_decay)
    else:
        opt = torch.optim.RMSprop(plist, lr=o.lr, alpha=o.alpha, eps=o.eps, momentum=o.momentum,
                                  weight_decay=o.weight_decay)
        # TensorFlow 1's RMSProp starts its square average at 1; torch's at 0, where the first step
        # moves every weight by ~lr / sqrt(1 - alpha) whatever its gradient.
        for group in opt.param_groups:
            for p in group["params"]:
                opt.state[p]["step"] = torch.tensor(0.0)
                opt.state[p]["square_avg"] = torch.ones_like(p, memory_format=torch.preserve_format)
                if o.momentum > 0:
                    opt.state[p]["momentum_buffer"] = torch.zeros_like(p, memory_format=torch.preserve_format)
    total = max(1, total_steps or (cfg.epochs * cfg.steps_per_epoch if cfg.steps_per_epoch else 1000))
    warm, floor = o.warmup_steps, o.min_lr_ratio
    milestones = list(o.milestones)

    def factor(step: int) -> float:
        w = min(1.0, (step + 1) / warm) if warm > 0 else 1.0
        if o.schedule == "step":
            return w * o.gamma ** sum(1 for m in milestones if step >= m)
        t = min(1.0, max(0.0, (step - warm) / max(1, total - warm)))
        return w * (floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * t)))

    return opt, torch.optim.lr_scheduler.LambdaLR(opt, factor)


class IntraRowWeightedCE(nn.Module):
    """Class-weighted cross-entropy where label :data:`~.data.INTRA_ROW_LABEL` is a weed pixel
    inside the crop row, weighted ``intra_row_weight`` times the weed class weight; the mean is over
    the weights, as ``nn.CrossEntropyLoss(weight=...)`` takes it."""

    def __init__(self, class_weights: torch.Tensor, intra_row_weight: float, ignore_index: int = -100) -> None:
        super().__init__()
        self.register_buffer("class_weights", class_weights)
        self.intra_row_weight = float(intra_row_weight)
        self.ignore_index = ignore_index

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        from .data import INTRA_ROW_LABEL
        intra = target == INTRA_ROW_LABEL
        y = torch.where(intra, torch.full_like(target, 2), target)
        valid = y != self.ignore_index
        y_safe = torch.where(valid, y, torch.zeros_like(y))
        ce = nn.functional.cross_entropy(logits, y_safe, reduction="none")
        weights: torch.Tensor = self.class_weights  # type: ignore[assignment]  # a registered buffer
        w = weights[y_safe] * valid * torch.where(intra, self.intra_row_weight, 1.0)
        return (ce * w).sum() / w.sum().clamp_min(1e-12)


def make_loss(cfg: TrainConfig, device: str | torch.device = "cpu") -> nn.Module:
    """Weighted cross-entropy (soil 1, crop 10, weed 10 by default); with ``optim.intra_row_weight``
    != 1 the intra-row weed pixels weigh that much more (:class:`IntraRowWeightedCE`)."""
    w = torch.tensor(cfg.optim.class_weights, dtype=torch.float32, device=device)
    if cfg.optim.intra_row_weight != 1.0:
        return IntraRowWeightedCE(w, cfg.optim.intra_row_weight).to(device)
    return nn.CrossEntropyLoss(weight=w)


def git_commit() -> str | None:
    """``git rev-parse HEAD`` of the source tree, or None outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def evaluate_samples(net: nn.Module, samples: Sequence[SeqSample], m_per_px: float,
                     device: str | torch.device = "cpu", batch: int = 2) -> MetricResult:
    """Object-wise metric of ``net`` (eval mode, full recomputation) over sequences."""
    metric = ObjectMetric()
    was = net.training
    net.eval()
    with torch.no_grad():
        for i in range(0, len(samples), batch):
            chunk = samples[i:i + batch]
            x, _ = to_batch(chunk)
            offs = batch_offsets(chunk)
            pred = net(x.to(device), None if offs is None else offs.to(device)).argmax(1).cpu().numpy()
            for p, s in zip(pred, chunk, strict=True):
                metric.update(p, s.labels, m_per_px, intra_row_mask=s.intra_row)
    net.train(was)
    return metric.result()


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=False)
    except (OSError, RuntimeError, EOFError) as err:
        raise ModelLoadError(f"{p}: not a readable checkpoint ({err})") from err
    if not isinstance(ckpt, dict) or "model" not in ckpt or "network" not in ckpt:
        raise ModelLoadError(f"{p}: not a cropweed_ros checkpoint (no 'model'/'network')")
    return ckpt


def _score(v: float | None) -> float:
    return -math.inf if v is None or math.isnan(v) else v


def intra_recall(val: Mapping[str, Any]) -> float:
    """Intra-row weed recall of a validation result dict (NaN when it holds no intra-row weeds)."""
    r = (val.get("intra_weed") or {}).get("recall")
    return math.nan if r is None else float(r)


def selection_score(val: Mapping[str, Any], select: str) -> float:
    """The figure best.ckpt is chosen by (``TrainConfig.select``); -inf without a validation score."""
    f1 = _score(val.get("avg_f1"))
    if select == "avg_f1_intra":
        r = intra_recall(val)
        if math.isfinite(f1) and not math.isnan(r):
            return 0.5 * (f1 + r)
    return f1


def _save(obj: dict[str, Any], path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    tmp.replace(path)


class PastNoGrad(nn.Module):
    """Training forward with the S-1 earlier frames encoded under ``no_grad``: their codes feed the
    sequential module, but only the current frame's pass trains the encoder (``past_frames:
    no_grad``). The parameters are the wrapped network's."""

    def __init__(self, net: SequentialFCN) -> None:
        super().__init__()
        self.net = net

    def forward(self, seq: torch.Tensor, past_offsets: torch.Tensor | None = None) -> torch.Tensor:
        net = self.net
        if not net.sequential or seq.shape[1] == 1:
            return net(seq, past_offsets)
        b, s = seq.shape[0], seq.shape[1]
        with torch.no_grad():
            past = net.encode(seq[:, :-1].flatten(0, 1))[-1].unflatten(0, (b, s - 1))
        return net.segment(net.encode(seq[:, -1]), past, past_offsets)


class AuxForward(nn.Module):
    """Training forward with an auxiliary head: (logits, auxiliary output) from
    :meth:`SequentialFCN.segment_with_strip` (``head='strip'``: a ``strip`` model with
    ``strip_aux``, ``optim.strip_aux_weight``) or :meth:`SequentialFCN.segment_with_lattice`
    (``head='lattice'``: ``lattice_aux``, ``optim.lattice_aux_weight``)."""

    def __init__(self, net: SequentialFCN, head: str) -> None:
        super().__init__()
        if head not in ("strip", "lattice"):
            raise ValueError(f"head must be 'strip' or 'lattice', got {head!r}")
        self.net = net
        self.head = head

    def forward(self, seq: torch.Tensor, past_offsets: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        current, past = split_sequence(self.net.encode(seq.flatten(0, 1)), seq.shape[0], seq.shape[1])
        run = self.net.segment_with_strip if self.head == "strip" else self.net.segment_with_lattice
        return run(current, past, past_offsets)


def lattice_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error of the lattice head (B, 3, h, w) against the simulator's map
    (B, 3, H, W), averaged to the head's resolution."""
    small = nn.functional.adaptive_avg_pool2d(target, (int(pred.shape[-2]), int(pred.shape[-1])))
    return nn.functional.mse_loss(pred, small)


def strip_targets(labels: torch.Tensor, past_labels: torch.Tensor, offsets: torch.Tensor | None, gap: int,
                  stride: int, num_classes: int) -> torch.Tensor:
    """(B, rows, w) targets of the auxiliary strip loss: each frame's labels (B, H, W) and
    (B, S-1, H, W) at code resolution (a cell is vegetation when at least a quarter of it is, then
    of its larger class), laid out as :func:`strip_canvas` lays out the codes; -100 (ignored) where
    no frame was seen."""
    b, s1 = past_labels.shape[0], past_labels.shape[1]
    every = torch.cat([past_labels, labels.unsqueeze(1)], 1).clamp(0, num_classes - 1)  # intra-row -> weed
    onehot = nn.functional.one_hot(every.flatten(0, 1), num_classes).permute(0, 3, 1, 2).float()
    frac = nn.functional.avg_pool2d(onehot, stride)
    veg = frac[:, 1:].sum(1) >= 0.25
    cls = torch.where(veg, frac[:, 1:].argmax(1) + 1, torch.zeros_like(veg, dtype=torch.long))
    small = nn.functional.one_hot(cls, num_classes).permute(0, 3, 1, 2).float().unflatten(0, (b, s1 + 1))
    canvas = strip_canvas(small[:, -1], small[:, :-1], gap, offsets)
    target = canvas[:, :num_classes].argmax(1)
    return torch.where(canvas[:, num_classes] > 0.5, target, torch.full_like(target, -100))


def initial_weights(path: str | Path, network: NetworkConfig) -> dict[str, torch.Tensor]:
    """The state dict of a run's checkpoint (.ckpt) or of a model artifact (.pt), checked to be of
    the same ``network``."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"init_from: {p}: no such checkpoint or model file")
    if p.suffix == ".ckpt":
        ckpt = load_checkpoint(p)
        theirs, weights = ckpt["network"], ckpt["model"]
    else:
        from ..model.artifact import load_artifact
        module, meta = load_artifact(p)
        theirs = dataclasses.asdict(meta.network)
        # the artifact also holds export-time buffers (e.g. preprocessing kernels): keep the network's
        keys = set(SequentialFCN(from_dict(NetworkConfig, theirs)).state_dict())
        weights = {k.removeprefix("net."): v for k, v in module.state_dict().items()
                   if k.removeprefix("net.") in keys}
    ours = dataclasses.asdict(network)
    theirs = dataclasses.asdict(from_dict(NetworkConfig, theirs))  # fields added since: their defaults
    diff = sorted(k for k in ours if ours[k] != theirs.get(k))
    if diff:
        raise ConfigError(f"init_from: {p}: its network differs from the config's in {', '.join(diff)}")
    return weights


def train(cfg: TrainConfig, out_dir: str | Path, resume: bool = False) -> TrainResult:
    """Train ``cfg`` into ``out_dir`` (see the module docstring); under torchrun, one rank of many."""
    out = Path(out_dir)
    info = distributed.setup(cfg.device)
    try:
        return _train(cfg, out, resume, info)
    finally:
        distributed.cleanup(info)


def _train(cfg: TrainConfig, out: Path, resume: bool, info: distributed.DistInfo) -> TrainResult:
    t_start = time.perf_counter()
    main = info.is_main
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    device = torch.device(info.device)
    last_path, best_path = out / "last.ckpt", out / "best.ckpt"
    if main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))

    torch.manual_seed(cfg.seed)
    net = SequentialFCN(cfg.network).to(device)
    stream = TrainStream(cfg, info.rank, info.world_size)
    aux_w, lat_w = cfg.optim.strip_aux_weight, cfg.optim.lattice_aux_weight
    wrapped = (AuxForward(net, "strip") if aux_w > 0 else AuxForward(net, "lattice") if lat_w > 0
               else PastNoGrad(net) if cfg.past_frames == "no_grad" else net)
    model = distributed.wrap(wrapped, info)
    steps_per_epoch = stream.steps_per_epoch
    total_steps = cfg.epochs * steps_per_epoch
    opt, sched = make_optimizer(cfg, model.parameters(), total_steps)
    loss_fn = make_loss(cfg, device)
    aux_loss_fn = nn.CrossEntropyLoss(weight=torch.tensor(cfg.optim.class_weights, dtype=torch.float32,
                                                          device=device), ignore_index=-100)

    start_epoch, step, best, history, prior_s = 0, 0, -math.inf, [], 0.0
    if cfg.init_from and not resume:
        net.load_state_dict(initial_weights(cfg.init_from, cfg.network), strict=True)
    if resume:
        if not last_path.is_file():
            raise ConfigError(f"{last_path}: no checkpoint to resume from")
        ckpt = load_checkpoint(last_path)
        # a checkpoint written before a network field existed has that field's default
        if dataclasses.asdict(from_dict(NetworkConfig, ckpt["network"])) != dataclasses.asdict(cfg.network):
            raise ConfigError(f"{last_path}: checkpoint network differs from the config's network")
        net.load_state_dict(ckpt["model"], strict=True)
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        start_epoch, step = int(ckpt["epoch"]), int(ckpt["step"])
        history = list(ckpt.get("history", []))
        # the best so far, scored by this run's criterion (it may differ from the one the run
        # started with; best.ckpt on disk stays the old choice until an epoch beats this)
        best = max((selection_score(h.get("val") or {}, cfg.select) for h in history),
                   default=float(ckpt.get("best_val_f1", -math.inf)))
        prior_s = float(ckpt.get("wall_s", 0.0))
        if "rng" in ckpt:
            torch.set_rng_state(ckpt["rng"]["torch"])

    val = stream.validation() if main and cfg.data.val_sequences > 0 else []
    tb = _tensorboard(out / "tb") if main else None
    csv_path = out / "log.csv"
    if main and (not resume or not csv_path.is_file()):
        with csv_path.open("w", newline="") as fh:
            csv.writer(fh).writerow(CSV_FIELDS)
    elif main:
        _upgrade_csv(csv_path)
    final_val: dict[str, Any] = history[-1]["val"] if history else {}
    # one bar over the whole run: tqdm shows steps/s and the ETA; one line per epoch is printed too
    bar = tqdm(total=total_steps, initial=step, desc=cfg.name, unit="step", dynamic_ncols=True,
               disable=not (main and cfg.progress), smoothing=0.05)
    run_t0, run_step0 = time.perf_counter(), step

    for epoch in range(start_epoch, cfg.epochs):
        torch.manual_seed(field_seed(cfg.seed, info.rank, epoch, 3))
        model.train()
        t0 = time.perf_counter()
        losses: list[float] = []
        for batch in stream.epoch(epoch):
            x, y = batch.images.to(device, non_blocking=True), batch.labels.to(device, non_blocking=True)
            offs = None if batch.offsets is None else batch.offsets.to(device)
            if aux_w > 0:
                if batch.past_labels is None:
                    raise ConfigError("optim.strip_aux_weight needs the labels of every frame of a "
                                      "sequence; this data has none for the earlier frames")
                logits, aux = model(x, offs)
                target = strip_targets(y, batch.past_labels.to(device), offs, cfg.network.seq_gap,
                                       cfg.network.stride, cfg.network.num_classes)
                loss = loss_fn(logits, y) + aux_w * aux_loss_fn(aux, target)
            elif lat_w > 0:
                if batch.lattice is None:
                    raise ConfigError("optim.lattice_aux_weight needs the simulator's lattice maps; "
                                      "this data has none")
                logits, lat = model(x, offs)
                loss = loss_fn(logits, y) + lat_w * lattice_loss(lat, batch.lattice.to(device))
            else:
                loss = loss_fn(model(x, offs), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.optim.grad_clip:
                nn.utils.clip_grad_norm_(model.parameters(), cfg.optim.grad_clip)
            opt.step()
            sched.step()
            step += 1
            lv = float(loss.detach())
            if not math.isfinite(lv):
                raise ConfigError(f"training diverged at epoch {epoch + 1}, step {step}: loss {lv}")
            losses.append(lv)
            bar.update(1)
            bar.set_postfix(epoch=f"{epoch + 1}/{cfg.epochs}", loss=f"{lv:.4f}",
                            lr=f"{opt.param_groups[0]['lr']:.2g}")
            if tb is not None:
                tb.add_scalar("train/loss", lv, step)
        mean_loss = distributed.all_reduce_mean(float(np.mean(losses)) if losses else math.nan, info)
        if not main:
            continue
        train_s = time.perf_counter() - t0
        lr = opt.param_groups[0]["lr"]  # the rate at the epoch's end (the schedule runs per step)
        res = evaluate_samples(net, val, stream.m_per_px, device) if val else None
        val_dict = res.to_dict() if res is not None else {}
        f1 = res.avg_f1 if res is not None else math.nan
        intra = intra_recall(val_dict)
        iou = res.mean_iou if res is not None else math.nan
        seconds = time.perf_counter() - t0
        wall = prior_s + time.perf_counter() - t_start
        rate = (step - run_step0) / max(1e-9, time.perf_counter() - run_t0)
        eta = (total_steps - step) / rate if rate > 0 else math.nan
        history.append({"epoch": epoch + 1, "step": step, "loss": mean_loss, "lr": lr, "val": val_dict,
                        "seconds": seconds, "wall_s": round(wall, 2),
                        "steps_per_s": round(len(losses) / max(1e-9, train_s), 4)})
        final_val = val_dict
        with csv_path.open("a", newline="") as fh:
            csv.writer(fh).writerow([epoch + 1, step, f"{mean_loss:.6f}", f"{lr:.3g}", _fmt(f1), _fmt(iou),
                                     f"{seconds:.2f}", f"{wall:.1f}", f"{len(losses) / max(1e-9, train_s):.3f}",
                                     _fmt(intra)])
        if main:  # also without the bar (--no-progress, a log file): one line per epoch
            intra_txt = "" if math.isnan(intra) else f", intra-row weed recall {pct(intra)}"
            line = (f"epoch {epoch + 1}/{cfg.epochs} step {step}: loss {mean_loss:.4f}, val avg F1 "
                    f"{pct(f1)}{intra_txt}, {rate:.2f} steps/s, ETA {_duration(eta)} (wall {_duration(wall)})")
            if cfg.progress:
                bar.write(line)
            else:
                print(line, flush=True)
        if tb is not None:
            tb.add_scalar("train/epoch_loss", mean_loss, step)
            tb.add_scalar("train/lr", lr, step)
            if res is not None:
                tb.add_scalar("val/avg_f1", f1, step)
                tb.add_scalar("val/pixel_iou", iou, step)
                if not math.isnan(intra):
                    tb.add_scalar("val/intra_recall", intra, step)
        wall = prior_s + time.perf_counter() - t_start
        score = selection_score(val_dict, cfg.select)
        improved = score > best or (not val and epoch == cfg.epochs - 1)
        if improved:
            best = max(best, score)
        ckpt = _checkpoint(cfg, net, opt, sched, epoch + 1, step, best, history, stream, wall, info)
        if improved:
            _save(ckpt, best_path)
        if (epoch + 1) % cfg.checkpoint_every == 0 or epoch + 1 == cfg.epochs:
            _save(ckpt, last_path)
        if history:
            _learning_curve(history, out / "learning_curve.png", cfg.name)
    bar.close()

    wall = prior_s + time.perf_counter() - t_start
    if tb is not None:
        tb.close()
    if not main:
        return TrainResult(out, None, cfg.epochs, step, best, final_val, wall, info.rank, info.world_size)
    weights = "best" if cfg.export == "best" and best_path.is_file() else "last"
    src = load_checkpoint(best_path) if weights == "best" else _checkpoint(
        cfg, net, opt, sched, cfg.epochs, step, best, history, stream, wall, info)
    prov = dict(src["provenance"])
    best_val = _best_val(history, cfg.select)
    prov.update({"weights": weights, "weights_epoch": int(src["epoch"]), "total_steps": step,
                 "total_epochs": cfg.epochs, "wall_time_s": round(wall, 2), "final_val": final_val,
                 "select": cfg.select,
                 "best_val_avg_f1": None if best_val is None else best_val.get("avg_f1"),
                 "best_val_intra_recall": None if best_val is None else (best_val.get("intra_weed") or {}).get("recall"),
                 "best_val_score": None if math.isinf(best) else best})
    export_net = SequentialFCN(from_dict(NetworkConfig, src["network"]))
    export_net.load_state_dict(src["model"], strict=True)
    meta = ModelMetadata(network=export_net.cfg, input_width=cfg.input.width, input_height=cfg.input.height,
                         ground_resolution_m=float(stream.m_per_px), training=prov)
    model_path = export_model(export_net, meta, out / "model.pt")
    result = TrainResult(out, model_path, cfg.epochs, step, best, final_val, wall, info.rank, info.world_size,
                         cfg.select, prov["best_val_avg_f1"], prov["best_val_intra_recall"])
    summary = {"model": str(model_path), "epochs": cfg.epochs, "steps": step, "wall_s": round(wall, 2),
               "best_val_avg_f1": prov["best_val_avg_f1"], "final_val": final_val,
               "parameters": count_parameters(net), "world_size": info.world_size, "device": info.device}
    (out / "result.json").write_text(json.dumps(summary, indent=2) + "\n")
    return result


def _upgrade_csv(path: Path) -> None:
    """A log.csv written before a column was added gets the current header (old rows padded empty)."""
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or tuple(rows[0]) == CSV_FIELDS or not set(rows[0]) <= set(CSV_FIELDS):
        return
    old = rows[0]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_FIELDS)
        for r in rows[1:]:
            d = dict(zip(old, r, strict=False))
            w.writerow([d.get(k, "") for k in CSV_FIELDS])


def _best_val(history: list[dict[str, Any]], select: str) -> dict[str, Any] | None:
    """The validation dict of the best epoch under ``select`` (the first of equals, as best.ckpt)."""
    best, out = -math.inf, None
    for row in history:
        score = selection_score(row.get("val") or {}, select)
        if score > best:
            best, out = score, row.get("val") or {}
    return out


def _checkpoint(cfg: TrainConfig, net: SequentialFCN, opt: torch.optim.Optimizer, sched: Any, epoch: int,
                step: int, best: float, history: list[dict[str, Any]], stream: TrainStream, wall: float,
                info: distributed.DistInfo) -> dict[str, Any]:
    """The checkpoint dict; 'model', 'network', 'provenance' and 'input' are what ``cropweed export`` reads."""
    provenance = {
        "data": dataclasses.asdict(cfg.data), "config": cfg.to_dict(), "name": cfg.name,
        "epochs": epoch, "steps": step, "wall_time_s": round(wall, 2),
        "final_val": history[-1]["val"] if history else {}, "git_commit": git_commit(),
        "package_version": __version__, "torch_version": torch.__version__, "world_size": info.world_size,
        "device": info.device, "synthetic": cfg.data.source == "sim",
    }
    return {
        "model": {k: v.detach().cpu() for k, v in net.state_dict().items()},
        "network": dataclasses.asdict(cfg.network),
        "provenance": provenance,
        "input": {"width": cfg.input.width, "height": cfg.input.height,
                  "ground_resolution_m": float(stream.m_per_px)},
        "optimizer": opt.state_dict(),
        "scheduler": sched.state_dict(),
        "epoch": epoch,
        "step": step,
        "best_val_f1": best,
        "history": history,
        "wall_s": wall,
        "rng": {"torch": torch.get_rng_state()},
        "config": cfg.to_dict(),
    }


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _learning_curve(history: list[dict[str, Any]], path: Path, name: str) -> None:
    """Validation avg F1 against steps and against wall time (PNG); skipped without matplotlib."""
    from ..eval.report import plot_learning_curves
    try:
        plot_learning_curves({name: history}, path, f"{name}: validation (object-wise)")
    except InputError:  # matplotlib not installed: the CSV and checkpoint still hold the curve
        return


def _fmt(v: float) -> str:
    return "" if math.isnan(v) else f"{v:.4f}"


def pct(v: float | None) -> str:
    """A fraction as the epoch and closing lines print it (``36.5 %``); ``n/a`` without a score (no
    validation set: NaN, or the -inf a best score starts from)."""
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:.1f} %"


def _tensorboard(path: Path) -> Any:
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(path))
