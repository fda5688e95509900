"""ROS side of ``fogdc play``: publish serialised bag messages with their recorded timing."""

from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Iterable

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from fog_drift_compensator.errors import BagReadError
from fog_drift_compensator.io.msgtypes import ros2_type_name

#: Reliable publishers reach reliable and best-effort subscribers alike.
PLAY_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def message_class(msgtype: str):
    """The rclpy message class of a ROS 2 type name; None when not installed."""
    pkg, _, name = ros2_type_name(msgtype).partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError, ValueError):
        return None


def play(
    bag,
    *,
    rate: float = 1.0,
    loop: bool = False,
    clock_hz: float | None = None,
    delay_s: float = 1.0,
) -> int:
    """Publish ``bag`` (iterable of (log_ns, topic, cdr), with ``.topics``); return 0.

    Pacing: message k is published at ``wall0 + (log_k - log_0) / rate``; a late message is
    published at once (the schedule is not shifted, so playback catches up), keeping the
    bag's order. ``/clock`` is published before a message when at least ``1 / clock_hz`` of
    bag time has passed since the last one (so not during gaps between messages).
    """
    rclpy.init()
    node = rclpy.create_node('fogdc_play')
    log = node.get_logger()
    counts: dict[str, int] = {}
    try:
        pubs = {}
        for topic, msgtype in bag.topics.items():
            cls = message_class(msgtype)
            if cls is None:
                log.warning(f'skipping {topic}: message type {msgtype} is not installed')
                continue
            pubs[topic] = node.create_publisher(cls, topic, PLAY_QOS)
            counts[topic] = 0
        if not pubs:
            raise BagReadError('no topic of the bag has an installed message type')
        clock_pub = node.create_publisher(Clock, '/clock', 10) if clock_hz else None
        clock_msg = Clock()
        clock_step_ns = int(1e9 / clock_hz) if clock_hz else 0
        _wait_for_subscribers([*pubs.values(), *([clock_pub] if clock_pub else [])], delay_s)
        passes = 0
        while True:
            passes += 1
            _play_once(bag, pubs, counts, rate, clock_pub, clock_msg, clock_step_ns)
            if not loop or not rclpy.ok():
                break
        total = sum(counts.values())
        if not rclpy.ok():  # SIGINT / SIGTERM: rclpy's handler shut the context down
            sys.stderr.write(f'stopped after {total} messages\n')
        else:
            sys.stderr.write(
                f'played {total} messages ({passes} pass(es)): '
                + ', '.join(f'{t} {n}' for t, n in counts.items())
                + '\n'
            )
    except (KeyboardInterrupt, ExternalShutdownException):
        sys.stderr.write(f'stopped after {sum(counts.values())} messages\n')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _wait_for_subscribers(publishers: list, timeout_s: float) -> None:
    """Give DDS discovery time: until every publisher has a subscriber, at most timeout_s.

    Messages published before a subscriber is matched are lost to it (volatile QoS).
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in publishers):
            time.sleep(0.2)  # matched on our side; let the other side finish too
            return
        time.sleep(0.02)


def _play_once(
    bag: Iterable, pubs: dict, counts: dict, rate: float, clock_pub, clock_msg, clock_step_ns: int
) -> None:
    t0_ns = None
    wall0 = 0.0
    next_clock_ns = None
    monotonic = time.monotonic
    sleep = time.sleep
    inv_rate = 1e-9 / rate
    for log_ns, topic, data in bag:
        pub = pubs.get(topic)
        if pub is None:
            continue
        if t0_ns is None:
            t0_ns = log_ns
            wall0 = monotonic()
        delay = wall0 + (log_ns - t0_ns) * inv_rate - monotonic()
        if delay > 0.0:
            sleep(delay)
        try:
            if clock_pub is not None and (next_clock_ns is None or log_ns >= next_clock_ns):
                clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(log_ns, 1_000_000_000)
                clock_pub.publish(clock_msg)
                next_clock_ns = log_ns + clock_step_ns
            pub.publish(data)
        except RCLError:
            # a signal (SIGINT, SIGTERM: rclpy's handlers) shut the context down between
            # the check below and this publish: stopped, not an error
            if rclpy.ok():
                raise
            return
        counts[topic] += 1
        if not rclpy.ok():
            return
