#!/usr/bin/env python3
"""DRLS kernel and Compensator throughput (issue: core engine, 'Speed').

Measures in the same run, on the same data:
- eq. (15) DRLS training over precomputed wavelon outputs, L = 30, 2 inputs: the plain
  numpy reference (per-sample loop) and the numba kernel, ns per sample per axis, and their
  ratio; the same training through the estimator object (``DRLS.update``);
- the whole Compensator over arrays (denoise + features + train + compensate), 3 axes:
  samples per second per axis.

Prints one JSON object, with the machine's 1-min load average at start and end (the
figures are only comparable under similar load). Usage:
python benchmarks/kernel.py [--samples N] [--repeat R]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from fog_drift_compensator.compensator import Compensator, CompensatorConfig
from fog_drift_compensator.wnn.drls import DRLS, drls_run, drls_run_reference
from fog_drift_compensator.wnn.network import WaveletNetwork


def best_of(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--samples', type=int, default=1_000_000, help='samples for the kernel')
    ap.add_argument('--reference-samples', type=int, default=20_000,
                    help='samples for the (slow) numpy reference')
    ap.add_argument('--repeat', type=int, default=3, help='best of R runs')
    args = ap.parse_args()
    load_start = os.getloadavg()[0]  # other work on the machine
    rng = np.random.default_rng(0)
    n = args.samples
    t = np.arange(n) / 100.0
    net = WaveletNetwork([0.0, -1.0], [t[-1], 1.0], hidden=30)
    H = np.ascontiguousarray(net.hidden_output(np.c_[t, np.sin(t / 30.0)]))
    d = np.sin(t / 100.0) + 0.1 * rng.standard_normal(n)
    lam, gl = 0.9995, 10.0
    drls_run(H[:10], d[:10], np.zeros(30), np.ones(30), lam, gl, True)  # JIT warm-up

    def fast():
        drls_run(H, d, np.zeros(30), np.ones(30), lam, gl, True)

    m = args.reference_samples

    def ref():
        drls_run_reference(H[:m], d[:m], np.zeros(30), np.ones(30), lam, gl, True)

    def estimator():
        DRLS(30, lam=lam, initial_gain=1.0, gain_limit=gl, normalised=True).update(H, d)

    estimator()  # JIT warm-up
    t_fast = best_of(fast, args.repeat) / n * 1e9
    t_est = best_of(estimator, args.repeat) / n * 1e9
    t_ref = best_of(ref, 1) / m * 1e9

    # whole compensator, 3 axes, default configuration, 'always' training
    nc = min(n, 1_000_000)
    tc = np.arange(nc) / 100.0
    gyro = 1e-5 * rng.standard_normal((nc, 3)) + 5e-5
    temp = 25.0 + 0.001 * tc
    Compensator(CompensatorConfig(training_mode='always')).process(tc[:2000], gyro[:2000],
                                                                    temperature_degC=temp[:2000])

    def comp():
        Compensator(CompensatorConfig(training_mode='always')).process(
            tc, gyro, temperature_degC=temp)

    t_comp = best_of(comp, args.repeat)
    out = {
        'machine': {'cpus': os.cpu_count(), 'python': platform.python_version(),
                    'processor': platform.processor() or platform.machine(),
                    'load_average_1min_start': round(load_start, 2),
                    'load_average_1min_end': round(os.getloadavg()[0], 2)},
        'kernel': {
            'hidden_neurons': 30, 'inputs': 2, 'samples': n,
            'numpy_reference_ns_per_sample_per_axis': round(t_ref, 1),
            'numba_kernel_ns_per_sample_per_axis': round(t_fast, 1),
            'drls_estimator_update_ns_per_sample_per_axis': round(t_est, 1),
            'speedup_ratio': round(t_ref / t_fast, 1),
            'target_ns_per_sample_per_axis': 200.0,
            'target_speedup_ratio': 50.0,
        },
        'compensator': {
            'samples': nc, 'axes': 3,
            'samples_per_s_per_axis': round(nc * 3 / t_comp),
            'samples_per_s_all_axes': round(nc / t_comp),
            'target_samples_per_s_per_axis': 1_000_000,
        },
    }
    print(json.dumps(out, indent=2))


if __name__ == '__main__':
    main()
