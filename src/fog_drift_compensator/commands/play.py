"""``fogdc play IN_BAG``: publish a bag's topics into the live ROS 2 graph with their timing.

The replay path for users who run the node next to their stack (``ros2 bag`` is not
installable here). Messages are published as they are stored (serialised CDR, every message
type whose Python message package is installed, e.g. Imu, Temperature, MagneticField,
Vector3Stamped, TwistStamped, Odometry, Bool), in log-time order, paced by their log times
divided by ``--rate``; ``--clock`` also publishes ``/clock`` (rosgraph_msgs/Clock) in bag time
for nodes with ``use_sim_time``; ``--loop`` plays the bag again and again (the stamps and
``/clock`` then jump back, which the node counts as a time jump and handles).

Why not ``io.reader.read_bag``: a replay must publish what was recorded. ``read_bag`` decodes
the supported types into arrays (TwistStamped/Odometry reduced to their angular rate, no
Bool, no log time for non-IMU topics); here the stored payloads are streamed unchanged, so
nothing is decoded, nothing lost, and a 2 kHz IMU at ``--rate 10`` costs one ``publish``
of bytes per message. ``io.reader.list_topics`` still validates the path (same errors).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

from fog_drift_compensator.errors import BagReadError, ConfigError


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


def ros2_type_name(msgtype: str) -> str:
    """``sensor_msgs/Imu`` or ``sensor_msgs/msg/Imu`` -> ``sensor_msgs/msg/Imu``."""
    parts = msgtype.split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return msgtype


class RawBag:
    """Stream the stored CDR payloads of a bag in log-time order (no decoding).

    Bare ``.mcap`` files are read with the ``mcap`` package; rosbag2 directories and ROS 1
    bags with ``rosbags.highlevel.AnyReader``. ROS 1 messages are decoded and mapped onto
    the same-named Jazzy types (fields ROS 2 dropped, e.g. ``Header.seq``, are left out),
    then serialised as CDR.
    """

    def __init__(self, path: str | Path, topics: list[str] | None = None) -> None:
        from fog_drift_compensator.io.reader import list_topics

        self.path = Path(path)
        available = list_topics(self.path)  # BagReadError for a missing/corrupt bag
        if topics:
            missing = [t for t in topics if t not in available]
            if missing:
                raise BagReadError(
                    f'{self.path}: no topic {", ".join(missing)} in the bag; it has '
                    f'{", ".join(sorted(available)) or "no topics"}'
                )
            available = {t: available[t] for t in topics}
        self.topics = {t: ros2_type_name(m) for t, m in available.items()}
        if not self.topics:
            raise BagReadError(f'{self.path}: the bag has no topics to play')

    def __iter__(self) -> Iterator[tuple[int, str, bytes]]:
        """(log time ns, topic, CDR payload) in log-time order."""
        try:
            if self.path.is_file() and self.path.suffix.lower() == '.mcap':
                yield from self._mcap()
            else:
                yield from self._rosbags()
        except BagReadError:
            raise
        except Exception as err:  # library errors cross this boundary as BagReadError
            raise BagReadError(f'{self.path}: cannot read the bag: {err}') from err

    def _mcap(self) -> Iterator[tuple[int, str, bytes]]:
        from mcap.reader import make_reader

        with self.path.open('rb') as f:
            reader = make_reader(f)
            for _schema, channel, message in reader.iter_messages(
                topics=list(self.topics), log_time_order=True
            ):
                if channel.message_encoding != 'cdr':
                    raise BagReadError(
                        f'{self.path}: topic {channel.topic} uses encoding '
                        f'{channel.message_encoding!r}; only ROS 2 CDR can be played'
                    )
                yield message.log_time, channel.topic, bytes(message.data)

    def _rosbags(self) -> Iterator[tuple[int, str, bytes]]:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        ros2 = get_typestore(Stores.ROS2_JAZZY)
        with AnyReader([self.path], default_typestore=ros2) as r:
            conns = [c for c in r.connections if c.topic in self.topics]
            ros1 = r.is2 is False
            for conn, log_ns, raw in r.messages(connections=conns):
                if ros1:  # ROS 1 types differ (Header.seq): decode, map onto the Jazzy type
                    msg = _to_ros2(r.deserialize(raw, conn.msgtype), ros2)
                    raw = ros2.serialize_cdr(msg, ros2_type_name(conn.msgtype))
                yield log_ns, conn.topic, bytes(raw)


def _to_ros2(msg, store):
    """A rosbags ROS 1 message as the same-named Jazzy message (fields ROS 2 lacks dropped)."""
    import dataclasses

    name = getattr(msg, '__msgtype__', None)
    if name is None:
        if isinstance(msg, list):
            return [_to_ros2(m, store) for m in msg]
        return msg
    cls = store.types.get(ros2_type_name(name))
    if cls is None:
        raise BagReadError(f'ROS 1 type {name} has no ROS 2 Jazzy counterpart to publish')
    return cls(
        **{
            f.name: _to_ros2(getattr(msg, f.name), store)
            for f in dataclasses.fields(cls)
            if f.name != '__msgtype__'
        }
    )


def run(args) -> int:
    _check_args(args)
    bag = RawBag(args.bag, args.topics)
    from fog_drift_compensator.ros.player import play  # rclpy only from here on

    return play(bag, rate=args.rate, loop=args.loop, clock_hz=args.clock, delay_s=args.delay)
