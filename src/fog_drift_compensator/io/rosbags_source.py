"""The rosbags source: sqlite3 and compressed rosbag2, ROS 1 bags, and ``fast=False``.

Raw payloads come from ``rosbags.highlevel.AnyReader`` and are decoded vectorised
(``io.cdr``); odd payloads, and everything with ``fast=False``, go through the rosbags
typestore. Package-internal (``io.reader`` is the public API).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from fog_drift_compensator.io.bagkind import _Bag
from fog_drift_compensator.io.cdr import _cdr_deserializer, _decode_cdr
from fog_drift_compensator.io.msgtypes import _ros2_name
from fog_drift_compensator.io.parts import _Part, _part_from_msgs


def _any_reader(bag: _Bag) -> Any:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    return AnyReader([bag.path], default_typestore=get_typestore(Stores.ROS2_JAZZY))


def _rosbags_topics(bag: _Bag) -> dict[str, str]:
    with _any_reader(bag) as reader:
        return {topic: (info.msgtype or '') for topic, info in sorted(reader.topics.items())}


def _rosbags_parts(
    bag: _Bag, wanted: dict[str, str], fast: bool, batch: int
) -> Iterator[dict[str, _Part]]:
    """Yield {topic: part} batches in the reader's (log time) order."""
    with _any_reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        is_cdr = reader.is2
        raws: dict[str, list[bytes]] = {t: [] for t in wanted}
        logs: dict[str, list[int]] = {t: [] for t in wanted}
        seq = {t: 0 for t in wanted}
        deser = {t: _cdr_deserializer(_ros2_name(k)) for t, k in wanted.items()}

        def flush(topic: str) -> _Part:
            key = wanted[topic]
            raw, lt = raws[topic], logs[topic]
            n = len(raw)
            s0 = seq[topic]
            seq[topic] += n
            raws[topic], logs[topic] = [], []
            if fast:  # vectorised; odd messages deserialised one by one inside
                lens = np.fromiter((len(r) for r in raw), dtype=np.int64, count=n)
                offs = np.zeros(n, dtype=np.int64)
                np.cumsum(lens[:-1], out=offs[1:])
                buf = np.frombuffer(b''.join(raw), dtype=np.uint8)
                if is_cdr:
                    generic = deser[topic]
                else:
                    msgtype = conn_types[topic]

                    def generic(r: bytes) -> Any:
                        return reader.deserialize(r, msgtype)

                stamp, values, frame = _decode_cdr(buf, offs, lens, key, generic, ros1=not is_cdr)
                return _Part(
                    n,
                    stamp,
                    np.array(lt, dtype=np.int64),
                    np.arange(s0, s0 + n, dtype=np.int64),
                    values,
                    frame,
                )
            msgs = [reader.deserialize(r, conn_types[topic]) for r in raw]
            return _part_from_msgs(key, msgs, lt, s0)

        conn_types = {c.topic: c.msgtype for c in conns}
        for conn, t, raw in reader.messages(connections=conns):
            topic = conn.topic
            raws[topic].append(raw)
            logs[topic].append(t)
            if len(raws[topic]) >= batch:
                yield {topic: flush(topic)}
        rest = {t: flush(t) for t in wanted if raws[t]}
        if rest:
            yield rest
