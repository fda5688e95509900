"""MCAP index reader: the summary section (schemas, channels, chunk indexes, statistics,
metadata) read from the footer without scanning the data section.

Package-internal except :func:`message_count` (a cheap count for progress bars).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from fog_drift_compensator.errors import BagReadError
from fog_drift_compensator.io.mcap import (
    _MAGIC,
    _MAX_CHUNK,
    _OP_CHANNEL,
    _OP_CHUNK_INDEX,
    _OP_FOOTER,
    _OP_METADATA,
    _OP_METADATA_INDEX,
    _OP_SCHEMA,
    _OP_STATISTICS,
    _ChunkInfo,
    _Cursor,
)

__all__ = ['message_count']


class _Unsupported(Exception):
    """The MCAP fast path does not apply: use the rosbags path instead."""


@dataclass
class _McapIndex:
    path: Path
    size: int
    schemas: dict[int, tuple[str, str]] = field(default_factory=dict)  # id -> (name, encoding)
    channels: dict[int, tuple[str, int, str]] = field(default_factory=dict)  # topic, schema, enc
    chunks: list[_ChunkInfo] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)  # channel id -> messages (Statistics)
    #: the summary's Schema and Channel records as stored (opcode, length, content), by id
    schema_records: dict[int, bytes] = field(default_factory=dict)
    channel_records: dict[int, bytes] = field(default_factory=dict)

    def topics(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for topic, schema_id, _enc in self.channels.values():
            name = self.schemas.get(schema_id, ('', ''))[0]
            out.setdefault(topic, name)
        return out

    def channel_ids(self, topic: str) -> list[int]:
        return [cid for cid, (t, _s, _e) in self.channels.items() if t == topic]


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
            index.schema_records[sid] = bytes(summary[pos:c.end])
        elif op == _OP_CHANNEL:
            cid = c.u16()
            sid = c.u16()
            topic = c.string()
            enc = c.string()
            index.channels[cid] = (topic, sid, enc)
            index.channel_records[cid] = bytes(summary[pos:c.end])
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
        elif op == _OP_METADATA_INDEX:  # metadata index: offset, length, name
            metadata_offsets.append(c.u64())
        elif op == _OP_STATISTICS:  # statistics: message counts per channel (a capacity hint only)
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


def message_count(path, topic: str) -> int | None:
    """Messages of ``topic`` from the MCAP summary (cheap), None when not available."""
    p = Path(path)
    files = [p] if p.is_file() else sorted(p.glob('*.mcap')) if p.is_dir() else []
    if not files or any(f.suffix != '.mcap' for f in files):
        return None
    try:
        from mcap.reader import make_reader

        total = 0
        for f in files:
            with open(f, 'rb') as fh:
                summary = make_reader(fh).get_summary()
            if summary is None or summary.statistics is None:
                return None
            ids = [c.id for c in summary.channels.values() if c.topic == topic]
            total += sum(summary.statistics.channel_message_counts.get(i, 0) for i in ids)
        return total
    except Exception:  # noqa: BLE001 - only a progress hint; the reader reports real errors
        return None
