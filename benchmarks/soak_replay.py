"""Soak of ``fogdc replay``: a long, high-rate bag replayed in bounded memory.

Writes (with the project's streaming ``McapWriter``, 60 s per batch, so the generator itself
stays small) an MCAP bag of ``--duration`` seconds at ``--rate`` Hz of ``sensor_msgs/Imu`` on
``/imu/data_raw`` -- a static FOG: white noise (30 deg/h per sample), constant bias, an
exponential warm-up drift and a thermal ramp -- plus ``sensor_msgs/Temperature`` at 10 Hz.
Then runs ``fogdc replay BAG -o OUT.mcap`` as a child process under ``/usr/bin/time -v`` and
reports its peak resident memory (``Maximum resident set size``; also
``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` as a cross-check), wall and CPU time, and
checks the output: message count equal to the input count, every corrected rate finite.

As a baseline measured in the same run, a bag of one tenth of the duration is replayed too:
``peak_rss_ratio_full_over_tenth`` near 1 means memory does not grow with the bag length.

    .venv/bin/python benchmarks/soak_replay.py --duration 3600 --rate 1000   # 3.6 M msgs

Prints JSON with units in the keys. ``--keep DIR`` writes the bags there and keeps them.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fog_drift_compensator.frames import G0
from fog_drift_compensator.io.types import ImuArrays, ScalarArrays
from fog_drift_compensator.io.writer import McapWriter

DPH = np.pi / 180.0 / 3600.0
BATCH_S = 60.0


def write_bag(path: Path, duration_s: float, rate_hz: float, seed: int = 1) -> int:
    """Write the soak bag batch by batch; return the number of Imu messages."""
    rng = np.random.default_rng(seed)
    n_total = int(round(duration_s * rate_hz))
    per = int(round(BATCH_S * rate_hz))
    t0_ns = 1_700_000_000 * 1_000_000_000
    bias = np.array([0.8, -0.4, 0.3]) * DPH
    with McapWriter(path) as w:
        for i in range(0, n_total, per):
            k = np.arange(i, min(i + per, n_total))
            t_s = k / rate_hz
            temp = 22.0 + 16.0 * (1.0 - np.exp(-t_s / 900.0))
            drift = bias + (1.5 * np.exp(-t_s / 300.0) + 0.02 * (temp - 25.0))[:, None] * DPH
            gyro = drift + rng.normal(0.0, 30 * DPH, (k.size, 3))
            acc = rng.normal(0.0, 2e-3, (k.size, 3)) + [0.0, 0.0, G0]
            stamp = t0_ns + np.round(t_s * 1e9).astype(np.int64)
            q = np.tile([0.0, 0.0, 0.0, 1.0], (k.size, 1))
            ocov = np.zeros((k.size, 9))
            ocov[:, 0] = -1.0
            w.write_imu('/imu/data_raw', ImuArrays(stamp, q, gyro, acc, ocov, None, None, 'fog'))
            every = max(1, int(round(rate_hz / 10.0)))
            w.write_temperature('/imu/temperature', ScalarArrays(stamp[::every], temp[::every]))
    return n_total


def _time_v_field(text: str, name: str) -> float | None:
    m = re.search(rf'{re.escape(name)}[^:]*:\s*([0-9.:]+)', text)
    if not m:
        return None
    value = m.group(1)
    if ':' in value:  # h:mm:ss or m:ss.ss
        parts = [float(p) for p in value.split(':')]
        return sum(p * 60.0 ** i for i, p in enumerate(reversed(parts)))
    return float(value)


def replay(bag: Path, out: Path, extra: list[str]) -> dict:
    """Run ``fogdc replay`` under /usr/bin/time -v; peak RSS, times, output check."""
    fogdc = str(Path(sys.executable).with_name('fogdc'))
    cmd = [fogdc, 'replay', str(bag), '-o', str(out), '--progress', 'never', *extra]
    use_time = Path('/usr/bin/time').exists()
    if use_time:
        cmd = ['/usr/bin/time', '-v', *cmd]
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    res = {
        'returncode': proc.returncode,
        'wall_s': wall,
        'peak_rss_mb': None,
        'getrusage_children_maxrss_mb': after / 1024.0 if after > before else None,
        'stderr_tail': proc.stderr.strip().splitlines()[-3:] if proc.returncode else [],
    }
    if use_time:
        rss_kb = _time_v_field(proc.stderr, 'Maximum resident set size')
        res['peak_rss_mb'] = rss_kb / 1024.0 if rss_kb is not None else None
        res['user_s'] = _time_v_field(proc.stderr, 'User time')
        res['system_s'] = _time_v_field(proc.stderr, 'System time')
    else:
        res['peak_rss_mb'] = res['getrusage_children_maxrss_mb']
    return res


def check_output(out: Path) -> dict:
    """Count the corrected messages and check that every rate is finite (streamed)."""
    from fog_drift_compensator.io.reader import iter_imu_chunks

    n = 0
    non_finite = 0
    for chunk in iter_imu_chunks(out, '/imu/data_corrected'):
        n += len(chunk)
        non_finite += int(np.count_nonzero(~np.isfinite(chunk.angular_velocity).all(axis=1)))
    return {'output_messages': n, 'output_non_finite': non_finite}


def soak(duration_s: float, rate_hz: float, work: Path, extra: list[str]) -> dict:
    result: dict = {'duration_s': duration_s, 'rate_hz': rate_hz, 'replay_args': extra,
                    'load_average_1min_start': round(os.getloadavg()[0], 2)}
    runs = {}
    for label, dur in (('tenth', duration_s / 10.0), ('full', duration_s)):
        bag = work / f'soak_{label}.mcap'
        out = work / f'soak_{label}_corrected.mcap'
        t0 = time.perf_counter()
        n = write_bag(bag, dur, rate_hz)
        gen_s = time.perf_counter() - t0
        r = replay(bag, out, extra)
        r.update(input_messages=n, bag_mb=bag.stat().st_size / 1e6, generate_s=gen_s)
        if r['returncode'] == 0:
            r.update(check_output(out))
            r['msgs_per_s'] = n / r['wall_s']
            r['leftover_temp_files'] = sorted(
                p.name for p in work.iterdir() if p.name.startswith('.')
            )
        runs[label] = r
    result['runs'] = runs
    f, t = runs['full'], runs['tenth']
    if f['peak_rss_mb'] and t['peak_rss_mb']:
        result['peak_rss_ratio_full_over_tenth'] = f['peak_rss_mb'] / t['peak_rss_mb']
    result['peak_rss_mb'] = f['peak_rss_mb']
    result['target_peak_rss_mb'] = 500.0
    result['target_met'] = bool(
        f['returncode'] == 0
        and f['peak_rss_mb'] is not None
        and f['peak_rss_mb'] < 500.0
        and f.get('output_messages') == f['input_messages']
        and f.get('output_non_finite') == 0
    )
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=3600.0, help='bag length, s')
    ap.add_argument('--rate', type=float, default=1000.0, help='Imu rate, Hz')
    ap.add_argument('--report', action='store_true',
                    help='also pass --report DIR to replay (report and plots)')
    ap.add_argument('--keep', type=Path, default=None, help='keep the bags in this directory')
    args = ap.parse_args(argv)
    work = args.keep or Path(tempfile.mkdtemp(prefix='fogdc_soak_replay_'))
    work.mkdir(parents=True, exist_ok=True)
    extra = ['--report', str(work / 'report')] if args.report else []
    try:
        print(json.dumps(soak(args.duration, args.rate, work, extra), indent=2))
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
