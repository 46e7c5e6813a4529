"""`cropweed replay BAG`: publish a bag's messages through rclpy (paced, or in lockstep with the
segmenter's masks); the player is :class:`cropweed_ros.ros.replay.BagReplayer`. rclpy is imported
only when the command runs, so `--help` answers without it."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..codec import MASK_TOPIC
from ..errors import BagError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="ROS 2 bag directory (mcap/sqlite3) or ROS 1 .bag file")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    mode.add_argument("--lockstep", action="store_true",
                      help="wait for the segmenter's label mask after each image (run the node with "
                           "policy:=lockstep)")
    parser.add_argument("--mask-topic", default=MASK_TOPIC, help="mask topic that lockstep waits for")
    parser.add_argument("--trigger-topic", default=None,
                        help="image topic that paces lockstep (default: the 4-channel or rgb topic)")
    parser.add_argument("--topics", nargs="+", default=None, help="replay only these topics")
    parser.add_argument("--timeout", type=float, default=10.0, help="lockstep: seconds to wait per mask")
    parser.add_argument("--wait-subscribers", type=float, default=30.0,
                        help="seconds to wait for subscribers before publishing")
    parser.add_argument("--settle", type=float, default=1.0,
                        help="seconds the matched subscribers must hold still before the first message, so "
                             "that a node discovered a moment later (a stamper beside the segmenter) gets the "
                             "whole bag (default 1.0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-clock", action="store_true",
                        help="do not publish the bag time on /clock (by default it is, so that a node run with "
                             "use_sim_time:=true ages frames on the bag's clock)")


def run(args: argparse.Namespace) -> int:
    if not args.bag.exists():
        raise BagError(f"{args.bag}: no such bag")
    from ..ros.replay import replay_bag

    stats = replay_bag(args.bag, rate=args.rate, lockstep=args.lockstep, mask_topic=args.mask_topic,
                       trigger_topic=args.trigger_topic, topics=args.topics, timeout=args.timeout,
                       wait_subscribers=args.wait_subscribers, clock=not args.no_clock,
                       progress=not args.no_progress, settle=args.settle)
    if stats is None:
        return 130  # interrupted
    print(f"cropweed replay: {stats.summary()}")
    return 1 if stats.timeouts else 0
