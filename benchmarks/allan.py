#!/usr/bin/env python3
"""Overlapping ADEV speed and agreement vs ``allantools.oadev`` (issue 3, 'Speed').

Same data, same run, same cluster sizes: white + random-walk rate noise, 8 h at 400 Hz
(11.52 M samples) per axis by default. Our time includes the noise identification, EDF and
confidence intervals, which allantools.oadev does not compute; the IEEE 952 fit is timed
separately. Prints one JSON object with the ratio allantools_s / ours_s (> 1: faster).

Usage: python benchmarks/allan.py [--hours 8] [--rate-hz 400] [--taus octave] [--repeat 1]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import allantools
import numpy as np

from fog_drift_compensator.analysis.allan import allan_deviation, fit_ieee952


def timed(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--hours', type=float, default=8.0)
    ap.add_argument('--rate-hz', type=float, default=400.0)
    ap.add_argument('--taus', default='octave')
    ap.add_argument('--repeat', type=int, default=1)
    args = ap.parse_args()
    n = int(args.hours * 3600 * args.rate_hz)
    rng = np.random.default_rng(1)
    y = 3.0 * rng.standard_normal(n) + 1e-3 * np.cumsum(rng.standard_normal(n)) + 10.0
    allan_deviation(y[:10_000], args.rate_hz, args.taus)  # numba warm-up (cached compile)
    ours_s, res = timed(lambda: allan_deviation(y, args.rate_hz, args.taus), args.repeat)
    fit_s, _ = timed(lambda: fit_ieee952(res), args.repeat)
    at_s, at = timed(lambda: allantools.oadev(y, rate=args.rate_hz, data_type='freq',
                                              taus=res.tau_s), args.repeat)
    k = len(at[0])
    rel = float(np.max(np.abs(res.adev[:k] / at[1] - 1.0)))
    print(json.dumps({
        'benchmark': 'allan_oadev',
        'samples': n,
        'duration_h': args.hours,
        'rate_hz': args.rate_hz,
        'taus': args.taus,
        'n_taus': int(len(res.tau_s)),
        'ours_s': round(ours_s, 4),
        'ours_fit_s': round(fit_s, 4),
        'allantools_oadev_s': round(at_s, 4),
        'ratio_allantools_over_ours': round(at_s / ours_s, 3),
        'max_rel_diff_vs_allantools': rel,
        'ours_includes': 'ADEV + lag-1 ACF noise id + Greenhall EDF + chi2 CI',
        'machine': {'python': platform.python_version(), 'cpus': os.cpu_count(),
                    'load_average_1min': round(os.getloadavg()[0], 2)},
    }, indent=1))


if __name__ == '__main__':
    main()
