"""Scale-factor corrections on BROAD: the orientation metric against the rate-error metric.

The done-when of issue 15 ranks the compensator on BROAD by the orientation error RMS of a
gyro-only strapdown over the movement phase (``benchmarks/compensation.py``); the
do-no-harm rule (``tests/test_do_no_harm.py``) requires the RMS of the 1 s block means of
(corrected rate - optical rate) to be no worse than the raw rate's. The accelerometer
aiding's scale-factor states (``accel_aiding_scale_std``) lower the first a lot and raise
the second on the fast trials. This script asks whether that is the estimator or the
metrics: it scores, with the same ``score_broad``, the 10 s startup mean bias with a
constant scale-factor correction s common to the three axes, corrected rate
(1 - s) (omega - b), for s on ``GRID``, and, beside it, the aiding with scale-factor states
(``accel_aiding: true``, ``accel_aiding_scale_std: 0.01``) and the rate-optimal per-axis
scale (least squares of the 1 s block means of the optical rate on those of omega, with an
offset, over the whole trial).

If on a trial the s that minimises the orientation error raises the rate error above raw
while the rate error is smallest near s = 0, no scale-factor estimate can lower that
trial's orientation error much and pass the do-no-harm rate test: the two metrics disagree
about the scale factor, not the estimator about the data.

BROAD: Laidig, Caruso, Cereatti, Seel, "BROAD - A Benchmark for Robust Inertial
Orientation Estimation", Data 2021, 6(7), 72, CC BY 4.0 (recorded by Kai Brands,
converted by Daniel Laidig).

Usage::

    .venv/bin/python benchmarks/broad_scale_sensitivity.py [--broad DIR] [--broad-holdout DIR]

JSON on stdout: per trial and s, the orientation error RMS (deg) and the rate error RMS as a
ratio to raw; per trial the orientation-optimal s on the grid, its rate ratio, and the
interval of the grid where the rate ratio is <= 1.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import compensation as cb  # noqa: E402  (the benchmark's loader and scorer)
from fog_drift_compensator.baselines import BASELINES  # noqa: E402
from fog_drift_compensator.compensator import CompensatorConfig  # noqa: E402

SHARED_BROAD = Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'broad'
#: common scale-factor corrections, fractions (corrected = (1 - s) (omega - b))
GRID = (-0.01, -0.0075, -0.005, -0.0025, 0.0, 0.0025, 0.005, 0.0075, 0.01)
AIDING_SCALE = {'accel_aiding': True, 'accel_aiding_scale_std': 0.01}


def rate_optimal_scale(tr: dict) -> list[float]:
    """Per-axis s minimising the 1 s block-mean rate error (with an offset), whole trial."""
    g, opt = tr['gyro'], tr['truth_rate']
    m = int(round(tr['rate_hz']))
    nb = g.shape[0] // m
    ok = np.all(np.isfinite(opt), axis=1)[:nb * m].reshape(nb, m).all(axis=1)
    gm = g[:nb * m].reshape(nb, m, 3)[ok].mean(axis=1)
    om = opt[:nb * m].reshape(nb, m, 3)[ok].mean(axis=1)
    out = []
    for j in range(3):
        a = np.c_[gm[:, j], np.ones(gm.shape[0])]
        c, *_ = np.linalg.lstsq(a, om[:, j], rcond=None)
        out.append(round(float(1.0 - c[0]), 5))
    return out


def trial_scores(path: str) -> dict:
    tr = cb.load_broad(path)
    g = tr['gyro']
    raw = cb.score_broad(tr, np.zeros_like(g))['drift_rms_error_dph']
    b0 = BASELINES['startup_bias_10s'](g, tr['rate_hz'], tr['accel'])
    grid = {}
    for s in GRID:
        sc = cb.score_broad(tr, b0 + s * (g - b0))  # drift such that g - drift = (1-s)(g-b0)
        grid[f'{s:+.4f}'] = {
            'orientation_error_rms_deg': round(sc['orientation_error_rms_deg'], 3),
            'rate_error_ratio_to_raw': round(sc['drift_rms_error_dph'] / raw, 4)}
    best = min(grid, key=lambda k: grid[k]['orientation_error_rms_deg'])
    ok = [float(k) for k, v in grid.items() if v['rate_error_ratio_to_raw'] <= 1.0]
    b, _ = cb.compensator_bias(tr['t_s'], g, tr['accel'], None, CompensatorConfig(**AIDING_SCALE))
    sa = cb.score_broad(tr, b)
    return {'grid': grid,
            'orientation_optimal_s': float(best),
            'orientation_optimal': grid[best],
            'rate_no_worse_than_raw_s': [min(ok), max(ok)] if ok else None,
            'rate_optimal_scale_xyz': rate_optimal_scale(tr),
            'aiding_scale_factor': {
                'orientation_error_rms_deg': round(sa['orientation_error_rms_deg'], 3),
                'rate_error_ratio_to_raw': round(sa['drift_rms_error_dph'] / raw, 4)}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--broad', default=str(SHARED_BROAD), help='directory of BROAD .mat trials')
    ap.add_argument('--broad-holdout', default=None,
                    help='a directory of further BROAD trials (those not in --broad are added)')
    args = ap.parse_args(argv)
    trials = cb.broad_trials(args.broad, trial_scores, args.broad_holdout)
    if not trials:
        print(f'error: no BROAD .mat trials in {args.broad}', file=sys.stderr)
        return 1
    gain = [t for t in trials.values() if t['orientation_optimal_s'] != 0.0
            and t['orientation_optimal']['orientation_error_rms_deg']
            < 0.9 * t['grid']['+0.0000']['orientation_error_rms_deg']]
    conflict = [k for k, t in trials.items() if t['orientation_optimal_s'] != 0.0
                and t['orientation_optimal']['rate_error_ratio_to_raw'] > 1.0]
    print(json.dumps({'trials': trials, 'n_trials': len(trials),
                      'trials_where_a_scale_lowers_orientation_error_10pct': len(gain),
                      'trials_where_the_orientation_optimal_scale_raises_rate_error_above_raw':
                          conflict,
                      'load_average_1min': round(os.getloadavg()[0], 2)}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
