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

Arrays of one topic are in log-time order (stable: ties keep file order). Every failure at
this boundary is a :class:`~fog_drift_compensator.errors.BagReadError`; library exceptions
are wrapped (``raise BagReadError(...) from err``).
"""

from __future__ import annotations

import os
import struct
import warnings
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fog_drift_compensator.errors import BagReadError, FogDriftError
from fog_drift_compensator.io.types import BagContents, ImuArrays, ScalarArrays, Vector3Arrays

__all__ = [
    'SUPPORTED_TYPES',
    'iter_imu_chunks',
    'list_topics',
    'normalize_msgtype',
    'read_bag',
    'read_metadata',
]

# --------------------------------------------------------------------------------------------
# Message types and their CDR layouts
# --------------------------------------------------------------------------------------------

#: ROS 2 type name -> decoder key.
SUPPORTED_TYPES: dict[str, str] = {
    'sensor_msgs/msg/Imu': 'imu',
    'sensor_msgs/msg/Temperature': 'temperature',
    'sensor_msgs/msg/MagneticField': 'magnetic_field',
    'geometry_msgs/msg/Vector3Stamped': 'vector3',
    'geometry_msgs/msg/TwistStamped': 'twist',
    'nav_msgs/msg/Odometry': 'odometry',
}

#: Body of each message after ``std_msgs/Header`` (stamp + frame_id): (kind, name, n) with
#: kind 'f8' (n float64, aligned to 8) or 'str' (a CDR string: uint32 length incl. NUL).
_SPECS: dict[str, tuple[tuple[str, str, int], ...]] = {
    'imu': (
        ('f8', 'orientation', 4),
        ('f8', 'orientation_covariance', 9),
        ('f8', 'angular_velocity', 3),
        ('f8', 'angular_velocity_covariance', 9),
        ('f8', 'linear_acceleration', 3),
        ('f8', 'linear_acceleration_covariance', 9),
    ),
    'temperature': (('f8', 'temperature', 1), ('f8', 'variance', 1)),
    'magnetic_field': (('f8', 'magnetic_field', 3), ('f8', 'magnetic_field_covariance', 9)),
    'vector3': (('f8', 'vector', 3),),
    'twist': (('f8', 'linear', 3), ('f8', 'angular', 3)),
    'odometry': (
        ('str', 'child_frame_id', 0),
        ('f8', 'position', 3),
        ('f8', 'orientation', 4),
        ('f8', 'pose_covariance', 36),
        ('f8', 'linear', 3),
        ('f8', 'angular', 3),
        ('f8', 'twist_covariance', 36),
    ),
}


def _xyz(v: Any) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


#: The same fields taken from a deserialised message object (generic path).
_GETTERS: dict[str, dict[str, Callable[[Any], Any]]] = {
    'imu': {
        'orientation': lambda m: (
            m.orientation.x,
            m.orientation.y,
            m.orientation.z,
            m.orientation.w,
        ),
        'orientation_covariance': lambda m: m.orientation_covariance,
        'angular_velocity': lambda m: _xyz(m.angular_velocity),
        'angular_velocity_covariance': lambda m: m.angular_velocity_covariance,
        'linear_acceleration': lambda m: _xyz(m.linear_acceleration),
        'linear_acceleration_covariance': lambda m: m.linear_acceleration_covariance,
    },
    'temperature': {
        'temperature': lambda m: (m.temperature,),
        'variance': lambda m: (m.variance,),
    },
    'magnetic_field': {
        'magnetic_field': lambda m: _xyz(m.magnetic_field),
        'magnetic_field_covariance': lambda m: m.magnetic_field_covariance,
    },
    'vector3': {'vector': lambda m: _xyz(m.vector)},
    'twist': {
        'linear': lambda m: _xyz(m.twist.linear),
        'angular': lambda m: _xyz(m.twist.angular),
    },
    'odometry': {
        'position': lambda m: _xyz(m.pose.pose.position),
        'orientation': lambda m: (
            m.pose.pose.orientation.x,
            m.pose.pose.orientation.y,
            m.pose.pose.orientation.z,
            m.pose.pose.orientation.w,
        ),
        'pose_covariance': lambda m: m.pose.covariance,
        'linear': lambda m: _xyz(m.twist.twist.linear),
        'angular': lambda m: _xyz(m.twist.twist.angular),
        'twist_covariance': lambda m: m.twist.covariance,
    },
}

_F8_COUNTS: dict[str, dict[str, int]] = {
    key: {name: n for kind, name, n in spec if kind == 'f8'} for key, spec in _SPECS.items()
}


def normalize_msgtype(msgtype: str) -> str:
    """Return the ROS 2 spelling ``pkg/msg/Name`` of a ROS 1 or ROS 2 type name.

    ``sensor_msgs/Imu`` (ROS 1, some MCAP writers) and ``sensor_msgs/msg/Imu`` both give
    ``sensor_msgs/msg/Imu``.
    """
    parts = msgtype.strip().replace('::', '/').split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return '/'.join(parts)


def _supported_list() -> str:
    return ', '.join(SUPPORTED_TYPES)


def _type_error(topic: str, msgtype: str) -> BagReadError:
    name = normalize_msgtype(msgtype)
    if 'imu' in name.lower():
        msg = (
            f'topic {topic!r} has the foreign IMU schema {msgtype!r}; only '
            f'sensor_msgs/msg/Imu (ROS 1 sensor_msgs/Imu) is understood — convert it or pick '
            f'another topic'
        )
    else:
        msg = (
            f'topic {topic!r} has the unsupported message type {msgtype!r}; supported: '
            f'{_supported_list()}'
        )
    return BagReadError(msg)


# --------------------------------------------------------------------------------------------
# Decoded parts: dicts of arrays for one batch of messages of one topic
# --------------------------------------------------------------------------------------------


@dataclass
class _Part:
    """Decoded messages of one topic from one chunk/batch (not yet in log-time order)."""

    n: int
    stamp_ns: np.ndarray
    log_time_ns: np.ndarray
    seq: np.ndarray  # file-order key, for a stable sort on log time
    values: dict[str, np.ndarray]  # field name -> (n, k) float64
    frame_id: str = ''

    @staticmethod
    def concat(parts: list[_Part], key: str) -> _Part:
        if not parts:
            return _empty_part(key)
        if len(parts) == 1:
            return parts[0]
        first = (
            min((p for p in parts if p.n), key=lambda p: (int(p.log_time_ns[0]), int(p.seq[0])))
            if any(p.n for p in parts)
            else parts[0]
        )
        return _Part(
            n=sum(p.n for p in parts),
            stamp_ns=np.concatenate([p.stamp_ns for p in parts]),
            log_time_ns=np.concatenate([p.log_time_ns for p in parts]),
            seq=np.concatenate([p.seq for p in parts]),
            values={k: np.concatenate([p.values[k] for p in parts]) for k in parts[0].values},
            frame_id=first.frame_id,
        )

    def sorted(self) -> _Part:
        """Log-time order; ties keep file order (``seq``)."""
        if self.n < 2:
            return self
        lt, sq = self.log_time_ns, self.seq
        if bool(np.all((lt[1:] > lt[:-1]) | ((lt[1:] == lt[:-1]) & (sq[1:] > sq[:-1])))):
            order = None
        else:
            order = np.lexsort((sq, lt))
        if order is None:
            return self
        frame_id = self.frame_id
        return _Part(
            self.n,
            self.stamp_ns[order],
            lt[order],
            sq[order],
            {k: v[order] for k, v in self.values.items()},
            frame_id,
        )

    def take(self, sel: np.ndarray | slice) -> _Part:
        stamp = self.stamp_ns[sel]
        return _Part(
            int(stamp.shape[0]),
            stamp,
            self.log_time_ns[sel],
            self.seq[sel],
            {k: v[sel] for k, v in self.values.items()},
            self.frame_id,
        )


def _empty_part(key: str) -> _Part:
    e = np.zeros(0, dtype=np.int64)
    return _Part(
        0, e, e.copy(), e.copy(), {k: np.zeros((0, n)) for k, n in _F8_COUNTS[key].items()}
    )


class _Acc:
    """Growable arrays of one topic that chunks are decoded into (no concatenation copy)."""

    def __init__(self, key: str, capacity: int) -> None:
        self.key = key
        self.n = 0
        self.frame_id = ''
        self._first: tuple[int, int] | None = None
        self._alloc(max(int(capacity), 16))

    def _alloc(self, cap: int) -> None:
        old = getattr(self, 'stamp', None)
        stamp = np.empty(cap, dtype=np.int64)
        log = np.empty(cap, dtype=np.int64)
        seq = np.empty(cap, dtype=np.int64)
        values = {k: np.empty((cap, m)) for k, m in _F8_COUNTS[self.key].items()}
        if old is not None and self.n:
            n = self.n
            stamp[:n], log[:n], seq[:n] = self.stamp[:n], self.log[:n], self.seq[:n]
            for k in values:
                values[k][:n] = self.values[k][:n]
        self.stamp, self.log, self.seq, self.values = stamp, log, seq, values
        self.cap = cap

    def reserve(self, m: int) -> int:
        """Room for ``m`` more messages; returns the start index."""
        if self.n + m > self.cap:
            self._alloc(max(2 * self.cap, self.n + m))
        start = self.n
        self.n += m
        return start

    def note_frame(self, frame_id: str, log_time: int, seq: int) -> None:
        if self._first is None or (log_time, seq) < self._first:
            self._first = (log_time, seq)
            self.frame_id = frame_id

    def part(self) -> _Part:
        n = self.n
        return _Part(
            n,
            self.stamp[:n],
            self.log[:n],
            self.seq[:n],
            {k: v[:n] for k, v in self.values.items()},
            self.frame_id,
        )


# --------------------------------------------------------------------------------------------
# Vectorised CDR decoding
# --------------------------------------------------------------------------------------------

_CDR_LE = 0x0001  # encapsulation (representation) id, big-endian on the wire: 00 01


@dataclass(frozen=True)
class _Layout:
    size: int  # payload size (bytes, incl. the 4-byte encapsulation header) of this group
    dtype: np.dtype
    strlens: tuple[tuple[str, int], ...]  # (field name of a string length, expected value)
    frame_range: tuple[int, int]  # frame_id bytes (without NUL) relative to payload start


def _cdr_layout(
    buf: np.ndarray, off: int, size: int, key: str, ros1: bool = False
) -> _Layout | None:
    """Layout of the payload at ``buf[off:off+size]`` (None if it does not parse).

    ROS 2 CDR: offsets follow the XCDR1 rule, a primitive of size s starts at a multiple of
    s counted from the first byte after the 4-byte encapsulation header; strings carry their
    NUL in the length. ROS 1: no encapsulation header, no alignment, ``Header`` starts with
    ``uint32 seq``, time is two ``uint32``, strings have no NUL.
    """
    base = 0 if ros1 else 4
    if ros1:
        names: list[str] = ['seq', 'sec', 'nanosec']
        formats: list[Any] = ['<u4', '<u4', '<u4']
        offsets: list[int] = [0, 4, 8]
        pos = 12
    else:
        names = ['encap', 'sec', 'nanosec']
        formats = ['>u2', '<i4', '<u4']
        offsets = [0, 4, 8]
        pos = 8  # after builtin_interfaces/Time (two 4-byte fields)
    nul = 0 if ros1 else 1
    strlens: list[tuple[str, int]] = []
    frame_range = (0, 0)
    tokens = (('str', 'frame_id', 0), *_SPECS[key])
    for kind, name, n in tokens:
        if kind == 'str':
            if not ros1:
                pos = (pos + 3) & ~3
            if base + pos + 4 > size:
                return None
            start = off + base + pos
            length = int(buf[start]) | int(buf[start + 1]) << 8
            length |= int(buf[start + 2]) << 16 | int(buf[start + 3]) << 24
            if length < nul or base + pos + 4 + length > size:
                return None
            fname = f'_len_{name}'
            names.append(fname)
            formats.append('<u4')
            offsets.append(base + pos)
            strlens.append((fname, length))
            if name == 'frame_id':
                frame_range = (base + pos + 4, base + pos + 4 + length - nul)
            pos += 4 + length
        else:
            if not ros1:
                pos = (pos + 7) & ~7
            names.append(name)
            formats.append(('<f8', (n,)))
            offsets.append(base + pos)
            pos += 8 * n
    if base + pos > size or (ros1 and base + pos != size):
        return None
    dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets, 'itemsize': size})
    return _Layout(size, dtype, tuple(strlens), frame_range)


def _gather(buf: np.ndarray, offs: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Records of ``dtype`` starting at byte offsets ``offs`` of ``buf`` (a copy or a view)."""
    n = int(offs.shape[0])
    size = dtype.itemsize
    if n == 0:
        return np.zeros(0, dtype=dtype)
    if n > 1:
        step = offs[1:] - offs[:-1]
        d0 = int(step[0])
        if d0 >= size and bool(np.all(step == d0)):
            # regular spacing (one channel per chunk, or a regular interleave): a strided view
            return np.ndarray((n,), dtype=dtype, buffer=buf, offset=int(offs[0]), strides=(d0,))
    # general case: a view with a record starting at every byte, then one fancy-index copy
    every = np.ndarray((buf.shape[0] - size + 1,), dtype=dtype, buffer=buf, strides=(1,))
    return every[offs]


def _decode_cdr(
    buf: np.ndarray,
    offs: np.ndarray,
    lens: np.ndarray,
    key: str,
    generic: Callable[[bytes], Any],
    out: tuple[np.ndarray, dict[str, np.ndarray]] | None = None,
    ros1: bool = False,
) -> tuple[np.ndarray, dict[str, np.ndarray], str]:
    """Decode N CDR payloads ``buf[offs[i]:offs[i]+lens[i]]`` of message kind ``key``.

    Returns (stamp_ns (N,) int64, {field: (N, k) float64}, frame_id of the first message),
    written into ``out`` (preallocated views) when given. Payloads that fit no vectorised
    group are deserialised one by one with ``generic``.
    """
    n = int(offs.shape[0])
    counts = _F8_COUNTS[key]
    if out is None:
        stamp = np.empty(n, dtype=np.int64)
        values = {name: np.empty((n, k)) for name, k in counts.items()}
    else:
        stamp, values = out
    frame_id = ''
    if n == 0:
        return stamp, values, frame_id
    done = np.zeros(n, dtype=bool)
    first_len = int(lens[0])
    sizes = [first_len] if bool(np.all(lens == first_len)) else np.unique(lens).tolist()
    for size in sizes:
        idx = None if len(sizes) == 1 else np.flatnonzero(lens == size)
        goffs = offs if idx is None else offs[idx]
        layout = _cdr_layout(buf, int(goffs[0]), int(size), key, ros1)
        if layout is None:
            continue
        recs = _gather(buf, goffs, layout.dtype)
        ok = np.ones(recs.shape[0], dtype=bool) if ros1 else recs['encap'] == _CDR_LE
        for fname, expect in layout.strlens:
            ok &= recs[fname] == expect
        if not bool(ok.all()):
            sel = np.flatnonzero(ok)
            recs = recs[sel]
            idx = sel if idx is None else idx[sel]
        target: Any = slice(None) if idx is None else idx
        stamp[target] = recs['sec'].astype(np.int64) * 1_000_000_000 + recs['nanosec']
        for name, k in counts.items():
            values[name][target] = recs[name].reshape(-1, k)
        done[target] = True
    if done[0]:
        a, b = _cdr_layout(buf, int(offs[0]), int(lens[0]), key, ros1).frame_range  # type: ignore
        frame_id = bytes(buf[int(offs[0]) + a : int(offs[0]) + b]).decode('utf-8', 'replace')
    if not bool(done.all()):
        getters = _GETTERS[key]
        for i in np.flatnonzero(~done).tolist():
            o, ln = int(offs[i]), int(lens[i])
            msg = generic(bytes(buf[o : o + ln]))
            stamp[i] = _stamp_of(msg)
            for name, k in counts.items():
                values[name][i] = np.asarray(getters[name](msg), dtype=np.float64).reshape(k)
            if i == 0:
                frame_id = msg.header.frame_id
    return stamp, values, frame_id


def _stamp_of(msg: Any) -> int:
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec if hasattr(st, 'nanosec') else st.nsec)


def _part_from_msgs(key: str, msgs: list[Any], log_times: list[int], seq0: int) -> _Part:
    """Generic path: a part from deserialised message objects."""
    n = len(msgs)
    getters = _GETTERS[key]
    values = {
        name: np.array([getters[name](m) for m in msgs], dtype=np.float64).reshape(n, k)
        for name, k in _F8_COUNTS[key].items()
    }
    return _Part(
        n=n,
        stamp_ns=np.array([_stamp_of(m) for m in msgs], dtype=np.int64),
        log_time_ns=np.array(log_times, dtype=np.int64),
        seq=np.arange(seq0, seq0 + n, dtype=np.int64),
        values=values,
        frame_id=msgs[0].header.frame_id if msgs else '',
    )


_TYPESTORE: Any = None


def _cdr_deserializer(msgtype: str) -> Callable[[bytes], Any]:
    """Per-message CDR deserialiser (rosbags typestore; the definitions of the supported
    types are the same in every ROS 2 distro). The typestore (~0.3 s to build) is only
    created when a message actually needs it."""

    def deserialize(raw: bytes) -> Any:
        global _TYPESTORE
        if _TYPESTORE is None:
            from rosbags.typesys import Stores, get_typestore

            _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
        return _TYPESTORE.deserialize_cdr(raw, msgtype)

    return deserialize


# --------------------------------------------------------------------------------------------
# MCAP: summary, chunks, message indexes
# --------------------------------------------------------------------------------------------

_MAGIC = b'\x89MCAP0\r\n'
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_METADATA = 0x06, 0x07, 0x08, 0x0C
_MSG_HEADER = 31  # opcode u8, length u64, channel u16, sequence u32, log_time u64, publish u64
_MSG_HDR_DTYPE = np.dtype(
    {
        'names': ['op', 'rlen', 'channel', 'log_time'],
        'formats': ['u1', '<u8', '<u2', '<u8'],
        'offsets': [0, 1, 9, 15],
        'itemsize': _MSG_HEADER,
    }
)
_MI_DTYPE = np.dtype([('log_time', '<u8'), ('offset', '<u8')])


#: Threads that read, decompress and CRC-check MCAP chunks ahead of the decoder (0: inline).
#: One is best on 2 cores (measured: 2 threads contend with the decoding main thread).
_WORKERS = int(os.environ.get('FOGDC_READ_THREADS', max(1, min(2, (os.cpu_count() or 2) - 1))))


#: Largest uncompressed chunk accepted (a corrupt size field must not allocate terabytes).
_MAX_CHUNK = 1 << 31


class _Unsupported(Exception):
    """The MCAP fast path does not apply: use the rosbags path instead."""


@dataclass
class _ChunkInfo:
    start_time: int
    end_time: int
    offset: int  # file offset of the chunk record
    length: int  # bytes of the chunk record (opcode + length + content)
    mi_offsets: dict[int, int]  # channel id -> file offset of its message index record
    mi_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


@dataclass
class _McapIndex:
    path: Path
    size: int
    schemas: dict[int, tuple[str, str]] = field(default_factory=dict)  # id -> (name, encoding)
    channels: dict[int, tuple[str, int, str]] = field(default_factory=dict)  # topic, schema, enc
    chunks: list[_ChunkInfo] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)  # channel id -> messages (Statistics)

    def topics(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for topic, schema_id, _enc in self.channels.values():
            name = self.schemas.get(schema_id, ('', ''))[0]
            out.setdefault(topic, name)
        return out

    def channel_ids(self, topic: str) -> list[int]:
        return [cid for cid, (t, _s, _e) in self.channels.items() if t == topic]


class _Cursor:
    """Little-endian field reader over bytes (raises _Corrupt-worthy IndexError/struct.error)."""

    __slots__ = ('data', 'pos', 'end')

    def __init__(self, data: bytes | memoryview, pos: int = 0, end: int | None = None) -> None:
        self.data = data
        self.pos = pos
        self.end = len(data) if end is None else end

    def _take(self, n: int) -> int:
        p = self.pos
        if p + n > self.end:
            raise BagReadError('record runs past its end (corrupt MCAP)')
        self.pos = p + n
        return p

    def u16(self) -> int:
        return struct.unpack_from('<H', self.data, self._take(2))[0]

    def u32(self) -> int:
        return struct.unpack_from('<I', self.data, self._take(4))[0]

    def u64(self) -> int:
        return struct.unpack_from('<Q', self.data, self._take(8))[0]

    def raw(self, n: int) -> bytes:
        p = self._take(n)
        return bytes(self.data[p : p + n])

    def string(self) -> str:
        return self.raw(self.u32()).decode('utf-8')

    def bytes_(self) -> bytes:
        return self.raw(self.u32())


def _open_mcap_index(path: Path) -> _McapIndex:
    """Read the summary of an MCAP file (footer -> summary section)."""
    size = path.stat().st_size
    with path.open('rb') as f:
        head = f.read(8)
        if head != _MAGIC:
            raise BagReadError(f'{path}: not an MCAP file (bad magic bytes)')
        if size < 8 + 29 + 8:
            raise BagReadError(f'{path}: truncated MCAP file ({size} bytes, no footer)')
        f.seek(size - 8 - 29)
        tail = f.read(8 + 29)
        if tail[-8:] != _MAGIC or tail[0] != _OP_FOOTER:
            raise BagReadError(
                f'{path}: truncated or corrupt MCAP file (no footer/end magic; an interrupted '
                f'recording? `mcap recover` can rebuild it)'
            )
        summary_start, _summary_offset_start, summary_crc = struct.unpack_from('<QQI', tail, 9)
        index = _McapIndex(path, size)
        if summary_start == 0:
            raise _Unsupported('no summary section')
        footer_pos = size - 8 - 29
        if not 8 <= summary_start <= footer_pos:
            raise BagReadError(f'{path}: corrupt MCAP footer (summary offset out of range)')
        f.seek(summary_start)
        summary = f.read(footer_pos - summary_start)
        if summary_crc:
            # MCAP spec, Footer.summary_crc: CRC-32 of the summary (and summary offset)
            # sections plus the footer up to (excluding) the CRC field itself
            if zlib.crc32(tail[:1 + 8 + 8 + 8], zlib.crc32(summary)) != summary_crc:
                raise BagReadError(f'{path}: corrupt MCAP summary section (summary CRC '
                                   'mismatch)')
        metadata_offsets: list[int] = []
    pos = 0
    while pos < len(summary):
        if pos + 9 > len(summary):
            raise BagReadError(f'{path}: corrupt MCAP summary section')
        op = summary[pos]
        (rlen,) = struct.unpack_from('<Q', summary, pos + 1)
        c = _Cursor(summary, pos + 9, pos + 9 + rlen)
        if c.end > len(summary):
            raise BagReadError(f'{path}: corrupt MCAP summary section')
        if op == _OP_SCHEMA:
            sid = c.u16()
            name = c.string()
            enc = c.string()
            index.schemas[sid] = (name, enc)
        elif op == _OP_CHANNEL:
            cid = c.u16()
            sid = c.u16()
            topic = c.string()
            enc = c.string()
            index.channels[cid] = (topic, sid, enc)
        elif op == _OP_CHUNK_INDEX:
            t0, t1, off, length = c.u64(), c.u64(), c.u64(), c.u64()
            mlen = c.u32()
            mi: dict[int, int] = {}
            stop = c.pos + mlen
            while c.pos < stop:
                cid = c.u16()
                mi[cid] = c.u64()
            mi_length = c.u64()
            comp = c.string()
            csize, usize = c.u64(), c.u64()
            if off + length + mi_length > size or csize > length:
                raise BagReadError(f'{path}: corrupt MCAP chunk index (chunk beyond file end)')
            if usize > _MAX_CHUNK or (comp == '' and usize != csize):
                raise BagReadError(f'{path}: corrupt MCAP chunk index (implausible size)')
            index.chunks.append(_ChunkInfo(t0, t1, off, length, mi, mi_length, comp, csize, usize))
        elif op == 0x0D:  # metadata index: offset, length, name
            metadata_offsets.append(c.u64())
        elif op == 0x0B:  # statistics: message counts per channel (a capacity hint only)
            c.raw(8 + 2 + 4 * 4 + 8 + 8)
            blen = c.u32()
            stop = c.pos + blen
            while c.pos < stop:
                cid = c.u16()
                index.counts[cid] = c.u64()
        pos = c.end
    if not index.chunks and index.channels:
        # unchunked MCAP or summary without chunk indexes: let rosbags scan it
        raise _Unsupported('no chunk indexes')
    index.chunks.sort(key=lambda ch: (ch.start_time, ch.offset))
    if metadata_offsets:
        with path.open('rb') as f:
            for off in metadata_offsets:
                f.seek(off)
                hdr = f.read(9)
                if len(hdr) < 9 or hdr[0] != _OP_METADATA:
                    continue
                (rlen,) = struct.unpack_from('<Q', hdr, 1)
                c = _Cursor(f.read(rlen))
                name = c.string()
                blen = c.u32()
                stop = c.pos + blen
                entries: dict[str, str] = {}
                while c.pos < stop:
                    k = c.string()
                    entries[k] = c.string()
                index.metadata[name] = entries
    return index


def _decompress(chunk: _ChunkInfo, data: memoryview, path: Path) -> np.ndarray:
    comp = chunk.compression
    if comp == '':
        out: bytes | memoryview = data
    elif comp == 'zstd':
        import zstandard

        out = zstandard.ZstdDecompressor().decompress(
            data, max_output_size=chunk.uncompressed_size
        )
    elif comp == 'lz4':
        import lz4.frame

        out = lz4.frame.decompress(bytes(data))
    else:
        raise BagReadError(f'{path}: unsupported MCAP chunk compression {comp!r}')
    if len(out) != chunk.uncompressed_size:
        raise BagReadError(f'{path}: corrupt MCAP chunk at byte {chunk.offset} (size mismatch)')
    return np.frombuffer(out, dtype=np.uint8)


@dataclass
class _ChunkRead:
    records: np.ndarray  # uncompressed chunk records, uint8
    per_channel: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]  # offs, lens, log_time


def _load_chunk(
    fd: int, path: Path, chunk: _ChunkInfo, verify_crc: bool
) -> tuple[bytes, np.ndarray]:
    """Read (``os.pread``, thread-safe), decompress and CRC-check one chunk.

    Runs in worker threads: zstandard, lz4 and zlib release the GIL on large buffers, so
    chunks are decompressed in parallel with the decoding of earlier ones.
    """
    blob = os.pread(fd, chunk.length + chunk.mi_length, chunk.offset)
    if len(blob) != chunk.length + chunk.mi_length or blob[0] != _OP_CHUNK:
        raise BagReadError(f'{path}: corrupt MCAP (no chunk record at byte {chunk.offset})')
    view = memoryview(blob)
    c = _Cursor(view, 9, chunk.length)
    c.u64()
    c.u64()
    usize = c.u64()
    crc = c.u32()
    comp = c.string()
    clen = c.u64()
    p = c._take(clen)
    if usize != chunk.uncompressed_size or comp != chunk.compression:
        raise BagReadError(f'{path}: corrupt MCAP chunk at byte {chunk.offset} (header mismatch)')
    try:
        records = _decompress(chunk, view[p : p + clen], path)
    except BagReadError:
        raise
    except Exception as err:
        raise BagReadError(
            f'{path}: corrupt MCAP chunk at byte {chunk.offset} ({chunk.compression}: {err})'
        ) from err
    if verify_crc and crc and zlib.crc32(records) != crc:
        raise BagReadError(f'{path}: corrupt MCAP chunk at byte {chunk.offset} (CRC mismatch)')
    return blob, records


def _index_chunk(
    path: Path, chunk: _ChunkInfo, blob: bytes, records: np.ndarray, wanted: Iterable[int]
) -> _ChunkRead:
    """Locate the message records of the wanted channels (message indexes when present)."""
    view = memoryview(blob)
    per: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    wanted = list(wanted)
    if all(cid in chunk.mi_offsets for cid in wanted) and chunk.mi_offsets:
        for cid in wanted:
            rel = chunk.mi_offsets[cid] - chunk.offset
            if not chunk.length <= rel < len(blob) - 15 or blob[rel] != _OP_MESSAGE_INDEX:
                raise BagReadError(f'{path}: corrupt MCAP message index of chunk {chunk.offset}')
            mc = _Cursor(view, rel + 9)
            if mc.u16() != cid:
                raise BagReadError(f'{path}: corrupt MCAP message index of chunk {chunk.offset}')
            alen = mc.u32()
            start = mc._take(alen)
            entries = np.frombuffer(blob, dtype=_MI_DTYPE, count=alen // 16, offset=start)
            offs = entries['offset'].astype(np.int64)
            per[cid] = _locate(records, offs, cid, path, chunk)
    elif wanted:
        offs_all, chans = _walk_chunk(records, path, chunk)
        for cid in wanted:
            per[cid] = _locate(records, offs_all[chans == cid], cid, path, chunk)
    return _ChunkRead(records, per)


def _locate(
    records: np.ndarray, offs: np.ndarray, cid: int, path: Path, chunk: _ChunkInfo
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check message records at ``offs``; return payload offsets, lengths, log times."""
    if offs.shape[0] == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e, e
    usize = records.shape[0]
    if int(offs.min()) < 0 or int(offs.max()) + _MSG_HEADER > usize:
        raise BagReadError(f'{path}: corrupt MCAP message index of chunk {chunk.offset}')
    hdr = _gather(records, offs, _MSG_HDR_DTYPE)
    rlen = hdr['rlen'].astype(np.int64)
    if (
        not bool(np.all(hdr['op'] == _OP_MESSAGE))
        or not bool(np.all(hdr['channel'] == cid))
        or bool(np.any(rlen < _MSG_HEADER - 9))
        or bool(np.any(offs + 9 + rlen > usize))
    ):
        raise BagReadError(f'{path}: corrupt MCAP chunk at byte {chunk.offset} (bad message)')
    return offs + _MSG_HEADER, rlen - (_MSG_HEADER - 9), hdr['log_time'].astype(np.int64)


def _walk_chunk(records: np.ndarray, path: Path, chunk: _ChunkInfo) -> tuple[np.ndarray, ...]:
    """Offsets and channel ids of the message records of a chunk without message indexes."""
    data = records.tobytes()
    n = len(data)
    pos = 0
    offs: list[int] = []
    chans: list[int] = []
    unpack = struct.unpack_from
    while pos < n:
        if pos + 9 > n:
            raise BagReadError(f'{path}: corrupt MCAP chunk at byte {chunk.offset}')
        op = data[pos]
        (rlen,) = unpack('<Q', data, pos + 1)
        if op == _OP_MESSAGE and pos + 11 <= n:
            offs.append(pos)
            chans.append(unpack('<H', data, pos + 9)[0])
        pos += 9 + rlen
    if pos != n:
        raise BagReadError(f'{path}: corrupt MCAP chunk at byte {chunk.offset}')
    return np.array(offs, dtype=np.int64), np.array(chans, dtype=np.int64)


def _mcap_topic_channels(index: _McapIndex, topic: str) -> tuple[str, list[int]]:
    """Decoder key and channel ids of a topic (checks schema name and message encoding)."""
    cids = index.channel_ids(topic)
    names = {index.schemas.get(index.channels[c][1], ('', ''))[0] for c in cids}
    encs = {index.channels[c][2] for c in cids}
    if len(names) != 1:
        raise BagReadError(f'{index.path}: topic {topic!r} has several types {sorted(names)}')
    name = names.pop()
    key = SUPPORTED_TYPES.get(normalize_msgtype(name))
    if key is None:
        raise _type_error(topic, name)
    if encs != {'cdr'}:
        raise BagReadError(
            f'{index.path}: topic {topic!r} ({name}) uses message encoding '
            f'{", ".join(sorted(encs))!r}; only ROS 2 CDR is supported in MCAP'
        )
    return key, cids


def _prefetch(
    fn: Callable[[Any], Any], items: list[Any], depth: int, workers: int = 2
) -> Iterator[Any]:
    """``fn(item)`` for each item, computed ``depth`` ahead in two worker threads."""
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    if not items:
        return
    if workers < 1:
        yield from map(fn, items)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures: deque[Any] = deque()
        nxt = 0
        try:
            while nxt < len(items) and len(futures) < depth:
                futures.append(pool.submit(fn, items[nxt]))
                nxt += 1
            while futures:
                result = futures.popleft().result()
                if nxt < len(items):
                    futures.append(pool.submit(fn, items[nxt]))
                    nxt += 1
                yield result
        finally:
            for fut in futures:
                fut.cancel()


def _mcap_parts(
    index: _McapIndex,
    keys: dict[str, tuple[str, list[int]]],
    verify_crc: bool,
    seq_base: int,
    accs: dict[str, _Acc] | None = None,
) -> Iterator[tuple[int, dict[str, _Part]]]:
    """Decode the chunks holding a wanted channel, in chunk start-time order.

    Yields (chunk position, {topic: part}); with ``accs`` the messages are decoded into
    those accumulators instead and the dict is empty.
    """
    chan_topic = {cid: topic for topic, (_k, cids) in keys.items() for cid in cids}
    deser = {topic: _cdr_deserializer(_ros2_name(key)) for topic, (key, _c) in keys.items()}
    todo = []
    for pos, chunk in enumerate(index.chunks):
        wanted = [cid for cid in chan_topic if cid in chunk.mi_offsets] or (
            list(chan_topic) if not chunk.mi_offsets else []
        )
        if wanted:
            todo.append((pos, chunk, wanted))
    fd = os.open(index.path, os.O_RDONLY)
    try:

        def load(item: tuple[int, _ChunkInfo, list[int]]) -> Any:
            pos, chunk, wanted = item
            blob, records = _load_chunk(fd, index.path, chunk, verify_crc)
            return pos, _index_chunk(index.path, chunk, blob, records, wanted)

        for pos, read in _prefetch(load, todo, depth=6, workers=_WORKERS):
            out: dict[str, _Part] = {}
            seq0 = (seq_base + pos) << 32
            for topic, (key, cids) in keys.items():
                found = [read.per_channel[c] for c in cids if c in read.per_channel]
                found = [f for f in found if f[0].shape[0]]
                if not found:
                    continue
                m = sum(f[0].shape[0] for f in found)
                acc = accs[topic] if accs is not None else _Acc(key, m)
                for offs, lens, logt in found:
                    k = offs.shape[0]
                    i = acc.reserve(k)
                    sl = slice(i, i + k)
                    views = (acc.stamp[sl], {f: v[sl] for f, v in acc.values.items()})
                    _s, _v, frame = _decode_cdr(read.records, offs, lens, key, deser[topic], views)
                    acc.log[sl] = logt
                    acc.seq[sl] = seq0 + offs
                    acc.note_frame(frame, int(logt[0]), int(seq0 + offs[0]))
                if accs is None:
                    out[topic] = acc.part()
            yield pos, out
    finally:
        os.close(fd)


def _ros2_name(key: str) -> str:
    return next(name for name, k in SUPPORTED_TYPES.items() if k == key)


# --------------------------------------------------------------------------------------------
# Bag kinds
# --------------------------------------------------------------------------------------------


@dataclass
class _Bag:
    path: Path
    kind: str  # 'mcap' (bare file), 'rosbag2' (directory), 'ros1', 'db3'
    mcap_files: list[Path] | None = None  # the fast path applies to these, in order


def _classify(path_like: str | os.PathLike[str]) -> _Bag:
    path = Path(path_like)
    if not path.exists():
        raise BagReadError(f'{path}: no such file or directory')
    if path.is_dir():
        meta = path / 'metadata.yaml'
        if not meta.is_file():
            raise BagReadError(
                f'{path}: a directory but not a rosbag2 bag (no metadata.yaml); pass a rosbag2 '
                f'directory, an .mcap file or a ROS 1 .bag file'
            )
        return _Bag(path, 'rosbag2', _rosbag2_mcap_files(path, meta))
    size = path.stat().st_size
    if size == 0:
        raise BagReadError(f'{path}: empty file (0 bytes)')
    suffix = path.suffix.lower()
    with path.open('rb') as f:
        head = f.read(16)
    if suffix == '.mcap' or head.startswith(_MAGIC):
        if not head.startswith(_MAGIC):
            raise BagReadError(f'{path}: not an MCAP file (bad magic bytes)')
        if suffix != '.mcap':
            raise BagReadError(f'{path}: an MCAP file needs the .mcap extension to be read')
        return _Bag(path, 'mcap', [path])
    if suffix == '.bag':
        if not head.startswith(b'#ROSBAG V2.0'):
            raise BagReadError(f'{path}: not a ROS 1 bag (no "#ROSBAG V2.0" header)')
        return _Bag(path, 'ros1')
    if suffix == '.db3':
        if not head.startswith(b'SQLite format 3'):
            raise BagReadError(f'{path}: not an sqlite3 database')
        return _Bag(path, 'db3')
    if path.name == 'metadata.yaml':
        return _classify(path.parent)
    raise BagReadError(
        f'{path}: unrecognised bag format {suffix or "(no extension)"!r}; expected a rosbag2 '
        f'directory (metadata.yaml), an .mcap file or a ROS 1 .bag file'
    )


def _rosbag2_mcap_files(path: Path, meta: Path) -> list[Path] | None:
    """The MCAP files of an uncompressed rosbag2 MCAP bag (None: use rosbags)."""
    import yaml

    try:
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
        if info.get('storage_identifier') != 'mcap':
            return None
        mode = str(info.get('compression_mode', '') or '').lower()
        if mode not in ('', 'none'):
            return None
        files = [path / Path(x).name for x in info['relative_file_paths']]
    except Exception as err:
        raise BagReadError(f'{meta}: invalid rosbag2 metadata ({err})') from err
    if missing := [str(x) for x in files if not x.exists()]:
        raise BagReadError(f'{path}: files listed in metadata.yaml are missing: {missing}')
    return files


# --------------------------------------------------------------------------------------------
# The rosbags path (sqlite3, compressed rosbag2, ROS 1, fast=False)
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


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


def _assemble(key: str, part: _Part) -> ImuArrays | ScalarArrays | Vector3Arrays:
    v = part.values
    if key == 'imu':
        return ImuArrays(
            stamp_ns=part.stamp_ns,
            orientation=v['orientation'],
            angular_velocity=v['angular_velocity'],
            linear_acceleration=v['linear_acceleration'],
            orientation_covariance=v['orientation_covariance'],
            angular_velocity_covariance=v['angular_velocity_covariance'],
            linear_acceleration_covariance=v['linear_acceleration_covariance'],
            frame_id=part.frame_id,
            log_time_ns=part.log_time_ns,
        )
    if key == 'temperature':
        return ScalarArrays(
            part.stamp_ns, v['temperature'][:, 0], v['variance'][:, 0], part.frame_id
        )
    if key == 'magnetic_field':
        return Vector3Arrays(
            part.stamp_ns, v['magnetic_field'], v['magnetic_field_covariance'], part.frame_id
        )
    if key == 'vector3':
        return Vector3Arrays(part.stamp_ns, v['vector'], None, part.frame_id)
    if key == 'twist':
        return Vector3Arrays(part.stamp_ns, v['angular'], None, part.frame_id)
    # odometry: angular rate and the angular block of the 6x6 twist covariance
    cov = v['twist_covariance'].reshape(-1, 6, 6)[:, 3:, 3:].reshape(-1, 9)
    return Vector3Arrays(part.stamp_ns, v['angular'], np.ascontiguousarray(cov), part.frame_id)


_FIELD = {
    'imu': 'imu',
    'temperature': 'temperature',
    'magnetic_field': 'magnetic_field',
    'vector3': 'vector3',
    'twist': 'vector3',
    'odometry': 'vector3',
}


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
                rest = merged.take(slice(k, None))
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
