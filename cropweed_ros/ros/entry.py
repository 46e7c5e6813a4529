"""The shared body of the nodes' entry points: parse, start, spin, and exit with a status."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from ..errors import CropweedError

__all__ = ["run_node"]


def run_node(name: str, factory: Callable[[], Node], parser: argparse.ArgumentParser,
             argv: Sequence[str]) -> int:
    """0 after a clean shutdown (Ctrl-C included); 1 with one ``<name>: fatal: ...`` line when the
    node cannot start (bad model, bad parameter); 130 when interrupted during start-up."""
    argv = list(argv)
    parser.parse_args(remove_ros_args(argv)[1:])  # --help exits here, before rclpy starts
    rclpy.init(args=argv)
    try:
        node = factory()
    except CropweedError as err:
        print(f"{name}: fatal: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    except KeyboardInterrupt:
        rclpy.try_shutdown()
        return 130
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
