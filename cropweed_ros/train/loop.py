"""The training loop: seeded, resumable, validated every epoch, exported as a TorchScript artifact.

``out_dir`` receives ``config.yaml`` (the resolved config), ``log.csv`` (one row per epoch),
``last.ckpt`` / ``best.ckpt`` (checkpoints, best by ``TrainConfig.select``), ``model.pt`` (the
artifact, with the run's provenance in its metadata), ``result.json`` and ``learning_curve.png`` (when
validated).
TensorBoard event files are written to ``out_dir/tb`` only when ``torch.utils.tensorboard`` is
importable.

Read top to bottom: :func:`train` sets up (:func:`set_up`), resumes (:func:`resume_state`), runs
the epochs (:func:`train_step` per batch, :func:`validate` and one :class:`EpochRecord` per epoch,
:func:`save_checkpoint`) and exports (:func:`export_run`). Only rank 0 validates, logs, checkpoints
and exports.

Determinism: model initialisation uses ``seed``; at the start of every epoch each rank reseeds
torch from (seed, rank, epoch), and the data of an epoch depends only on (data.seed, rank, epoch),
so a run resumed from an epoch-boundary checkpoint continues exactly.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import subprocess
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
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
from ..model.network import NetworkConfig, SequentialFCN, count_parameters
from ..model.retired import drop_retired
from . import distributed
from .config import OptimConfig, TrainConfig
from .data import Batch, SeqSample, TrainStream, field_seed, to_batch

__all__ = ["TrainResult", "EpochRecord", "train", "set_up", "train_step", "validate", "make_optimizer",
           "make_loss", "evaluate_samples", "git_commit", "save_checkpoint", "load_checkpoint",
           "selection_score", "best_record", "CSV_FIELDS"]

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


# ----------------------------------------------------------------------------- one epoch's record
def selection_score(avg_f1: float, intra_recall: float, select: str) -> float:
    """The figure best.ckpt is chosen by (``TrainConfig.select``); -inf without a validation score.
    ``avg_f1_intra`` falls back to avg F1 where the validation set holds no intra-row weeds (NaN)."""
    if math.isnan(avg_f1):
        return -math.inf
    if select == "avg_f1_intra" and not math.isnan(intra_recall):
        return 0.5 * (avg_f1 + intra_recall)
    return avg_f1


def _nan(v: Any) -> float:
    return math.nan if v is None else float(v)


def _json(v: float) -> float | None:
    return None if math.isnan(v) else v


@dataclass(frozen=True)
class EpochRecord:
    """One epoch of a run: a row of log.csv, the epoch line, and an entry of the checkpoint's history.
    Figures without a validation set (or, for the intra-row recall, without intra-row weeds) are NaN."""

    epoch: int
    step: int
    loss: float
    lr: float            # at the epoch's end (the schedule runs per step)
    val_avg_f1: float
    val_pixel_iou: float
    val_intra_recall: float
    seconds: float       # training and validating this epoch
    wall_s: float        # since the run began, earlier (resumed) parts included
    steps_per_s: float   # training steps of this epoch per second
    #: the whole validation report (``MetricResult.to_dict()``, {} without validation): what the
    #: artifact's metadata records as ``final_val``
    val: Mapping[str, Any] = field(default_factory=dict)

    def score(self, select: str) -> float:
        return selection_score(self.val_avg_f1, self.val_intra_recall, select)

    def csv_row(self) -> list[str]:
        def fmt(v: float) -> str:
            return "" if math.isnan(v) else f"{v:.4f}"
        return [str(self.epoch), str(self.step), f"{self.loss:.6f}", f"{self.lr:.3g}", fmt(self.val_avg_f1),
                fmt(self.val_pixel_iou), f"{self.seconds:.2f}", f"{self.wall_s:.1f}", f"{self.steps_per_s:.3f}",
                fmt(self.val_intra_recall)]

    def to_dict(self) -> dict[str, Any]:
        """The checkpoint's history row (also what :func:`~cropweed_ros.eval.report.plot_learning_curves` reads)."""
        return {"epoch": self.epoch, "step": self.step, "loss": self.loss, "lr": self.lr, "val": dict(self.val),
                "seconds": self.seconds, "wall_s": round(self.wall_s, 2), "steps_per_s": round(self.steps_per_s, 4)}

    @classmethod
    def from_dict(cls, row: Mapping[str, Any]) -> EpochRecord:
        """A history row of a checkpoint (rows of earlier versions may lack ``wall_s``/``steps_per_s``)."""
        val = row.get("val") or {}
        return cls(int(row["epoch"]), int(row["step"]), _nan(row.get("loss")), _nan(row.get("lr")),
                   _nan(val.get("avg_f1")), _nan(val.get("mean_iou")),
                   _nan((val.get("intra_weed") or {}).get("recall")), _nan(row.get("seconds")),
                   _nan(row.get("wall_s")), _nan(row.get("steps_per_s")), val)


def best_record(history: Iterable[EpochRecord], select: str) -> EpochRecord | None:
    """The best epoch under ``select`` (the first of equals, as best.ckpt); None without a score."""
    best, out = -math.inf, None
    for rec in history:
        if rec.score(select) > best:
            best, out = rec.score(select), rec
    return out


# ------------------------------------------------------------------------------------- set-up
def make_optimizer(optim: OptimConfig, params: Iterable[nn.Parameter], total_steps: int
                   ) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LambdaLR]:
    """Adam and its schedule, stepped once per optimiser step: a linear warm-up over
    ``warmup_steps`` to ``lr``, then a cosine decay to ``lr * min_lr_ratio`` at ``total_steps``."""
    opt = torch.optim.Adam(list(params), lr=optim.lr, eps=optim.eps, weight_decay=optim.weight_decay)
    total, warm, floor = max(1, total_steps), optim.warmup_steps, optim.min_lr_ratio

    def factor(step: int) -> float:
        w = min(1.0, (step + 1) / warm) if warm > 0 else 1.0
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


def make_loss(optim: OptimConfig, device: str | torch.device = "cpu", ignore_index: int = -100,
              class_weights: Sequence[float] | None = None) -> nn.Module:
    """Weighted cross-entropy (soil 1, crop 10, weed 10 by default; ``class_weights`` replaces
    them, as ``class_weights: auto`` needs); with ``intra_row_weight`` != 1 the intra-row weed pixels
    weigh that much more (:class:`IntraRowWeightedCE`). Labels ``ignore_index`` do not count."""
    if class_weights is None:
        if optim.class_weights == "auto":
            raise ConfigError("optim.class_weights: auto needs the weights computed from the data")
        class_weights = optim.class_weights
    w = torch.tensor(list(class_weights), dtype=torch.float32, device=device)
    if optim.intra_row_weight != 1.0:
        return IntraRowWeightedCE(w, optim.intra_row_weight, ignore_index).to(device)
    return nn.CrossEntropyLoss(weight=w, ignore_index=ignore_index)


class PastNoGrad(nn.Module):
    """Training forward with the S-1 earlier frames encoded under ``no_grad``: their codes feed the
    sequential module, but only the current frame's pass trains the encoder (``past_frames:
    no_grad``). The parameters are the wrapped network's."""

    def __init__(self, net: SequentialFCN) -> None:
        super().__init__()
        self.net = net

    def forward(self, seq: torch.Tensor) -> torch.Tensor:
        net = self.net
        if not net.sequential or seq.shape[1] == 1:
            return net(seq)
        b, s = seq.shape[0], seq.shape[1]
        with torch.no_grad():
            past = net.encode(seq[:, :-1].flatten(0, 1))[-1].unflatten(0, (b, s - 1))
        return net.segment(net.encode(seq[:, -1]), past)


@dataclass(frozen=True)
class Setup:
    """What a run trains with: the network, its training forward (``model``: ``past_frames`` and
    DDP wrapped around ``net``), the data, the optimiser with its schedule, and the loss."""

    net: SequentialFCN
    model: nn.Module
    stream: TrainStream
    opt: torch.optim.Optimizer
    sched: torch.optim.lr_scheduler.LambdaLR
    loss_fn: nn.Module
    device: torch.device
    total_steps: int
    class_weights: tuple[float, ...] = ()
    #: pixel shares of the classes (training, validation) of a labelled folder
    shares: tuple[np.ndarray, np.ndarray] | None = None


def set_up(cfg: TrainConfig, out: Path, info: distributed.DistInfo) -> Setup:
    """Threads, the run folder with its ``config.yaml`` (rank 0), the seeded network, data,
    optimiser and loss; ``init_from`` weights are loaded by :func:`train`, a checkpoint by
    :func:`resume_state`."""
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    if info.is_main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    device = torch.device(info.device)
    torch.manual_seed(cfg.seed)
    net = SequentialFCN(cfg.network).to(device)
    stream = TrainStream(cfg, info.rank, info.world_size)
    model = distributed.wrap(PastNoGrad(net) if cfg.past_frames == "no_grad" else net, info)
    total_steps = cfg.epochs * stream.steps_per_epoch
    opt, sched = make_optimizer(cfg.optim, model.parameters(), total_steps)
    shares = stream.class_shares() if info.is_main or cfg.optim.class_weights == "auto" else None
    if cfg.optim.class_weights == "auto":
        from .data import inverse_frequency_weights
        assert shares is not None  # a labelled folder (TrainConfig checks)
        weights = inverse_frequency_weights(shares[0], cfg.optim.class_weight_max)
    else:
        weights = tuple(cfg.optim.class_weights)
    return Setup(net, model, stream, opt, sched, make_loss(cfg.optim, device, class_weights=weights), device,
                 total_steps, weights, shares)


# ------------------------------------------------------------------------------ step and epoch
def batch_loss(model: nn.Module, batch: Batch, loss_fn: nn.Module, device: torch.device) -> torch.Tensor:
    """The loss of ``model`` (training forward) on one batch."""
    x = batch.images.to(device, non_blocking=True)
    return loss_fn(model(x), batch.labels.to(device, non_blocking=True))


def train_step(loss: torch.Tensor, params: Sequence[nn.Parameter], opt: torch.optim.Optimizer,
               sched: torch.optim.lr_scheduler.LRScheduler, grad_clip: float | None) -> float:
    """One optimiser step on ``loss`` (gradients clipped to ``grad_clip``), then one schedule step;
    returns the loss value. A non-finite loss takes no optimiser step (the schedule still
    advances): the caller decides whether that ends the run."""
    opt.zero_grad(set_to_none=True)
    value = float(loss.detach())
    if math.isfinite(value):
        loss.backward()
        if grad_clip:
            nn.utils.clip_grad_norm_(params, grad_clip)
        opt.step()
    sched.step()
    return value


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
            pred = net(x.to(device)).argmax(1).cpu().numpy()
            for p, s in zip(pred, chunk, strict=True):
                metric.update(p, s.labels, m_per_px, intra_row_mask=s.intra_row)
    net.train(was)
    return metric.result()


def validate(net: nn.Module, val: Sequence[SeqSample], m_per_px: float, device: torch.device
             ) -> MetricResult | None:
    """The validation metric, None without a validation set."""
    return evaluate_samples(net, val, m_per_px, device) if val else None


def epoch_record(epoch: int, step: int, loss: float, lr: float, res: MetricResult | None, seconds: float,
                 wall_s: float, steps_per_s: float) -> EpochRecord:
    if res is None:
        return EpochRecord(epoch, step, loss, lr, math.nan, math.nan, math.nan, seconds, wall_s, steps_per_s)
    intra = res.intra_weed.recall if res.intra_weed is not None else math.nan
    return EpochRecord(epoch, step, loss, lr, res.avg_f1, res.mean_iou, intra, seconds, wall_s, steps_per_s,
                       res.to_dict())


# ------------------------------------------------------------------------------- checkpoints
@dataclass(frozen=True)
class RunState:
    """Where a run stands at an epoch boundary: epochs and optimiser steps done, the best selection
    score, the history, and the wall time of earlier (resumed) parts."""

    epoch: int = 0
    step: int = 0
    best: float = -math.inf
    history: tuple[EpochRecord, ...] = ()
    prior_s: float = 0.0


def _save(obj: dict[str, Any], path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    tmp.replace(path)


def _model_ref(path: str | None) -> dict[str, str] | None:
    """The starting model by name and hash (never a path that changes meaning), or None."""
    if not path or not Path(path).is_file():
        return None
    from ..model.metadata import model_ref
    return model_ref(path)


def checkpoint_dict(cfg: TrainConfig, run: Setup, state: RunState, wall: float,
                    info: distributed.DistInfo) -> dict[str, Any]:
    """The checkpoint; 'model', 'network', 'provenance' and 'input' are what ``cropweed export`` reads."""
    history = [r.to_dict() for r in state.history]
    provenance = {
        "data": dataclasses.asdict(cfg.data), "config": cfg.to_dict(), "name": cfg.name,
        "epochs": state.epoch, "steps": state.step, "wall_time_s": round(wall, 2),
        "final_val": history[-1]["val"] if history else {}, "git_commit": git_commit(),
        "package_version": __version__, "torch_version": torch.__version__, "world_size": info.world_size,
        "device": info.device, "synthetic": cfg.data.source == "sim",
        "init_from_model": _model_ref(cfg.init_from),
    }
    return {
        "model": {k: v.detach().cpu() for k, v in run.net.state_dict().items()},
        "network": dataclasses.asdict(cfg.network),
        "provenance": provenance,
        "input": {"width": cfg.input.width, "height": cfg.input.height,
                  "ground_resolution_m": float(run.stream.m_per_px)},
        "optimizer": run.opt.state_dict(),
        "scheduler": run.sched.state_dict(),
        "epoch": state.epoch,
        "step": state.step,
        "best_val_f1": state.best,
        "history": history,
        "wall_s": wall,
        "rng": {"torch": torch.get_rng_state()},
        "config": cfg.to_dict(),
    }


def save_checkpoint(path: Path, cfg: TrainConfig, run: Setup, state: RunState, wall: float,
                    info: distributed.DistInfo) -> None:
    _save(checkpoint_dict(cfg, run, state, wall, info), path)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """A run's checkpoint; its ``network`` without the keys of retired options
    (:mod:`cropweed_ros.model.retired`: a checkpoint that used one is refused)."""
    p = Path(path)
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=False)
    except (OSError, RuntimeError, EOFError) as err:
        raise ModelLoadError(f"{p}: not a readable checkpoint ({err})") from err
    if not isinstance(ckpt, dict) or "model" not in ckpt or not isinstance(ckpt.get("network"), dict):
        raise ModelLoadError(f"{p}: not a cropweed_ros checkpoint (no 'model'/'network')")
    try:
        ckpt["network"] = drop_retired(ckpt["network"], "network", str(p))
    except ConfigError as err:
        raise ModelLoadError(str(err)) from err
    return ckpt


def resume_state(cfg: TrainConfig, path: Path, run: Setup) -> RunState:
    """Load ``path`` (last.ckpt) into the network, optimiser and schedule; the run's state. The best
    score so far is rescored under this run's ``select`` (it may differ from the one the run started
    with; best.ckpt on disk stays the old choice until an epoch beats it)."""
    if not path.is_file():
        raise ConfigError(f"{path}: no checkpoint to resume from")
    ckpt = load_checkpoint(path)
    # a checkpoint written before a network field existed has that field's default
    if dataclasses.asdict(from_dict(NetworkConfig, ckpt["network"])) != dataclasses.asdict(cfg.network):
        raise ConfigError(f"{path}: checkpoint network differs from the config's network")
    run.net.load_state_dict(ckpt["model"], strict=True)
    run.opt.load_state_dict(ckpt["optimizer"])
    run.sched.load_state_dict(ckpt["scheduler"])
    if "rng" in ckpt:
        torch.set_rng_state(ckpt["rng"]["torch"])
    history = tuple(EpochRecord.from_dict(h) for h in ckpt.get("history", []))
    best = max((r.score(cfg.select) for r in history), default=float(ckpt.get("best_val_f1", -math.inf)))
    return RunState(int(ckpt["epoch"]), int(ckpt["step"]), best, history, float(ckpt.get("wall_s", 0.0)))


#: network fields ``init_from`` maps (:mod:`.transfer`) instead of requiring them equal
MAPPED_FIELDS = ("in_channels", "num_classes")


def initial_weights(path: str | Path, network: NetworkConfig, notes: list[str] | None = None
                    ) -> dict[str, torch.Tensor]:
    """The state dict of a run's checkpoint (.ckpt) or of a model artifact (.pt) for ``network``:
    of the same network, or one that differs in input channels or classes only, mapped by channel
    and class name (:mod:`.transfer`; what was mapped is appended to ``notes``)."""
    from ..types import CLASS_NAMES
    from .transfer import map_state_dict
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"init_from: {p}: no such checkpoint or model file")
    their_classes: tuple[str, ...] = CLASS_NAMES
    if p.suffix == ".ckpt":
        ckpt = load_checkpoint(p)
        theirs, weights = ckpt["network"], ckpt["model"]
    else:
        from ..model.artifact import load_artifact
        module, meta = load_artifact(p)
        theirs = dataclasses.asdict(meta.network)
        their_classes = tuple(meta.classes)
        # the artifact also holds export-time buffers (e.g. preprocessing kernels): keep the network's
        keys = set(SequentialFCN(meta.network).state_dict())
        weights = {k.removeprefix("net."): v for k, v in module.state_dict().items()
                   if k.removeprefix("net.") in keys}
    ours = dataclasses.asdict(network)
    theirs = dataclasses.asdict(from_dict(NetworkConfig, theirs))  # fields added since: their defaults
    diff = sorted(k for k in ours if ours[k] != theirs.get(k) and k not in MAPPED_FIELDS)
    if diff:
        raise ConfigError(f"init_from: {p}: its network differs from the config's in {', '.join(diff)}")
    if all(ours[k] == theirs[k] for k in MAPPED_FIELDS) and len(their_classes) == network.num_classes \
            and their_classes == CLASS_NAMES[:len(their_classes)]:
        return weights
    our_classes = CLASS_NAMES if network.num_classes == len(CLASS_NAMES) else tuple(
        f"class {i}" for i in range(network.num_classes))
    fresh = SequentialFCN(network).state_dict()
    mapped, said = map_state_dict(weights, fresh, src_classes=their_classes, dst_classes=our_classes,
                                  source=f"init_from: {p}")
    if notes is not None:
        notes.extend(said)
    return mapped


# ------------------------------------------------------------------------------------ logging
class RunLog:
    """Where a run reports: the progress bar over all steps, log.csv, the epoch line, TensorBoard
    (rank 0 only; the other ranks' log does nothing)."""

    def __init__(self, cfg: TrainConfig, out: Path, resume: bool, main: bool, total_steps: int, step: int) -> None:
        self.cfg, self.main = cfg, main
        self.csv_path = out / "log.csv"
        if main and (not resume or not self.csv_path.is_file()):
            with self.csv_path.open("w", newline="") as fh:
                csv.writer(fh).writerow(CSV_FIELDS)
        elif main:
            _upgrade_csv(self.csv_path)
        self.tb = _tensorboard(out / "tb") if main else None
        # one bar over the whole run: tqdm shows steps/s and the ETA; one line per epoch is printed too
        self.bar = tqdm(total=total_steps, initial=step, desc=cfg.name, unit="step", dynamic_ncols=True,
                        disable=not (main and cfg.progress), smoothing=0.05)
        self.total_steps, self.t0, self.step0 = total_steps, time.perf_counter(), step

    def step(self, epoch: int, step: int, loss: float, lr: float) -> None:
        self.bar.update(1)
        self.bar.set_postfix(epoch=f"{epoch + 1}/{self.cfg.epochs}", loss=f"{loss:.4f}", lr=f"{lr:.2g}")
        if self.tb is not None:
            self.tb.add_scalar("train/loss", loss, step)

    def epoch(self, rec: EpochRecord) -> None:
        with self.csv_path.open("a", newline="") as fh:
            csv.writer(fh).writerow(rec.csv_row())
        rate = (rec.step - self.step0) / max(1e-9, time.perf_counter() - self.t0)
        eta = (self.total_steps - rec.step) / rate if rate > 0 else math.nan
        intra = "" if math.isnan(rec.val_intra_recall) else f", intra-row weed recall {pct(rec.val_intra_recall)}"
        validated = self.cfg.data.val_sequences > 0 or self.cfg.data.folds is not None
        val = f", val avg F1 {pct(rec.val_avg_f1)}{intra}" if validated else ""
        line = (f"epoch {rec.epoch}/{self.cfg.epochs} step {rec.step}: loss {rec.loss:.4f}{val}, {rate:.2f} steps/s, "
                f"ETA {_duration(eta)} (wall {_duration(rec.wall_s)})")
        if self.cfg.progress:
            self.bar.write(line)
        else:  # also without the bar (--no-progress, a log file): one line per epoch
            print(line, flush=True)
        if self.tb is not None:
            self.tb.add_scalar("train/epoch_loss", rec.loss, rec.step)
            self.tb.add_scalar("train/lr", rec.lr, rec.step)
            for name, v in (("val/avg_f1", rec.val_avg_f1), ("val/pixel_iou", rec.val_pixel_iou),
                            ("val/intra_recall", rec.val_intra_recall)):
                if not math.isnan(v):
                    self.tb.add_scalar(name, v, rec.step)

    def lines(self, lines: Sequence[str]) -> None:
        """Print lines above the progress bar (rank 0)."""
        for line in lines:
            if self.cfg.progress:
                self.bar.write(line)
            else:
                print(line, flush=True)

    def close(self) -> None:
        self.bar.close()
        if self.tb is not None:
            self.tb.close()


def probe_step_seconds(cfg: TrainConfig, run: Setup, steps: int = 2) -> float:
    """Seconds of one training step (forward and backward on a copy of the network, the first
    step not counted): for the ETA printed before training. The run's own weights, optimiser and
    random state are untouched."""
    import copy
    it = run.stream.epoch(0)
    try:
        batch = next(iter(it))
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()
    rng = torch.get_rng_state()
    net = copy.deepcopy(run.net)
    model: nn.Module = PastNoGrad(net) if cfg.past_frames == "no_grad" else net
    model.train()
    times = []
    for _ in range(steps + 1):
        t0 = time.perf_counter()
        batch_loss(model, batch, run.loss_fn, run.device).backward()
        net.zero_grad(set_to_none=True)
        times.append(time.perf_counter() - t0)
    torch.set_rng_state(rng)
    return float(np.median(times[1:]))


def expectations(cfg: TrainConfig, run: Setup, n_val: int, notes: Sequence[str], step_s: float) -> list[str]:
    """What a run on a labelled folder expects, printed before it starts: images, classes found
    (pixel shares), the scale used, the class weights, init_from's mapping, steps and ETA."""
    from ..types import CLASS_NAMES
    src = run.stream.source
    assert src is not None
    ds = src.dataset
    n_train = len(run.stream.train_index)
    native = ds.camera.ground_resolution(ds.mount.height) * 1000.0
    fold = "" if cfg.data.folds is None else f"fold {cfg.data.fold + 1} of {cfg.data.folds}, "
    held = (f"{n_val} for validation ({fold}seeded random, data.val_seed {cfg.data.val_seed})" if n_val else
            "none for validation (data.val_sequences 0): the last weights are exported")
    lines = [f"data: {ds.root}: {len(ds)} images ({', '.join(ds.channels)}), {n_train} for training, {held}"]
    if run.shares is not None:
        names = CLASS_NAMES if cfg.network.num_classes == len(CLASS_NAMES) else tuple(
            str(i) for i in range(cfg.network.num_classes))
        tr, va = run.shares
        if n_val:
            lines.append("classes (pixel share, training / validation): " + ", ".join(
                f"{n} {100 * a:.1f} / {100 * b:.1f} %" for n, a, b in zip(names, tr, va, strict=True)))
        else:
            lines.append("classes (pixel share): " + ", ".join(
                f"{n} {100 * a:.1f} %" for n, a in zip(names, tr, strict=True)))
    how = "data.mm_per_px" if cfg.data.mm_per_px is not None else "calibration"
    if ds.scale_assumed:
        lines.append(f"warning: {ds.root} has no calibration and no data.mm_per_px: ASSUMED "
                     f"{native:.2f} mm/px; object sizes (the metric's 0.5 cm^2 floor, weed areas) are in that "
                     "assumed scale (give --mm-per-px for true sizes)")
        how = "assumed"
    lines.append(f"scale: {native:.3f} mm/px in the images ({how}), {1000 * run.stream.m_per_px:.3f} mm/px at the "
                 f"input {cfg.input.width}x{cfg.input.height}")
    weights = ", ".join(f"{w:.2f}" for w in run.class_weights)
    lines.append(f"class weights: {weights}" + (" (auto: inverse pixel frequency, clipped to "
                                                f"[1, {cfg.optim.class_weight_max:g}])"
                                                if cfg.optim.class_weights == "auto" else ""))
    for note in notes:
        lines.append(f"init_from {cfg.init_from}: {note}")
    eta = run.total_steps * step_s
    lines.append(f"plan: {cfg.epochs} epochs x {run.stream.steps_per_epoch} steps = {run.total_steps} steps of "
                 f"{cfg.batch_size}; ~{step_s:.2f} s/step ({1 / max(step_s, 1e-9):.2f} steps/s), ETA "
                 f"{_duration(eta)} for the steps" + (", plus validation each epoch" if n_val else ""))
    return lines


# ---------------------------------------------------------------------------------- the loop
def train(cfg: TrainConfig, out_dir: str | Path, resume: bool = False) -> TrainResult:
    """Train ``cfg`` into ``out_dir`` (see the module docstring); under torchrun, one rank of many."""
    info = distributed.setup(cfg.device)
    try:
        return _train(cfg, Path(out_dir), resume, info)
    finally:
        distributed.cleanup(info)


def _train(cfg: TrainConfig, out: Path, resume: bool, info: distributed.DistInfo) -> TrainResult:
    t_start = time.perf_counter()
    run = set_up(cfg, out, info)
    notes: list[str] = []
    if cfg.init_from and not resume:
        run.net.load_state_dict(initial_weights(cfg.init_from, cfg.network, notes), strict=True)
    state = resume_state(cfg, out / "last.ckpt", run) if resume else RunState()
    val = run.stream.validation() if info.is_main and cfg.data.val_sequences > 0 else []
    log = RunLog(cfg, out, resume, info.is_main, run.total_steps, state.step)
    if info.is_main and run.stream.source is not None:
        log.lines(expectations(cfg, run, len(val), notes, probe_step_seconds(cfg, run)))
    params = list(run.model.parameters())

    for epoch in range(state.epoch, cfg.epochs):
        torch.manual_seed(field_seed(cfg.seed, info.rank, epoch, 3))
        run.model.train()
        t0 = time.perf_counter()
        step, losses = state.step, []
        for batch in run.stream.epoch(epoch):
            lv = train_step(batch_loss(run.model, batch, run.loss_fn, run.device), params, run.opt, run.sched,
                            cfg.optim.grad_clip)
            step += 1
            if not math.isfinite(lv):
                raise ConfigError(f"training diverged at epoch {epoch + 1}, step {step}: loss {lv}")
            losses.append(lv)
            log.step(epoch, step, lv, run.opt.param_groups[0]["lr"])
        mean_loss = distributed.all_reduce_mean(float(np.mean(losses)) if losses else math.nan, info)
        if not info.is_main:
            state = dataclasses.replace(state, epoch=epoch + 1, step=step)
            continue
        train_s = time.perf_counter() - t0
        res = validate(run.net, val, run.stream.m_per_px, run.device)
        wall = state.prior_s + time.perf_counter() - t_start
        rec = epoch_record(epoch + 1, step, mean_loss, run.opt.param_groups[0]["lr"], res,
                           time.perf_counter() - t0, wall, len(losses) / max(1e-9, train_s))
        log.epoch(rec)
        improved = rec.score(cfg.select) > state.best or (not val and epoch == cfg.epochs - 1)
        state = RunState(epoch + 1, step, max(state.best, rec.score(cfg.select)), (*state.history, rec), state.prior_s)
        wall = state.prior_s + time.perf_counter() - t_start
        if improved:
            save_checkpoint(out / "best.ckpt", cfg, run, state, wall, info)
        if (epoch + 1) % cfg.checkpoint_every == 0 or epoch + 1 == cfg.epochs:
            save_checkpoint(out / "last.ckpt", cfg, run, state, wall, info)
        _learning_curve(state.history, out / "learning_curve.png", cfg.name)
    log.close()

    wall = state.prior_s + time.perf_counter() - t_start
    final_val = dict(state.history[-1].val) if state.history else {}
    if not info.is_main:
        return TrainResult(out, None, cfg.epochs, state.step, state.best, final_val, wall, info.rank,
                           info.world_size)
    return export_run(cfg, out, run, state, wall, info)


# ---------------------------------------------------------------------------------- export
def export_run(cfg: TrainConfig, out: Path, run: Setup, state: RunState, wall: float,
               info: distributed.DistInfo) -> TrainResult:
    """``model.pt`` from best.ckpt (``export: best``, when there is one) or the last weights, with the
    run's provenance; ``result.json``."""
    best_path = out / "best.ckpt"
    weights = "best" if cfg.export == "best" and best_path.is_file() else "last"
    src = load_checkpoint(best_path) if weights == "best" else checkpoint_dict(
        cfg, run, dataclasses.replace(state, epoch=cfg.epochs), wall, info)
    final_val = dict(state.history[-1].val) if state.history else {}
    chosen = best_record(state.history, cfg.select)
    best_f1 = None if chosen is None else _json(chosen.val_avg_f1)
    best_intra = None if chosen is None else _json(chosen.val_intra_recall)
    prov = dict(src["provenance"])
    prov.update({"weights": weights, "weights_epoch": int(src["epoch"]), "total_steps": state.step,
                 "total_epochs": cfg.epochs, "wall_time_s": round(wall, 2), "final_val": final_val,
                 "select": cfg.select, "best_val_avg_f1": best_f1, "best_val_intra_recall": best_intra,
                 "best_val_score": None if math.isinf(state.best) else state.best})
    export_net = SequentialFCN(from_dict(NetworkConfig, src["network"]))
    export_net.load_state_dict(src["model"], strict=True)
    meta = ModelMetadata(network=export_net.cfg, input_width=cfg.input.width, input_height=cfg.input.height,
                         ground_resolution_m=float(run.stream.m_per_px), training=prov)
    model_path = export_model(export_net, meta, out / "model.pt")
    summary = {"model": str(model_path), "epochs": cfg.epochs, "steps": state.step, "wall_s": round(wall, 2),
               "best_val_avg_f1": best_f1, "final_val": final_val, "parameters": count_parameters(run.net),
               "world_size": info.world_size, "device": info.device}
    (out / "result.json").write_text(json.dumps(summary, indent=2) + "\n")
    return TrainResult(out, model_path, cfg.epochs, state.step, state.best, final_val, wall, info.rank,
                       info.world_size, cfg.select, best_f1, best_intra)


# ---------------------------------------------------------------------------------- helpers
def git_commit() -> str | None:
    """``git rev-parse HEAD`` of the source tree, or None outside a git checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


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


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _learning_curve(history: Sequence[EpochRecord], path: Path, name: str) -> None:
    """Validation avg F1 against steps and against wall time (PNG); skipped without matplotlib and
    without a validation score (``data.val_sequences: 0``: ``log.csv`` holds the training loss)."""
    from ..eval.report import plot_learning_curves
    if not any(math.isfinite(r.val_avg_f1) for r in history):
        return
    try:
        plot_learning_curves({name: [r.to_dict() for r in history]}, path, f"{name}: validation (object-wise)")
    except InputError:  # matplotlib not installed: the CSV and checkpoint still hold the curve
        return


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
