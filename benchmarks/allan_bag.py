#!/usr/bin/env python3
"""``fogdc allan`` of a long bag as a subprocess: wall time and peak memory (issue 14).

Generates an MCAP bag of ``--hours`` (default 8) of ``sensor_msgs/Imu`` at ``--rate-hz``
(default 1000) with noise on all three gyro axes (white rate noise, a rate random walk and a
constant bias per axis, plus accelerometer noise) in a temporary directory under ``--tmp``
(default /tmp), with the vectorised ``io.writer.McapWriter`` (zstd level 1, the project's
default), then times::

    fogdc allan BAG --json OUT.json

as a subprocess (process start, imports, reading, three ADEVs with EDF intervals and
IEEE 952 fits, JSON written), best of ``--repeat``, with the peak resident set size of that
child alone (``os.wait4`` rusage ``ru_maxrss``). Same-run baseline: ``rosbags``' raw
iteration over the records of a bag of 1/``--baseline-fraction`` of the messages, scaled
to the whole record, and the process start plus CLI import time. The bag is deleted at the end.

Usage::

    .venv/bin/python benchmarks/allan_bag.py [--hours 8] [--rate-hz 1000] [--repeat 1]

Prints one JSON object (seconds, msgs/s, peak RSS in MB, target met or not, load average).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BLOCK = 1 << 20


def generate(path: Path, n: int, rate_hz: float, seed: int = 7) -> None:
    """Write ``n`` Imu messages in blocks (bounded memory): 3-axis FOG-like noise."""
    from fog_drift_compensator.frames import DPH_PER_RADPS
    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter

    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_hz
    bias = np.array([0.5, -0.3, 0.2]) / DPH_PER_RADPS  # rad/s
    arw = np.array([0.005, 0.006, 0.004]) / 60.0 * np.pi / 180.0  # rad/s/sqrt(Hz)
    rrw = np.array([0.02, 0.03, 0.01]) / 60.0 / 3600.0 * np.pi / 180.0  # rad/s^2/sqrt(Hz)
    walk = np.zeros(3)
    t0 = 1_700_000_000_000_000_000
    step = int(round(1e9 / rate_hz))
    q = np.zeros((BLOCK, 4))
    q[:, 3] = 1.0
    with McapWriter(path) as w:
        for i in range(0, n, BLOCK):
            k = min(BLOCK, n - i)
            white = rng.standard_normal((k, 3)) * (arw / np.sqrt(dt))
            rw = walk + np.cumsum(rng.standard_normal((k, 3)) * (rrw * np.sqrt(dt)), axis=0)
            walk = rw[-1].copy()
            gyro = bias + white + rw
            accel = np.array([0.0, 0.0, 9.81]) + 2e-3 * rng.standard_normal((k, 3))
            stamps = t0 + step * np.arange(i, i + k, dtype=np.int64)
            w.write_imu('/imu/data_raw', ImuArrays(stamps, q[:k], gyro, accel, None, None,
                                                   None, 'imu'))


def run_child(cmd: list[str], env: dict | None = None) -> tuple[int, float, float, str]:
    """(exit code, wall s, peak RSS MB of this child alone, stderr) of ``cmd``."""
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env)
        _pid, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read().decode('utf-8', 'replace')
    return proc.returncode, wall, usage.ru_maxrss / 1024.0, text  # ru_maxrss: KiB on Linux


def _generate_child(path: Path, n: int, rate_hz: float) -> tuple[float, float]:
    code = (f'import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); '
            f'import allan_bag; allan_bag.generate(__import__("pathlib").Path({str(path)!r}), '
            f'{n}, {rate_hz!r})')
    rc, wall, rss, err = run_child([sys.executable, '-c', code])
    if rc != 0:
        raise SystemExit(f'bag generation failed: {err[-2000:]}')
    return wall, rss


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--hours', type=float, default=8.0)
    ap.add_argument('--rate-hz', type=float, default=1000.0)
    ap.add_argument('--repeat', type=int, default=1)
    ap.add_argument('--tmp', default='/tmp', help='directory for the generated bag')
    ap.add_argument('--baseline-fraction', type=int, default=16,
                    help='rosbags raw iteration over 1/this of the messages (scaled)')
    ap.add_argument('--keep', action='store_true', help='keep the bag (prints its path)')
    args = ap.parse_args(argv)
    n = int(round(args.hours * 3600.0 * args.rate_hz))
    fogdc = str(Path(sys.executable).with_name('fogdc'))
    env = dict(os.environ, MPLBACKEND='Agg')
    tmp = Path(tempfile.mkdtemp(prefix='fogdc_allan_bench_', dir=args.tmp))
    load_start = os.getloadavg()[0]
    try:
        bag = tmp / 'long.mcap'
        gen_s, gen_rss = _generate_child(bag, n, args.rate_hz)
        out_json = tmp / 'allan.json'
        best, rss, stderr = float('inf'), [], ''
        for _ in range(args.repeat):
            rc, dt, peak_mb, stderr = run_child(
                [fogdc, 'allan', str(bag), '--json', str(out_json)], env)
            if rc != 0:
                raise SystemExit(f'fogdc allan failed ({rc}): {stderr[-2000:]}')
            best = min(best, dt)
            rss.append(peak_mb)
        res = json.loads(out_json.read_text())
        # same-run baselines: interpreter + CLI import, rosbags raw iteration (a prefix bag)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, '-c', 'import fog_drift_compensator.cli'], check=True)
        t_import = time.perf_counter() - t0
        small = tmp / 'prefix.mcap'
        m = max(1000, n // args.baseline_fraction)
        _generate_child(small, m, args.rate_hz)
        from rosbags.rosbag2 import Reader

        t0 = time.perf_counter()
        k = 0
        with Reader(small) as reader:
            for _c, _t, _raw in reader.messages():
                k += 1
        t_rosbags = (time.perf_counter() - t0) * n / k
        size_mb = bag.stat().st_size / 1e6
    finally:
        if args.keep:
            print(f'kept {tmp}', file=sys.stderr)
        else:
            for p in sorted(tmp.glob('*')):
                p.unlink()
            tmp.rmdir()
    peak = max(rss)
    out = {
        'benchmark': 'fogdc_allan_long_bag',
        'messages': n,
        'duration_h': args.hours,
        'rate_hz': args.rate_hz,
        'bag_size_mb': round(size_mb, 1),
        'generate_s': round(gen_s, 2),
        'fogdc_allan_s': round(best, 2),
        'fogdc_allan_msgs_per_s': round(n / best),
        'fogdc_allan_peak_rss_mb': round(peak, 1),
        'peak_rss_bytes_per_message': round(peak * 2**20 / n, 1),
        'generator_peak_rss_mb': round(gen_rss, 1),
        'python_start_and_cli_import_s': round(t_import, 2),
        'rosbags_raw_iter_s_scaled': round(t_rosbags, 2),
        'ratio_fogdc_allan_vs_rosbags_raw_iter': round(best / t_rosbags, 3),
        'target_60s_met': bool(best <= 60.0),
        'taus': len(res['axes'][next(iter(res['axes']))]['tau_s']),
        'axes': sorted(res['axes']),
        'arw_deg_rt_h': {a: v['fit']['terms']['arw_deg_rt_h']['value']
                         for a, v in res['axes'].items()},
        'stderr_tail': stderr[-400:],
        'load_average_1min_start': round(load_start, 2),
        'load_average_1min_end': round(os.getloadavg()[0], 2),
        'cpus': os.cpu_count(),
        'python': platform.python_version(),
    }
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
