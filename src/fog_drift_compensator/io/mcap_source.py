"""The MCAP fast path: decode the chunks holding the wanted channels, read ahead in threads.

Package-internal (``io.reader`` is the public API).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import Any

from fog_drift_compensator.errors import BagReadError
from fog_drift_compensator.io.cdr import _cdr_deserializer, _decode_cdr
from fog_drift_compensator.io.index import _McapIndex
from fog_drift_compensator.io.mcap import _ChunkInfo, _index_chunk, _load_chunk
from fog_drift_compensator.io.msgtypes import (
    SUPPORTED_TYPES,
    _ros2_name,
    _type_error,
    normalize_msgtype,
)
from fog_drift_compensator.io.parts import _Acc, _Part

#: Threads that read, decompress and CRC-check MCAP chunks ahead of the decoder (0: inline).
#: One is best on 2 cores (measured: 2 threads contend with the decoding main thread).
_WORKERS = int(os.environ.get('FOGDC_READ_THREADS', max(1, min(2, (os.cpu_count() or 2) - 1))))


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
    """``fn(item)`` for each item, computed ``depth`` ahead in a thread pool."""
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
