"""Vectorised MCAP writer for ROS 2 bags (``ros2`` profile, ``cdr`` message encoding).

The python ``mcap`` writer frames one message at a time (tens of µs each), far too slow for
10^6 IMU samples. Here messages with a fixed ``frame_id`` have a constant CDR size, so all
records of a batch are built at once as one structured numpy array (MCAP message record
header followed by the CDR payload) and chunks are cut from it in bulk. Framing follows the
MCAP specification (https://mcap.dev/spec): magic, Header, data section (Schema and Channel
records, Chunks each followed by their MessageIndex records), DataEnd, summary section
(Schemas, Channels, Statistics, ChunkIndexes), SummaryOffsets, Footer, magic.

Schemas are ``ros2msg`` with the full message definition text taken from the rosbags
typestore for ROS 2 Jazzy, so ``rosbags`` (AnyReader), the ``mcap`` reader (with
``mcap-ros2-support``) and Foxglove decode the messages without the ROS install.

The output is written to a temporary file in the destination directory and moved into place
with ``os.replace`` only when the writer is closed without an exception.
"""

from __future__ import annotations

import os
import struct
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import TracebackType

import numpy as np

from fog_drift_compensator import __version__
from fog_drift_compensator.errors import BagReadError, BagWriteError
from fog_drift_compensator.fileio import atomic_path
from fog_drift_compensator.io.chunkcopy import ChunkCopyPlan, message_index_counts
from fog_drift_compensator.io.mcap import (
    _OP_CHANNEL,
    _OP_CHUNK,
    _OP_CHUNK_INDEX,
    _OP_DATA_END,
    _OP_FOOTER,
    _OP_HEADER,
    _OP_MESSAGE,
    _OP_MESSAGE_INDEX,
    _OP_SCHEMA,
    _OP_STATISTICS,
    _OP_SUMMARY_OFFSET,
    MAGIC,
    _record,
    _s,
    crc32,
)
from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays

try:  # pragma: no cover - depends on the environment
    import zstandard as _zstd
except ImportError:  # pragma: no cover
    _zstd = None  # type: ignore[assignment]
try:  # pragma: no cover
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

#: LZ4 frame compression level of the chunks (< 0: fast acceleration; measured in
#: benchmarks/write_compression.py).
_LZ4_LEVEL = -4

__all__ = ['McapWriter', 'MAGIC', 'cdr_fixed_dtype', 'msgdef']

#: Message record header: opcode u8, length u64, channel_id u16, sequence u32,
#: log_time u64, publish_time u64 (MCAP spec, "Message (op=0x05)").
_MSG_HEADER_SIZE = 1 + 8 + 2 + 4 + 8 + 8

IMU = 'sensor_msgs/msg/Imu'
TEMPERATURE = 'sensor_msgs/msg/Temperature'
VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
MAGNETIC_FIELD = 'sensor_msgs/msg/MagneticField'

_TYPESTORE = None


def _typestore():
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


#: ROS 2 Jazzy definitions (field and constant lines, as rosbags' typestore states them)
#: of the types this package writes: :func:`msgdef` composes their schema text without
#: building the typestore, which costs ~0.1 s of every ``fogdc`` start (tests/test_writer.py
#: checks the texts against rosbags).
_DEFINITIONS: dict[str, tuple[str, ...]] = {
    'builtin_interfaces/Time': ('int32 sec', 'uint32 nanosec'),
    'std_msgs/Header': ('builtin_interfaces/Time stamp', 'string frame_id'),
    'geometry_msgs/Quaternion': ('float64 x', 'float64 y', 'float64 z', 'float64 w'),
    'geometry_msgs/Vector3': ('float64 x', 'float64 y', 'float64 z'),
    'geometry_msgs/Vector3Stamped': ('std_msgs/Header header', 'geometry_msgs/Vector3 vector'),
    'sensor_msgs/Imu': ('std_msgs/Header header', 'geometry_msgs/Quaternion orientation',
                        'float64[9] orientation_covariance',
                        'geometry_msgs/Vector3 angular_velocity',
                        'float64[9] angular_velocity_covariance',
                        'geometry_msgs/Vector3 linear_acceleration',
                        'float64[9] linear_acceleration_covariance'),
    'sensor_msgs/Temperature': ('std_msgs/Header header', 'float64 temperature',
                                'float64 variance'),
    'sensor_msgs/MagneticField': ('std_msgs/Header header',
                                  'geometry_msgs/Vector3 magnetic_field',
                                  'float64[9] magnetic_field_covariance'),
    'diagnostic_msgs/KeyValue': ('string key', 'string value'),
    'diagnostic_msgs/DiagnosticStatus': ('byte OK=0', 'byte WARN=1', 'byte ERROR=2',
                                         'byte STALE=3', 'byte level', 'string name',
                                         'string message', 'string hardware_id',
                                         'diagnostic_msgs/KeyValue[] values'),
    'diagnostic_msgs/DiagnosticArray': ('std_msgs/Header header',
                                        'diagnostic_msgs/DiagnosticStatus[] status'),
}


def _composed_msgdef(name: str) -> str | None:
    """``ros2msg`` text of ``name`` (``pkg/Type``) from :data:`_DEFINITIONS`: its lines, then
    each dependency once, depth first in field order, after a line of 80 ``=`` and
    ``MSG: pkg/Type``; None when a type is not in the table."""
    order: list[str] = []

    def visit(t: str) -> bool:
        for line in _DEFINITIONS[t]:
            dep = line.split()[0].split('[')[0]
            if '/' in dep and dep not in order:
                if dep not in _DEFINITIONS:
                    return False
                order.append(dep)
                if not visit(dep):
                    return False
        return True

    if name not in _DEFINITIONS or not visit(name):
        return None
    parts = ['\n'.join(_DEFINITIONS[name]) + '\n']
    parts += [f'{"=" * 80}\nMSG: {d}\n' + '\n'.join(_DEFINITIONS[d]) + '\n' for d in order]
    return ''.join(parts)


def msgdef(msgtype: str) -> str:
    """Full ``ros2msg`` definition text of ``msgtype`` (dependencies appended), Jazzy:
    composed from :data:`_DEFINITIONS` for the types written here, else from the rosbags
    Jazzy typestore.

    Raises
    ------
    BagWriteError
        If the type is unknown to the rosbags Jazzy typestore.
    """
    pkg, _, name = msgtype.partition('/msg/')
    text = _composed_msgdef(f'{pkg}/{name}') if name else None
    if text is not None:
        return text
    store = _typestore()
    try:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    except Exception as err:  # rosbags raises its own TypesysError / KeyError
        raise BagWriteError(f'unknown message type {msgtype!r}: {err}') from err
    return text


def cdr_fixed_dtype(frame_id: str, n_float64: int) -> tuple[np.dtype, int]:
    """Packed dtype of one MCAP message record whose CDR payload is header + float64s.

    Every message type written here is ``std_msgs/Header`` followed only by float64 fields,
    so for a fixed ``frame_id`` the CDR payload has a constant size: encapsulation header
    (4 bytes, little-endian CDR), ``stamp.sec`` int32, ``stamp.nanosec`` uint32, the string
    (uint32 length incl. NUL, bytes, NUL), padding to 8-byte alignment relative to the end
    of the encapsulation header, then the doubles.

    Returns
    -------
    dtype : structured dtype with fields ``op, length, channel, sequence, log_time,
        publish_time, encap, sec, nanosec, str_len, frame, values``.
    payload_size : size of the CDR payload in bytes.
    """
    name = frame_id.encode('utf-8') + b'\x00'
    pos = 4 + 4 + 4 + len(name)  # relative to CDR origin (after the 4-byte encapsulation)
    pad = (-pos) % 8
    frame_len = len(name) + pad
    payload = 4 + pos + pad + 8 * n_float64
    names = ['op', 'length', 'channel', 'sequence', 'log_time', 'publish_time', 'encap',
             'sec', 'nanosec', 'str_len', 'frame', 'values']
    formats = ['u1', '<u8', '<u2', '<u4', '<u8', '<u8', 'V4', '<i4', '<u4', '<u4',
               f'V{frame_len}', ('<f8', (n_float64,))]
    offsets = [0, 1, 9, 11, 15, 23, 31, 35, 39, 43, 47, 47 + frame_len]
    dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                      'itemsize': _MSG_HEADER_SIZE + payload})
    return dtype, payload


class _Pending:
    """Per-channel buffer of message records not yet flushed into a chunk."""

    __slots__ = ('parts', 'times', 'nbytes')

    def __init__(self) -> None:
        self.parts: list[np.ndarray] = []  # (n, record_size) uint8 records
        self.times: list[np.ndarray] = []
        self.nbytes = 0


class McapWriter:
    """Write ROS 2 messages to an MCAP file, vectorised; use as a context manager.

    Parameters
    ----------
    path : destination ``.mcap`` file; replaced atomically on a clean ``close()``.
    compression : ``'zstd'``, ``'lz4'``, ``'none'`` or ``'auto'`` (zstd, else lz4, else none).
    chunk_size : target uncompressed chunk size in bytes (bounded memory per channel).
    zstd_level : zstd level (1 is several times faster than the default 3 for similar size
        on noisy float data).
    lz4_level : LZ4 frame compression level (default ``_LZ4_LEVEL``, -4: fast acceleration;
        blocks are independent). ``benchmarks/write_compression.py`` measures the choice.

    Notes
    -----
    Each ``write_*`` method may be called repeatedly with consecutive batches (streaming);
    memory stays bounded by ``chunk_size`` per channel plus the batch being written. Log and
    publish times of a message are its header stamp. Sequence numbers count per channel.
    """

    def __init__(self, path: str | os.PathLike, *, compression: str = 'auto',
                 chunk_size: int = 4 << 20, zstd_level: int = 1,
                 lz4_level: int | None = None) -> None:
        self.path = Path(path)
        if compression == 'auto':
            compression = 'zstd' if _zstd is not None else ('lz4' if _lz4 is not None else '')
        elif compression == 'none':
            compression = ''
        if compression == 'zstd' and _zstd is None:
            raise BagWriteError('zstd compression requested but zstandard is not installed')
        if compression == 'lz4' and _lz4 is None:
            raise BagWriteError('lz4 compression requested but lz4 is not installed')
        if compression not in ('', 'zstd', 'lz4'):
            raise BagWriteError(f'unknown compression {compression!r} (zstd, lz4, none, auto)')
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self._zstd_level = int(zstd_level)
        self._lz4_level = _LZ4_LEVEL if lz4_level is None else int(lz4_level)
        self._pool = ThreadPoolExecutor(max_workers=max(1, min(4, os.cpu_count() or 1)))
        self._jobs: list = []
        self._max_jobs = 8
        # fileio.atomic_path, held open from here to close() (commit) or abort() (discard)
        self._atomic = atomic_path(self.path, 'bag', BagWriteError)
        self._tmp = self._atomic.__enter__()
        try:
            self._fh = self._tmp.open('wb')
        except OSError as err:
            self._atomic.__exit__(type(err), err, err.__traceback__)
            raise BagWriteError(f'cannot write {str(self.path)!r}: {err.strerror}') from err
        self._pos = 0
        self._closed = False
        self._schemas: dict[str, tuple[int, bytes]] = {}  # msgtype -> (id, record)
        self._channels: dict[str, tuple[int, str, bytes]] = {}  # topic -> (id, type, record)
        # copied with their ids from an input file (copy_chunks): id -> record
        self._copied_schemas: dict[int, bytes] = {}
        self._copied_channels: dict[int, bytes] = {}
        self._next_sid = 1
        self._next_cid = 0
        self._pending: dict[int, _Pending] = {}
        self._templates: dict[tuple, np.ndarray] = {}
        self._seq: dict[int, int] = {}
        self._counts: dict[int, int] = {}
        self._chunk_indexes: list[bytes] = []
        self._t_start: int | None = None
        self._t_end: int | None = None
        self._emit(MAGIC)
        self._emit(_record(_OP_HEADER, _s('ros2') + _s(f'fog_drift_compensator/{__version__}')))

    # -- context manager ----------------------------------------------------------------
    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # -- low level ----------------------------------------------------------------------
    def _emit(self, data: bytes | memoryview) -> None:
        try:
            self._fh.write(data)
        except OSError as err:
            self.abort()
            raise BagWriteError(f'cannot write {str(self.path)!r}: {err.strerror}') from err
        self._pos += len(data)

    def _check_open(self) -> None:
        if self._closed:
            raise BagWriteError(f'McapWriter for {str(self.path)!r} is already closed')

    def _channel(self, topic: str, msgtype: str) -> int:
        if topic in self._channels:
            cid, known, _ = self._channels[topic]
            if known != msgtype:
                raise BagWriteError(f'topic {topic!r} already has type {known!r}, not {msgtype!r}')
            return cid
        if msgtype not in self._schemas:
            sid = self._next_sid
            self._next_sid += 1
            body = (struct.pack('<H', sid) + _s(msgtype) + _s('ros2msg')
                    + _s(msgdef(msgtype)))  # data is length-prefixed bytes, same framing
            rec = _record(_OP_SCHEMA, body)
            self._schemas[msgtype] = (sid, rec)
            self._emit(rec)
        sid = self._schemas[msgtype][0]
        cid = self._next_cid
        self._next_cid += 1
        body = (struct.pack('<HH', cid, sid) + _s(topic) + _s('cdr')
                + struct.pack('<I', 0))  # empty metadata map
        rec = _record(_OP_CHANNEL, body)
        self._channels[topic] = (cid, msgtype, rec)
        self._emit(rec)
        self._pending[cid] = _Pending()
        self._seq[cid] = 0
        self._counts[cid] = 0
        return cid

    def _compress(self, raw: bytes | memoryview) -> tuple[int, bytes | memoryview]:
        """(CRC-32 of the uncompressed records, compressed records); thread-safe."""
        crc = crc32(raw)
        if self.compression == 'zstd':
            return crc, _zstd.ZstdCompressor(level=self._zstd_level).compress(raw)
        if self.compression == 'lz4':
            # independent blocks with fast acceleration: LZ4 frames every reader decodes
            return crc, _lz4.compress(raw, compression_level=self._lz4_level,
                                      block_linked=False)
        return crc, raw

    def _write_chunk(self, cid: int, records: bytes | memoryview, rec_offsets: np.ndarray,
                     times: np.ndarray) -> None:
        """Queue one chunk of channel ``cid``; compression and CRC run in the thread pool."""
        job = self._pool.submit(self._compress, records)
        self._jobs.append((cid, len(records), rec_offsets, times, job))
        if len(self._jobs) > self._max_jobs:
            self._drain(self._max_jobs // 2)

    def _drain(self, keep: int = 0) -> None:
        """Write queued chunks (in submission order) until at most ``keep`` remain."""
        while len(self._jobs) > keep:
            cid, size, rec_offsets, times, job = self._jobs.pop(0)
            crc, compressed = job.result()
            self._emit_chunk(cid, size, crc, compressed, rec_offsets, times)

    def _emit_chunk(self, cid: int, size: int, crc: int, compressed: bytes | memoryview,
                    rec_offsets: np.ndarray, times: np.ndarray) -> None:
        """Chunk record, then its MessageIndex record; remember the ChunkIndex."""
        t0, t1 = int(times.min()), int(times.max())
        head = struct.pack('<QQQI', t0, t1, size, crc)
        head += _s(self.compression) + struct.pack('<Q', len(compressed))
        chunk_start = self._pos
        self._emit(struct.pack('<BQ', _OP_CHUNK, len(head) + len(compressed)) + head)
        self._emit(compressed)
        chunk_length = self._pos - chunk_start
        # MessageIndex: channel_id u16, records: u32 byte length + (timestamp, offset) pairs
        index = np.empty((len(times), 2), dtype='<u8')
        index[:, 0] = times
        index[:, 1] = rec_offsets
        body = struct.pack('<HI', cid, index.nbytes) + index.tobytes()
        mi_start = self._pos
        self._emit(_record(_OP_MESSAGE_INDEX, body))
        mi_length = self._pos - mi_start
        self._index_chunk(t0, t1, chunk_start, chunk_length, {cid: mi_start}, mi_length,
                          self.compression, len(compressed), size)

    def _index_chunk(self, t0: int, t1: int, start: int, length: int,
                     mi_offsets: dict[int, int], mi_length: int, compression: str,
                     compressed_size: int, uncompressed_size: int) -> None:
        """Remember the ChunkIndex record of a chunk written at ``start`` (MCAP spec,
        "Chunk Index (op=0x08)") and widen the file's message time range."""
        mi = b''.join(struct.pack('<HQ', cid, off) for cid, off in sorted(mi_offsets.items()))
        ci = struct.pack('<QQQQ', t0, t1, start, length)
        ci += struct.pack('<I', len(mi)) + mi
        ci += struct.pack('<Q', mi_length) + _s(compression)
        ci += struct.pack('<QQ', compressed_size, uncompressed_size)
        self._chunk_indexes.append(_record(_OP_CHUNK_INDEX, ci))
        self._t_start = t0 if self._t_start is None else min(self._t_start, t0)
        self._t_end = t1 if self._t_end is None else max(self._t_end, t1)

    def _flush(self, cid: int) -> None:
        pend = self._pending[cid]
        if not pend.parts:
            return
        offsets = []
        base = 0
        for part in pend.parts:
            n, rec = part.shape
            offsets.append(base + rec * np.arange(n, dtype=np.uint64))
            base += n * rec
        # zero-copy for one contiguous part: the record arrays are never modified once queued
        flat = pend.parts[0] if len(pend.parts) == 1 else np.concatenate(pend.parts)
        records = np.ascontiguousarray(flat).reshape(-1).data
        self._write_chunk(cid, records, np.concatenate(offsets), np.concatenate(pend.times))
        self._pending[cid] = _Pending()

    def _add_records(self, cid: int, recs: np.ndarray, times: np.ndarray) -> None:
        """Queue (n, record_size) uint8 records; cut full chunks in bulk."""
        rec_size = recs.shape[1]
        per_chunk = max(1, self.chunk_size // rec_size)
        pend = self._pending[cid]
        start = 0
        n = recs.shape[0]
        room = max(0, per_chunk - pend.nbytes // rec_size) if pend.parts else per_chunk
        while start < n:
            take = min(room, n - start)
            pend.parts.append(recs[start:start + take])
            pend.times.append(times[start:start + take])
            pend.nbytes += take * rec_size
            start += take
            if pend.nbytes >= per_chunk * rec_size:
                self._flush(cid)
                pend = self._pending[cid]
            room = per_chunk

    def _write_fixed(self, topic: str, msgtype: str, stamp_ns: np.ndarray, frame_id: str,
                     columns: list, log_time_ns: np.ndarray | None = None,
                     fields: list[tuple[str, int]] | None = None) -> None:
        """``columns``: float64 field blocks in message order; an int k is k zero fields
        (left to the zero template, no copy). ``fields``: (name, width) of every column:
        an array must be (N, width), or (N,) for width 1 (a transposed or wrongly sized
        field would shift the others or leave a record that cannot be read back). The
        records' log and publish times are ``log_time_ns`` when given, else the header
        stamps."""
        self._check_open()
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        n = stamp_ns.shape[0]
        log_ns = stamp_ns
        if log_time_ns is not None:
            log_ns = np.asarray(log_time_ns, dtype=np.int64).reshape(-1)
            if log_ns.shape != stamp_ns.shape or np.any(log_ns < 0):
                raise BagWriteError(f'{topic}: log_time_ns must be {n} stamps >= 0')
        blocks: list[int | np.ndarray] = []
        for col in columns:
            if isinstance(col, int):
                blocks.append(col)
                continue
            col = np.asarray(col, dtype=np.float64)
            if fields is not None:
                field, width = fields[len(blocks)]
                if not (col.shape == (n, width) or (width == 1 and col.shape == (n,))):
                    want = f'({n},)' if width == 1 else f'({n}, {width})'
                    raise BagWriteError(f'{topic}: {field} must have shape {want} (one row '
                                        f'per stamp), got {col.shape}')
            if col.ndim == 0 or col.shape[0] != n:
                raise BagWriteError(f'{topic}: field arrays must have {n} rows like stamp_ns, '
                                    f'got shape {col.shape}')
            # (n, k) per field; no rows: the width from the trailing shape (reshape(0, -1)
            # cannot infer it)
            blocks.append(col.reshape(n, -1) if n else
                          col.reshape(0, int(np.prod(col.shape[1:], dtype=np.int64))))
        cid = self._channel(topic, msgtype)
        if n == 0:
            return
        if np.any(stamp_ns < 0):
            raise BagWriteError(f'{topic}: negative stamps cannot be written')
        width = sum(b if isinstance(b, int) else b.shape[1] for b in blocks)
        dtype, _ = cdr_fixed_dtype(frame_id, width)
        key = (cid, frame_id, width)
        template = self._templates.get(key)
        if template is None:  # constant part of every record of this channel
            template = np.zeros(1, dtype=dtype)
            template['op'] = _OP_MESSAGE
            template['length'] = dtype.itemsize - 9
            template['channel'] = cid
            template['encap'] = np.void(b'\x00\x01\x00\x00')
            name = frame_id.encode('utf-8')
            template['str_len'] = len(name) + 1
            frame_len = dtype['frame'].itemsize
            template['frame'] = np.void(name + b'\x00' * (frame_len - len(name)))
            self._templates[key] = template
        rec = np.empty(n, dtype=dtype)
        rec[...] = template[0]
        seq0 = self._seq[cid]
        rec['sequence'] = (seq0 + np.arange(n, dtype=np.uint64)) & 0xFFFFFFFF
        rec['log_time'] = log_ns
        rec['publish_time'] = log_ns
        rec['sec'] = stamp_ns // 1_000_000_000
        rec['nanosec'] = stamp_ns % 1_000_000_000
        vals = rec['values']
        col0 = 0
        for b in blocks:
            if isinstance(b, int):
                col0 += b  # zeros from the template
                continue
            vals[:, col0:col0 + b.shape[1]] = b
            col0 += b.shape[1]
        self._seq[cid] = seq0 + n
        self._counts[cid] += n
        self._add_records(cid, rec.view(np.uint8).reshape(n, dtype.itemsize), log_ns)

    # -- public API ---------------------------------------------------------------------
    def write_imu(self, topic: str, arrays: ImuArrays,
                  log_time_ns: np.ndarray | None = None) -> None:
        """Append ``sensor_msgs/msg/Imu`` messages (orientation, rad/s, m/s^2); record
        times ``log_time_ns`` when given (a recorder's receive times), else the stamps."""
        z9 = 9  # zero covariance: from the record template
        self._write_fixed(topic, IMU, arrays.stamp_ns, arrays.frame_id, [
            arrays.orientation,
            z9 if arrays.orientation_covariance is None else arrays.orientation_covariance,
            arrays.angular_velocity,
            z9 if arrays.angular_velocity_covariance is None
            else arrays.angular_velocity_covariance,
            arrays.linear_acceleration,
            z9 if arrays.linear_acceleration_covariance is None
            else arrays.linear_acceleration_covariance,
        ], log_time_ns, fields=[('orientation', 4), ('orientation_covariance', 9),
                                ('angular_velocity', 3), ('angular_velocity_covariance', 9),
                                ('linear_acceleration', 3),
                                ('linear_acceleration_covariance', 9)])

    def write_temperature(self, topic: str, arrays: ScalarArrays,
                          log_time_ns: np.ndarray | None = None) -> None:
        """Append ``sensor_msgs/msg/Temperature`` messages (``value`` in degC); record
        times as :meth:`write_imu`."""
        var = 1 if arrays.variance is None else arrays.variance
        self._write_fixed(topic, TEMPERATURE, arrays.stamp_ns, arrays.frame_id,
                          [arrays.value, var], log_time_ns,
                          fields=[('value', 1), ('variance', 1)])

    def write_vector3(self, topic: str, arrays: Vector3Arrays,
                      log_time_ns: np.ndarray | None = None) -> None:
        """Append ``geometry_msgs/msg/Vector3Stamped`` messages; record times as
        :meth:`write_imu`."""
        self._write_fixed(topic, VECTOR3_STAMPED, arrays.stamp_ns, arrays.frame_id,
                          [arrays.xyz], log_time_ns=log_time_ns, fields=[('vector', 3)])

    def write_magnetic_field(self, topic: str, arrays: Vector3Arrays) -> None:
        """Append ``sensor_msgs/msg/MagneticField`` messages (tesla)."""
        cov = 9 if arrays.covariance is None else arrays.covariance
        self._write_fixed(topic, MAGNETIC_FIELD, arrays.stamp_ns, arrays.frame_id,
                          [arrays.xyz, cov], fields=[('magnetic_field', 3),
                                                     ('magnetic_field_covariance', 9)])

    def write_raw(self, topic: str, msgtype: str, stamp_ns, payloads: list[bytes]) -> None:
        """Append already CDR-serialised messages of any Jazzy type (one record each)."""
        self._check_open()
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        if len(payloads) != stamp_ns.shape[0]:
            raise BagWriteError(f'{topic}: {len(payloads)} payloads for {stamp_ns.shape[0]} '
                                'stamps')
        cid = self._channel(topic, msgtype)
        if not payloads:
            return
        if np.any(stamp_ns < 0):
            raise BagWriteError(f'{topic}: negative stamps cannot be written')
        start = 0
        while start < len(payloads):  # groups of about chunk_size bytes
            parts, offs, size, stop = [], [], 0, start
            while stop < len(payloads) and (size < self.chunk_size or stop == start):
                seq = (self._seq[cid] + stop) & 0xFFFFFFFF
                data = bytes(payloads[stop])
                t = int(stamp_ns[stop])
                head = struct.pack('<BQHIQQ', _OP_MESSAGE, 22 + len(data), cid, seq, t, t)
                offs.append(size)
                parts.append(head)
                parts.append(data)
                size += len(head) + len(data)
                stop += 1
            self._flush(cid)
            records = b''.join(parts)
            self._write_chunk(cid, records, np.asarray(offs, dtype=np.uint64),
                              stamp_ns[start:stop])
            start = stop
        self._seq[cid] += len(payloads)
        self._counts[cid] += len(payloads)

    def copy_chunks(self, plan: ChunkCopyPlan) -> None:
        """Copy the chunks of ``plan`` (``io.chunkcopy.chunk_copy_plan``) as they are stored:
        chunk records with their compression and CRC, their MessageIndex records, and the
        input's Schema and Channel records with their ids (so the copied message records
        stay valid byte for byte). Call it before anything else is written: the ids of the
        channels this writer creates afterwards follow the copied ones.

        Raises
        ------
        BagWriteError : a copied id is already used here; BagReadError : the input changed.
        """
        self._check_open()
        own_sids = {sid for sid, _ in self._schemas.values()}
        own_cids = {cid for cid, _, _ in self._channels.values()}
        clash = (set(plan.schema_records) & (own_sids | set(self._copied_schemas))
                 or set(plan.channel_records) & (own_cids | set(self._copied_channels)))
        if clash:
            raise BagWriteError(f'{self.path}: cannot copy chunks of {plan.path}: ids '
                                f'{sorted(clash)} already written')
        for sid, rec in plan.schema_records.items():
            self._copied_schemas[sid] = rec
            self._emit(rec)
        for cid, rec in plan.channel_records.items():
            self._copied_channels[cid] = rec
            self._counts.setdefault(cid, 0)
            self._emit(rec)
        self._next_sid = max([self._next_sid, *(s + 1 for s in plan.schema_records)])
        self._next_cid = max([self._next_cid, *(c + 1 for c in plan.channel_records)])
        try:
            fd = os.open(plan.path, os.O_RDONLY)
        except OSError as err:
            raise BagReadError(f'{plan.path}: cannot read ({err.strerror})') from err
        try:
            for ch in plan.chunks:
                blob = plan.read(fd, ch)
                counts = message_index_counts(plan.path, ch, blob)
                start = self._pos
                self._emit(blob)
                for cid, k in counts.items():
                    self._counts[cid] = self._counts.get(cid, 0) + k
                self._index_chunk(ch.start_time, ch.end_time, start, ch.length,
                                  {cid: start + off - ch.offset
                                   for cid, off in ch.mi_offsets.items()},
                                  ch.mi_length, ch.compression, ch.compressed_size,
                                  ch.uncompressed_size)
        finally:
            os.close(fd)

    def close(self) -> None:
        """Flush, write the summary and footer, and move the file into place."""
        if self._closed:
            return
        for cid in list(self._pending):
            self._flush(cid)
        self._drain()
        self._pool.shutdown()
        self._emit(_record(_OP_DATA_END, struct.pack('<I', 0)))
        summary_start = self._pos
        crc = 0
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, recs: list[bytes]) -> None:
            nonlocal crc
            if not recs:
                return
            blob = b''.join(recs)
            groups.append((opcode, self._pos, len(blob)))
            crc = crc32(blob, crc)
            self._emit(blob)

        group(_OP_SCHEMA, [*self._copied_schemas.values(),
                           *(rec for _, rec in self._schemas.values())])
        group(_OP_CHANNEL, [*self._copied_channels.values(),
                            *(rec for _, _, rec in self._channels.values())])
        counts = b''.join(struct.pack('<HQ', cid, c) for cid, c in self._counts.items())
        stats = struct.pack('<QHIIIIQQ', sum(self._counts.values()),
                            len(self._schemas) + len(self._copied_schemas),
                            len(self._channels) + len(self._copied_channels), 0, 0,
                            len(self._chunk_indexes),
                            self._t_start or 0, self._t_end or 0)
        stats += struct.pack('<I', len(counts)) + counts
        group(_OP_STATISTICS, [_record(_OP_STATISTICS, stats)])
        group(_OP_CHUNK_INDEX, self._chunk_indexes)
        summary_offset_start = self._pos
        offs = b''.join(_record(_OP_SUMMARY_OFFSET, struct.pack('<BQQ', *g)) for g in groups)
        crc = crc32(offs, crc)
        self._emit(offs)
        footer_head = struct.pack('<BQQQ', _OP_FOOTER, 20, summary_start, summary_offset_start)
        crc = crc32(footer_head, crc)
        self._emit(footer_head + struct.pack('<I', crc) + MAGIC)
        self._closed = True
        try:
            self._fh.close()
        except OSError as err:
            self._atomic.__exit__(type(err), err, err.__traceback__)  # removes the temp file
            raise BagWriteError(f'cannot write {str(self.path)!r}: {err.strerror}') from err
        self._atomic.__exit__(None, None, None)  # mode 0666 & ~umask, os.replace

    def abort(self) -> None:
        """Discard everything: close and delete the temporary file."""
        if self._closed:
            return
        self._closed = True
        try:
            self._pool.shutdown(cancel_futures=True)
            self._jobs.clear()
            self._fh.close()
        finally:
            err = BagWriteError('aborted')
            self._atomic.__exit__(BagWriteError, err, None)  # removes the temp file
