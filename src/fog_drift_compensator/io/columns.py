"""Column reads of long Imu records: stamps, angular rate and (optionally) acceleration only.

``fogdc allan`` of an 8 h, 1 kHz bag needs 28.8 M rates, not 28.8 M full ``sensor_msgs/Imu``
messages (37 float64 each, 320 B per message once decoded). :func:`read_rate_columns`
streams the topic and writes only the wanted fields into arrays preallocated from the MCAP
summary's message count (grown by doubling when the count is unknown), one contiguous row
per axis, so that memory is 8 B per message for the stamps plus 24 B per message and
3-vector kept, and no decoded copy of the whole record ever exists.

Two paths, same result (the tests compare them with ``io.reader.read_bag``):

- **MCAP columns**: a bare ``.mcap`` file or a rosbag2 directory with one uncompressed MCAP
  file, one channel for the topic, chunks that do not overlap in log time and messages in
  log-time order inside each chunk (what every recorder writes). Chunks are read,
  decompressed and CRC-checked in a read-ahead thread (``io.mcap_source._prefetch``); the
  CDR payloads of one size are viewed in place with the layout of ``io.cdr`` (a strided
  view over the decompressed chunk), checked (encapsulation, string length) and only the
  stamp and the wanted 3-vectors are copied out. A chunk whose payloads do not all fit one
  vectorised layout is decoded by ``io.cdr._decode_cdr`` (exactly as ``read_bag`` does).
- **any other bag** (sqlite3, ROS 1, overlapping chunks, several files): the columns are
  copied out of ``io.reader.iter_imu_chunks`` pieces (bounded by the piece size).

``geometry_msgs/Vector3Stamped`` (and the other rate types of ``read_bag``'s ``vector3``)
are read with ``read_bag``: they are 3 float64 per message already.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fog_drift_compensator.errors import BagReadError, FogDriftError
from fog_drift_compensator.io.bagkind import _classify
from fog_drift_compensator.io.cdr import (
    _CDR_LE,
    _cdr_deserializer,
    _cdr_layout,
    _decode_cdr,
    _gather,
)
from fog_drift_compensator.io.index import _open_mcap_index, _Unsupported
from fog_drift_compensator.io.mcap import _index_chunk, _load_chunk
from fog_drift_compensator.io.mcap_source import _mcap_topic_channels, _prefetch
from fog_drift_compensator.io.msgtypes import _ros2_name

__all__ = ['RateColumns', 'read_rate_columns']

#: Read-ahead threads (read, decompress, CRC) of the column path. The main thread only
#: copies three columns out of each chunk, so two threads keep both cores busy (measured on
#: 3.6 M messages, zstd, CRC on: 0.66 s with two, 1.09 s with one); FOGDC_READ_THREADS
#: overrides it as for the full reader.
_COLUMN_WORKERS = int(os.environ.get('FOGDC_READ_THREADS', max(1, min(2, os.cpu_count() or 1))))


@dataclass
class RateColumns:
    """Columns of one rate topic, in log-time order.

    Attributes
    ----------
    stamp_ns : (N,) int64 header stamps.
    rate : (3, N) float64, one contiguous row per axis (rad/s for Imu angular velocity);
        ``rate.T`` is the (N, 3) view the rest of the code takes.
    accel : (3, N) float64 linear acceleration (m/s²) when asked for and the topic is Imu,
        else None.
    kind : ``'imu'`` or the ``read_bag`` key of the vector type (``'vector3'`` ...).
    """

    stamp_ns: np.ndarray
    rate: np.ndarray
    accel: np.ndarray | None
    kind: str

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


class _Columns:
    """Preallocated output columns, grown by doubling when the count hint is short."""

    def __init__(self, capacity: int, accel: bool) -> None:
        self.n = 0
        self.cap = max(16, int(capacity))
        self.stamp = np.empty(self.cap, dtype=np.int64)
        self.rate = np.empty((3, self.cap))
        self.accel = np.empty((3, self.cap)) if accel else None

    def reserve(self, k: int) -> slice:
        if self.n + k > self.cap:
            cap = max(2 * self.cap, self.n + k)
            stamp = np.empty(cap, dtype=np.int64)
            stamp[:self.n] = self.stamp[:self.n]
            rate = np.empty((3, cap))
            rate[:, :self.n] = self.rate[:, :self.n]
            if self.accel is not None:
                accel = np.empty((3, cap))
                accel[:, :self.n] = self.accel[:, :self.n]
                self.accel = accel
            self.stamp, self.rate, self.cap = stamp, rate, cap
        sl = slice(self.n, self.n + k)
        self.n += k
        return sl

    def finish(self) -> RateColumns:
        n = self.n
        if n < self.cap:  # shrink in place when the hint was generous (no copy when exact)
            self.stamp = self.stamp[:n].copy() if n < self.cap // 2 else self.stamp[:n]
            self.rate = (np.ascontiguousarray(self.rate[:, :n]) if n < self.cap // 2
                         else self.rate[:, :n])
            if self.accel is not None:
                self.accel = (np.ascontiguousarray(self.accel[:, :n]) if n < self.cap // 2
                              else self.accel[:, :n])
        return RateColumns(self.stamp, self.rate, self.accel, 'imu')


def _fast_chunk(buf: np.ndarray, offs: np.ndarray, lens: np.ndarray, cols: _Columns,
                deser) -> None:
    """Append one chunk's Imu payloads (in order) to ``cols``."""
    k = int(offs.shape[0])
    if k == 0:
        return
    sl = cols.reserve(k)
    size = int(lens[0])
    layout = None
    if bool(np.all(lens == size)):
        layout = _cdr_layout(buf, int(offs[0]), size, 'imu')
    if layout is not None:
        recs = _gather(buf, offs, layout.dtype)
        ok = bool(np.all(recs['encap'] == _CDR_LE))
        for fname, expect in layout.strlens:
            ok = ok and bool(np.all(recs[fname] == expect))
        if ok:
            np.multiply(recs['sec'], 1_000_000_000, out=cols.stamp[sl], dtype=np.int64)
            cols.stamp[sl] += recs['nanosec']
            cols.rate[:, sl] = recs['angular_velocity'].T
            if cols.accel is not None:
                cols.accel[:, sl] = recs['linear_acceleration'].T
            return
    stamp, values, _frame = _decode_cdr(buf, offs, lens, 'imu', deser)
    cols.stamp[sl] = stamp
    cols.rate[:, sl] = values['angular_velocity'].T
    if cols.accel is not None:
        cols.accel[:, sl] = values['linear_acceleration'].T


def _mcap_columns(path: Path, topic: str, accel: bool, verify_crc: bool) -> RateColumns | None:
    """The MCAP column path, or None when its conditions (module docstring) do not hold."""
    bag = _classify(path)
    if not bag.mcap_files or len(bag.mcap_files) != 1:
        return None
    try:
        ix = _open_mcap_index(bag.mcap_files[0])
    except _Unsupported:
        return None
    cids = ix.channel_ids(topic)
    if len(cids) != 1:
        return None
    key, _ = _mcap_topic_channels(ix, topic)
    if key != 'imu':
        return None
    cid = cids[0]
    todo = [c for c in ix.chunks if cid in c.mi_offsets or not c.mi_offsets]
    for a, b in zip(todo, todo[1:], strict=False):
        if b.start_time < a.end_time:  # overlapping chunks: needs the general re-sort
            return None
    hint = ix.counts.get(cid, 0)
    cap = sum(c.uncompressed_size for c in todo) // 40  # a corrupt count must not allocate much
    cols = _Columns(min(hint, cap) if hint else cap // 8, accel)
    deser = _cdr_deserializer(_ros2_name('imu'))
    fd = os.open(ix.path, os.O_RDONLY)
    try:
        def load(chunk):
            blob, records = _load_chunk(fd, ix.path, chunk, verify_crc)
            return _index_chunk(ix.path, chunk, blob, records, [cid])

        last_t = None
        for read in _prefetch(load, todo, depth=4, workers=_COLUMN_WORKERS):
            offs, lens, logt = read.per_channel.get(cid, (None, None, None))
            if offs is None or offs.shape[0] == 0:
                continue
            in_order = (bool(np.all(logt[1:] >= logt[:-1]))
                        and bool(np.all(offs[1:] > offs[:-1]))
                        and (last_t is None or int(logt[0]) >= last_t))
            if not in_order:  # messages out of log-time order: needs the general re-sort
                return None
            last_t = int(logt[-1])
            _fast_chunk(read.records, offs, lens, cols, deser)
    finally:
        os.close(fd)
    return cols.finish()


def _general_columns(path: Path, topic: str, accel: bool, verify_crc: bool) -> RateColumns:
    from fog_drift_compensator.io.index import message_count
    from fog_drift_compensator.io.reader import iter_imu_chunks

    cols = _Columns(message_count(path, topic) or (1 << 16), accel)
    for piece in iter_imu_chunks(path, topic, 1 << 16, verify_crc=verify_crc):
        sl = cols.reserve(len(piece))
        cols.stamp[sl] = piece.stamp_ns
        cols.rate[:, sl] = piece.angular_velocity.T
        if cols.accel is not None:
            cols.accel[:, sl] = piece.linear_acceleration.T
    return cols.finish()


def read_rate_columns(path: str | os.PathLike[str], topic: str, *, accel: bool = False,
                      verify_crc: bool = True) -> RateColumns:
    """Stamps and angular rate (and the Imu acceleration with ``accel``) of ``topic``.

    The topic is ``sensor_msgs/Imu`` or one of the vector types ``io.reader.read_bag``
    files under ``vector3`` (Vector3Stamped, TwistStamped, Odometry angular rate). Order,
    values and errors are those of ``read_bag(path, [topic])``.

    Raises
    ------
    BagReadError
        As ``read_bag``; also for a topic of a type that carries no angular rate.
    """
    from fog_drift_compensator.io.reader import _select, _topics_of, _wrap, read_bag

    try:
        bag = _classify(path)
        try:
            indexes = [_open_mcap_index(p) for p in bag.mcap_files] if bag.mcap_files else None
        except _Unsupported:
            indexes = None
        available = _topics_of(bag, indexes)
        key = _select(bag, available, [topic])[topic]
        if key == 'imu':
            cols = _mcap_columns(Path(path), topic, accel, verify_crc)
            return cols if cols is not None else _general_columns(Path(path), topic, accel,
                                                                  verify_crc)
        contents = read_bag(path, [topic], verify_crc=verify_crc)
        if topic not in contents.vector3:
            raise BagReadError(f'{path}: topic {topic} ({available[topic]}) carries no '
                               'angular rate (need sensor_msgs/Imu or '
                               'geometry_msgs/Vector3Stamped)')
        arr = contents.vector3[topic]
        return RateColumns(arr.stamp_ns, np.ascontiguousarray(arr.xyz.T), None, key)
    except FogDriftError:
        raise
    except Exception as err:
        raise _wrap(path, err) from err

