#!/usr/bin/env python3
"""Where the compensator's heading error on the simulated FOG comes from.

On the static and thermal-ramp FOG recordings of ``benchmarks/compensation.py`` the
compensator's end heading error was several times the random-walk Kalman baseline's, with
about the same drift RMS error, before the bias state's model selection and anchoring
(``bias_state_rate_select_s``, ``bias_state_anchor``; found with this benchmark). The
heading error is

    psi(T) = integral of (omega_z - b_z - true rate_z) dt
           = integral of the white noise dt  -  integral of (b_z - true drift_z) dt,

the first term the same for every method on one record. This benchmark measures the second
term, the estimate's own contribution, over several seeds (so that one noise realisation
does not decide), for the default compensator, variants that switch one mechanism off, and
the Kalman baseline; and its mean per time bin (deg/h), which shows *when* the estimate is
biased (start-up, the end of the warm-up, later).

Variants: ``defaults``; ``before_selection_and_anchor`` (the bias-rate model alone and
the bias state following the source minus the network output: the defaults before
``bias_state_rate_select_s`` and ``bias_state_anchor``); ``no_selection``
(``bias_state_rate_select_s: 0``); ``no_anchor`` (``bias_state_anchor: false``);
``no_evidence_shrink`` (the output not shrunk toward 0 by its own variance);
``no_rate_state`` (the bias a random walk alone); ``network_frozen`` (DRLS gain 1e-12: the
network output stays 0, the bias state alone carries the drift); ``random_walk_only`` (the
network frozen, no shrink, no rate state: the bias state as a plain random-walk Kalman
filter at rest); ``kalman_random_walk`` (the baseline). Seeds 21-26 by default, not the
seeds 11-13 of docs/compensation.md.

Usage::

    .venv/bin/python benchmarks/heading_budget.py [--seeds 21 22 ...] [--duration 1800]
        [--scenarios static thermal_ramp vehicle foreign_trapezoid foreign_sinusoid]
        [--markdown FILE]

Scenarios: the demo scenarios of the project simulator (``commands.demo``) and
``foreign_*``, static FOG records of the independent generator
``benchmarks/foreign_generator.py`` (``FOREIGN_AXES``: a data set the compensator's own
simulator did not make). Prints JSON. Deterministic (seeded); about 8 s per scenario.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import compensation as cb  # noqa: E402
import foreign_generator as fg  # noqa: E402
from fog_drift_compensator.commands.demo import simulate_recording  # noqa: E402
from fog_drift_compensator.compensator import CompensatorConfig  # noqa: E402
from fog_drift_compensator.frames import DPH_PER_RADPS  # noqa: E402

VARIANTS = {
    'defaults': {},
    'before_selection_and_anchor': {'bias_state_rate_select_s': 0.0,
                                    'bias_state_anchor': False},
    'no_selection': {'bias_state_rate_select_s': 0.0},
    'no_anchor': {'bias_state_anchor': False},
    'no_evidence_shrink': {'evidence_shrink': False},
    'no_rate_state': {'bias_state_rate_tau_s': 0.0},
    'network_frozen': {'initial_gain': 1e-12, 'gain_limit': 1e-12},
    'random_walk_only': {'initial_gain': 1e-12, 'gain_limit': 1e-12, 'evidence_shrink': False,
                         'bias_state_rate_tau_s': 0.0},
}
BINS_S = (0, 20, 60, 300, 450, 900, 1800)
#: Records of the second, independent generator (``benchmarks/foreign_generator.py``: numpy
#: only, written from PHYSICS.md, no code shared with ``physics/``): a static FOG, 100 Hz,
#: ARW 0.02 deg/sqrt(h), bias 4 deg/h, warm-up 6 deg/h over 300 s, temperature coefficient
#: 0.05 deg/h/degC, Gauss-Markov 0.1 deg/h over 300 s, rate random walk 0.01 (deg/h)/sqrt(h),
#: no Earth rate; the temperature a trapezoid of +-0.5 degC/min ramps or a 6 degC sinusoid.
FOREIGN_AXES = {'bias_dph': 4.0, 'arw_deg_rt_h': 0.02, 'warmup_amplitude_dph': 6.0,
                'warmup_tau_s': 300.0, 'temp_coef_dph_per_degC': 0.05, 'gm_sigma_dph': 0.1,
                'gm_tau_s': 300.0, 'rrw_dph_rt_h': 0.01}
FOREIGN_TEMPERATURE = {
    'foreign_trapezoid': {'type': 'trapezoid', 'start_degC': 20.0, 'hold_s': 300.0,
                          'ramp_s': 900.0, 'rate_degC_per_min': 0.5},
    'foreign_sinusoid': {'type': 'sinusoid', 'mean_degC': 25.0, 'amplitude_degC': 6.0,
                         'period_s': 1500.0},
    'foreign_table': {'type': 'trapezoid', 'start_degC': 20.0, 'hold_s': 300.0,
                      'ramp_s': 900.0, 'rate_degC_per_min': 0.5},
}
#: ``foreign_table``: the same FOG on a rate table about z, rests of 60 s between rate
#: steps of +-30 and +-90 deg/s (the diagnosis suite's table), so that the training gate
#: closes for 20-30 s at a time while the warm-up and the temperature move the drift.
FOREIGN_MOTION = {'foreign_table': {'type': 'table',
                                    'steps_dps': [0.0, 30.0, 0.0, -30.0, 0.0, 90.0, 0.0,
                                                  -90.0],
                                    'step_s': [60.0, 30.0, 60.0, 30.0, 60.0, 20.0, 60.0,
                                               20.0]}}


def foreign_recording(scenario: str, duration_s: float, seed: int) -> dict:
    """A record of the foreign generator with its true drift: the same spec and seed with
    the white noise scaled to 0 (its draws still taken, so every other random stream is the
    same) gives the rate without white noise; minus the true rate, the drift."""
    spec = {'rate_hz': 100.0, 'duration_s': duration_s,
            'motion': FOREIGN_MOTION.get(scenario, {'type': 'static'}),
            'temperature': FOREIGN_TEMPERATURE[scenario], 'earth_rate': False,
            'axes': {'all': dict(FOREIGN_AXES)}}
    rec = fg.generate(spec, seed)
    quiet = {**spec, 'axes': {'all': {**FOREIGN_AXES, 'arw_deg_rt_h': 0.0}}}
    drift = fg.generate(quiet, seed)['rate_dph'] - rec['truth_dph']
    return {'t_s': rec['t_s'], 'gyro_radps': rec['rate_dph'] / DPH_PER_RADPS,
            'truth_rate_radps': rec['truth_dph'] / DPH_PER_RADPS,
            'truth_drift_radps': drift / DPH_PER_RADPS, 'accel_mps2': rec['accel_mps2'],
            'temperature_degC': rec['temperature_degC'], 'rate_hz': 100.0}


def budget(scenario: str, seeds, duration_s: float) -> dict:
    """Per variant: the estimate's heading contribution (mean and standard error over the
    seeds, deg), drift RMS error on z (deg/h) and the mean z error per time bin (deg/h)."""
    edges = np.array([b for b in BINS_S if b < duration_s] + [duration_s])
    names = [*VARIANTS, 'kalman_random_walk']
    acc: dict[str, dict[str, list]] = {n: {'head': [], 'rms': [], 'bins': []} for n in names}
    kalman = cb.methods('simulated')['kalman_random_walk']
    for seed in seeds:
        rec = (foreign_recording(scenario, duration_s, seed) if scenario in FOREIGN_TEMPERATURE
               else simulate_recording(scenario, duration_s, 100.0, seed))
        t, dt = rec['t_s'], 1.0 / rec['rate_hz']
        truth = rec['truth_drift_radps'][:, 2]
        idx = np.searchsorted(t, edges)
        for name in names:
            if name == 'kalman_random_walk':
                b = kalman(rec['gyro_radps'], rec['rate_hz'], rec['accel_mps2'])
            else:
                cfg = CompensatorConfig().replace(**VARIANTS[name])
                b, _ = cb.compensator_bias(t, rec['gyro_radps'], rec['accel_mps2'],
                                           rec['temperature_degC'], cfg)
            e = b[:, 2] - truth  # rad/s
            a = acc[name]
            a['head'].append(float(-np.rad2deg(np.sum(e) * dt)))
            a['rms'].append(float(np.sqrt(np.mean(e * e)) * DPH_PER_RADPS))
            a['bins'].append([float(e[i:j].mean() * DPH_PER_RADPS)
                              for i, j in zip(idx[:-1], idx[1:], strict=True)])
    out = {}
    for name, a in acc.items():
        h, bins = np.asarray(a['head']), np.asarray(a['bins'])
        out[name] = {
            'estimate_heading_deg_mean': float(h.mean()),
            'estimate_heading_deg_se': (float(h.std(ddof=1) / np.sqrt(h.shape[0]))
                                        if h.shape[0] > 1 else float('nan')),
            'estimate_heading_abs_deg_mean': float(np.abs(h).mean()),
            'drift_rms_error_z_dph_mean': float(np.mean(a['rms'])),
            'mean_error_z_dph_by_bin': {
                f'{int(edges[k])}-{int(edges[k + 1])}_s': round(float(bins[:, k].mean()), 4)
                for k in range(bins.shape[1])},
        }
    return out


def markdown(res: dict, command: str) -> str:
    lines = [
        '# Heading budget of the simulated FOG', '',
        f'Produced by `{command}` (seeded, deterministic). The estimate\'s own contribution '
        'to the end heading error, -integral of (b_z - true drift_z) dt, per variant of the '
        'compensator and for the random-walk Kalman baseline of `benchmarks/compensation.py` '
        '(the integrated white noise, the same for every method on a record, left out); mean '
        'and standard error over the seeds; and the mean z error of the estimate per time '
        'bin (deg/h), which shows when it is biased. Variants: see the docstring of '
        '`benchmarks/heading_budget.py`.', '']
    for scen, rows in res['scenarios'].items():
        bins = list(next(iter(rows.values()))['mean_error_z_dph_by_bin'])
        lines += [f'{scen} (seeds {", ".join(map(str, res["seeds"]))}, {res["duration_s"]:g} s):',
                  '',
                  '| variant | estimate heading, mean ± SE (deg) | mean abs (deg) | drift RMS z '
                  '(deg/h) | ' + ' | '.join(f'mean error {b} (deg/h)' for b in bins) + ' |',
                  '|---' * (4 + len(bins)) + '|']
        for name, r in rows.items():
            lines.append(
                f'| {name} | {r["estimate_heading_deg_mean"]:+.4f} ± '
                f'{r["estimate_heading_deg_se"]:.4f} | {r["estimate_heading_abs_deg_mean"]:.4f} '
                f'| {r["drift_rms_error_z_dph_mean"]:.3f} | '
                + ' | '.join(f'{v:+.3f}' for v in r['mean_error_z_dph_by_bin'].values()) + ' |')
        lines.append('')
    return '\n'.join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--seeds', type=int, nargs='+', default=[21, 22, 23, 24, 25, 26])
    p.add_argument('--duration', type=float, default=1800.0, help='s (default 1800)')
    p.add_argument('--scenarios', nargs='+', default=['static', 'thermal_ramp', 'vehicle'],
                   help='demo scenarios of the project simulator and/or '
                        + ', '.join(FOREIGN_TEMPERATURE) + ' (the foreign generator)')
    p.add_argument('--markdown', help='also write the tables to this file')
    args = p.parse_args(argv)
    res = {'seeds': args.seeds, 'duration_s': args.duration, 'scenarios': {}}
    for scen in args.scenarios:
        res['scenarios'][scen] = budget(scen, args.seeds, args.duration)
        print(f'{scen}: done', file=sys.stderr)
    if args.markdown:
        cmd = 'python benchmarks/heading_budget.py ' + ' '.join(argv if argv is not None
                                                                else sys.argv[1:])
        Path(args.markdown).write_text(markdown(res, cmd.strip()) + '\n')
    print(json.dumps(res, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
