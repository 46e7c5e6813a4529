"""``cropweed evaluate``: object-wise evaluation of a model artifact on a dataset or simulated drives.

    cropweed evaluate --model run/model.pt --data path/to/sugarbeets_folder --json out.json
    cropweed evaluate --model run/model.pt --data sim:stuttgart:40:7 --json out.json --report out/

``--data`` is a labelled dataset folder (any layout :class:`~cropweed_ros.data.dataset.LabelledDataset`
reads; ``--mm-per-px`` gives its scale when it has no calibration) or ``sim:NAME[:N[:SEED]]``: N
sequences (default 20) of simulated drives with seed SEED (default 12345); NAME is a simulator
preset (bonn2016, stuttgart, bonn2017: realistic images) or ``arrangement`` (binary blobs, the
paper's Sec. IV-F, field layout drawn per drive; ``arrangement-tight``: the crops' position noise
at 2-2.6 % of the spacing instead of 10 %, see ``ARRANGEMENT_TEST_SETS``). Inference is cached
(each frame encoded once) over sequences of non-overlapping keyframes
(:func:`~cropweed_ros.data.sequences.build_sequences`); frames are resized to the model's ground
resolution (area-averaged images, :func:`~cropweed_ros.imageops.resize_area`; nearest labels).

What is scored, never a silent subset. A dataset folder: every labelled keyframe. Those with fewer
than ``seq_len - 1`` earlier keyframes are padded (their earliest history frame repeated, see
``build_sequences(pad=True)``) and counted as ``n_padded``; ``--no-pad`` leaves them out instead,
counted as ``n_left_out``. A folder of single images (no timestamps): every image, on its own (a
sequential model sees no history: the runner's start-up policy; ``--no-pad`` is refused). Simulated
drives are rendered long enough for full histories (no padding unless ``--pad``).
"""
from __future__ import annotations

import argparse
import math
import sys
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import strictjson
from ..errors import ConfigError, CropweedError, DatasetError
from ..eval.metric import MetricResult, ObjectMetric, format_size_table, format_table
from ..eval.weaktruth import WeakTruthConfig, WeakTruthMetric, WeakTruthResult, vegetation_mask
from ..imageops import labels_from_probs
from ..types import CameraMount, Frame, Pose2D

if TYPE_CHECKING:  # torch stays out of `cropweed evaluate --help`
    import torch

    from ..model.inference import ModelRunner

__all__ = ["DataSpec", "Evaluation", "parse_data_spec", "evaluate", "evaluate_weak", "weak_frames",
           "add_arguments", "run",
           "DEFAULT_SIM_SEQUENCES", "DEFAULT_SIM_SEED", "SEQUENCES_PER_DRIVE"]

DEFAULT_SIM_SEQUENCES = 20
DEFAULT_SIM_SEED = 12345
#: simulated evaluation: sequences taken from each drive (a new field, and layout, per drive)
SEQUENCES_PER_DRIVE = 5
_MIN_EVAL_LEN = 5


@dataclass(frozen=True)
class DataSpec:
    """A parsed ``--data`` value."""

    kind: str                 # 'dataset' | 'sim' | 'bonirob' (raw chunk, unlabelled) | 'bag' (unlabelled)
    path: str = ""
    name: str = ""            # sim: preset name or 'arrangement'
    count: int = DEFAULT_SIM_SEQUENCES
    seed: int = DEFAULT_SIM_SEED
    mm_per_px: float | None = None  # dataset: the images' ground resolution (no calibration)
    classes: str | None = None      # dataset: the masks' class map (data/classmap.py), None: ours

    def __post_init__(self) -> None:
        if self.mm_per_px is not None:
            if self.kind != "dataset":
                raise ConfigError(f"{self.label}: mm/px applies to dataset folders only")
            if not (math.isfinite(self.mm_per_px) and self.mm_per_px > 0):
                raise ConfigError(f"{self.label}: mm/px must be > 0, got {self.mm_per_px}")

    @property
    def label(self) -> str:
        return self.path if self.kind != "sim" else f"sim:{self.name}:{self.count}:{self.seed}"

    @property
    def weak(self) -> bool:
        """Unlabelled real data, scored against weak truth."""
        return self.kind in ("bonirob", "bag")


def parse_data_spec(text: str, mm_per_px: float | None = None) -> DataSpec:
    """``sim:NAME[:N[:SEED]]``, ``sample:bonirob``, a bag, a BoniRob raw chunk or a labelled folder
    (``mm_per_px``: its images' scale)."""
    if text == "sample:bonirob":
        from ..data.samples import bonirob_sample_dir
        return DataSpec("bonirob", path=str(bonirob_sample_dir()))
    if text.startswith("sample:"):
        raise ConfigError(f"{text!r}: unknown sample; known: sample:bonirob")
    if not text.startswith("sim:"):
        from ..bags.process import is_bag
        p = Path(text)
        if is_bag(p):
            return DataSpec("bag", path=text)
        if not p.is_dir():
            raise DatasetError(f"{text}: no such dataset folder or bag (or use sim:PRESET[:N[:SEED]], "
                               "sample:bonirob)")
        from ..data.bonirob import RGB_DIR
        from ..data.dataset import ANNOTATION_DIRS
        if (p / RGB_DIR).is_dir() and not any((p / d).is_dir() for d in ANNOTATION_DIRS):
            return DataSpec("bonirob", path=text)  # a raw chunk without annotations: weak truth
        return DataSpec("dataset", path=text, mm_per_px=mm_per_px)
    if mm_per_px is not None:
        raise ConfigError(f"{text}: --mm-per-px applies to dataset folders only")
    from ..sim.config import PRESETS
    parts = text.split(":")[1:]
    if not 1 <= len(parts) <= 3 or not parts[0]:
        raise ConfigError(f"{text!r}: expected sim:NAME[:N[:SEED]]")
    name = parts[0]
    from ..train.data import ARRANGEMENT_TEST_SETS
    if name not in ARRANGEMENT_TEST_SETS and name not in PRESETS:
        raise ConfigError(f"{text!r}: unknown simulator data {name!r}; known: "
                          f"{', '.join(sorted(ARRANGEMENT_TEST_SETS) + sorted(PRESETS))}")
    try:
        count = int(parts[1]) if len(parts) > 1 else DEFAULT_SIM_SEQUENCES
        seed = int(parts[2]) if len(parts) > 2 else DEFAULT_SIM_SEED
    except ValueError as err:
        raise ConfigError(f"{text!r}: N and SEED must be integers") from err
    if count < 1:
        raise ConfigError(f"{text!r}: N must be >= 1")
    return DataSpec("sim", name=name, count=count, seed=seed)


@dataclass(frozen=True)
class Evaluation:
    """The result of one evaluation, with a few (image, prediction, ground truth) samples."""

    result: MetricResult
    data: str
    synthetic: bool
    n_sequences: int
    input_size: tuple[int, int]
    m_per_px: float
    samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list, repr=False)
    n_padded: int = 0          # scored with a shorter history (padded)
    n_left_out: int = 0        # labelled keyframes not scored for want of history (pad=False)
    single_images: bool = False
    #: simulated drives rendered and scored at this size (the model's probabilities upsampled
    #: bilinearly), or None: scored at the model's input size
    score_size: tuple[int, int] | None = None
    score_m_per_px: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"data": self.data, "synthetic": self.synthetic, "n_sequences": self.n_sequences,
                "n_padded": self.n_padded, "n_left_out": self.n_left_out, "single_images": self.single_images,
                "input_size": list(self.input_size), "m_per_px": self.m_per_px,
                "score_size": None if self.score_size is None else list(self.score_size),
                "score_m_per_px": self.score_m_per_px, "metrics": self.result.to_dict()}

    def coverage(self, seq_len: int | None = None) -> str:
        """One line on what was scored: padded and left-out frames, or single images."""
        if self.single_images:
            return f"{self.n_sequences} single images, each scored on its own (no history)"
        need = f" (fewer than {seq_len - 1} earlier keyframes)" if seq_len else ""
        parts = [f"{self.n_sequences} targets scored"]
        if self.n_padded:
            parts.append(f"{self.n_padded} of them padded{need}")
        if self.n_left_out:
            parts.append(f"{self.n_left_out} labelled keyframes left out{need}; --pad scores them")
        return ", ".join(parts)


def _drives(spec: DataSpec, width: int, height: int, seq_len: int, channels: int
            ) -> Iterator[tuple[Any, int, bool]]:
    """(drive, max sequences to take from it, single images?) until the spec's sequences are covered."""
    from ..data.dataset import LabelledDataset
    from ..train.data import ARRANGEMENT_TEST_SETS, dataset_drive, field_seed, sim_drive
    if spec.kind == "dataset":
        res = None if spec.mm_per_px is None else spec.mm_per_px / 1000.0
        from ..data.classmap import parse_class_map
        ds = LabelledDataset(spec.path, ground_resolution_m=res,
                             classes=None if spec.classes is None else parse_class_map(spec.classes))
        ds.check_channels(channels)
        yield dataset_drive(ds), -1, ds.single_images
        return
    arrangement = spec.name in ARRANGEMENT_TEST_SETS
    mode = "arrangement" if arrangement else "realistic"
    preset = "bonn2016" if arrangement else spec.name
    vary = ARRANGEMENT_TEST_SETS[spec.name] if arrangement else None
    left, k = spec.count, 0
    while left > 0:
        take = min(SEQUENCES_PER_DRIVE, left)
        seed = field_seed(spec.seed, 0xE7A1, k)
        yield sim_drive(mode, preset, width, height, vary, seed, (take + seq_len + 2) * 4), take, False
        left -= take
        k += 1


class _DriveCache:
    """Bounded caches of one drive's resized frames and their visual codes (each encoded once)."""

    def __init__(self, drive: Any, runner: ModelRunner, size: tuple[int, int], capacity: int) -> None:
        from ..sim.simulator import SIM_EXTRAS_KEY
        self._key = SIM_EXTRAS_KEY
        self.drive, self.runner, self.size, self.capacity = drive, runner, size, capacity
        self.frames: OrderedDict[int, tuple[np.ndarray, np.ndarray | None, np.ndarray | None]] = OrderedDict()
        self.codes: OrderedDict[int, torch.Tensor] = OrderedDict()

    def frame(self, i: int) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        if i not in self.frames:
            from ..train.data import resize_frame
            f: Frame = self.drive.get(i)
            info = f.extras.get(self._key)
            intra = getattr(info, "intra_row_mask", None) if info is not None else None
            self.frames[i] = resize_frame(f.image, f.labels, self.size[0], self.size[1], intra)
            if len(self.frames) > self.capacity:
                self.frames.popitem(last=False)
        return self.frames[i]

    def full(self, i: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Frame ``i``'s labels and intra-row flags as rendered (not resized)."""
        f: Frame = self.drive.get(i)
        if f.labels is None:
            raise DatasetError(f"{self.drive.name}: frame {i} has no labels")
        info = f.extras.get(self._key)
        intra = getattr(info, "intra_row_mask", None) if info is not None else None
        return f.labels, intra

    def code(self, i: int) -> torch.Tensor:
        if i not in self.codes:
            self.codes[i] = self.runner.encode(self.frame(i)[0])[-1]
            if len(self.codes) > self.capacity:
                self.codes.popitem(last=False)
        return self.codes[i]


def evaluate(runner: ModelRunner, data: str | DataSpec, *, seq_len: int | None = None, pad: bool | None = None,
             max_sequences: int | None = None, n_samples: int = 4, min_area_m2: float | None = None,
             progress: bool = False, score_size: tuple[int, int] | None = None) -> Evaluation:
    """Cached inference over keyframe sequences of ``data`` and the object-wise metric.

    Targets are the frames ending sequences of ``seq_len`` (default max(5, the model's S))
    non-overlapping keyframes, so a baseline and a sequential model are scored on the same frames.
    ``pad`` (default: True for a dataset folder, False for simulated drives) scores targets with a
    shorter history too; the result counts what was padded or left out (module docstring).
    ``progress``: a bar of sequences on stderr. ``score_size`` (simulated drives only): render the
    drives at this size and score there, the input area-resized to the model's ground resolution and
    its probabilities upsampled bilinearly to the labels (what the node publishes at camera
    resolution), so that models of different input sizes are scored on the same ground truth.
    """
    from tqdm import tqdm

    from ..train.data import drive_sequences
    spec = parse_data_spec(data) if isinstance(data, str) else data
    meta = runner.meta
    if score_size is not None and spec.kind != "sim":
        raise ConfigError(f"{spec.label}: --score-size applies to simulated drives (sim:NAME); a dataset is "
                          "scored at the model's input size")
    render = score_size or (meta.input_width, meta.input_height)
    score_res: float | None = None
    length = seq_len or max(_MIN_EVAL_LEN, runner.seq_len)
    metric = ObjectMetric() if min_area_m2 is None else ObjectMetric(min_area_m2)
    samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    n_seq, size, res = 0, (meta.input_width, meta.input_height), math.nan
    n_padded = n_left_out = 0
    single = False
    total = spec.count if spec.kind == "sim" else None
    if total is not None and max_sequences is not None:
        total = min(total, max_sequences)
    bar = tqdm(total=total, unit="seq", desc="evaluate", disable=not progress, dynamic_ncols=True)
    for drive, take, single in _drives(spec, render[0], render[1], length, runner.channels):
        if single:
            if pad is False:
                raise ConfigError(f"{spec.label}: single images have no history, so pad=False (--no-pad) "
                                  "would leave every image out; leave it unset")
            seqs: list[tuple[int, ...]] = [(i,) for i in range(len(drive.poses))]
        else:
            every = drive_sequences(drive, length, pad=True)
            full = [s for s in every if len(set(s)) == len(s)]  # padding repeats a frame
            use_pad = pad if pad is not None else take < 0
            seqs = every if use_pad else full
            if take >= 0:
                seqs = seqs[:take]
            else:
                n_padded += len(every) - len(full) if use_pad else 0
                n_left_out += 0 if use_pad else len(every) - len(full)
        if max_sequences is not None:
            seqs = seqs[:max(0, max_sequences - n_seq)]
        if not seqs:
            continue
        if bar.total is None:  # a dataset folder: one drive, its sequences known now
            bar.reset(total=len(seqs))
        from ..model.inference import model_input_size
        size = model_input_size(drive.camera, drive.mount.height, meta)
        res = drive.camera.scaled(*size).ground_resolution(drive.mount.height)
        cache = _DriveCache(drive, runner, size, 2 * length)
        for seq in seqs:
            target = seq[-1]
            image, labels, intra = cache.frame(target)
            if labels is None:
                raise DatasetError(f"{drive.name}: frame {target} has no labels")
            hist_idx = seq[-runner.seq_len:-1] if runner.seq_len > 1 else ()
            history = [cache.code(i) for i in hist_idx]
            feats = runner.encode(image)
            cache.codes[target] = feats[-1]
            probs = runner.segment(feats, history)
            pred = probs.argmax(0).astype(np.uint8)
            if score_size is not None:
                labels, intra = cache.full(target)
                score_res = drive.camera.ground_resolution(drive.mount.height)
                pred = labels_from_probs(probs, score_size[0], score_size[1])
                metric.update(pred, labels, score_res, intra_row_mask=intra)
            else:
                metric.update(pred, labels, res, intra_row_mask=intra)
            if len(samples) < n_samples:
                samples.append((image, pred, labels))
            n_seq += 1
            bar.update(1)
        if max_sequences is not None and n_seq >= max_sequences:
            break
    bar.close()
    if n_seq == 0:
        hint = "" if pad else " (try --pad to evaluate frames with a shorter history)"
        raise DatasetError(f"{spec.label}: no sequences of {length} non-overlapping labelled frames{hint}")
    return Evaluation(metric.result(), spec.label, spec.kind == "sim", n_seq, (int(size[0]), int(size[1])),
                      float(res), samples, n_padded=n_padded, n_left_out=n_left_out,
                      single_images=single and spec.kind == "dataset", score_size=score_size,
                      score_m_per_px=score_res)


def weak_frames(spec: DataSpec, mount: CameraMount | None = None
                ) -> tuple[Iterator[Frame], CameraMount, list[Pose2D] | None, int | None]:
    """(frames in order, mount, odometry to feed in lockstep or None, frame count or None) of an
    unlabelled bag or BoniRob chunk."""
    if spec.kind == "bonirob":
        from ..data.bonirob import read_bonirob_chunk
        chunk = read_bonirob_chunk(spec.path)
        return iter(chunk.frames), mount or chunk.mount, None, len(chunk.frames)
    if spec.kind == "bag":
        from ..bags.process import count_images
        from ..bags.rosbag_io import BagTopics, read_frames, read_odometry
        bag = Path(spec.path)
        frames = read_frames(bag, BagTopics(), with_labels=False)
        return frames, mount or CameraMount(), read_odometry(bag), count_images(bag, BagTopics())
    raise ConfigError(f"{spec.label}: not unlabelled real data (a bag or a BoniRob raw chunk)")


def evaluate_weak(runner: ModelRunner, data: str | DataSpec, *, mount: CameraMount | None = None,
                  cfg: WeakTruthConfig | None = None, progress: bool = False, max_frames: int | None = None,
                  first_frame: int = 0, n_samples: int = 4) -> tuple[WeakTruthResult, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Run the node's pipeline over an unlabelled drive, in order, and score it against weak truth.
    Frames before ``first_frame`` run through the pipeline (history) but are not scored; at most
    ``max_frames`` frames are scored. Returns the result and a few (image, weak vegetation mask,
    predicted labels) samples."""
    from tqdm import tqdm

    from ..pipeline import Pipeline, PipelineConfig
    from ..pipeline.lockstep import lockstep
    spec = parse_data_spec(data) if isinstance(data, str) else data
    frames, mnt, odometry, total = weak_frames(spec, mount)
    pipe = Pipeline(runner, PipelineConfig(mount=mnt))
    metric = WeakTruthMetric(mnt, cfg)
    samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    pairs = lockstep(frames, odometry, pipe) if odometry is not None else ((f, pipe.process(f)) for f in frames)
    total = None if total is None else max(0, total - first_frame)
    bar = tqdm(total=total if max_frames is None else min(total or max_frames, max_frames), unit="frame",
               desc="weak truth", disable=not progress, dynamic_ncols=True)
    try:
        for n, (frame, res) in enumerate(pairs):
            if n < first_frame:
                continue
            if max_frames is not None and n - first_frame >= max_frames:
                break
            if frame.image.ndim != 3 or frame.image.shape[2] < 4:
                raise DatasetError(f"{spec.label}: weak truth needs NIR (R, G, B, NIR frames); "
                                   f"frame at {frame.stamp:.3f} s has shape {frame.image.shape}")
            metric.update(frame, res.labels)
            if len(samples) < n_samples:
                res_m = frame.camera.ground_resolution(mnt.height)
                samples.append((frame.image, vegetation_mask(frame.image, res_m, metric.cfg), res.labels))
            bar.update()
    finally:
        bar.close()
    if not metric.frames:
        raise DatasetError(f"{spec.label}: no frames")
    return metric.result(), samples


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, help="model artifact (.pt)")
    p.add_argument("--data", required=True,
                   help="labelled dataset folder, sim:NAME[:N[:SEED]], or unlabelled real data scored against "
                        "weak truth: a bag, a BoniRob raw chunk, or sample:bonirob (the shipped real frames)")
    p.add_argument("--mm-per-px", type=float,
                   help="ground resolution of the dataset's images (mm per pixel), for a folder without "
                        "a calibration file (overrides one it has)")
    p.add_argument("--classes", metavar="MAP",
                   help="what a dataset folder's mask values mean, e.g. 0:soil,1:weed,2:crop or "
                        "#000000:soil,#00ff00:crop,#ff0000:weed (default 0 soil, 1 crop, 2 weed)")
    p.add_argument("--json", required=True, help="write the metrics JSON here")
    p.add_argument("--report", help="also write table.txt, metrics.json and PNG plots into this folder")
    p.add_argument("--name", help="row name in the table (default: the model file's stem)")
    p.add_argument("--seq-len", type=int, help="keyframes per evaluation sequence (default max(5, model's S))")
    p.add_argument("--max-sequences", type=int, help="evaluate at most this many sequences")
    p.add_argument("--score-size", metavar="WxH",
                   help="simulated drives: render and score at this size, the model's probabilities upsampled "
                        "bilinearly (compares models of different input sizes on the same ground truth, e.g. "
                        "512x384 for 1 mm/px); default: the model's input size")
    p.add_argument("--pad", action=argparse.BooleanOptionalAction, default=None,
                   help="score targets with fewer earlier keyframes too, their history padded (default: "
                        "yes for a dataset folder, no for simulated drives); --no-pad leaves them out "
                        "and says how many")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _bag_has_labels(path: Path) -> bool:
    """Whether a bag holds the simulator's ground-truth topic (False when it cannot be read)."""
    from ..bags.rosbag_io import BagTopics, bag_topic_names
    try:
        return BagTopics().labels in bag_topic_names(path)
    except CropweedError:
        return False


def run(args: argparse.Namespace) -> int:
    from ..model.inference import configure_threads
    configure_threads(args.threads)
    spec = parse_data_spec(args.data, getattr(args, "mm_per_px", None))
    from ..model.inference import ModelRunner
    runner = ModelRunner.from_artifact(args.model, args.device)
    spec = _own_folder(spec, runner, getattr(args, "classes", None))
    from ..model.artifact import blob_model_note
    note = blob_model_note(runner.meta)
    if note and not (spec.kind == "sim" and spec.name.startswith("arrangement")):
        print(f"cropweed evaluate: warning: {note}", file=sys.stderr)
    if spec.weak:
        return _run_weak(args, spec, runner)
    length = args.seq_len or max(_MIN_EVAL_LEN, runner.seq_len)
    score_size = None
    if getattr(args, "score_size", None):
        from ..config import parse_size
        score_size = parse_size(args.score_size, "--score-size")
    ev = evaluate(runner, spec, seq_len=length, pad=args.pad, max_sequences=args.max_sequences,
                  progress=not getattr(args, "no_progress", False), score_size=score_size)
    name = args.name or Path(args.model).stem
    print(f"{'SYNTHETIC data: ' if ev.synthetic else ''}{ev.data}: {ev.n_sequences} sequences at "
          f"{ev.input_size[0]}x{ev.input_size[1]} ({1000 * ev.m_per_px:.2f} mm/px)")
    if not ev.synthetic:
        print(ev.coverage(length))
    if ev.score_size is not None and ev.score_m_per_px is not None:
        print(f"scored at {ev.score_size[0]}x{ev.score_size[1]} ({1000 * ev.score_m_per_px:.2f} mm/px), the "
              "model's probabilities upsampled bilinearly")
    print(format_table({name: ev.result}))
    if ev.result.weed_by_size:
        print(format_size_table({name: ev.result}))
    if ev.result.intra_weed is not None:
        r = ev.result.intra_weed.recall
        print(f"intra-row weed recall: {'n/a' if math.isnan(r) else f'{100 * r:.1f} %'}")
    out = {"model": str(args.model), "name": name, **ev.to_dict()}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(strictjson.dumps(out, indent=2) + "\n")
    if args.report:
        from ..eval.report import write_report
        write_report(args.report, {name: ev.result}, samples=ev.samples)
        print(f"wrote {path} and the report in {args.report}")
    else:
        print(f"wrote {path}")
    return 0


def _own_folder(spec: DataSpec, runner: ModelRunner, classes: str | None) -> DataSpec:
    """A dataset folder with ``--classes``, and without a calibration or ``--mm-per-px`` at the
    scale assumed from the model (:func:`~cropweed_ros.data.dataset.assumed_mm_per_px`, warned)."""
    import dataclasses
    if spec.kind != "dataset":
        if classes is not None:
            raise ConfigError(f"{spec.label}: --classes applies to labelled dataset folders only")
        return spec
    if classes is not None:
        from ..data.classmap import parse_class_map
        from ..errors import InputError
        try:
            parse_class_map(classes)
        except InputError as err:
            raise ConfigError(f"--classes: {err}") from err
        spec = dataclasses.replace(spec, classes=classes)
    if spec.mm_per_px is None:
        from ..data.dataset import assumed_mm_per_px
        meta = runner.meta
        mm = assumed_mm_per_px(spec.path, meta.ground_resolution_m, meta.input_width)
        if mm is not None:
            print(f"cropweed evaluate: warning: {spec.path} has no calibration and no --mm-per-px: ASSUMED "
                  f"{mm:.3f} mm/px (the images span the model's {meta.input_width} px input at "
                  f"{1000 * meta.ground_resolution_m:.3f} mm/px); object sizes are in that assumed scale",
                  file=sys.stderr)
            spec = dataclasses.replace(spec, mm_per_px=mm)
    return spec


def _run_weak(args: argparse.Namespace, spec: DataSpec, runner: ModelRunner) -> int:
    """``cropweed evaluate`` on unlabelled real data: weak-truth figures, JSON and an optional report."""
    result, samples = evaluate_weak(runner, spec, progress=not getattr(args, "no_progress", False),
                                    max_frames=args.max_sequences)
    name = args.name or Path(args.model).stem
    print(f"{spec.label}: {name}, scored against weak truth (labels, if the data has any, are not read)")
    if spec.kind == "bag" and _bag_has_labels(Path(spec.path)):
        print(f"  note: this bag has ground-truth masks (/ground_truth/label_mask); `cropweed process {spec.path} "
              "--out OUT` scores them with the object-wise metric")
    print("\n".join(result.lines()))
    out = {"model": str(args.model), "name": name, "data": spec.label, "synthetic": False,
           "truth": "weak truth", "weak_truth": result.to_dict()}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(strictjson.dumps(out, indent=2) + "\n")
    if args.report:
        from ..eval.report import write_weak_report
        write_weak_report(args.report, name, result, samples)
        print(f"wrote {path} and the report in {args.report}")
    else:
        print(f"wrote {path}")
    return 0
