"""``cropweed bag``: bag utilities.

* ``cropweed bag from-bonirob CHUNK --out BAG``: an unpacked BoniRob raw-data chunk (or the shipped
  sample, ``--sample``) -> a ROS 2 bag with the default topics, written atomically.
* ``cropweed bag info BAG``: topics, types, message counts and time span of a bag.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Literal

from tqdm import tqdm

from ..bags.rosbag_io import TYPESTORE, write_bag
from ..errors import BagError, ConfigError

__all__ = ["add_arguments", "run", "bonirob_to_bag"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bag_command", metavar="ACTION", required=True)
    conv = sub.add_parser("from-bonirob", help="convert a BoniRob raw-data chunk to a bag",
                          description="Convert an unpacked Sugar Beets 2016 raw-data chunk (camera/, odometry/) "
                                      "into a ROS 2 bag with the default topics: the 4-channel image and its "
                                      "CameraInfo, odometry, and (--separate-channels) the rgb and nir streams; "
                                      "--sample converts the six frames shipped with the package.")
    conv.add_argument("chunk", nargs="?", type=Path, help="unpacked chunk folder (camera/, odometry/, ...)")
    conv.add_argument("--sample", action="store_true", help="convert the sample shipped with the package")
    conv.add_argument("--out", type=Path, required=True, help="output bag directory (must not exist)")
    conv.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="storage of the output bag")
    conv.add_argument("--separate-channels", action="store_true",
                      help="also write /camera/jai/rgb/image (rgb8) + /camera/jai/nir/image (mono8)")
    conv.add_argument("--camera-height", type=float, default=0.85, help="camera height [m] (not in the files)")
    conv.add_argument("--no-progress", action="store_true", help="no progress bar")
    info = sub.add_parser("info", help="topics, counts and time span of a bag",
                          description="List a bag's topics with their message types and counts, and its time "
                                      "span. MCAP bags are read from their summary section (no message is "
                                      "read); other bags by reading them.")
    info.add_argument("bag", type=Path, help="a ROS 2 bag folder (MCAP or sqlite3), an .mcap file or a ROS 1 .bag")


def bonirob_to_bag(chunk: Path, out: Path, *, storage: Literal["mcap", "sqlite3"] = "mcap", separate_channels: bool = False,
                   camera_height: float = 0.85, progress: bool = False) -> str:
    """Convert ``chunk`` into the bag ``out`` (temporary directory + rename); returns a summary line."""
    from ..atomic import staged_output
    from ..data.bonirob import ODOM_TXT, iter_bonirob_frames, read_odom_txt
    if out.exists():
        raise BagError(f"{out}: output exists already, not overwriting")
    odom_path = chunk / ODOM_TXT
    odometry = read_odom_txt(odom_path) if odom_path.is_file() else []
    frames = iter_bonirob_frames(chunk, camera_height=camera_height)
    with staged_output(out, error=BagError) as tmp:
        bar = tqdm(frames, unit="frame", desc=chunk.name, disable=not progress)
        try:
            summary = write_bag(tmp, bar, odometry, storage=storage, separate_channels=separate_channels)
        finally:
            bar.close()
    counts = ", ".join(f"{t} {c}" for t, c in summary.counts)
    return (f"wrote {summary.frames} frames and {summary.odometry} odometry messages to {out} "
            f"({summary.storage}, {summary.end - summary.start:.2f} s): {counts}")


def _mcap_rows(bag: Path) -> tuple[list[tuple[str, str, int]], float] | None:
    """Topics, types, counts and span from an MCAP file's summary section (no message is read:
    instant on a large bag), or None when the bag is not MCAP or has no statistics."""
    files = [bag] if bag.is_file() else sorted(bag.glob("*.mcap")) if bag.is_dir() else []
    if not files or any(f.suffix != ".mcap" for f in files):
        return None
    from mcap.reader import make_reader
    counts: dict[tuple[str, str], int] = {}
    start, end = None, None
    for f in files:
        with f.open("rb") as fh:
            summary = make_reader(fh).get_summary()
        if summary is None or summary.statistics is None:
            return None
        st = summary.statistics
        for cid, n in st.channel_message_counts.items():
            ch = summary.channels[cid]
            schema = summary.schemas.get(ch.schema_id)
            key = (ch.topic, schema.name if schema is not None else "?")
            counts[key] = counts.get(key, 0) + n
        if st.message_count:
            start = st.message_start_time if start is None else min(start, st.message_start_time)
            end = st.message_end_time if end is None else max(end, st.message_end_time)
    rows = sorted((t, ty, n) for (t, ty), n in counts.items())
    return rows, ((end - start) * 1e-9 if start is not None and end is not None else 0.0)


def _info(bag: Path) -> str:
    from rosbags.highlevel import AnyReader

    if not bag.exists():
        raise BagError(f"{bag}: no such bag")
    try:
        fast = _mcap_rows(bag)
    except Exception:  # a damaged summary: fall back to reading the bag
        fast = None
    if fast is not None:
        rows, span = fast
        width = max((len(t) for t, _, _ in rows), default=5)
        lines = [f"{bag}: {len(rows)} topics, {span:.2f} s (from the MCAP summary)"]
        lines += [f"  {t.ljust(width)}  {n:6d}  {ty}" for t, ty, n in rows]
        return "\n".join(lines)
    try:
        with AnyReader([bag], default_typestore=TYPESTORE) as reader:
            rows = sorted((c.topic, c.msgtype, c.msgcount) for c in reader.connections)
            span = (reader.end_time - reader.start_time) * 1e-9 if rows else 0.0
    except Exception as err:  # rosbags' reader errors, OSError
        raise BagError(f"{bag}: cannot open bag: {err}") from err
    width = max((len(t) for t, _, _ in rows), default=5)
    lines = [f"{bag}: {len(rows)} topics, {span:.2f} s"]
    lines += [f"  {t.ljust(width)}  {n:6d}  {ty}" for t, ty, n in rows]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.bag_command == "info":
        print(_info(args.bag))
        return 0
    if args.sample == (args.chunk is not None):
        raise ConfigError("give either a CHUNK folder or --sample")
    if args.sample:
        from ..data.samples import bonirob_sample_dir
        chunk = bonirob_sample_dir()
    else:
        chunk = args.chunk
    print(bonirob_to_bag(chunk, args.out, storage=args.storage, separate_channels=args.separate_channels,
                         camera_height=args.camera_height, progress=not args.no_progress))
    return 0
