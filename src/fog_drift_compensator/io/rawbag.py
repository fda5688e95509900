"""Raw bag for ``fogdc play``: the stored CDR payloads of a bag in log-time order, undecoded.

Why not ``io.reader.read_bag``: a replay must publish what was recorded. ``read_bag`` decodes
the supported types into arrays (TwistStamped/Odometry reduced to their angular rate, no
Bool, no log time for non-IMU topics); here the stored payloads are streamed unchanged, so
nothing is decoded, nothing lost. ``io.reader.list_topics`` still validates the path (same
errors).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from fog_drift_compensator.errors import BagReadError
from fog_drift_compensator.io.msgtypes import normalize_msgtype

__all__ = ['RawBag']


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
        self.topics = {t: normalize_msgtype(m) for t, m in available.items()}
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
                    yield log_ns, conn.topic, bytes(
                        ros2.serialize_cdr(msg, normalize_msgtype(conn.msgtype)))
                else:
                    yield log_ns, conn.topic, bytes(raw)


def _to_ros2(msg, store):
    """A rosbags ROS 1 message as the same-named Jazzy message (fields ROS 2 lacks dropped)."""
    import dataclasses

    name = getattr(msg, '__msgtype__', None)
    if name is None:
        if isinstance(msg, list):
            return [_to_ros2(m, store) for m in msg]
        return msg
    cls = store.types.get(normalize_msgtype(name))
    if cls is None:
        raise BagReadError(f'ROS 1 type {name} has no ROS 2 Jazzy counterpart to publish')
    return cls(
        **{
            f.name: _to_ros2(getattr(msg, f.name), store)
            for f in dataclasses.fields(cls)
            if f.name != '__msgtype__'
        }
    )
