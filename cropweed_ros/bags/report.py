"""The HTML page of ``cropweed process --report DIR``: per bag its counts and skipped input, the
metric where the bag has ground truth, and a map of the targets it wrote (read back from the
output bag's ``<namespace>/targets``) along the input's odometry."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from .. import codec
from ..errors import BagError

if TYPE_CHECKING:
    from ..report import MapTarget
    from .process import BagReport

__all__ = ["written_targets", "write_process_page"]


def written_targets(bag: str | Path, namespace: str = "/segmenter") -> list[MapTarget]:
    """The last position of each target id in an output bag's ``<namespace>/targets``, withheld
    when it was ever withheld (BagError when the bag cannot be read)."""
    from rosbags.highlevel import AnyReader

    from ..report import MapTarget
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    topic = f"{ns}/targets"
    last: dict[int, tuple[float, float, bool]] = {}
    try:
        with AnyReader([Path(bag)], default_typestore=codec.TYPESTORE) as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            for conn, _, raw in reader.messages(connections=conns):
                for t in codec.parse_targets(reader.deserialize(raw, conn.msgtype), topic):
                    last[t.id] = (t.x, t.y, t.withheld or last.get(t.id, (0.0, 0.0, False))[2])
    except Exception as err:  # rosbags' reader errors, the codec's CodecError
        raise BagError(f"{bag}: cannot read the targets on {topic}: {err}") from err
    return [MapTarget(i, x, y, held) for i, (x, y, held) in sorted(last.items())]


def write_process_page(out_dir: str | Path, reports: Sequence[BagReport], namespace: str = "/segmenter",
                       model: str = "") -> Path:
    """``out_dir/report.html`` of a ``cropweed process`` run over ``reports``; returns its path."""
    from ..eval.metric import MetricResult
    from ..report import Report, Table, target_map
    from .rosbag_io import read_odometry_checked
    page = Report(f"cropweed process: {len(reports)} bag(s)", f"model {model}" if model else "")
    rows = tuple((r.bag.name, str(r.frames), str(r.keyframes), str(r.weeds_tracked), str(r.targets_published),
                  str(r.withheld), str(r.n_skipped), f"{r.fps:.1f}", f"{r.mean_model_ms:.1f} ms",
                  f"{r.mean_total_ms:.1f} ms", str(r.out)) for r in reports)
    page.table(Table("Bags", ("bag", "frames", "keyframes", "weeds tracked", "targets published", "withheld",
                              "skipped messages", "frames/s", "model per frame", "pipeline per frame", "output"),
                     rows, note="targets published (to stamp) and withheld (near a crop in some frame): distinct "
                                "target ids, as a subscriber of ~/targets counts them; weeds tracked: "
                                "distinct tracker ids"))
    skipped = tuple((r.bag.name, kind, str(n)) for r in reports for kind, n in sorted(r.skipped.items()))
    if skipped:
        page.table(Table("Skipped input messages", ("bag", "kind", "messages"), skipped,
                         note="first listed: " + "; ".join(line for r in reports for line in r.issues[:5])))
    scored: list[tuple[str, MetricResult]] = [(r.bag.name, r.metric) for r in reports if r.metric is not None]
    if scored:
        def pct(v: float) -> str:
            return "n/a" if v != v else f"{100 * v:.1f} %"
        page.table(Table("Object-wise metric (ground truth in the bag)",
                         ("bag", "avg. F1", "crop recall", "weed recall", "crop precision", "weed precision"),
                         tuple((name, pct(m.avg_f1), pct(m.crop.recall), pct(m.weed.recall), pct(m.crop.precision),
                                pct(m.weed.precision)) for name, m in scored)))
    for r in reports:
        drive = [(p.x, p.y) for p in read_odometry_checked(r.bag)[0]]
        page.figure(f"{r.bag.name}: weed targets on the map", target_map(written_targets(r.out, namespace), (), drive),
                    caption=f"from {r.out}; positions in the odometry frame [m]")
    return page.write(out_dir)
