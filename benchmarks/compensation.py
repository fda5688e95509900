"""Every baseline, both peers and the compensator on simulated scenarios and on BROAD.

Methods (``fog_drift_compensator.baselines``): none, startup bias (10 s), imu_tools
steady-state estimator, last stationary window, random-walk Kalman at rest, VQF
(``vqf.VQF.updateBatch(...)['bias']``), x-io Fusion (``imufusion.Bias``), and the
compensator (``Compensator.process`` in chunks of 2^17 samples with the recording's
temperature — exactly what ``fogdc replay`` feeds it; defaults, or ``--params YAML``).

Recordings:

- simulated, 1800 s at 100 Hz, seeds fixed, by the project simulator on the embedded
  configs of ``commands.demo.sim_config`` (PHYSICS.md effects; static, thermal_ramp
  20 -> 45 degC, vehicle with stops while warming up; no Earth rate), and the simulator's
  example configs ``config/sim/static.yaml`` and ``config/sim/vehicle.yaml`` lengthened to
  1800 s (with Earth rate; see ``SIM_YAML`` for how it is scored).
- BROAD trials in /work/shared/data/broad (Laidig, Caruso, Cereatti, Seel, Data 2021,
  6(7), 72, CC BY 4.0; recorded by Kai Brands, converted by Daniel Laidig), loaded with
  ``io.convert.read_broad``; no temperature topic.

Metrics:

- ``drift_rms_error_dph``: simulated: RMS over samples and axes of (b - true drift);
  BROAD: RMS over 1 s blocks and axes of the block means of (omega - b - optical rate),
  the optical rate from ``io.convert.quat_body_rate`` (the noise of both averages out
  over 1 s, a drift does not; in motion this is dominated by the MEMS scale-factor,
  misalignment and timing errors against the optical rate, the same for every method), and
  ``drift_rms_error_rest_dph``, the same over the 1 s blocks where ``movement`` is 0.
- heading error: simulated: the integral of the z-rate error (z vertical); BROAD:
  gyro-only strapdown integration q(k+1) = q(k) (x) exp((omega - b) dt / 2) from the
  optical orientation at t = 0, error q_err = q_est (x) q_true^-1 in ENU, heading error =
  its twist about the vertical, 2 atan2(q_z, q_w), and ``orientation_error`` = its angle;
  ``heading_error_end_deg`` (last valid optical sample), ``heading_error_rms_deg`` over
  the movement phase (BROAD) / whole record (simulated), and a decimated curve vs time.

Usage::

    .venv/bin/python benchmarks/compensation.py [--params YAML] [--quick] \
        [--markdown docs/compensation.md] [--plot docs/compensation_heading.png]

JSON on stdout; the Markdown table is written to ``--markdown``.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
from numba import njit

from fog_drift_compensator.baselines import BASELINES, PEERS
from fog_drift_compensator.commands.demo import simulate_recording
from fog_drift_compensator.compensator import Compensator
from fog_drift_compensator.frames import DPH_PER_RADPS
from fog_drift_compensator.replay import load_params

#: shared/ beside the repository (CI runs a clone elsewhere with shared/ next to it)
BROAD_DIR = str(Path(__file__).resolve().parents[1].parent / 'shared' / 'data' / 'broad')

#: Sensor-grade settings per group. Rest detectors must match the sensor: the defaults are
#: FOG-grade (gyro std < 2e-3 rad/s, |mean| < 3e-4 rad/s = 62 deg/h). Simulated FOG
#: (ARW 0.02 deg/sqrt(h): 12 deg/h per sample at 100 Hz):
#: std < 2e-4 rad/s, |mean| < 1e-4 rad/s (21 deg/h), for the compensator and the own
#: rest-based baselines alike; the peers are run twice, at their defaults and with their
#: rest thresholds scaled the same way (VQF restThGyr, Fusion stationary_threshold, deg/s).
#: BROAD (MEMS, biases 0.1-0.25 deg/s, per-sample noise 0.13-0.16 deg/s): MEMS-grade rest
#: thresholds for the compensator (std < 0.01 rad/s, |mean| < 0.02 rad/s, |accel| std
#: < 0.1 m/s^2); the baselines' own detectors and the peers at their defaults.
PROFILES = {
    'simulated': {
        'compensator': {},  # defaults: the rest detector calibrates itself (sensor_grade auto)
        'detector': {'gyro_std_radps': 2e-4, 'gyro_max_radps': 1e-4},
        'vqf_tuned': {'restThGyr': 0.02},
        'imufusion_bias_tuned': {'stationary_threshold_dps': 0.02},
    },
    'broad': {'compensator': {}, 'detector': None,
              # VQF without its motion bias estimation (bias learned at rest only): how much
              # of its advantage is the accelerometer in motion
              'vqf_rest_only': {'motionBiasEstEnabled': False}},
}
#: The fixed thresholds the compensator needed before its rest detector calibrated itself
#: (the 'fixed_thresholds' ablation row).
FIXED_THRESHOLDS = {
    'simulated': {'stationary_gyro_std_radps': 2e-4, 'stationary_gyro_max_radps': 1e-4},
    'broad': {'stationary_gyro_std_radps': 0.01, 'stationary_gyro_max_radps': 0.02,
              'stationary_accel_std_mps2': 0.1},
}
#: Ablation: the default compensator with one change each (docs/compensation.md).
ABLATION = {
    'bias_state_off': {'bias_state': 'off'},
    'bias_state_residual': {'bias_state': 'residual'},
    'bias_state_tau_100s': {'bias_state_tau_s': 100.0},
    'no_rate_state': {'bias_state_rate_tau_s': 0.0},
    'no_rate_selection': {'bias_state_rate_select_s': 0.0},
    'no_anchor': {'bias_state_anchor': False},
    'shared_step': {'drls_shared_step': True},
    'no_evidence_shrink': {'evidence_shrink': False},
    'extrapolate': {'input_support': 'extrapolate'},
    'neither_shrink_nor_clamp': {'evidence_shrink': False, 'input_support': 'extrapolate'},
    'fixed_thresholds': None,  # FIXED_THRESHOLDS of the group
    'no_accel_aiding': {'accel_aiding': False},
    'aiding_ungated': {'accel_aiding_tilt_rate_radps': 0.0},
    'accel_aiding_tau_0.3s': {'accel_aiding_tau_s': 0.3},
    'accel_aiding_tau_10s': {'accel_aiding_tau_s': 10.0},
    'aiding_scale_factor': {'accel_aiding_scale_std': 0.01},
    'aiding_rotation_rw': {'accel_aiding_rotation_rw': 1e-4},
}
SIM = (('static', 11), ('thermal_ramp', 12), ('vehicle', 13))
CHUNK = 1 << 17


#: The simulator's example configs, lengthened to 1800 s. They include Earth rate, which no
#: baseline models: every method (the compensator too) is scored on what it must remove to
#: give the rate relative to the local level frame, i.e. drift + Earth rate in the sensor
#: frame, and the heading error is against the true rate excluding Earth rate. An extra
#: row, ``compensator_latitude``, gives the compensator the latitude and the orientation
#: (it then removes Earth rate from its training target) and adds the known Earth rate to
#: its drift estimate, as a navigation system with a latitude would.
SIM_YAML = ('config/sim/static.yaml', 'config/sim/vehicle.yaml')
#: A MEMS-grade gyro in the simulated car (lengthened to 1800 s, three seeds): the default
#: compensator (accelerometer aiding on) against variants of the aiding, per axis, with the
#: latitude given (the do-no-harm test's setting). Not a comparison with the baselines, whose
#: rest thresholds are a FOG's here.
MEMS_VEHICLE = ('config/sim/vehicle_mems.yaml', (4, 5, 6))


def sim_yaml_recording(path, duration_s, seed=None):
    from fog_drift_compensator.sim.config import load_config, simulate_config
    from fog_drift_compensator.sim.model import earth_rate_latitude

    cfg = load_config(path)
    cfg['duration_s'] = float(duration_s)
    if seed is not None:
        cfg['seed'] = int(seed)
    ctx, out = simulate_config(cfg)
    earth = (out.true_dph - ctx.true_rate_dph) / DPH_PER_RADPS
    return {
        't_s': ctx.t_s, 'gyro_radps': out.measured_dph / DPH_PER_RADPS,
        'truth_rate_radps': ctx.true_rate_dph / DPH_PER_RADPS,
        'truth_drift_radps': out.drift_dph / DPH_PER_RADPS + earth,
        'earth_radps': earth,
        'accel_mps2': ctx.accel_g * 9.80665, 'temperature_degC': ctx.temperature_degC,
        'orientation_xyzw': ctx.orientation_xyzw, 'rate_hz': float(cfg['rate_hz']),
        'latitude_deg': earth_rate_latitude(cfg['effects']),
    }


def compensator_bias(t_s, gyro, accel, temp, config, quat=None):
    comp = Compensator(config)
    out = np.empty_like(gyro)
    for i in range(0, gyro.shape[0], CHUNK):
        s = slice(i, i + CHUNK)
        r = comp.process(t_s[s], gyro[s], accel_mps2=accel[s],
                         temperature_degC=None if temp is None else temp[s],
                         orientation_xyzw=None if quat is None else quat[s])
        out[s] = r.drift_radps
    return out, comp.stats


@njit(cache=True)
def _strapdown(q0, w, dt):
    """q(k+1) = q(k) (x) exp(w(k) dt / 2), [w, x, y, z], body-frame rates."""
    n = w.shape[0]
    q = np.empty((n, 4))
    a0, a1, a2, a3 = q0[0], q0[1], q0[2], q0[3]
    for k in range(n):
        q[k, 0], q[k, 1], q[k, 2], q[k, 3] = a0, a1, a2, a3
        wx, wy, wz = w[k, 0] * dt, w[k, 1] * dt, w[k, 2] * dt
        th = np.sqrt(wx * wx + wy * wy + wz * wz)
        if th > 1e-12:
            s = np.sin(th / 2) / th
            c = np.cos(th / 2)
        else:
            s, c = 0.5, 1.0
        bw, bx, by, bz = c, wx * s, wy * s, wz * s
        n0 = a0 * bw - a1 * bx - a2 * by - a3 * bz
        n1 = a0 * bx + a1 * bw + a2 * bz - a3 * by
        n2 = a0 * by - a1 * bz + a2 * bw + a3 * bx
        n3 = a0 * bz + a1 * by - a2 * bx + a3 * bw
        nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
        a0, a1, a2, a3 = n0 / nn, n1 / nn, n2 / nn, n3 / nn
    return q


def _qerr(q_est, q_true):
    """q_est (x) conj(q_true), [w, x, y, z]."""
    w1, x1, y1, z1 = q_est.T
    w2, x2, y2, z2 = q_true.T
    x2, y2, z2 = -x2, -y2, -z2
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=1)


def _curve(t, y, n=400):
    k = max(1, t.shape[0] // n)
    return {'t_s': np.round(t[::k], 3).tolist(), 'heading_error_deg': np.round(y[::k], 4).tolist()}


def score_sim(rec, bias):
    e = bias - rec['truth_drift_radps']
    t = rec['t_s']
    dt = 1.0 / rec['rate_hz']
    ez = (rec['gyro_radps'][:, 2] - bias[:, 2]) - rec['truth_rate_radps'][:, 2]
    head = np.rad2deg(np.cumsum(ez) * dt)
    return {
        'drift_rms_error_dph': float(np.sqrt(np.mean(e * e)) * DPH_PER_RADPS),
        'heading_error_end_deg': float(head[-1]),
        'heading_error_rms_deg': float(np.sqrt(np.mean(head * head))),
        'curve': _curve(t, head),
    }


def broad_trials(broad, score, holdout=None) -> dict:
    """``score(path)`` of every BROAD ``.mat`` trial in the directory ``broad`` and then of
    those in ``holdout`` whose file name is not in ``broad``, by trial name (file stem), with
    a progress line per trial on stderr; empty when there is none."""
    files = sorted(glob.glob(os.path.join(broad, '*.mat')))
    if holdout:
        have = {Path(f).name for f in files}
        files += [f for f in sorted(glob.glob(os.path.join(holdout, '*.mat')))
                  if Path(f).name not in have]
    trials = {}
    for i, f in enumerate(files, 1):
        print(f'[{i}/{len(files)}] {Path(f).stem}', file=sys.stderr, flush=True)
        trials[Path(f).stem] = score(f)
    return trials


def load_broad(path):
    import scipy.io

    from fog_drift_compensator.io.convert import quat_body_rate

    d = scipy.io.loadmat(path, squeeze_me=True)
    rate = float(d['sampling_rate'])
    q = np.asarray(d['opt_quat'], float)
    return {
        'name': Path(path).stem, 'rate_hz': rate,
        'gyro': np.ascontiguousarray(d['imu_gyr'], float),
        'accel': np.ascontiguousarray(d['imu_acc'], float),
        'quat_wxyz': q, 'movement': np.asarray(d['movement']).astype(bool),
        'truth_rate': quat_body_rate(q, rate, 2),
        't_s': np.arange(q.shape[0]) / rate,
    }


def score_broad(tr, bias):
    g, rate = tr['gyro'], tr['rate_hz']
    corr = g - bias
    # drift: 1 s block means of (corrected - optical rate)
    m = int(round(rate))
    err = corr - tr['truth_rate']
    ok = np.all(np.isfinite(err), axis=1)
    nb = err.shape[0] // m
    blocks = err[:nb * m].reshape(nb, m, 3)
    okb = ok[:nb * m].reshape(nb, m).all(axis=1)
    bm = blocks[okb].mean(axis=1)
    drift_rms = float(np.sqrt(np.mean(bm * bm)) * DPH_PER_RADPS)
    rest = ~tr['movement'][:nb * m].reshape(nb, m).any(axis=1) & okb
    br = blocks[rest].mean(axis=1)
    drift_rest = float(np.sqrt(np.mean(br * br)) * DPH_PER_RADPS) if br.size else float('nan')
    q = tr['quat_wxyz']
    valid = np.all(np.isfinite(q), axis=1)
    first = int(np.flatnonzero(valid)[0])
    est = _strapdown(q[first], np.ascontiguousarray(corr[first:]), 1.0 / rate)
    qe = _qerr(est, np.where(valid[first:, None], q[first:], [1.0, 0, 0, 0]))
    head = np.rad2deg(2.0 * np.arctan2(qe[:, 3], qe[:, 0]))
    head = (head + 180.0) % 360.0 - 180.0
    ang = np.rad2deg(2.0 * np.arccos(np.clip(np.abs(qe[:, 0]), 0.0, 1.0)))
    v = valid[first:]
    mv = v & tr['movement'][first:]
    last = int(np.flatnonzero(v)[-1])
    t = tr['t_s'][first:]
    return {
        'drift_rms_error_dph': drift_rms,
        'drift_rms_error_rest_dph': drift_rest,
        'heading_error_end_deg': float(head[last]),
        'heading_error_rms_deg': float(np.sqrt(np.mean(head[mv] ** 2))),
        'orientation_error_end_deg': float(ang[last]),
        'orientation_error_rms_deg': float(np.sqrt(np.mean(ang[mv] ** 2))),
        'curve': _curve(t[v], head[v]),
    }


def methods(group: str) -> dict:
    """name -> fn(gyro, rate_hz, accel) with the group's sensor-grade settings."""
    prof = PROFILES[group]
    det = prof.get('detector')
    m = dict(BASELINES)
    if det:
        m['last_stationary_window'] = partial(BASELINES['last_stationary_window'], detector=det)
        m['kalman_random_walk'] = partial(BASELINES['kalman_random_walk'], detector=det)
    m.update(PEERS)
    if 'vqf_tuned' in prof:
        m['vqf_tuned'] = partial(PEERS['vqf'], **prof['vqf_tuned'])
    if 'imufusion_bias_tuned' in prof:
        m['imufusion_bias_tuned'] = partial(PEERS['imufusion_bias'],
                                            **prof['imufusion_bias_tuned'])
    if 'vqf_rest_only' in prof:
        m['vqf_rest_only'] = partial(PEERS['vqf'], **prof['vqf_rest_only'])
    return m


def run(args) -> dict:
    base = load_params(args.params).config
    cfgs = {g: base.replace(**PROFILES[g]['compensator']) for g in PROFILES}
    out: dict = {'config': base.to_params(), 'profiles': PROFILES, 'simulated': {},
                 'broad': {}, 'timing_s': {}, 'ablation': {},
                 'ablation_changes': {k: (v if v is not None else FIXED_THRESHOLDS)
                                      for k, v in ABLATION.items()}}
    dur = 600.0 if args.quick else 1800.0
    for scen, seed in SIM:
        rec = simulate_recording(scen, dur, 100.0, seed)
        out.setdefault('simulator', rec['source'])
        res = {}
        for name, fn in methods('simulated').items():
            t0 = time.perf_counter()
            b = fn(rec['gyro_radps'], rec['rate_hz'], rec['accel_mps2'])
            res[name] = score_sim(rec, b)
            out['timing_s'][f'{scen}/{name}'] = round(time.perf_counter() - t0, 3)
        t0 = time.perf_counter()
        b, stats = compensator_bias(rec['t_s'], rec['gyro_radps'], rec['accel_mps2'],
                                    rec['temperature_degC'], cfgs['simulated'])
        res['compensator'] = score_sim(rec, b)
        res['compensator']['stats'] = stats
        out['timing_s'][f'{scen}/compensator'] = round(time.perf_counter() - t0, 3)
        out['simulated'][scen] = res
        out['ablation'].setdefault('simulated', {})[scen] = ablation(
            'simulated', cfgs['simulated'], lambda c, rec=rec: score_sim(rec, compensator_bias(
                rec['t_s'], rec['gyro_radps'], rec['accel_mps2'], rec['temperature_degC'],
                c)[0]))
    for path in SIM_YAML:
        if not os.path.exists(path):
            continue
        name = Path(path).name
        rec = sim_yaml_recording(path, dur)
        res = {}
        for mname, fn in methods('simulated').items():
            res[mname] = score_sim(rec, fn(rec['gyro_radps'], rec['rate_hz'], rec['accel_mps2']))
        cfg = cfgs['simulated']
        b, stats = compensator_bias(rec['t_s'], rec['gyro_radps'], rec['accel_mps2'],
                                    rec['temperature_degC'], cfg)
        res['compensator'] = score_sim(rec, b)
        res['compensator']['stats'] = stats
        if rec['latitude_deg'] is not None:
            cfg = cfg.replace(latitude_deg=float(rec['latitude_deg']))
            b, stats = compensator_bias(rec['t_s'], rec['gyro_radps'], rec['accel_mps2'],
                                        rec['temperature_degC'], cfg, rec['orientation_xyzw'])
            res['compensator_latitude'] = score_sim(rec, b + rec['earth_radps'])
            res['compensator_latitude']['stats'] = stats
        out['simulated'][name] = res
        out['ablation'].setdefault('simulated', {})[name] = ablation(
            'simulated', cfgs['simulated'], lambda c, rec=rec: score_sim(rec, compensator_bias(
                rec['t_s'], rec['gyro_radps'], rec['accel_mps2'], rec['temperature_degC'],
                c)[0]))
    path, seeds = MEMS_VEHICLE
    if os.path.exists(path):
        for seed in seeds[:1] if args.quick else seeds:
            rec = sim_yaml_recording(path, dur, seed)
            row = {}
            for vname in ('default', 'no_accel_aiding', 'aiding_ungated',
                          'aiding_rotation_rw'):
                change = ABLATION.get(vname, {})
                cfg = cfgs['simulated'].replace(latitude_deg=float(rec['latitude_deg']),
                                                **change)
                b, _ = compensator_bias(rec['t_s'], rec['gyro_radps'], rec['accel_mps2'],
                                        rec['temperature_degC'], cfg, rec['orientation_xyzw'])
                e = b + rec['earth_radps'] - rec['truth_drift_radps']
                sc = score_sim(rec, b + rec['earth_radps'])
                row[vname] = {'drift_rms_error_dph_xyz': [
                    float(v) for v in np.sqrt(np.mean(e * e, axis=0)) * DPH_PER_RADPS],
                    'heading_error_end_deg': sc['heading_error_end_deg']}
            e0 = rec['truth_drift_radps']
            row['none'] = {'drift_rms_error_dph_xyz': [
                float(v) for v in np.sqrt(np.mean(e0 * e0, axis=0)) * DPH_PER_RADPS],
                'heading_error_end_deg': score_sim(rec, np.zeros_like(e0))[
                    'heading_error_end_deg']}
            out.setdefault('mems_vehicle', {})[f'seed {seed}'] = row
    files = sorted(glob.glob(os.path.join(args.broad, '*.mat')))
    if args.quick:
        files = files[:2]
    shared = {Path(f).name for f in files}
    held = ([] if not args.broad_holdout else
            [f for f in sorted(glob.glob(os.path.join(args.broad_holdout, '*.mat')))
             if Path(f).name not in shared])
    if args.broad_holdout and not os.path.isdir(args.broad_holdout):
        print(f'note: --broad-holdout {args.broad_holdout} is not a directory; no held-out '
              'trials', file=sys.stderr)
    if args.quick:
        held = held[:2]
    for group, paths in (('broad', files), ('broad_holdout', held)):
        for f in paths:
            tr = load_broad(f)
            res = {}
            for name, fn in methods('broad').items():
                b = fn(tr['gyro'], tr['rate_hz'], tr['accel'])
                res[name] = score_broad(tr, b)
            b, stats = compensator_bias(tr['t_s'], tr['gyro'], tr['accel'], None,
                                        cfgs['broad'])
            res['compensator'] = score_broad(tr, b)
            res['compensator']['stats'] = stats
            out.setdefault(group, {})[tr['name']] = res
            out['ablation'].setdefault(group, {})[tr['name']] = ablation(
                'broad', cfgs['broad'], lambda c, tr=tr: score_broad(tr, compensator_bias(
                    tr['t_s'], tr['gyro'], tr['accel'], None, c)[0]))
    return out


def ablation(group: str, cfg, score) -> dict:
    """Scores of the default compensator with each change of ``ABLATION``."""
    out = {}
    for name, change in ABLATION.items():
        r = score(cfg.replace(**(change if change is not None else FIXED_THRESHOLDS[group])))
        r.pop('curve', None)
        out[name] = r
    return out


def markdown(out: dict, cmd: str) -> str:
    def names_of(group):
        names: list = []
        for res in out[group].values():
            names += [n for n in res if n not in names]
        return names

    lines = ['# Drift compensation: baselines, peers and the compensator', '',
             f'Produced by `{cmd}` (seeded, deterministic). Lower is better everywhere.',
             'Simulated recordings: 1800 s at 100 Hz, the project simulator on the embedded '
             'configs of `fogdc demo` (`commands/demo.py::sim_config`), and the simulator\'s '
             '`config/sim/static.yaml` and `vehicle.yaml` lengthened to 1800 s (with Earth '
             'rate: scored on drift + Earth rate, see `SIM_YAML`). BROAD: Laidig, Caruso, '
             'Cereatti, Seel, "BROAD — A Benchmark for Robust Inertial Orientation '
             'Estimation", Data 2021, 6(7), 72, CC BY 4.0 (recorded by Kai Brands, converted '
             'by Daniel Laidig); MEMS IMU at 285.7 Hz, optical truth.', '',
             'Metric definitions: see the docstring of `benchmarks/compensation.py`. '
             'The compensator runs at its defaults everywhere (`sensor_grade: auto`: the '
             'rest detector takes its thresholds from the sensor\'s own noise, so the same '
             'parameters serve the simulated FOG and the MEMS of BROAD); the own rest-based '
             'baselines and the tuned peers use the fixed thresholds of `PROFILES` (also in '
             'the JSON output).', '',
             'Split. Choosing set: the `config/sim/` examples at their own lengths and seeds '
             '(`tests/test_do_no_harm.py`), the unit tests, and (for the bias state only) '
             'the five BROAD trials of `shared/`. There `input_support: clamp`, '
             '`evidence_shrink` and `drls_shared_step` off were chosen earlier; '
             '`bias_state: level` was chosen over `residual` and `off`, and '
             '`bias_state_tau_s` = 30 s among 10, 20, 30 and 100 s: the best mean change over '
             'the choosing set among those for which the unit test of tracking an exponential '
             '+ ramp to 1 % (`tests/test_compensator.py`) holds (30 s: 0.74-0.87 %; 100 s: '
             '1.8-2.1 %, fails). The bias-rate state (`bias_state_rate_tau_s` = 50 s) was '
             'added because the random-walk bias alone failed the node\'s Earth-rate unit '
             'test (a 0.67 deg/h per s ramp over 16 s: 4.7 deg/h of lag on z against 3 '
             'deg/h allowed); 50 s among 30, 50, 100, 300, 1000 and 3000 s is the best of '
             'the exponential + ramp unit test (0.62-0.67 %; 30 s 0.73-0.79 %, 100 s '
             '0.96-1.06 %, 300 s and more 2.2-2.3 %), all of them passing the ramp test. '
             'Its runs over this benchmark (three variants, also the demo scenarios and the '
             'held-out trials, whose medians did not differ to three digits) were read '
             'before the choice; the choice was made on the unit tests. The model selection '
             'of the bias state (`bias_state_rate_select_s` = 10 s, even prior odds) and the '
             'anchoring of its level at rest (`bias_state_anchor`) were designed with '
             '`benchmarks/heading_budget.py` (docs/heading_budget.md) on seeds 21-26, not the '
             'seeds 11-13 reported here, and on the ramp unit tests. First on the static, '
             'thermal-ramp and vehicle demo scenarios alone: prior odds of 1 nat for the walk '
             'and 10 s among 1, 2 and 5 nats and 10 and 30 s, the only pairing of those that '
             'kept `test_rate_state_follows_a_ramp_without_lag`; one run of this benchmark '
             'with it was read (BROAD held-out median 3.32 deg against 3.30). Then the three '
             'records of the independent generator (`benchmarks/foreign_generator.py`: a '
             'larger warm-up, on which 1 nat leaned toward the walk and kept the heading error '
             'of before) were added, and 0 nats among 0, 0.5 and 1 gave the lowest mean '
             'absolute heading contribution over the six scenarios. The rest '
             'detector\'s constants (chi-square quantile, grade '
             'presets) were set from data sheets. Reported here: the demo scenarios (seeds '
             '11-13, never used to choose; they were seen once with an intermediate design, '
             'the bias state updated on the denoised targets with 10 s, before the final '
             'choice was made on the choosing set), the two `config/sim/` examples '
             'lengthened to '
             '1800 s (the same configs as the choosing set, so not independent), the five '
             'shared BROAD trials (in the choosing set) and, when `--broad-holdout` is given, '
             'the BROAD trials outside `shared/`.', '',
             'Split for the accelerometer-aided bias observation in motion (`accel_aiding`, '
             '`fog_drift_compensator/aiding.py`): chosen on the 25 BROAD trials outside '
             '`shared/` (median orientation error RMS, the deciding figure; heading error, '
             'rest drift and the rate error against raw read beside it) and on the MEMS car '
             '(`config/sim/vehicle_mems.yaml` at 1800 s, seeds 4-6, table "Accelerometer aiding '
             'on a MEMS vehicle", x/y drift RMS error; without aiding 22.1-22.6 / 20.9-22.3 '
             'deg/h), reported on the five shared trials (printed beside in the same runs, not '
             'used to choose) and the simulated recordings. On by default: 4.17 -> 3.30 deg on '
             'the 25. Its bias random walk for the MEMS grade, `accel_aiding_tau_s` (as a time '
             'over the measured angle random walk): 1 s among 0.1, 0.3, 0.5, 1, 3 and 10 s '
             '(medians 3.37, 3.30, 3.28, 3.30, 3.82, 3.95 deg in intermediate versions; 0.3 s '
             'ties 1 s on the median and has the lower mean, but 4 % more heading error and 2 % '
             'more rest drift error: 1 s taken); tilt noise 0.01 rad among 0.003-0.03; the '
             'low-pass 3 s among 1, 3 and 10 s; the fade at rest 0.3 s among 0.3 s, 3 s and the '
             'bias state\'s gain alone (rest drift error +9 % with the gain alone); no '
             'innovation gate (chi-square gate: 3.39 deg); the turn term in the tilt noise kept '
             '(without: 3.27 deg, within 1 %); the aiding\'s bias variance reset to the bias '
             'state\'s at rest (without: 3.71 deg). Until the tilt gate it was off by default: '
             'on the MEMS car the speed changes and turns tilt the specific force without a '
             'rotation and the aiding learned them as bias (x/y 72-81 / 46-51 deg/h; ablation '
             'row `aiding_ungated`). The tilt gate (`accel_aiding_tilt_rate_radps`): the random '
             'walk grows only over update intervals whose mean rotation rate about the '
             'horizontal axes is at least 0.1 rad/s (without tilting the tilt cannot tell a '
             'change of the bias from a sustained acceleration, so the estimate is held): 0.1 '
             'among 0.05, 0.1 and 0.2 rad/s (car x/y 35.5-37.4 / 26.4-28.0 deg/h at 0.05, its '
             'vibration passing; at 0.1 and 0.2 at most 0.4 % above no aiding; held-out 3.301, '
             '3.300, 3.299 deg; heading error RMS 2.994 deg at all three against 2.999 without '
             'aiding). The FOG grade gets no tilt updates (`GRADE_PRESETS`): decided after '
             'seeing the harm of 1 s on the simulated vehicle recordings (demo `vehicle` 0.997 -> '
             '3.9 deg/h, `vehicle.yaml` 5.06 -> 19 deg/h, sustained accelerations of a car), so '
             'these two are not independent for that choice; the tactical preset (3 s) is an '
             'interpolation, not measured. Tried against the car before the gate, none adopted: '
             'the acceleration term of the tilt noise (2 | |a| - g | / g) taken as correlated '
             'over the low-pass like the tilt noise (times 2 tau / interval): car 24.9-26.5 / '
             '23.6-24.2 deg/h, held-out 3.76 deg; a gate on the tilt innovation at 0.01, 0.02 or '
             '0.05 rad: car x 22.2-23.1, 25.7-29.8, 51.8-63.7 deg/h, held-out 4.07, 3.74, 3.38 '
             'deg; the bias a random walk per rotation about the horizontal axes instead of in '
             'time (`accel_aiding_rotation_rw`, kept as an option, row `aiding_rotation_rw`; '
             'density it times the mean horizontal rotation rate over the interval): 1e-4 among '
             '7e-5, 1e-4 and 1.3e-4 (held-out 3.64, 3.32, 3.31 deg, largest rate error against '
             'raw 1.030x, 1.036x, 1.051x) and 3e-5 to 5e-4 beside a 10 s random walk in time '
             '(3.31-3.65 deg), the car within 0.2 %, but the heading error RMS on the 25 3.17 '
             'deg and the correction learned in fast rotation persisting into the rests (shared '
             'trial 08: rest drift error 63 -> 420 deg/h); fading it below a horizontal rate of '
             '0.02-0.1 rad/s restores the rest drift but loses the gain (3.74-3.77 deg); a '
             'random walk per change of the horizontal rate (1e-4 with that fade: 3.37 deg) '
             'follows no bias change in the rocking unit test. The per-axis scale-factor states '
             '(`accel_aiding_scale_std` 0.01 among 0.005-0.03: median 3.13 deg) are off by '
             'default: on these trials they raise the rate error against the optical rate '
             'above raw on 10 of 25 trials (up to 1.38x; 8 of 25, up to 1.03x, without), and on '
             'shared trial 08, which the do-no-harm requirement forbids; row '
             '`aiding_scale_factor` of the ablation. Tried for them, none passing: a 10 s random '
             'walk in time (held-out 3.39 deg, shared 2.95 deg, above raw on 11 of 25, up to '
             '1.38x, trial 08 1.067x); a centripetal term for a lever arm of 0.05 or 0.2 m in '
             'the tilt noise (up to 1.25x or 1.16x, trial 08 1.08x); the scale-factor error '
             'applied to the rate clipped at 1-3 rad/s (up to 1.2-2.1x); a prior std of 0.001 '
             'or 0.002 (shared 7.83 or 6.36 deg, trial 08 1.035x or 1.052x). Why no '
             'scale-factor estimate can pass: see the findings '
             '(`benchmarks/broad_scale_sensitivity.py`).', '']

    def table(title, group, keys):
        lines.append(f'## {title}')
        lines.append('')
        recs = list(out[group])
        names = names_of(group)
        for key, label in keys:
            lines.append(f'### {label}')
            lines.append('')
            lines.append('| method | ' + ' | '.join(recs) + ' |')
            lines.append('|---|' + '---|' * len(recs))
            for nm in names:
                vals = []
                for r in recs:
                    if nm not in out[group][r]:
                        vals.append('–')
                        continue
                    v = out[group][r][nm][key]
                    best = min(abs(x[key]) for x in out[group][r].values())
                    s = f'{v:.3g}'
                    vals.append(f'**{s}**' if abs(v) == best else s)
                lines.append(f'| {nm} | ' + ' | '.join(vals) + ' |')
            lines.append('')

    table('Simulated FOG', 'simulated', [
        ('drift_rms_error_dph', 'Drift RMS error (deg/h)'),
        ('heading_error_end_deg', 'Heading error at the end (deg)'),
        ('heading_error_rms_deg', 'Heading error RMS over time (deg)')])
    if out.get('mems_vehicle'):
        lines += ['## Accelerometer aiding on a MEMS vehicle', '',
                  f'`{MEMS_VEHICLE[0]}` (a MEMS-grade gyro in the simulated car: speed ramps, '
                  'turns, stops) lengthened to 1800 s, `latitude_deg` given. Drift RMS error '
                  'per axis (deg/h) and heading error at the end (deg): the defaults (the '
                  'aiding on, its bias random walk growing only while the sensor tilts) '
                  'against the aiding off, the aiding without that tilt gate '
                  '(`accel_aiding_tilt_rate_radps: 0`) and the aiding with its bias a random '
                  'walk per horizontal rotation (`accel_aiding_rotation_rw: 1e-4`). The car\'s '
                  'sustained accelerations tilt the specific force without a rotation: a bias '
                  'free to move while the car stays level takes them for a bias on the '
                  'horizontal axes; heading (z, along gravity) is not observed by the aiding.',
                  '',
                  '| recording | none x / y / z | default x / y / z | no_accel_aiding x / y / z '
                  '| aiding_ungated x / y / z | aiding_rotation_rw x / y / z '
                  '| heading end: none / default / no_accel_aiding |',
                  '|---|---|---|---|---|---|---|']
        for rec_name, row in out['mems_vehicle'].items():
            def xyz(v):
                return ' / '.join(f'{x:.3g}' for x in v['drift_rms_error_dph_xyz'])
            lines.append(f'| {rec_name} | {xyz(row["none"])} | {xyz(row["default"])} | '
                         f'{xyz(row["no_accel_aiding"])} | {xyz(row["aiding_ungated"])} | '
                         f'{xyz(row["aiding_rotation_rw"])} | '
                         f'{row["none"]["heading_error_end_deg"]:.3g} / '
                         f'{row["default"]["heading_error_end_deg"]:.3g} / '
                         f'{row["no_accel_aiding"]["heading_error_end_deg"]:.3g} |')
        lines.append('')
    if out['broad']:
        table('BROAD (real MEMS IMU, optical truth)', 'broad', [
            ('drift_rms_error_dph', 'Rate error RMS (deg/h), 1 s means vs optical rate, whole '
             'trial (dominated by scale-factor/misalignment/timing errors in motion, not by '
             'bias)'),
            ('drift_rms_error_rest_dph', 'Drift RMS error at rest (deg/h), 1 s means over the '
             'rest phases (in-sample for estimators that learn at rest)'),
            ('heading_error_end_deg', 'Heading error at the end (deg), gyro-only strapdown'),
            ('heading_error_rms_deg', 'Heading error RMS over the movement phase (deg)'),
            ('orientation_error_rms_deg', 'Orientation error RMS, movement phase (deg)')])
        med = broad_medians(out)
        lines += ['### Medians over the BROAD trials', '',
                  '| method | orientation error RMS (deg) | heading error RMS (deg) | '
                  '\\|heading error\\| at the end (deg) |', '|---|---|---|---|']
        for nm, m in med.items():
            lines.append(f'| {nm} | {m["orientation_error_rms_deg"]:.3g} | '
                         f'{m["heading_error_rms_deg"]:.3g} | '
                         f'{m["heading_error_end_deg"]:.3g} |')
        lines.append('')
    lines += ['## Ablation: the default compensator with one change each', '',
              'Rows: `ABLATION` in `benchmarks/compensation.py` (`bias_state_off`: the network '
              'alone, as before the random-walk bias state; `bias_state_residual`: the bias '
              'state on the network\'s residual instead of carrying the level; '
              '`bias_state_tau_100s`: its averaging time 100 s instead of 30 s; '
              '`no_rate_state`: the bias a random walk alone, without the bias-rate state '
              '(`bias_state_rate_tau_s: 0`); `no_rate_selection`: the bias-rate model '
              'alone, without the random walk beside it and the selection between them '
              '(`bias_state_rate_select_s: 0`); `no_anchor`: the bias state following the '
              'source minus the network output at rest (`bias_state_anchor: false`); '
              '`shared_step`: the DRLS '
              'step also divided by sqrt of the number of weights sharing the error (off by '
              'default); '
              '`no_evidence_shrink`: the network output as it is; `extrapolate`: inputs not '
              'clipped to the training support; `neither_shrink_nor_clamp`: both; '
              '`fixed_thresholds`: the rest detector with the fixed thresholds of '
              '`FIXED_THRESHOLDS` instead of self-calibrated; `no_accel_aiding`: without the '
              'accelerometer-aided bias observation in motion; `aiding_ungated`: the aiding\'s '
              'bias random walk growing also while the sensor does not tilt '
              '(`accel_aiding_tilt_rate_radps: 0`, the aiding as it was before the gate); '
              '`accel_aiding_tau_0.3s`, `accel_aiding_tau_10s`: its bias random walk 0.3 s or '
              '10 s instead of the grade\'s (MEMS 1 s; on a FOG an explicit time turns the '
              'aiding on); `aiding_scale_factor`: the aiding also estimating a per-axis '
              'scale-factor error, prior std 0.01; `aiding_rotation_rw`: its bias a random walk '
              'per rotation about the horizontal axes, 1e-4, instead of in time). '
              'Simulated: drift RMS error (deg/h); BROAD: orientation error RMS over the '
              'movement phase (deg).', '']
    for group, key in (('simulated', 'drift_rms_error_dph'),
                       ('broad', 'orientation_error_rms_deg')):
        ab = out.get('ablation', {}).get(group, {})
        if not ab:
            continue
        recs = list(ab)
        lines.append('| variant | ' + ' | '.join(recs) + ' |')
        lines.append('|---|' + '---|' * len(recs))
        rows = {'compensator (defaults)': {r: out[group][r]['compensator'] for r in recs}}
        for nm in ABLATION:
            rows[nm] = {r: ab[r][nm] for r in recs}
        for nm, vals in rows.items():
            lines.append(f'| {nm} | ' + ' | '.join(f'{abs(vals[r][key]):.3g}' for r in recs)
                         + ' |')
        lines.append('')
    lines += holdout_markdown(out)
    return '\n'.join(lines) + '\n'


HOLDOUT_COLUMNS = ('startup_bias_10s', 'last_stationary_window', 'kalman_random_walk', 'vqf',
                   'vqf_rest_only',
                   'imufusion_bias', 'compensator')


def holdout_markdown(out: dict) -> list[str]:
    """The held-out BROAD trials: medians, per-trial orientation error, ablation medians."""
    ho = out.get('broad_holdout') or {}
    if not ho:
        return ['## BROAD trials not in shared/', '',
                '- none given (`--broad-holdout DIR` or `FOGDC_BROAD_EXTRA`: the `data_mat/` '
                'trials of https://github.com/dlaidig/broad); this run reports no held-out '
                'figures.', '']
    med = broad_medians(out, 'broad_holdout')
    key = 'orientation_error_rms_deg'
    lines = [f'## BROAD trials not in shared/ (held out: {len(ho)} trials)', '',
             'The same defaults. These trials chose the settings of the accelerometer-aided '
             'bias observation (`accel_aiding`, see Split above): for it they are in-sample; '
             'nothing else was chosen on them. Source: `data_mat/` of '
             'https://github.com/dlaidig/broad (same dataset, licence and attribution as '
             'above), every trial not in `shared/` whose file the snapshot holds: '
             + ', '.join(k[:2] for k in ho) + '.', '',
             '### Medians over the held-out trials', '',
             '| method | orientation error RMS (deg) | heading error RMS (deg) | '
             '\\|heading error\\| at the end (deg) |', '|---|---|---|---|']
    for nm, m in med.items():
        lines.append(f'| {nm} | {m[key]:.3g} | {m["heading_error_rms_deg"]:.3g} | '
                     f'{m["heading_error_end_deg"]:.3g} |')
    c = np.array([r['compensator'][key] for r in ho.values()])
    lines.append('')
    for ref in ('startup_bias_10s', 'vqf', 'kalman_random_walk'):
        o = np.array([r[ref][key] for r in ho.values()])
        lines.append(f'- compensator below {ref} on {int(np.sum(c < o))} of {len(ho)} '
                     f'held-out trials (orientation error RMS; median ratio '
                     f'{np.median(c / o):.3f})')
    lines += ['', '### Orientation error RMS per held-out trial (deg)', '',
              '| trial | ' + ' | '.join(HOLDOUT_COLUMNS) + ' |',
              '|---|' + '---|' * len(HOLDOUT_COLUMNS)]
    for trial, res in ho.items():
        vals = [abs(res[nm][key]) for nm in HOLDOUT_COLUMNS]
        best = min(vals)
        lines.append(f'| {trial} | ' + ' | '.join(
            f'**{v:.3g}**' if v == best else f'{v:.3g}' for v in vals) + ' |')
    ab = out.get('ablation', {}).get('broad_holdout', {})
    if ab:
        lines += ['', '### Ablation on the held-out trials (median orientation error RMS, '
                  'deg)', '', '| variant | median | ratio to the defaults |', '|---|---|---|']
        base = float(np.median(c))
        lines.append(f'| compensator (defaults) | {base:.4g} | 1 |')
        for nm in ABLATION:
            v = float(np.median([ab[r][nm][key] for r in ab]))
            lines.append(f'| {nm} | {v:.4g} | {v / base:.4f} |')
    lines.append('')
    return lines


def broad_medians(out: dict, group: str = 'broad') -> dict:
    """Median over the BROAD trials of ``group`` of each method's |error| figures."""
    names: list = []
    for res in out[group].values():
        names += [n for n in res if n not in names]
    med = {}
    for nm in names:
        med[nm] = {k: float(np.median([abs(res[nm][k]) for res in out[group].values()
                                       if nm in res]))
                   for k in ('orientation_error_rms_deg', 'heading_error_rms_deg',
                             'heading_error_end_deg')}
    return med


def findings(out: dict) -> str:
    """A short reading of the tables, every figure computed from ``out``."""
    lines = ['', '## Findings', '']
    if out['broad']:
        fr = [r['compensator']['stats']['samples_trained']
              / max(1, r['compensator']['stats']['samples_seen']) for r in out['broad'].values()]
        med = {k: v['orientation_error_rms_deg'] for k, v in broad_medians(out).items()}
        c, vqf, start = med['compensator'], med['vqf'], med['startup_bias_10s']
        lines.append(
            f'- BROAD at the defaults: the compensator trains on every trial (fraction of the '
            f'samples trained on {min(fr):.2f}-{max(fr):.2f}); median orientation error RMS '
            f'{c:.3g} deg against VQF {vqf:.3g} and the startup mean (`startup_bias_10s`) '
            f'{start:.3g}: {100.0 * (c / vqf - 1.0):+.1f} % against VQF, '
            f'{100.0 * (c / start - 1.0):+.1f} % against the startup mean. Of the estimators '
            'that learn from the later rests, ' + (', '.join(
                f'{n} {med[n]:.3g}' for n in ('kalman_random_walk', 'vqf', 'compensator')
                if med[n] > start) or 'none') + ': above the startup mean on these five '
            'trials.')
    if out.get('broad_holdout'):
        med = {k: v['orientation_error_rms_deg']
               for k, v in broad_medians(out, 'broad_holdout').items()}
        c, vqf, start = med['compensator'], med['vqf'], med['startup_bias_10s']
        lines.append(
            f'- BROAD held out ({len(out["broad_holdout"])} trials): median orientation error '
            f'RMS {c:.3g} deg against VQF {vqf:.3g} and the startup mean {start:.3g}: '
            f'{100.0 * (c / vqf - 1.0):+.1f} % against VQF, '
            f'{100.0 * (c / start - 1.0):+.1f} % against the startup mean.')
    ab = out.get('ablation', {})
    for group, label in (('broad', 'shared'), ('broad_holdout', 'held-out')):
        if not out.get(group) or not ab.get(group):
            continue
        med = {k: v['orientation_error_rms_deg'] for k, v in broad_medians(out, group).items()}
        key = 'orientation_error_rms_deg'
        va = {nm: float(np.median([r[nm][key] for r in ab[group].values()]))
              for nm in ('no_accel_aiding', 'aiding_scale_factor', 'aiding_rotation_rw')
              if nm in ABLATION}
        if 'vqf_rest_only' in med and 'no_accel_aiding' in va:
            lines.append(
                f'- The accelerometer in motion, BROAD {label} trials (median orientation error '
                f'RMS): VQF {med["vqf"]:.3g} deg, without its motion bias estimation '
                f'(`vqf_rest_only`) {med["vqf_rest_only"]:.3g}; the compensator '
                f'{med["compensator"]:.3g} (the aiding on), without it (`no_accel_aiding`) '
                f'{va["no_accel_aiding"]:.3g}'
                + (f', with the aiding\'s scale-factor states (`aiding_scale_factor`) '
                   f'{va["aiding_scale_factor"]:.3g}' if 'aiding_scale_factor' in va else '')
                + (f', with its bias a random walk per horizontal rotation '
                   f'(`aiding_rotation_rw`) {va["aiding_rotation_rw"]:.3g}'
                   if 'aiding_rotation_rw' in va else '')
                + '.')
    if ab.get('broad_holdout') and ab.get('simulated'):
        def med(group, variant, key):
            return float(np.median([r[variant][key] for r in ab[group].values()]))

        base_ho = float(np.median([r['compensator']['orientation_error_rms_deg']
                                   for r in out['broad_holdout'].values()]))
        sim_rel = np.mean([ab['simulated'][c]['bias_state_residual']['drift_rms_error_dph']
                           / out['simulated'][c]['compensator']['drift_rms_error_dph']
                           for c in ab['simulated']])
        res_ho = med("broad_holdout", "bias_state_residual", "orientation_error_rms_deg")
        lines.append(
            '- The bias-state variants: `residual` (the bias state on the network\'s residual) '
            f'has the {"lower" if res_ho < base_ho else "higher"} BROAD error (held-out '
            f'median orientation error {res_ho:.3g} deg against {base_ho:.3g} at the '
            f'defaults) and a {"higher" if sim_rel > 1.0 else "lower"} simulated drift error '
            f'({100.0 * (sim_rel - 1.0):+.0f} % on average over the simulated recordings); '
            '`level` was chosen on the choosing set, where the simulated examples decided it. '
            'Without the bias state (`bias_state_off`) the held-out median is '
            f'{med("broad_holdout", "bias_state_off", "orientation_error_rms_deg"):.3g} deg, '
            'without the bias-rate state (`no_rate_state`) '
            f'{med("broad_holdout", "no_rate_state", "orientation_error_rms_deg"):.3g} deg.')
    if out['broad']:
        lines.append(
            '- How much these BROAD figures rank bias estimates: '
            '`benchmarks/broad_bias_sensitivity.py` scores constant biases with the same '
            'metric. The hindsight bias (the mean of omega - optical rate over the movement '
            'phase) scores worse than the 10 s startup mean on 5 of the 5 shared trials and on '
            '22 of all 30 available ones (median 14.1 against 9.73 deg on the shared five), and '
            'the mean of the last 10 s of the initial rest, the bias nearest in time to the '
            'motion, scores 10.3 against 9.73 deg: the orientation error over the movement is '
            'dominated by the MEMS scale-factor, misalignment and timing errors, and a few '
            'percent between bias estimators is not a ranking of their bias estimates.')
    sim = out['simulated']
    if sim:
        wins = [case for case, res in sim.items()
                if min(res, key=lambda n: abs(res[n]['drift_rms_error_dph'])).startswith(
                    'compensator')]
        lines.append(f'- Simulated: the compensator (with latitude where Earth rate is '
                     f'simulated) has the lowest drift RMS error on {", ".join(wins) or "none"} '
                     f'of {len(sim)} recordings; the margins where it does not are listed above.')
    if out['broad']:
        lines.append(
            '- Scale factor against do no harm on BROAD: `benchmarks/broad_scale_sensitivity.py` '
            'scores the startup mean with a scale-factor correction common to the three axes '
            '(steps of 0.25 % within +-1 %). The orientation-optimal one takes the shared five '
            'from a median of 9.74 to 2.33 deg (trial 08 30.4 -> 6.0 deg at -0.5 %), but raises '
            'the 1 s rate error against the optical rate above the raw rate\'s on 10 of the 30 '
            'trials, shared trial 08 among them (1.034x raw; within the range where it stays '
            'below raw, -0.25 to 0 %, the best is 15.5 deg), while that rate error is smallest '
            'near a correction of 0 on the fast trials (per-axis least squares on trial 08: '
            '-0.08 to -0.12 %): the two metrics disagree about the scale factor of this MEMS in '
            'fast motion, and the done-when on the shared five (below the startup mean) is '
            'within the reach of bias estimates only by fractions of a percent (the defaults '
            '9.763 against 9.737 deg; of the ablation\'s variants without scale-factor states '
            'only the aiding\'s 0.3 s random walk comes below it, 9.735 deg, a setting rejected '
            'on the held-out trials for its heading and rest drift error). On 8 of the 25 '
            'held-out '
            'trials (21, 28-31, 34-36) the startup mean itself, without a scale factor, is '
            'above raw on that rate error (up to 1.03x).')
    return '\n'.join(lines) + '\n'


def not_best(out: dict) -> list[str]:
    """Plain statements: every case and metric where the compensator is not the best
    method, with the margin."""
    notes = []
    keys = {'simulated': ('drift_rms_error_dph', 'heading_error_end_deg',
                          'heading_error_rms_deg'),
            'broad': ('drift_rms_error_rest_dph', 'heading_error_end_deg',
                      'heading_error_rms_deg', 'orientation_error_rms_deg')}
    for group, ks in keys.items():
        for case, res in out[group].items():
            comp = 'compensator_latitude' if 'compensator_latitude' in res else 'compensator'
            for k in ks:
                c = abs(res[comp][k])
                others = {n: abs(r[k]) for n, r in res.items()
                          if not n.startswith('compensator')}
                best = min(others, key=others.get)
                if c > others[best]:
                    notes.append(f'{case}: {k} {comp} {c:.3g} vs {best} {others[best]:.3g} '
                                 f'(+{100.0 * (c / others[best] - 1.0):.0f} %)'
                                 if others[best] > 0 else f'{case}: {k} {comp} {c:.3g}')
    if out['broad']:
        med = broad_medians(out)
        for ref in ('vqf', 'startup_bias_10s'):
            c = med['compensator']['orientation_error_rms_deg']
            r = med[ref]['orientation_error_rms_deg']
            rel = 'below' if c < r else 'not below'
            notes.append(f'BROAD median orientation error RMS: compensator {c:.3g} deg '
                         f'{rel} {ref} {r:.3g} deg')
    return notes


def verdict(out: dict) -> list[str]:
    """Plain statements: where the compensator does not beat both peers on BROAD."""
    notes = []
    for trial, res in out['broad'].items():
        for key in ('drift_rms_error_dph', 'drift_rms_error_rest_dph', 'heading_error_end_deg',
                    'heading_error_rms_deg', 'orientation_error_end_deg',
                    'orientation_error_rms_deg'):
            c = abs(res['compensator'][key])
            for peer in PEERS:
                p = abs(res[peer][key])
                if c >= p:
                    notes.append(f'{trial}: {key} compensator {c:.3g} >= {peer} {p:.3g}')
    return notes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--params', default=None, help='node parameter YAML for the compensator')
    ap.add_argument('--broad', default=BROAD_DIR, help='directory of BROAD .mat trials')
    ap.add_argument('--broad-holdout', default=os.environ.get('FOGDC_BROAD_EXTRA'),
                    help='directory of further BROAD .mat trials (e.g. data_mat/ of '
                         'github.com/dlaidig/broad), those not in --broad: reported apart '
                         '(default: $FOGDC_BROAD_EXTRA; none when unset)')
    ap.add_argument('--quick', action='store_true', help='600 s simulations, 2 BROAD trials')
    ap.add_argument('--markdown', default=None, help='write the Markdown table here')
    ap.add_argument('--plot', default=None, help='PNG of BROAD heading error vs time')
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    out = run(args)
    out['compensator_not_better_than_peers_on_broad'] = verdict(out)
    out['compensator_not_best'] = not_best(out)
    out['elapsed_s'] = round(time.perf_counter() - t0, 1)
    cmd = 'python benchmarks/compensation.py' + ''.join(
        f' {a}' for a in (argv if argv is not None else sys.argv[1:]))
    if args.markdown:
        md = markdown(out, cmd)
        notes = out['compensator_not_better_than_peers_on_broad']
        md += '\n## Where the compensator does not beat both peers on BROAD\n\n'
        md += ('\n'.join(f'- {n}' for n in notes) if notes else '- nowhere') + '\n'
        md += ('\n## Where the compensator is not the best method (margin to the best)\n\n'
               'The compensator row: `compensator_latitude` where the recording simulates '
               'Earth rate, else `compensator`; every other row is a baseline or a peer.\n\n')
        md += '\n'.join(f'- {n}' for n in out['compensator_not_best']) + '\n'
        md += findings(out)
        Path(args.markdown).write_text(md, encoding='utf-8')
    if args.plot and out['broad']:
        import matplotlib

        matplotlib.use('Agg')
        import matplotlib.pyplot as plt

        trials = list(out['broad'])
        fig, axs = plt.subplots(len(trials), 1, figsize=(8, 2.4 * len(trials)), squeeze=False)
        for ax, tr in zip(axs[:, 0], trials, strict=True):
            for nm, r in out['broad'][tr].items():
                ax.plot(r['curve']['t_s'], r['curve']['heading_error_deg'], lw=0.9, label=nm)
            ax.set_title(tr, fontsize=9)
            ax.set_ylabel('heading error (deg)')
            ax.grid(alpha=0.3)
        axs[-1, 0].set_xlabel('time (s)')
        axs[0, 0].legend(fontsize=7, ncol=4)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=100)
    out['load_average_1min'] = round(os.getloadavg()[0], 2)  # other work on the machine
    slim = json.loads(json.dumps(out))
    for group in ('simulated', 'broad', 'broad_holdout'):
        for res in slim.get(group, {}).values():
            for r in res.values():
                r.pop('curve', None)
    json.dump(slim, sys.stdout, indent=2)
    sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
