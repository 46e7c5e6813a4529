"""Dataset readers: BoniRob raw chunks, labelled folders (class maps of their masks), non-overlapping sequences."""
from __future__ import annotations

from .bonirob import (
    BonirobChunk,
    iter_bonirob_frames,
    parse_camera_info_yaml,
    read_bonirob_chunk,
    read_odom_txt,
    read_timestamps_txt,
    write_camera_info_yaml,
    write_odom_txt,
    write_timestamps_txt,
)
from .classmap import ClassMap, parse_class_map
from .dataset import LabelledDataset, colour_from_labels, labels_from_colour, write_labelled_dataset
from .samples import bonirob_sample_dir
from .sequences import build_sequences, select_keyframes

__all__ = [
    "BonirobChunk",
    "ClassMap",
    "LabelledDataset",
    "bonirob_sample_dir",
    "build_sequences",
    "colour_from_labels",
    "iter_bonirob_frames",
    "labels_from_colour",
    "parse_camera_info_yaml",
    "parse_class_map",
    "read_bonirob_chunk",
    "read_odom_txt",
    "read_timestamps_txt",
    "select_keyframes",
    "write_camera_info_yaml",
    "write_labelled_dataset",
    "write_odom_txt",
    "write_timestamps_txt",
]
