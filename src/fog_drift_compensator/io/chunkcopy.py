"""Verbatim copy of input MCAP chunks: the plan (which chunks, which records) and its checks.

``fogdc replay`` copies its input topics into the output (``copy_inputs``). Re-encoding them
costs as much as writing the corrected Imu again (build the records, compress, CRC: about
0.4 s of CPU per 10^6 Imu messages on the development machine). When the input is one
MCAP file whose chunks holding the copied topics hold nothing else, those chunks can be
copied as they are, compressed bytes, CRC and MessageIndex records included
(``io.writer.McapWriter.copy_chunks``), with the input's Schema and Channel records and
their ids. :func:`chunk_copy_plan` says whether that applies; when it does not (a chunk
shared with another topic, several files, no message indexes, a compression the output must
not carry), the caller re-encodes as before.

What a copy keeps from the input: every message record byte for byte (its log time,
publish time and sequence number), the chunk compression (lz4 or zstd chunks stay what they
were; ``--compression none`` copies only uncompressed chunks), and the chunks' order of
log times; what the re-encoding writes instead: the messages in header-stamp order with
the stamp as log time.

MCAP specification: https://mcap.dev/spec (Chunk, Message Index, Chunk Index, Summary).
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

from fog_drift_compensator.errors import BagReadError
from fog_drift_compensator.io.mcap import _OP_CHUNK, _OP_MESSAGE_INDEX, _ChunkInfo

__all__ = ['ChunkCopyPlan', 'chunk_copy_plan', 'message_index_counts']

#: Chunk compressions of the MCAP specification (every reader decodes them).
_SPEC_COMPRESSIONS = ('', 'lz4', 'zstd')


@dataclass
class ChunkCopyPlan:
    """What :meth:`McapWriter.copy_chunks` copies from one input MCAP file."""

    path: Path
    schema_records: dict[int, bytes]  # schema id -> Schema record (as stored)
    channel_records: dict[int, bytes]  # channel id -> Channel record (as stored)
    chunks: list[_ChunkInfo]  # every chunk holding a copied channel, in file order
    topics: tuple[str, ...]

    def read(self, fd: int, chunk: _ChunkInfo) -> bytes:
        """The chunk record and its MessageIndex records, as stored (``os.pread``)."""
        size = chunk.length + chunk.mi_length
        blob = os.pread(fd, size, chunk.offset)
        if len(blob) != size or blob[0] != _OP_CHUNK:
            raise BagReadError(f'{self.path}: corrupt MCAP (no chunk record at byte '
                               f'{chunk.offset})')
        return blob


def message_index_counts(path, chunk: _ChunkInfo, blob: bytes) -> dict[int, int]:
    """Messages per channel of ``chunk`` from its MessageIndex records (``blob``: the chunk
    record and its message indexes as stored, from ``chunk.offset``; each index entry is a
    (log time, offset) pair of 16 bytes), located through the chunk index and checked.

    Raises
    ------
    BagReadError : a message index is not where the chunk index says.
    """
    counts: dict[int, int] = {}
    for cid, off in chunk.mi_offsets.items():
        rel = off - chunk.offset
        if (not chunk.length <= rel <= len(blob) - 15 or blob[rel] != _OP_MESSAGE_INDEX
                or struct.unpack_from('<H', blob, rel + 9)[0] != cid):
            raise BagReadError(f'{path}: corrupt MCAP message index of chunk {chunk.offset}')
        (nbytes,) = struct.unpack_from('<I', blob, rel + 11)
        counts[cid] = nbytes // 16
    return counts


def chunk_copy_plan(path, topics, compression: str) -> ChunkCopyPlan | None:
    """The verbatim copy of ``topics`` from the bag at ``path``, or None when it does not
    apply (then re-encode).

    Applies when the bag is one MCAP file with a summary (Schema, Channel and Chunk Index
    records) and every chunk that holds a message of a channel of ``topics`` holds messages
    of those channels only, is followed by its MessageIndex records, and uses a compression
    the output may carry (``compression`` is the output's: ``'none'`` accepts only
    uncompressed chunks, ``'lz4'`` and ``'zstd'`` only compressed ones, of either kind:
    uncompressed input chunks are re-encoded with the output's compression). Topics absent
    from the bag are ignored.
    """
    from fog_drift_compensator.io.bagkind import _classify
    from fog_drift_compensator.io.index import _open_mcap_index, _Unsupported

    try:
        bag = _classify(path)
    except BagReadError:
        return None
    if not bag.mcap_files or len(bag.mcap_files) != 1:
        return None
    try:
        index = _open_mcap_index(bag.mcap_files[0])
    except (_Unsupported, BagReadError):
        return None
    wanted = {cid for t in topics for cid in index.channel_ids(t)}
    if not wanted:
        return None
    plain_only = compression in ('none', '')
    chunks = []
    for ch in index.chunks:
        if not ch.mi_offsets:
            if ch.uncompressed_size:  # channels unknown without message indexes
                return None
            continue
        held = set(ch.mi_offsets)
        if not held & wanted:
            continue
        if not held <= wanted:
            return None  # shared with a topic that is not copied
        if ch.compression not in _SPEC_COMPRESSIONS or plain_only == bool(ch.compression):
            return None  # compressed for 'none', or plain when a compression was asked for
        lo, hi = ch.offset + ch.length, ch.offset + ch.length + ch.mi_length
        if any(not lo <= off < hi for off in ch.mi_offsets.values()):
            return None  # message indexes elsewhere: not one contiguous copy
        chunks.append(ch)
    if not chunks:
        return None
    schema_ids = {index.channels[cid][1] for cid in wanted}
    if (0 in schema_ids or any(s not in index.schema_records for s in schema_ids)
            or any(c not in index.channel_records for c in wanted)):
        return None
    chunks.sort(key=lambda c: c.offset)
    return ChunkCopyPlan(bag.mcap_files[0],
                         {s: index.schema_records[s] for s in sorted(schema_ids)},
                         {c: index.channel_records[c] for c in sorted(wanted)},
                         chunks, tuple(topics))
