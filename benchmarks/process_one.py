#!/usr/bin/env python3
"""Per-sample core: ``Compensator.process`` with one sample per call (what the ROS node
calls while it keeps up), 3 axes, temperature and acceleration given, default config.

Measured in the same run, on the same record (a FOG at rest with white noise, a slow drift
and a temperature ramp, so that the rest detector opens the gate and DRLS trains):

- per-call time of N = 1 calls (time.perf_counter_ns around each call), after a warm-up:
  p50, p90, p99, p99.9 and max in microseconds, and the same split into the calls that end
  a denoiser hop (wavelet denoising of the window and DRLS over the ready targets) and the
  others, for the run with the lowest p50; p50, p99 and max of every run beside (on a
  shared machine p99 and max follow the preemption by other jobs);
- same-run yardsticks: the batch path's cost per sample (one call over the whole record)
  and a bare numpy call of similar size (``np.add`` of two (1, 3) arrays into a
  preallocated output), each as a ratio.

Prints one JSON object with the machine's 1-min load average at start and end (figures
are only comparable under similar load). Usage:
python benchmarks/process_one.py [--calls N] [--warmup N] [--repeat R]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

from fog_drift_compensator.compensator import Compensator, CompensatorConfig
from fog_drift_compensator.frames import DPH_PER_RADPS

FS_HZ = 100.0


def record(n: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """A FOG at rest: drift 5 deg/h + 1 deg/h per hour, ARW 0.01 deg/sqrt(h), gravity on z,
    temperature rising 1 degC per 1000 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS_HZ
    sigma = 60.0 * 0.01 * np.sqrt(FS_HZ) / DPH_PER_RADPS
    drift = (5.0 + t / 3600.0) / DPH_PER_RADPS
    gyro = drift[:, None] * np.array([1.0, 0.5, -1.0]) + sigma * rng.standard_normal((n, 3))
    accel = np.array([0.0, 0.0, 9.81]) + 0.01 * rng.standard_normal((n, 3))
    temp = 20.0 + 0.001 * t
    return t, gyro, accel, temp


def pct(a: np.ndarray) -> dict[str, float]:
    if a.size == 0:
        return {}
    us = a / 1000.0
    return {'p50_us': float(np.percentile(us, 50)), 'p90_us': float(np.percentile(us, 90)),
            'p99_us': float(np.percentile(us, 99)), 'p99_9_us': float(np.percentile(us, 99.9)),
            'max_us': float(us.max()), 'mean_us': float(us.mean()), 'calls': int(a.size)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--calls', type=int, default=5000, help='timed N = 1 calls (default 5000)')
    p.add_argument('--warmup', type=int, default=3000,
                   help='untimed N = 1 calls before (default 3000)')
    p.add_argument('--repeat', type=int, default=3,
                   help='runs; the one with the lowest p50 is reported (default 3)')
    a = p.parse_args(argv)
    if a.calls < 100 or a.warmup < 1 or a.repeat < 1:
        print('error: --calls >= 100, --warmup >= 1, --repeat >= 1', file=sys.stderr)
        return 2
    load0 = os.getloadavg()[0]
    cfg = CompensatorConfig()
    n = a.warmup + a.calls
    t, gyro, accel, temp = record(n)
    hop, win = cfg.window_hop, cfg.window_size

    # yardstick 1: the batch path over the whole record, per sample
    Compensator(cfg).process(t[:500], gyro[:500], accel_mps2=accel[:500],
                             temperature_degC=temp[:500])  # kernels loaded
    batch_ns = []
    for _ in range(a.repeat):
        c = Compensator(cfg)
        t0 = time.perf_counter_ns()
        c.process(t, gyro, accel_mps2=accel, temperature_degC=temp)
        batch_ns.append((time.perf_counter_ns() - t0) / n)
    batch_per_sample_ns = float(min(batch_ns))

    # yardstick 2: a bare numpy call of similar size
    x, y, out = np.ones((1, 3)), np.ones((1, 3)), np.empty((1, 3))
    bare = np.empty(a.calls, dtype=np.int64)
    for k in range(a.calls):
        t0 = time.perf_counter_ns()
        np.add(x, y, out=out)
        bare[k] = time.perf_counter_ns() - t0
    bare_p50_ns = float(np.percentile(bare, 50))

    # the node's call: views of one row of preallocated buffers
    best: dict[str, object] | None = None
    runs: list[dict[str, float]] = []
    for _ in range(a.repeat):
        c = Compensator(cfg)
        tb, gb, ab, Tb = (np.empty(1), np.empty((1, 3)), np.empty((1, 3)), np.empty(1))
        per = np.empty(a.calls, dtype=np.int64)
        for k in range(n):
            tb[0] = t[k]
            gb[0] = gyro[k]
            ab[0] = accel[k]
            Tb[0] = temp[k]
            t0 = time.perf_counter_ns()
            c.process(tb, gb, accel_mps2=ab, temperature_degC=Tb)
            dt = time.perf_counter_ns() - t0
            if k >= a.warmup:
                per[k - a.warmup] = dt
        idx = np.arange(a.warmup, n)
        hop_end = (idx >= win - 1) & ((idx - (win - 1)) % hop == 0)
        res = {'all': pct(per), 'hop_end_calls': pct(per[hop_end]),
               'other_calls': pct(per[~hop_end]), 'samples_trained': int(c.samples_trained)}
        runs.append({k: res['all'][k] for k in ('p50_us', 'p99_us', 'max_us')})  # type: ignore
        if best is None or res['all']['p50_us'] < best['all']['p50_us']:  # type: ignore
            best = res
    assert best is not None
    allp = best['all']
    assert isinstance(allp, dict)
    load1 = os.getloadavg()[0]
    print(json.dumps({
        'benchmark': 'Compensator.process, N = 1 per call',
        'config': 'default (3 axes, inputs time/temperature/temperature_rate, bias_state '
                  f'level, W {win}, H {hop})',
        'sample_rate_hz': FS_HZ, 'warmup_calls': a.warmup, 'timed_calls': a.calls,
        'repeat': a.repeat,
        'per_call': best,
        'per_call_every_run': runs,  # p99 and max follow the machine's other jobs
        'target_us': {'p50': 25.0, 'p99': 150.0},
        'baseline': {
            'batch_per_sample_ns': batch_per_sample_ns,
            'bare_numpy_add_1x3_p50_ns': bare_p50_ns,
            'ratio_p50_to_batch_per_sample': allp['p50_us'] * 1000.0 / batch_per_sample_ns,
            'ratio_p50_to_bare_numpy_call': allp['p50_us'] * 1000.0 / bare_p50_ns,
        },
        'load_avg_1min': {'start': load0, 'end': load1}, 'cpus': os.cpu_count(),
        'python': platform.python_version(),
    }, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
