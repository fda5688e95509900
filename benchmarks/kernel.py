#!/usr/bin/env python3
"""DRLS kernel and Compensator throughput (issue: core engine, 'Speed').

Measures in the same run, on the same data:
- eq. (15) DRLS training over precomputed wavelon outputs, L = 30, 2 inputs: the plain
  numpy reference (per-sample loop) and the numba kernel, ns per sample per axis, and their
  ratio; the same training through the estimator object (``DRLS.update``);
- the whole Compensator over arrays (denoise + features + train + compensate), 3 axes:
  samples per second per axis;
- two same-run yardsticks for the kernel: the previous kernel (one fused loop for (15b),
  the normalisation sum and numba's checked division, copied here as it was) and the
  *floor*, the two strict left-to-right sums of every step (the a-priori error
  e = d - w.h and s = sum U h^2, 2L dependent additions) with the same loads but no
  division; the FLOP and division count per sample is printed beside them.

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
from numba import njit

from fog_drift_compensator.compensator import Compensator, CompensatorConfig
from fog_drift_compensator.wnn.drls import DRLS, drls_run, drls_run_reference
from fog_drift_compensator.wnn.network import WaveletNetwork


@njit(cache=True)
def _fused_step(w, U, h, d, lam, gain_limit):  # the kernel before issue 14 (normalised=1)
    L = w.shape[0]
    y = 0.0
    for i in range(L):
        y += w[i] * h[i]
    e = d - y
    if not np.isfinite(e):
        return np.nan
    inv_lam = 1.0 / lam
    s = 0.0
    for i in range(L):
        hi = h[i]
        up = U[i] * inv_lam
        un = up / (1.0 + up * hi * hi)
        if un > gain_limit:
            un = gain_limit
        U[i] = un
        s += un * hi * hi
    g = e / s if s > 1.0 else e
    for i in range(L):
        w[i] += U[i] * h[i] * g
    return e


@njit(cache=True)
def fused_run(H, d, w, U, lam, gain_limit):
    e = np.empty(H.shape[0])
    for k in range(H.shape[0]):
        e[k] = _fused_step(w, U, H[k], d[k], lam, gain_limit)
    return e


@njit(cache=True)
def floor_run(H, d, w, U):
    """The serial part of every step: y = w.h and s = sum U h h, left to right, then a
    weight update so the next y depends on this step (no division)."""
    e = np.empty(H.shape[0])
    L = w.shape[0]
    for k in range(H.shape[0]):
        h = H[k]
        y = 0.0
        for i in range(L):
            y += w[i] * h[i]
        ek = d[k] - y
        s = 0.0
        for i in range(L):
            s += U[i] * h[i] * h[i]
        g = ek * 1e-3 if s > 1.0 else ek
        for i in range(L):
            w[i] += U[i] * h[i] * g
        e[k] = ek
    return e


def _cpu_mhz() -> float | None:
    try:
        with open('/proc/cpuinfo') as fh:
            for line in fh:
                if line.startswith('cpu MHz'):
                    return float(line.split(':')[1])
    except OSError:
        pass
    return None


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
    fused_run(H[:10], d[:10], np.zeros(30), np.ones(30), lam, gl)
    floor_run(H[:10], d[:10], np.zeros(30), np.ones(30))
    # the new kernel must give the old kernel's numbers bit for bit
    w_a, U_a, w_b, U_b = np.zeros(30), np.ones(30), np.zeros(30), np.ones(30)
    same = bool(np.array_equal(drls_run(H, d, w_a, U_a, lam, gl, True),
                               fused_run(H, d, w_b, U_b, lam, gl))
                and np.array_equal(w_a, w_b) and np.array_equal(U_a, U_b))
    t_fast = t_fused = t_floor = np.inf
    for _ in range(args.repeat):  # interleaved, so that load changes hit all three alike
        t_fast = min(t_fast, best_of(fast, 1) / n * 1e9)
        t_fused = min(t_fused, best_of(
            lambda: fused_run(H, d, np.zeros(30), np.ones(30), lam, gl), 1) / n * 1e9)
        t_floor = min(t_floor, best_of(
            lambda: floor_run(H, d, np.zeros(30), np.ones(30) * 1e-3), 1) / n * 1e9)
    t_est = best_of(estimator, args.repeat) / n * 1e9
    t_ref = best_of(ref, 1) / m * 1e9
    mhz = _cpu_mhz()
    L = 30
    # per sample, normalised step: y (L mul + L add), (15b) (3 mul + 1 add + 1 div + 1 cmp
    # per weight), s (2 mul + 1 add), (15a) (2 mul + 1 add), e and g (1 sub, 1 div)
    flops = 2 * L + 6 * L + 3 * L + 3 * L + 2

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
            'bit_identical_to_previous_kernel': same,
            'previous_fused_kernel_ns_per_sample_per_axis': round(t_fused, 1),
            'ratio_previous_over_kernel': round(t_fused / t_fast, 2),
            'floor_two_serial_sums_ns_per_sample': round(t_floor, 1),
            'ratio_kernel_over_floor': round(t_fast / t_floor, 2),
            'flops_per_sample': flops,
            'divisions_per_sample': L + 1,
            'serial_dependent_additions_per_sample': 2 * L,
            'cpu_mhz': mhz,
            'kernel_cycles_per_sample': None if mhz is None else round(t_fast * mhz / 1e3),
            'target_ns_per_sample_per_axis_issue14': 60.0,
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
