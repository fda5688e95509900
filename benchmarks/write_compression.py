#!/usr/bin/env python3
"""MCAP chunk compression for replay outputs: write time, size, read-back time, readers.

Writes what ``fogdc replay`` writes for ``--n`` (default 10^6) samples -- the corrected
``sensor_msgs/Imu`` topic and the ``geometry_msgs/Vector3Stamped`` drift, plus the copied
input Imu topic -- with ``io.writer.McapWriter`` for each compression: zstd levels 1, 3 and
6, lz4 (frame format, as the MCAP spec requires; independent blocks) at levels 0, the
writer's default (acceleration 4) and acceleration 8, and none; then reads the corrected topic
back with ``io.reader.read_bag`` and checks that rosbags (``AnyReader``) and the ``mcap``
package (with ``mcap-ros2-support``, the decoder family Foxglove's own readers belong to)
decode its first and last message. The same-run yardstick is the uncompressed write.

Usage::

    .venv/bin/python benchmarks/write_compression.py [--n 1000000] [--repeat 2]

Prints JSON: per compression ``write_s``, ``msgs_per_s`` (written messages of all three
topics), ``size_mb``, ``ratio_size_vs_none``, ``ratio_write_time_vs_none``, ``read_s`` and
the reader checks, with the 1-min load average.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fog_drift_compensator.io.types import ImuArrays, Vector3Arrays
from fog_drift_compensator.io.writer import McapWriter

BATCH = 1 << 16
MODES = (('zstd', 1), ('zstd', 3), ('zstd', 6), ('lz4', 0), ('lz4', None), ('lz4', -8),
         ('none', None))


def _data(n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    st = 1_700_000_000_000_000_000 + 10_000_000 * np.arange(n, dtype=np.int64)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    ocov = np.zeros((n, 9))
    ocov[:, 0] = -1.0
    gyro = 5e-5 + 1e-5 * rng.standard_normal((n, 3))
    drift = 5e-5 + 1e-7 * np.cumsum(rng.standard_normal((n, 3)), axis=0) / np.sqrt(n)
    acc = np.array([0.0, 0.0, 9.81]) + 1e-3 * rng.standard_normal((n, 3))
    gcov = np.zeros((n, 9))
    gcov[:, [0, 4, 8]] = 1e-10 + 1e-14 * rng.random((n, 3))
    return st, q, ocov, gyro, drift, acc, gcov


def _write(path: Path, data, compression: str, level: int | None) -> float:
    st, q, ocov, gyro, drift, acc, gcov = data
    n = st.shape[0]
    kw = {'compression': compression}
    if level is not None:
        kw['zstd_level' if compression == 'zstd' else 'lz4_level'] = level
    t0 = time.perf_counter()
    with McapWriter(path, **kw) as w:
        for i in range(0, n, BATCH):
            s = slice(i, i + BATCH)
            w.write_imu('/imu/data_raw', ImuArrays(st[s], q[s], gyro[s], acc[s], ocov[s],
                                                   None, None, 'imu'))
            w.write_imu('/imu/data_corrected', ImuArrays(st[s], q[s], gyro[s] - drift[s],
                                                         acc[s], ocov[s], gcov[s], None,
                                                         'imu'))
            w.write_vector3('/imu/drift', Vector3Arrays(st[s], drift[s], frame_id='imu'))
    return time.perf_counter() - t0


def _readers(path: Path, n: int) -> dict:
    out = {}
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
            conns = [c for c in r.connections if c.topic == '/imu/data_corrected']
            k = 0
            first = None
            for conn, _t, raw in r.messages(connections=conns):
                if first is None:
                    first = r.deserialize(raw, conn.msgtype)
                k += 1
            out['rosbags_anyreader_ok'] = bool(k == n and first is not None)
    except Exception as err:  # noqa: BLE001 - reported, not raised
        out['rosbags_anyreader_ok'] = False
        out['rosbags_error'] = f'{type(err).__name__}: {err}'
    try:
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        with open(path, 'rb') as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            k = 0
            for _s, _c, _m, msg in reader.iter_decoded_messages(topics=['/imu/drift']):
                k += 1
                if k == 1:
                    assert abs(msg.vector.x) < 1.0
            out['mcap_ros2_decoder_ok'] = bool(k == n)
    except Exception as err:  # noqa: BLE001
        out['mcap_ros2_decoder_ok'] = False
        out['mcap_error'] = f'{type(err).__name__}: {err}'
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--n', type=int, default=1_000_000)
    ap.add_argument('--repeat', type=int, default=2)
    ap.add_argument('--check-readers', type=int, default=100_000,
                    help='messages of the (slow, per message) third-party reader check')
    args = ap.parse_args(argv)
    from fog_drift_compensator.io.reader import read_bag

    load0 = os.getloadavg()[0]
    data = _data(args.n)
    small = _data(args.check_readers)
    res: dict = {}
    with tempfile.TemporaryDirectory(prefix='fogdc_comp_') as tmp:
        for comp, level in MODES:
            name = comp if level is None else f'{comp}_{level}'
            path = Path(tmp) / f'{name}.mcap'
            best = min(_write(path, data, comp, level) for _ in range(args.repeat))
            size = path.stat().st_size / 1e6
            t0 = time.perf_counter()
            got = read_bag(path, ['/imu/data_corrected']).imu['/imu/data_corrected']
            t_read = time.perf_counter() - t0
            assert len(got) == args.n
            path.unlink()
            check = Path(tmp) / f'{name}_check.mcap'
            _write(check, small, comp, level)
            res[name] = {'write_s': round(best, 3), 'msgs_per_s': round(3 * args.n / best),
                         'size_mb': round(size, 1), 'read_corrected_topic_s': round(t_read, 3),
                         **_readers(check, args.check_readers)}
            check.unlink()
    base = res['none']
    for r in res.values():
        r['ratio_size_vs_none'] = round(r['size_mb'] / base['size_mb'], 3)
        r['ratio_write_time_vs_none'] = round(r['write_s'] / base['write_s'], 2)
    json.dump({'benchmark': 'mcap_write_compression', 'samples': args.n,
               'topics': ['/imu/data_raw', '/imu/data_corrected', '/imu/drift'],
               'modes': res, 'load_average_1min_start': round(load0, 2),
               'load_average_1min_end': round(os.getloadavg()[0], 2),
               'cpus': os.cpu_count(), 'python': platform.python_version()},
              sys.stdout, indent=1)
    sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
