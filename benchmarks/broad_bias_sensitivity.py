"""How much the BROAD orientation metric says about the quality of a bias estimate.

``benchmarks/compensation.py`` ranks bias estimators on BROAD by the orientation error RMS
of a gyro-only strapdown over the movement phase. This script scores, with the same
``score_broad``, constant biases taken from the initial rest phase in different ways and
the hindsight bias (the mean of omega - optical rate over the movement phase, the constant
that best explains the rate error in motion), beside the compensator (defaults, and with
the bias-rate state off):

- ``startup_10s``: mean of the first 10 s; ``rest_all``: mean of the whole initial rest;
  ``rest_last_10s``: mean of its last 10 s (the bias closest in time to the motion);
- ``compensator``, ``compensator_held`` (its estimate at the end of the initial rest, held),
  ``compensator_no_rate_state`` (``bias_state_rate_tau_s: 0``);
- ``hindsight_motion``: see above.

If the hindsight bias scores worse than a rest mean, the metric is dominated by errors
other than the bias (the MEMS scale factor, misalignment and timing in motion against the
optical rate), and differences of a few percent between bias estimators are not a ranking
of their bias estimates.

BROAD: Laidig, Caruso, Cereatti, Seel, "BROAD - A Benchmark for Robust Inertial
Orientation Estimation", Data 2021, 6(7), 72, CC BY 4.0 (recorded by Kai Brands,
converted by Daniel Laidig).

Usage::

    .venv/bin/python benchmarks/broad_bias_sensitivity.py [--broad DIR]

JSON on stdout (orientation error RMS per trial and method, deg).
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
from fog_drift_compensator.compensator import CompensatorConfig  # noqa: E402

SHARED_BROAD = Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'broad'


def trial_scores(path: str) -> dict:
    tr = cb.load_broad(path)
    n, fs = len(tr['t_s']), tr['rate_hz']
    g = tr['gyro']
    m0 = int(np.flatnonzero(tr['movement'])[0])
    w10 = int(10 * fs)
    const = {
        'startup_10s': g[:w10].mean(axis=0),
        'rest_all': g[:m0].mean(axis=0),
        'rest_last_10s': g[max(0, m0 - w10):m0].mean(axis=0),
    }
    bias = {k: np.tile(v, (n, 1)) for k, v in const.items()}
    b, _ = cb.compensator_bias(tr['t_s'], g, tr['accel'], None, CompensatorConfig())
    bias['compensator'] = b
    bias['compensator_held'] = np.tile(b[m0 - 1], (n, 1))
    b0, _ = cb.compensator_bias(tr['t_s'], g, tr['accel'], None,
                                CompensatorConfig(bias_state_rate_tau_s=0.0))
    bias['compensator_no_rate_state'] = b0
    e = g - tr['truth_rate']
    ok = np.all(np.isfinite(e), axis=1) & tr['movement']
    bias['hindsight_motion'] = np.tile(e[ok].mean(axis=0), (n, 1))
    return {'initial_rest_s': round(m0 / fs, 2),
            'orientation_error_rms_deg': {k: round(cb.score_broad(tr, v)[
                'orientation_error_rms_deg'], 3) for k, v in bias.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--broad', default=str(SHARED_BROAD), help='directory of BROAD .mat trials')
    args = ap.parse_args(argv)
    trials = cb.broad_trials(args.broad, trial_scores)
    if not trials:
        print(f'error: no BROAD .mat trials in {args.broad}', file=sys.stderr)
        return 1
    names = list(next(iter(trials.values()))['orientation_error_rms_deg'])
    med = {k: round(float(np.median([t['orientation_error_rms_deg'][k]
                                     for t in trials.values()])), 3) for k in names}
    hind_worse = sum(t['orientation_error_rms_deg']['hindsight_motion']
                     > t['orientation_error_rms_deg']['startup_10s'] for t in trials.values())
    print(json.dumps({'trials': trials, 'median_orientation_error_rms_deg': med,
                      'hindsight_worse_than_startup_10s_trials': hind_worse,
                      'n_trials': len(trials),
                      'load_average_1min': round(os.getloadavg()[0], 2)}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
