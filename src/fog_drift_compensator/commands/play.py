"""``fogdc play IN_BAG``: publish a bag's topics into the live ROS 2 graph with their timing.

The replay path for users who run the node next to their stack (``ros2 bag`` is not
installable here). Messages are published as they are stored (serialised CDR, every message
type whose Python message package is installed, e.g. Imu, Temperature, MagneticField,
Vector3Stamped, TwistStamped, Odometry, Bool), in log-time order, paced by their log times
divided by ``--rate``; ``--clock`` also publishes ``/clock`` (rosgraph_msgs/Clock) in bag time
for nodes with ``use_sim_time``; ``--loop`` plays the bag again and again (the stamps and
``/clock`` then jump back, which the node counts as a time jump and handles).

The payloads are streamed unchanged by :class:`~fog_drift_compensator.io.rawbag.RawBag`
(re-exported here), so nothing is decoded, nothing lost, and a 2 kHz IMU at ``--rate 10``
costs one ``publish`` of bytes per message. Publishing is ``ros/player.py`` (rclpy is
imported only there, when playing starts).
"""

from __future__ import annotations

import argparse

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.io.msgtypes import ros2_type_name  # noqa: F401 - re-export
from fog_drift_compensator.io.rawbag import RawBag


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        'play',
        help='publish a bag into the live ROS 2 graph with its original timing',
        description=(
            'Publish the topics of IN_BAG (MCAP file, rosbag2 directory or ROS 1 .bag) with '
            'their recorded timing scaled by --rate, optionally with /clock. Runs until the '
            'bag ends (or Ctrl-C with --loop). DDS discovery follows ROS_DOMAIN_ID and '
            'ROS_AUTOMATIC_DISCOVERY_RANGE as for any ROS 2 process.'
        ),
    )
    p.add_argument('bag', metavar='IN_BAG', help='bag to play')
    p.add_argument(
        '--rate',
        type=float,
        default=1.0,
        help='playback speed factor (default 1.0; 2 = twice real time)',
    )
    p.add_argument('--loop', action='store_true', help='play the bag again at its end')
    p.add_argument(
        '--clock',
        nargs='?',
        type=float,
        const=100.0,
        default=None,
        metavar='HZ',
        help='publish /clock (rosgraph_msgs/Clock) in bag time at HZ (default 100)',
    )
    p.add_argument(
        '--topics', nargs='+', metavar='TOPIC', help='play only these topics (default: all)'
    )
    p.add_argument(
        '--delay',
        type=float,
        default=2.0,
        metavar='S',
        help='before playing, wait until every topic has a subscriber, at most S '
        'seconds (DDS discovery; default 2)',
    )
    p.set_defaults(func=run)
    return p


def _check_args(args) -> None:
    if not args.rate > 0.0 or args.rate == float('inf'):
        raise ConfigError(f'--rate must be a positive number, got {args.rate}')
    if args.clock is not None and not args.clock > 0.0:
        raise ConfigError(f'--clock must be a positive rate in Hz, got {args.clock}')
    if not args.delay >= 0.0:
        raise ConfigError(f'--delay must be >= 0, got {args.delay}')


def run(args) -> int:
    _check_args(args)
    bag = RawBag(args.bag, args.topics)
    from fog_drift_compensator.ros.player import play  # rclpy only from here on

    return play(bag, rate=args.rate, loop=args.loop, clock_hz=args.clock, delay_s=args.delay)
