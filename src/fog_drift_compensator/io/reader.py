"""Read IMU bags (MCAP, rosbag2 directories, ROS 1 ``.bag``) into the arrays of ``io.types``.

Three decoders, fastest first; each message is decoded by the first that applies:

1. **MCAP fast path** (bare ``.mcap`` files and uncompressed-file rosbag2 directories with
   MCAP storage). The MCAP summary (chunk indexes, channels, schemas) and each chunk's
   message indexes are read directly; a chunk is read with one ``read``, decompressed once
   (``zstandard`` / ``lz4``, the modules the ``mcap`` package uses), its CRC checked, and the
   message records of every wanted channel are gathered with numpy fancy indexing. The CDR
   payloads are then decoded vectorised (below).
2. **Vectorised decode** of raw payloads obtained from rosbags (rosbag2 sqlite3, file- or
   message-compressed rosbag2, ROS 1 bags). ROS 2 CDR (XCDR1, OMG DDS-XTypes 1.3 section
   7.4.3.5) aligns a primitive of size s to a multiple of s *relative to the payload start*,
   i.e. after the 4-byte encapsulation header; ROS 1 serialisation packs fields without
   alignment. All messages of one size whose string lengths match form a group with one
   fixed layout, read with ``np.ndarray(..., strides=...)`` over a structured dtype. Of ROS 2
   payloads only little-endian plain CDR (encapsulation id 0x0001) is decoded this way.
3. **Generic deserialiser**: the rosbags typestore (``AnyReader``), for big-endian or
   otherwise unusual payloads (message by message, inside the vectorised decoder), and for
   everything whenever ``fast=False`` is passed (which the tests use to check that the fast
   paths are exact).

Supported types (any distro's name: ``sensor_msgs/Imu`` and ``sensor_msgs/msg/Imu`` alike):
``sensor_msgs/Imu`` -> ``BagContents.imu``; ``sensor_msgs/Temperature`` ->
``BagContents.temperature``; ``sensor_msgs/MagneticField`` -> ``BagContents.magnetic_field``;
``geometry_msgs/Vector3Stamped`` -> ``BagContents.vector3``; and, as reference angular rates
in ``BagContents.vector3``, ``geometry_msgs/TwistStamped`` (``twist.angular``) and
``nav_msgs/Odometry`` (``twist.twist.angular``, covariance = the angular 3x3 block of the
twist covariance).

Layout of the package (one module per seam; this module is the public API and re-exports
the names other code and the tests use): ``io.msgtypes`` (type table), ``io.cdr`` (CDR
layouts, shared with the writer and the node), ``io.parts`` (decoded batches), ``io.mcap``
(MCAP framing), ``io.index`` (MCAP summary), ``io.mcap_source`` (fast path),
``io.bagkind`` (format detection), ``io.rosbags_source`` (rosbags path); ``io.rawbag``
streams undecoded payloads for ``fogdc play`` and ``io.reorder`` re-sorts Imu chunks by
stamp.

Arrays of one topic are in log-time order (stable: ties keep file order). Every failure at
this boundary is a :class:`~fog_drift_compensator.errors.BagReadError`; library exceptions
are wrapped (``raise BagReadError(...) from err``).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from fog_drift_compensator.errors import BagReadError, FogDriftError
from fog_drift_compensator.io.bagkind import _Bag, _classify
from fog_drift_compensator.io.cdr import _cdr_deserializer, _cdr_layout, _decode_cdr
from fog_drift_compensator.io.index import (
    _McapIndex,
    _open_mcap_index,
    _Unsupported,
    message_count,
)
from fog_drift_compensator.io.mcap_source import _mcap_parts, _mcap_topic_channels
from fog_drift_compensator.io.msgtypes import SUPPORTED_TYPES, _type_error, normalize_msgtype
from fog_drift_compensator.io.parts import _FIELD, _Acc, _assemble, _Part
from fog_drift_compensator.io.rosbags_source import _any_reader, _rosbags_parts, _rosbags_topics
from fog_drift_compensator.io.types import BagContents, ImuArrays

__all__ = [
    'SUPPORTED_TYPES',
    'iter_imu_chunks',
    'list_topics',
    'message_count',
    'normalize_msgtype',
    'read_bag',
    'read_metadata',
]

#: Package-internal names kept importable from here (tests and benchmarks use them).
_REEXPORTED = (_cdr_deserializer, _cdr_layout, _decode_cdr, _any_reader, _open_mcap_index)


def _wrap(path: Any, err: Exception) -> BagReadError:
    return BagReadError(f'{path}: cannot read bag ({type(err).__name__}: {err})')


def _mcap_indexes(bag: _Bag) -> list[_McapIndex] | None:
    if not bag.mcap_files:
        return None
    try:
        return [_open_mcap_index(p) for p in bag.mcap_files]
    except _Unsupported:
        return None


def _topics_of(bag: _Bag, indexes: list[_McapIndex] | None) -> dict[str, str]:
    if indexes is not None:
        out: dict[str, str] = {}
        for ix in indexes:
            for topic, name in ix.topics().items():
                out.setdefault(topic, name)
        return dict(sorted(out.items()))
    return _rosbags_topics(bag)


def list_topics(path: str | os.PathLike[str]) -> dict[str, str]:
    """Topics of a bag and their message type names (as stored in the bag).

    Parameters
    ----------
    path : a bare ``.mcap`` file, a rosbag2 directory (``metadata.yaml``; MCAP or sqlite3
        storage) or a ROS 1 ``.bag`` file.

    Returns
    -------
    dict
        ``{topic: msgtype}``, sorted by topic.

    Raises
    ------
    BagReadError
        Missing, empty, truncated or corrupt bag, or a path that is not a bag.
    """
    try:
        bag = _classify(path)
        return _topics_of(bag, _mcap_indexes(bag))
    except FogDriftError:
        raise
    except Exception as err:
        raise _wrap(path, err) from err


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """MCAP Metadata records ``{name: {key: value}}`` (e.g. ``'attribution'``).

    Empty for formats without metadata records (sqlite3, ROS 1) and for MCAP files whose
    summary has no metadata index.
    """
    try:
        bag = _classify(path)
        out: dict[str, dict[str, str]] = {}
        for ix in _mcap_indexes(bag) or []:
            out.update(ix.metadata)
        return out
    except FogDriftError:
        raise
    except Exception as err:
        raise _wrap(path, err) from err


def _select(bag: _Bag, available: dict[str, str], topics: Iterable[str] | None) -> dict[str, str]:
    """{topic: decoder key} for the requested topics (all supported ones when None)."""
    if topics is None:
        out = {}
        for topic, msgtype in available.items():
            key = SUPPORTED_TYPES.get(normalize_msgtype(msgtype))
            if key is not None:
                out[topic] = key
            elif 'imu' in msgtype.lower():
                warnings.warn(
                    f'{bag.path}: skipping topic {topic!r} with the foreign IMU schema '
                    f'{msgtype!r} (only sensor_msgs/msg/Imu is read)',
                    UserWarning,
                    stacklevel=3,
                )
        return out
    if isinstance(topics, str):
        topics = [topics]
    out = {}
    for topic in topics:
        if topic not in available:
            listing = ', '.join(f'{t} ({m})' for t, m in available.items()) or '(the bag is empty)'
            raise BagReadError(f'{bag.path}: topic {topic!r} not found; topics: {listing}')
        key = SUPPORTED_TYPES.get(normalize_msgtype(available[topic]))
        if key is None:
            raise BagReadError(f'{bag.path}: {_type_error(topic, available[topic])}')
        out[topic] = key
    return out


def _iter_parts(
    bag: _Bag,
    indexes: list[_McapIndex] | None,
    wanted: dict[str, str],
    fast: bool,
    verify_crc: bool,
    batch: int,
    accs: dict[str, _Acc] | None = None,
) -> Iterator[tuple[int | None, dict[str, _Part]]]:
    """Yield (start time of the next chunk or None, {topic: part}) in file order.

    The first element bounds the log times still to come (MCAP: chunks sorted by start
    time) so a streaming consumer may emit everything earlier; None means "unknown yet".
    """
    if fast and indexes is not None:
        for file_no, ix in enumerate(indexes):
            keys = {t: _mcap_topic_channels(ix, t) for t in wanted if ix.channel_ids(t)}
            if not keys:
                continue
            for pos, parts in _mcap_parts(ix, keys, verify_crc, file_no << 20, accs):
                # split rosbag2 files follow each other in time: a file's end is a bound
                nxt = ix.chunks[pos + 1].start_time if pos + 1 < len(ix.chunks) else None
                yield nxt, parts
        return
    if indexes is not None:
        for ix in indexes:  # schema-name checks also on the generic path
            for t in wanted:
                if ix.channel_ids(t):
                    _mcap_topic_channels(ix, t)
    for parts in _rosbags_parts(bag, wanted, fast, batch):
        yield None, parts


def read_bag(
    path: str | os.PathLike[str],
    topics: Iterable[str] | str | None = None,
    *,
    fast: bool = True,
    verify_crc: bool = True,
) -> BagContents:
    """Read the supported topics of a bag into arrays.

    Parameters
    ----------
    path : a bare ``.mcap`` file, a rosbag2 directory (``metadata.yaml``, MCAP or sqlite3
        storage) or a ROS 1 ``.bag`` file.
    topics : topics to read; None reads every topic of a supported type (others are listed
        in ``BagContents.topics`` only).
    fast : use the vectorised decoders (default). ``False`` deserialises every message with
        the rosbags typestore; the results are identical, only slower.
    verify_crc : check the CRC-32 of each MCAP chunk when the writer stored one.

    Returns
    -------
    BagContents
        ``imu`` / ``temperature`` / ``magnetic_field`` / ``vector3`` dicts keyed by topic
        (TwistStamped and Odometry angular rates go to ``vector3``), arrays in log-time
        order, header stamps in int64 ns; ``topics`` lists every topic with its type.

    Raises
    ------
    BagReadError
        Missing, empty, truncated or corrupt bag; a path that is not a bag; a requested topic
        that does not exist (the message lists those that do) or has an unsupported type.
    """
    try:
        bag = _classify(path)
        indexes = _mcap_indexes(bag)
        available = _topics_of(bag, indexes)
        wanted = _select(bag, available, topics)
        collected: dict[str, list[_Part]] = {t: [] for t in wanted}
        accs: dict[str, _Acc] | None = None
        if fast and indexes is not None:
            accs = {}
            for topic, key in wanted.items():
                hint = sum(
                    ix.counts.get(cid, 0) for ix in indexes for cid in ix.channel_ids(topic)
                )
                # a capacity hint only; a corrupt Statistics count must not allocate much
                cap = sum(c.uncompressed_size for ix in indexes for c in ix.chunks) // 40
                accs[topic] = _Acc(key, min(hint, cap))
        for _bound, parts in _iter_parts(bag, indexes, wanted, fast, verify_crc, 1 << 16, accs):
            for topic, part in parts.items():
                collected[topic].append(part)
        if accs is not None:
            collected = {t: [a.part()] for t, a in accs.items()}
        out = BagContents(topics=dict(available))
        for topic, key in wanted.items():
            part = _Part.concat(collected[topic], key).sorted()
            getattr(out, _FIELD[key])[topic] = _assemble(key, part)
        return out
    except FogDriftError:
        raise
    except Exception as err:
        raise _wrap(path, err) from err


def iter_imu_chunks(
    path: str | os.PathLike[str],
    topic: str,
    chunk_size: int = 65536,
    *,
    fast: bool = True,
    verify_crc: bool = True,
) -> Iterator[ImuArrays]:
    """Stream an Imu topic in pieces of ``chunk_size`` messages (the last one shorter), in
    log-time order.

    Memory stays bounded by one MCAP chunk plus the messages whose log time overlaps the
    next chunk's range (MCAP chunks are visited in start-time order; a message is emitted
    once no later chunk can hold an earlier one). Other formats are streamed through
    rosbags in batches. Concatenating the pieces gives exactly ``read_bag(path,
    [topic]).imu[topic]``.

    Raises
    ------
    BagReadError
        As :func:`read_bag`, and if ``topic`` is not a ``sensor_msgs/Imu`` topic.
    """
    if int(chunk_size) < 1:
        raise BagReadError(f'chunk_size must be >= 1, got {chunk_size}')
    chunk_size = int(chunk_size)
    try:
        bag = _classify(path)
        indexes = _mcap_indexes(bag)
        available = _topics_of(bag, indexes)
        wanted = _select(bag, available, [topic])
        if wanted[topic] != 'imu':
            raise BagReadError(
                f'{bag.path}: topic {topic!r} is {available[topic]}, not sensor_msgs/msg/Imu'
            )
        mcap_fast = fast and indexes is not None
        pending: list[_Part] = []  # decoded, not yet known to be in final order
        out: list[_Part] = []  # in final order, waiting to fill a piece of chunk_size
        out_n = 0
        frame_id: str | None = None

        def pieces(final: bool) -> Iterator[ImuArrays]:
            nonlocal out, out_n
            while out_n >= chunk_size or (final and out_n):
                merged = _Part.concat(out, 'imu')
                k = min(chunk_size, merged.n)
                piece = merged.take(slice(0, k))
                rest = merged.take(slice(k, None)).detached()
                out, out_n = ([rest] if rest.n else []), rest.n
                piece.frame_id = frame_id or ''
                yield _assemble('imu', piece)  # type: ignore[misc]

        for bound, parts in _iter_parts(bag, indexes, wanted, fast, verify_crc, chunk_size):
            if topic in parts and parts[topic].n:
                pending.append(parts[topic])
            if not pending:
                continue
            if not mcap_fast:  # rosbags yields in log-time order already
                ready, pending = _Part.concat(pending, 'imu'), []
            else:
                merged = _Part.concat(pending, 'imu').sorted()
                if bound is None:
                    ready, pending = merged, []
                else:
                    cut = int(np.searchsorted(merged.log_time_ns, bound, side='left'))
                    ready = merged.take(slice(0, cut))
                    pending = [merged.take(slice(cut, None))] if cut < merged.n else []
            if ready.n:
                if frame_id is None:
                    frame_id = ready.frame_id
                out.append(ready)
                out_n += ready.n
                yield from pieces(final=False)
        if pending:  # the topic's last chunk was followed by chunks of other channels
            rest = _Part.concat(pending, 'imu').sorted()
            if frame_id is None:
                frame_id = rest.frame_id
            out.append(rest)
            out_n += rest.n
        yield from pieces(final=True)
    except FogDriftError:
        raise
    except Exception as err:
        raise _wrap(path, err) from err
