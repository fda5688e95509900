"""MCAP framing: record opcodes, the field cursor, chunk read/decompress/CRC, message records.

MCAP spec (https://mcap.dev/spec): a chunk record holds compressed message records; each
message record is opcode u8, length u64, channel u16, sequence u32, log_time u64,
publish_time u64, then the payload. Package-internal (``io.reader`` is the public API).
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fog_drift_compensator.errors import BagReadError

try:  # ISA-L's CRC-32 (the zlib polynomial, same values): ~6x zlib's on this machine
    from isal.isal_zlib import crc32
except ImportError:  # pragma: no cover - isal is a dependency; zlib is the fallback
    from zlib import crc32
from fog_drift_compensator.io.cdr import _gather

#: File magic, at the start and the end of every MCAP file.
MAGIC = b'\x89MCAP0\r\n'
_MAGIC = MAGIC
#: Record opcodes (MCAP spec), shared by the reader, the writer and ``io.convert``.
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL = 0x01, 0x02, 0x03, 0x04
_OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX, _OP_CHUNK_INDEX = 0x05, 0x06, 0x07, 0x08
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX = 0x0B, 0x0C, 0x0D
_OP_SUMMARY_OFFSET, _OP_DATA_END = 0x0E, 0x0F


_MSG_HEADER = 31  # opcode u8, length u64, channel u16, sequence u32, log_time u64, publish u64


def _s(text: str) -> bytes:
    """An MCAP string: uint32 byte length, then UTF-8 bytes."""
    raw = text.encode('utf-8')
    return struct.pack('<I', len(raw)) + raw


def _record(opcode: int, body: bytes) -> bytes:
    """An MCAP record: opcode u8, content length u64, content."""
    return struct.pack('<BQ', opcode, len(body)) + body


_MSG_HDR_DTYPE = np.dtype(
    {
        'names': ['op', 'rlen', 'channel', 'log_time'],
        'formats': ['u1', '<u8', '<u2', '<u8'],
        'offsets': [0, 1, 9, 15],
        'itemsize': _MSG_HEADER,
    }
)


_MI_DTYPE = np.dtype([('log_time', '<u8'), ('offset', '<u8')])


#: Largest uncompressed chunk accepted (a corrupt size field must not allocate terabytes).
_MAX_CHUNK = 1 << 31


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

    Runs in pool threads: zstandard, lz4 and zlib release the GIL on large buffers, so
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
    if verify_crc and crc and crc32(records) != crc:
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
