"""Read throughput of the MCAP fast path against the generic readers, in the same run.

Builds an MCAP bag of ``--n`` (default 10^6) ``sensor_msgs/Imu`` messages (fixed frame_id,
random values, zstd chunks from ``io.writer.McapWriter``) in a temporary directory, then times

- ``read_bag`` (vectorised fast path; CRC checked and not),
- ``iter_imu_chunks`` (streaming, 65536 messages per piece),
- rosbags ``Reader.messages()`` iterating the raw records (no deserialisation),
- mcap ``make_reader(...).iter_messages()`` iterating the raw records,

each the best of ``--repeat`` runs, and prints JSON with msgs/s and the ratios of the fast
path to the two baselines, by wall time and (fast path vs rosbags) by CPU time of all
threads, which other load on a shared machine distorts less. Usage::

    .venv/bin/python benchmarks/read.py [--n 1000000] [--repeat 3]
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

from fog_drift_compensator.io.reader import iter_imu_chunks, read_bag
from fog_drift_compensator.io.types import ImuArrays
from fog_drift_compensator.io.writer import McapWriter


def build(path: Path, n: int, rng: np.random.Generator) -> ImuArrays:
    stamp = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 2_500_000
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    imu = ImuArrays(
        stamp_ns=stamp,
        orientation=quat,
        angular_velocity=rng.normal(size=(n, 3)) * 1e-3,
        linear_acceleration=rng.normal(size=(n, 3)) + [0.0, 0.0, 9.81],
        frame_id='imu_link',
    )
    with McapWriter(path) as writer:
        writer.write_imu('/imu/data', imu)
    return imu


def best_of(repeat: int, fn) -> tuple[float, object]:
    """Best wall time of ``repeat`` runs; the CPU time (all threads) of each run is kept in
    ``CPU_S`` under the function's name, as a measure that other load on the machine does
    not inflate as much as wall time."""
    best, out = float('inf'), None
    for _ in range(repeat):
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = fn()
        wall = time.perf_counter() - t0
        CPU_S[fn.__name__] = min(CPU_S.get(fn.__name__, float('inf')), time.process_time() - c0)
        best = min(best, wall)
    return best, out


CPU_S: dict[str, float] = {}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--n', type=int, default=1_000_000, help='Imu messages (default 1e6)')
    parser.add_argument('--repeat', type=int, default=3, help='runs per reader, best kept')
    args = parser.parse_args(argv)
    rng = np.random.default_rng(20261213)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'imu.mcap'
        imu = build(path, args.n, rng)
        n = args.n

        def fast_read():
            return read_bag(path, ['/imu/data'])

        def fast_read_no_crc():
            return read_bag(path, ['/imu/data'], verify_crc=False)

        def fast_stream():
            return sum(len(c) for c in iter_imu_chunks(path, '/imu/data'))

        t_fast, contents = best_of(args.repeat, fast_read)
        got = contents.imu['/imu/data']  # type: ignore[union-attr]
        exact = bool(
            np.array_equal(got.angular_velocity, imu.angular_velocity)
            and np.array_equal(got.stamp_ns, imu.stamp_ns)
        )
        t_nocrc, _ = best_of(args.repeat, fast_read_no_crc)
        t_stream, count = best_of(args.repeat, fast_stream)

        from rosbags.rosbag2 import Reader

        def rosbags_raw() -> int:
            k = 0
            with Reader(path) as reader:
                for _conn, _t, _raw in reader.messages():
                    k += 1
            return k

        t_rosbags, k_rosbags = best_of(args.repeat, rosbags_raw)

        from mcap.reader import make_reader

        def mcap_raw() -> int:
            k = 0
            with path.open('rb') as f:
                for _schema, _channel, _message in make_reader(f).iter_messages():
                    k += 1
            return k

        t_mcap, k_mcap = best_of(1, mcap_raw)  # slow: one run
        size_mb = path.stat().st_size / 1e6

    result = {
        'messages': n,
        'bag_size_mb': round(size_mb, 1),
        'fast_read_exact': exact,
        'fast_read_msgs_per_s': round(n / t_fast),
        'fast_read_no_crc_msgs_per_s': round(n / t_nocrc),
        'fast_stream_msgs_per_s': round(n / t_stream),
        'rosbags_raw_iter_msgs_per_s': round(k_rosbags / t_rosbags),
        'mcap_iter_messages_msgs_per_s': round(k_mcap / t_mcap),
        'ratio_fast_vs_rosbags_raw': round(t_rosbags / t_fast, 2),
        'ratio_fast_vs_mcap_iter': round(t_mcap / t_fast, 2),
        'ratio_stream_vs_rosbags_raw': round(t_rosbags / t_stream, 2),
        'fast_read_s': round(t_fast, 3),
        'rosbags_raw_iter_s': round(t_rosbags, 3),
        'mcap_iter_messages_s': round(t_mcap, 3),
        'stream_count_ok': count == n,
        'fast_read_msgs_per_cpu_s': round(n / CPU_S['fast_read']),
        'rosbags_raw_iter_msgs_per_cpu_s': round(k_rosbags / CPU_S['rosbags_raw']),
        'ratio_cpu_fast_vs_rosbags_raw': round(CPU_S['rosbags_raw'] / CPU_S['fast_read'], 2),
        'cpu_count': os.cpu_count(),
        'load_avg_1min': round(os.getloadavg()[0], 2),
        'python': platform.python_version(),
        'repeat': args.repeat,
    }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
