"""CPU cost of one subscription callback in rclpy's SingleThreadedExecutor, by what the node carries.

A benchmark, not a test: one process, a node with the segmenter's entity count (6 publishers,
4 subscriptions, parameter services) receives odometry from a second node in the same context,
and the executor thread's CPU time per odometry callback is printed for each variant: typed or
raw (``raw=True``) messages, with or without rclpy's default QoS event handlers on the
publishers and subscriptions, with or without parameter services. DDS stays on loopback.

    python scripts/bench_executor.py --messages 2000
"""
from __future__ import annotations

import argparse
import os
import sys
import time


def _trial(domain: int, pub_events: bool, sub_events: bool, params: bool, raw: bool, n: int) -> float:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        node = rclpy.create_node("bench_executor", context=ctx, start_parameter_services=params)
        pkw = {} if pub_events else {"event_callbacks": PublisherEventCallbacks(use_default_callbacks=False)}
        skw = {} if sub_events else {"event_callbacks": SubscriptionEventCallbacks(use_default_callbacks=False)}
        for i in range(6):
            node.create_publisher(Image, f"out{i}", 10, **pkw)
        for topic in ("image", "camera_info", "other"):
            node.create_subscription(Image, topic, lambda m: None, 10, **skw)
        got = [0]

        def on_odom(_msg: object) -> None:
            got[0] += 1

        node.create_subscription(Odometry, "odom", on_odom, 100, raw=raw, **skw)
        src = rclpy.create_node("bench_executor_source", context=ctx)
        pub = src.create_publisher(Odometry, "odom", 100)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        end = time.monotonic() + 5.0
        while pub.get_subscription_count() == 0 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        msg = Odometry()
        cpu, base, burst = 0.0, got[0], 20
        for i in range(n // burst):
            for _ in range(burst):
                pub.publish(msg)
            time.sleep(0.003)
            t0 = time.thread_time()
            deadline = time.monotonic() + 5.0
            while got[0] < base + (i + 1) * burst and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
            cpu += time.thread_time() - t0
        ex.shutdown()
        node.destroy_node()
        src.destroy_node()
        return cpu / max(got[0] - base, 1)
    finally:
        rclpy.try_shutdown(context=ctx)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--messages", type=int, default=2000, help="odometry messages per variant (default %(default)s)")
    args = p.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    domain = 150 + os.getpid() % 50
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    variants = [  # (publisher events, subscription events, parameter services, raw)
        (True, True, True, False), (False, True, True, False), (True, True, True, True),
        (False, True, True, True), (False, False, False, True)]
    print(f"rclpy SingleThreadedExecutor, {args.messages} odometry callbacks per variant, CPU of the "
          "executor thread per callback")
    for pub_ev, sub_ev, params, raw in variants:
        us = _trial(domain, pub_ev, sub_ev, params, raw, args.messages) * 1e6
        print(f"  {'raw bytes' if raw else 'typed msg'}, publisher QoS events {'on ' if pub_ev else 'off'}, "
              f"subscription QoS events {'on ' if sub_ev else 'off'}, parameter services "
              f"{'on ' if params else 'off'}: {us:5.0f} us", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
