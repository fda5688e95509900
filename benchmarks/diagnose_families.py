"""``fogdc diagnose`` on simulations it did not make and on real sensor noise (issue 11).

Three families, every case seeded; prints JSON (``--out`` also writes it):

- ``foreign``: both sides from ``benchmarks/foreign_generator.py`` (numpy only, written from
  PHYSICS.md, no code shared with ``physics/``), written as bags with only Imu +
  Temperature topics (no true rate) and read back by ``pair_from_bags``.
- ``long_memory``: the same generator with flicker bias instability from ``colorednoise``
  and rate random walk from ``allantools.noise``, quantization and a vibration line known
  to both sides, on every case; the true rate on a topic named ``/reference/angular_rate``
  (not ``/truth/angular_velocity``).
- ``real``: BROAD rest phases (real MEMS gyro, CC BY 4.0; attribution below): per trial
  the first half of the initial rest is the "real" side with an effect injected, the
  second half (mean matched: the bias of one rest phase is not the point) the "sim" side.
  Only what a 15 s static record can show is injected (no Earth rate, scale factor or
  RRW: say so, not fake it).
- ``real_long`` (with ``--imudata DIR``): the six 2.78 h static records of an ADIS16405
  MEMS IMU in the R package imudata (CC BY-NC-SA 4.0: not shipped, read from DIR by
  ``imudata_reader``), split the same way into two 5 000 s halves; the slow effects
  (temperature, Shupe, warm-up, Gauss-Markov, RRW, scale factor on a synthetic rate table
  added to both halves) scaled to LONG_K times the record's own ADEV at their time scale.

Each family covers the cases of ``benchmarks/concealed_effects.py`` and null pairs; the
summary gives right-effect-first, parameters within +-25 % (+-35 % for correlation times),
clean nulls (negligible entries allowed). ``--quick`` drops the 12 h RRW case and runs one
seed; ``--speed`` also times the CLI on a 1 h, 100 Hz, 3-axis bag pair.

    .venv/bin/python benchmarks/diagnose_families.py [--families foreign,long_memory,real]
        [--quick] [--speed] [--imudata DIR [--imudata-records N]] [--out F.json]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import foreign_generator as gen  # noqa: E402
from concealed_effects import score_case  # noqa: E402
from fog_drift_compensator.diagnose.bags import pair_from_bags  # noqa: E402
from fog_drift_compensator.diagnose.engine import diagnose  # noqa: E402
from fog_drift_compensator.diagnose.pair import DiagnosisPair  # noqa: E402

REAL_SEED, SIM_SEED = 101, 202
SHARED = Path(__file__).resolve().parents[2] / 'shared'
BROAD_ATTRIBUTION = ('BROAD (Laidig, Caruso, Cereatti, Seel, Data 2021, 6(7), 72), '
                     'CC BY 4.0; data recorded by Kai Brands, converted by Daniel Laidig')

BASE = {'bias_dph': 0.3, 'arw_deg_rt_h': 0.01}
LONG = {'bi_dph': 0.02, 'rrw_dph_rt_h': 0.002, 'q_urad': 0.05, 'vib_amplitude_dph': 2.0,
        'vib_frequency_hz': 12.5}
STATIC = {'type': 'static', 'yaw_deg': 30.0}
TRAPEZOID = {'type': 'trapezoid', 'start_degC': 20.0, 'hold_s': 300.0, 'ramp_s': 900.0,
             'rate_degC_per_min': 0.5}
SINE_T = {'type': 'sinusoid', 'mean_degC': 25.0, 'amplitude_degC': 6.0, 'period_s': 1500.0}
TABLE = {'type': 'table', 'steps_dps': [0.0, 30.0, 0.0, -30.0, 0.0, 90.0, 0.0, -90.0],
         'step_s': [60.0, 30.0, 60.0, 30.0, 60.0, 20.0, 60.0, 20.0]}
HEADINGS = {'type': 'headings', 'yaw_deg': [0.0, 90.0, 180.0, 270.0], 'dwell_s': 440.0,
            'transition_s': 10.0}


def _spec(motion, axes_all, z=None, temperature=None, duration_s=3600.0, rate_hz=100.0,
          earth=True, source='numpy'):
    axes = {'all': copy.deepcopy(axes_all)}
    if z:
        axes['z'] = copy.deepcopy(z)
    return {'rate_hz': rate_hz, 'duration_s': duration_s, 'motion': motion,
            'temperature': temperature, 'latitude_deg': 45.0, 'earth_rate': earth,
            'axes': axes, 'noise_source': source}


def sim_cases(base: dict, source: str, quick: bool) -> dict:
    """name -> (real spec, sim spec, expectation), the first suite's cases."""
    def s(*a, **k):
        return _spec(*a, source=source, **k)

    gm = {**base, 'gm_sigma_dph': 0.05, 'gm_tau_s': 300.0}
    sigma = 60 * 0.01 * np.sqrt(100.0)
    out = {
        'shupe_during_ramps': (s(STATIC, base, {'shupe_dph_per_degC_per_min': 0.3}, TRAPEZOID),
                               s(STATIC, base, None, TRAPEZOID), {
            'effect': 'thermal_gradient_bias', 'axis': 'z',
            'params': {'coef_dph_per_degC_per_min': (0.3, 0.25)}}),
        'temperature_bias_with_gm_confounder': (
            s(STATIC, gm, {'temp_coef_dph_per_degC': 0.05}, SINE_T), s(STATIC, gm, None, SINE_T),
            {'effect': 'temperature_bias', 'axis': 'z',
             'params': {'coef_dph_per_degC': (0.05, 0.25)}}),
        'earth_rate_turntable': (s(HEADINGS, base), s(HEADINGS, base, earth=False), {
            'effect': 'earth_rate', 'axis': 'x', 'params': {'latitude_deg': (45.0, 0.25)}}),
        'earth_rate_single_orientation': (s(STATIC, base), s(STATIC, base, earth=False), {
            'not_identifiable': ['constant_bias', 'earth_rate']}),
        'sinusoid_10x_below_noise': (
            s(STATIC, base, {'sine_amplitude_dph': float(sigma / 10),
                             'sine_frequency_hz': 0.37}), s(STATIC, base), {
                'effect': 'sinusoidal', 'axis': 'z',
                'params': {'amplitude_dph': (float(sigma / 10), 0.25),
                           'frequency_hz': (0.37, 0.25)}}),
        'scale_factor_only_in_motion': (s(TABLE, base, {'sf_ppm': 150.0}), s(TABLE, base), {
            'effect': 'scale_factor', 'axis': 'z', 'params': {'sf_ppm': (150.0, 0.25)}}),
        'quantization': (s(STATIC, base, {'q_urad': 0.3}, duration_s=1800.0),
                         s(STATIC, base, duration_s=1800.0), {
            'effect': 'quantization', 'axis': 'z', 'params': {'q_urad': (0.3, 0.25)}}),
        'gauss_markov': (s(STATIC, base, {'gm_sigma_dph': 0.25, 'gm_tau_s': 120.0}),
                         s(STATIC, base), {
            'effect': 'gauss_markov', 'axis': 'z',
            'params': {'sigma_dph': (0.25, 0.25), 'tau_s': (120.0, 0.35)}}),
        'warmup_transient': (s(STATIC, base, {'warmup_amplitude_dph': 0.8,
                                              'warmup_tau_s': 300.0}), s(STATIC, base), {
            'effect': 'warmup_transient', 'axis': 'z',
            'params': {'amplitude_dph': (0.8, 0.25), 'tau_s': (300.0, 0.35)}}),
        'wrong_arw': (s(STATIC, base, {'arw_deg_rt_h': 0.012}), s(STATIC, base), {
            'effect': 'angle_random_walk', 'axis': 'z',
            'params': {'arw_deg_rt_h': (0.012, 0.25)}}),
        'two_at_once_sf_and_shupe': (
            s(TABLE, base, {'sf_ppm': 150.0, 'shupe_dph_per_degC_per_min': 0.3}, TRAPEZOID),
            s(TABLE, base, None, TRAPEZOID), {
                'effects': ['scale_factor', 'thermal_gradient_bias'], 'axis': 'z',
                'params': {'sf_ppm': (150.0, 0.25), 'coef_dph_per_degC_per_min': (0.3, 0.25)}}),
        'overlap_temperature_and_warmup': (
            s(STATIC, base, {'temp_coef_dph_per_degC': 0.05, 'warmup_amplitude_dph': 6.0,
                             'warmup_tau_s': 300.0}, SINE_T), s(STATIC, base, None, SINE_T), {
                'effects': ['warmup_transient', 'temperature_bias'], 'axis': 'z',
                'params': {'amplitude_dph': (6.0, 0.25), 'coef_dph_per_degC': (0.05, 0.25)}}),
    }
    if not quick:
        k = float(np.sqrt(3.0) * 0.01)
        out['rrw_above_1h'] = (
            s(STATIC, base, {'rrw_dph_rt_h': k}, duration_s=12 * 3600.0, rate_hz=10.0),
            s(STATIC, base, duration_s=12 * 3600.0, rate_hz=10.0), {
                'effect': 'rate_random_walk', 'axis': 'z',
                'params': {'rrw_dph_rt_h': (k, 0.25)}})
    full = {**base, 'gm_sigma_dph': 0.05, 'gm_tau_s': 300.0, 'temp_coef_dph_per_degC': 0.02,
            'shupe_dph_per_degC_per_min': 0.1}
    full.setdefault('bi_dph', 0.02)
    nulls = {
        'null_static_thermal': s(STATIC, full, None, TRAPEZOID),
        'null_rate_table': s(TABLE, {**base, 'sf_ppm': 200.0, 'bi_dph': base.get('bi_dph', 0.02)}),
        'null_headings_rrw': s(HEADINGS, {**base, 'rrw_dph_rt_h': 0.005}),
    }
    for name, spec in nulls.items():
        out[name] = (spec, spec, {'null': True})
    return out


def run_bag_case(real_spec, sim_spec, truth_topic, directory):
    t0 = time.perf_counter()
    rec_r = gen.generate(real_spec, REAL_SEED)
    rec_s = gen.generate(sim_spec, SIM_SEED)
    t_gen = time.perf_counter() - t0
    gen.write_bag(directory / 'real.mcap', rec_r)
    gen.write_bag(directory / 'sim.mcap', rec_s, truth_topic=truth_topic)
    pair = pair_from_bags(directory / 'real.mcap', directory / 'sim.mcap')
    t1 = time.perf_counter()
    result, _ = diagnose(pair)
    return result, t_gen, time.perf_counter() - t1, len(pair)


# --------------------------------------------------------------------------- real noise


def broad_rests(trim_s: float = 2.0, trim_end_s: float = 5.0) -> dict:
    """trial -> (gyro rest phase (N, 3) deg/h, accel (N, 3) g, rate Hz): the initial rest,
    without its first ``trim_s`` and its last ``trim_end_s`` (the movement flag rises a few
    seconds after the motion starts: the per-2 s standard deviation grows 3-15 fold there)."""
    import scipy.io

    out = {}
    for path in sorted((SHARED / 'data' / 'broad').glob('*.mat')):
        d = scipy.io.loadmat(path, squeeze_me=True)
        fs = float(d['sampling_rate'])
        k = int(np.argmax(np.asarray(d['movement']) > 0))
        lo = int(trim_s * fs)
        hi = k - int(trim_end_s * fs)
        g = np.asarray(d['imu_gyr'], dtype=np.float64)[lo:hi] * gen.DPH_PER_RADPS
        a = np.asarray(d['imu_acc'], dtype=np.float64)[lo:hi] / 9.80665
        out[path.stem] = (g, a, fs)
    return out


def real_cases(sigma_dph: float) -> dict:
    """Injections scaled to the MEMS per-sample noise sigma (about 450 deg/h) and to the
    record (about 4000 samples, 100 times fewer than the 1 h suite: amplitudes about five
    to ten times larger relative to sigma than there). The synthetic temperature channel is
    two sinusoids (2 degC at one period over the record, 1 degC at three)."""
    s = sigma_dph
    return {
        'sinusoid_2x_below_noise': ({'sine': (s / 2, 3.7)}, {
            'effect': 'sinusoidal', 'axis': 'z',
            'params': {'amplitude_dph': (s / 2, 0.25), 'frequency_hz': (3.7, 0.25)}}),
        'temperature_bias': ({'temp': 0.1 * s}, {
            'effect': 'temperature_bias', 'axis': 'z',
            'params': {'coef_dph_per_degC': (0.1 * s, 0.25)}}),
        'shupe': ({'shupe': 0.005 * s}, {
            'effect': 'thermal_gradient_bias', 'axis': 'z',
            'params': {'coef_dph_per_degC_per_min': (0.005 * s, 0.25)}}),
        'warmup_transient': ({'warmup': (1.0 * s, 3.0)}, {
            'effect': 'warmup_transient', 'axis': 'z',
            'params': {'amplitude_dph': (1.0 * s, 0.25), 'tau_s': (3.0, 0.35)}}),
        'gauss_markov': ({'gm': (0.5 * s, 0.5)}, {
            'effect': 'gauss_markov', 'axis': 'z', 'params': {'tau_s': (0.5, 0.35)}}),
        'wrong_arw': ({'white': 0.6 * s}, {'effect': 'angle_random_walk', 'axis': 'z',
                                          'params': {}}),
        'two_at_once_sine_and_shupe': ({'sine': (s / 2, 3.7), 'shupe': 0.005 * s}, {
            'effects': ['sinusoidal', 'thermal_gradient_bias'], 'axis': 'z',
            'params': {'amplitude_dph': (s / 2, 0.25),
                       'coef_dph_per_degC_per_min': (0.005 * s, 0.25)}}),
        'null': ({}, {'null': True}),
    }


def _inject(z, t, fs, temp_dev, dtemp, inject: dict, rng) -> None:
    """Add the effects of ``inject`` to the z rate ``z`` (deg/h, in place), in this order
    (the random ones draw from ``rng`` in it): sinusoid (amplitude, Hz), temperature
    coefficient on ``temp_dev`` (degC from the reference), Shupe on ``dtemp`` (degC/min),
    warm-up (amplitude, tau s), Gauss-Markov (sigma, tau_c s; AR(1)), rate random walk K
    ((deg/h)/sqrt(h)), white noise (sigma per sample)."""
    n = z.shape[0]
    if 'sine' in inject:
        amp, f = inject['sine']
        z += amp * np.sin(2 * np.pi * f * t + 0.4)
    if 'temp' in inject:
        z += inject['temp'] * temp_dev
    if 'shupe' in inject:
        z += inject['shupe'] * dtemp
    if 'warmup' in inject:
        amp, tau = inject['warmup']
        z += amp * np.exp(-t / tau)
    if 'gm' in inject:
        sig, tau = inject['gm']
        phi = np.exp(-1.0 / (fs * tau))
        e = rng.standard_normal(n) * sig * np.sqrt(1 - phi * phi)
        b = np.empty(n)
        b[0] = sig * rng.standard_normal()
        for k in range(1, n):
            b[k] = phi * b[k - 1] + e[k]
        z += b
    if 'rrw' in inject:
        z += np.cumsum(rng.standard_normal(n)) * inject['rrw'] / 60.0 / np.sqrt(fs)
    if 'white' in inject:
        z += inject['white'] * rng.standard_normal(n)


def real_pair(g, a, fs, inject: dict, seed: int) -> DiagnosisPair:
    rng = np.random.default_rng(seed)
    n = g.shape[0] // 2
    real = g[:n].copy()
    sim = g[n: 2 * n] - g[n: 2 * n].mean(axis=0) + g[:n].mean(axis=0)
    t = np.arange(n) / fs
    span = t[-1]
    # a synthetic temperature channel: 2 degC at one period over the record plus 1 degC at
    # three (a single sinusoid lagged is its own derivative: temperature and Shupe terms
    # would not be separable)
    temp = 25.0 + 2.0 * np.sin(2 * np.pi * t / span) + np.sin(6 * np.pi * t / span + 1.0)
    dtemp = np.gradient(temp, t) * 60.0
    z = real[:, 2]
    _inject(z, t, fs, temp - 25.0, dtemp, inject, rng)
    return DiagnosisPair(t_s=t, real_dph=real, ref_dph=sim, true_rate_dph=np.zeros((n, 3)),
                         real_error_dph=real - real.mean(axis=0),
                         sim_error_dph=sim - sim.mean(axis=0), temperature_degC=temp,
                         accel_g=a[:n], ref_noise_factor=2, notes=[BROAD_ATTRIBUTION])


# --------------------------------------------------------------------------- long real noise

# Slow injections on the long records: LONG_K times the record's own Allan deviation at the
# effect's time scale (the record's bias wander, not its white noise, hides a slow effect).
LONG_K = 5.0
GM_ADEV_PEAK = 0.6198  # max over tau of ADEV/sigma of a Gauss-Markov process (tau ~ 1.89 T)


def long_rests(directory) -> dict:
    """record -> (gyro (N, 3) deg/h, accel (N, 3) g, rate Hz) of the imudata ADIS16405
    static records (``imudata_reader``; CC BY-NC-SA 4.0, read from ``directory``)."""
    from imudata_reader import load_adis16405

    return {name: (rec['gyro_dps'] * 3600.0, rec['accel_g'], rec['rate_hz'])
            for name, rec in load_adis16405(directory).items()}


def _adev_at(z: np.ndarray, fs: float):
    """tau -> the overlapping ADEV of ``z`` (log-log interpolation between octaves)."""
    from fog_drift_compensator.analysis.allan import allan_deviation

    r = allan_deviation(z, fs)
    lt, la = np.log(r.tau_s), np.log(r.adev)
    return lambda tau: float(np.exp(np.interp(np.log(tau), lt, la)))


def long_real_cases(sigma_dph: float, adev, fs: float) -> dict:
    """name -> (injection, temperature spec, expectation) for a 5 000 s half of a static
    record: the sinusoid, extra white noise and quantization scaled to the per-sample noise
    sigma as in the 1 h suite; every slow effect to LONG_K x the record's ADEV at its time
    scale (temperature: a 1 500 s period, tau 750 s; Shupe: 900 s ramps; warm-up and
    Gauss-Markov: their tau, GM at the peak of its ADEV; RRW: tau 1 000 s; scale factor:
    the 20 s holds of the rate table at 90 deg/s)."""
    s, k = sigma_dph, LONG_K
    temp_c = k * adev(750.0) / SINE_T['amplitude_degC']
    shupe_c = k * adev(900.0) / TRAPEZOID['rate_degC_per_min']
    warm = (k * adev(300.0), 300.0)
    gm = (k * adev(1.89 * 120.0) / GM_ADEV_PEAK, 120.0)
    rrw = k * adev(1000.0) / np.sqrt(1000.0 / 3600.0 / 3.0)  # ADEV of RRW: K sqrt(tau/3)
    sf_ppm = k * adev(20.0) / (90.0 * 3600.0) * 1e6
    q_urad = 0.4 * s / (np.sqrt(2.0) * fs) / (1e-6 * gen.DPH_PER_RADPS)
    z = {'axis': 'z'}
    return {
        'sinusoid_10x_below_noise': ({'sine': (s / 10, 0.37)}, SINE_T, {
            'effect': 'sinusoidal', **z,
            'params': {'amplitude_dph': (s / 10, 0.25), 'frequency_hz': (0.37, 0.25)}}),
        'temperature_bias': ({'temp': temp_c}, SINE_T, {
            'effect': 'temperature_bias', **z, 'params': {'coef_dph_per_degC': (temp_c, 0.25)}}),
        'shupe_during_ramps': ({'shupe': shupe_c}, TRAPEZOID, {
            'effect': 'thermal_gradient_bias', **z,
            'params': {'coef_dph_per_degC_per_min': (shupe_c, 0.25)}}),
        'scale_factor_only_in_motion': ({'sf': sf_ppm}, SINE_T, {
            'effect': 'scale_factor', **z, 'params': {'sf_ppm': (sf_ppm, 0.25)}}),
        'quantization': ({'q': q_urad}, SINE_T, {
            'effect': 'quantization', **z, 'params': {'q_urad': (q_urad, 0.25)}}),
        'gauss_markov': ({'gm': gm}, SINE_T, {
            'effect': 'gauss_markov', **z,
            'params': {'sigma_dph': (gm[0], 0.25), 'tau_s': (gm[1], 0.35)}}),
        'warmup_transient': ({'warmup': warm}, SINE_T, {
            'effect': 'warmup_transient', **z,
            'params': {'amplitude_dph': (warm[0], 0.25), 'tau_s': (warm[1], 0.35)}}),
        # the same warm-up four times larger: where the record starts to show it
        'warmup_transient_20x': ({'warmup': (4 * warm[0], warm[1])}, SINE_T, {
            'effect': 'warmup_transient', **z,
            'params': {'amplitude_dph': (4 * warm[0], 0.25), 'tau_s': (warm[1], 0.35)}}),
        'wrong_arw': ({'white': 0.6 * s}, SINE_T, {'effect': 'angle_random_walk', **z,
                                                   'params': {}}),
        'rate_random_walk': ({'rrw': rrw}, SINE_T, {
            'effect': 'rate_random_walk', **z, 'params': {'rrw_dph_rt_h': (rrw, 0.25)}}),
        'two_at_once_sf_and_shupe': ({'sf': sf_ppm, 'shupe': shupe_c}, TRAPEZOID, {
            'effects': ['scale_factor', 'thermal_gradient_bias'], **z,
            'params': {'sf_ppm': (sf_ppm, 0.25), 'coef_dph_per_degC_per_min': (shupe_c, 0.25)}}),
        'overlap_temperature_and_warmup': ({'temp': temp_c, 'warmup': warm}, SINE_T, {
            'effects': ['warmup_transient', 'temperature_bias'], **z,
            'params': {'amplitude_dph': (warm[0], 0.25), 'coef_dph_per_degC': (temp_c, 0.25)}}),
        'null_sine_temperature': ({}, SINE_T, {'null': True}),
        'null_trapezoid_temperature': ({}, TRAPEZOID, {'null': True}),
        'null_rate_table': ({'sf': 0.0}, SINE_T, {'null': True}),
    }


def long_real_pair(g, a, fs, inject: dict, temp_spec: dict, seed: int,
                   attribution: str) -> DiagnosisPair:
    """First half of the record = "real" (effect injected on z), second half = "sim" (mean
    matched); a synthetic temperature channel; with ``'sf'`` in ``inject`` the rate table
    of the 1 h suite is added to both halves (the true rate given), the scale factor to
    the real half only."""
    rng = np.random.default_rng(seed)
    n = g.shape[0] // 2
    real = g[:n].copy()
    sim = g[n: 2 * n] - g[n: 2 * n].mean(axis=0) + g[:n].mean(axis=0)
    t = np.arange(n) / fs
    temp = gen.temperature(temp_spec, t)
    dtemp = np.gradient(temp, t) * 60.0
    true = np.zeros((n, 3))
    z = real[:, 2]
    _inject(z, t, fs, temp - SINE_T['mean_degC'], dtemp, inject, rng)
    if 'sf' in inject:
        true[:, 2] = gen.profile(TABLE, t)[0][:, 2]
        z += (1.0 + inject['sf'] * 1e-6) * true[:, 2]
        sim[:, 2] += true[:, 2]
    if 'q' in inject:  # angle quantization of the real output, as in foreign_generator
        step = inject['q'] * np.sqrt(12.0) * 1e-6 * gen.DPH_PER_RADPS
        theta0 = rng.uniform()
        counts = np.floor(theta0 + np.cumsum(z / fs) / step)
        z[:] = np.diff(counts, prepend=np.floor(theta0)) * step * fs
    real_err, sim_err = real - true, sim - true
    return DiagnosisPair(t_s=t, real_dph=real, ref_dph=sim, true_rate_dph=true,
                         real_error_dph=real_err - real_err.mean(axis=0),
                         sim_error_dph=sim_err - sim_err.mean(axis=0), temperature_degC=temp,
                         accel_g=a[:n], ref_noise_factor=2, notes=[attribution])


def run_family_real_long(directory, seeds=(1,), records=None, cases=None):
    from imudata_reader import ATTRIBUTION

    out = {}
    rests = long_rests(directory)
    if not rests:
        raise SystemExit(f'--imudata {directory}: no adis_16405_imu*.rda files there')
    for name, (g, a, fs) in list(rests.items())[: records or None]:
        sigma = float(np.std(np.diff(g[:, 2])) / np.sqrt(2.0))
        adev = _adev_at(g[:, 2], fs)
        for case, (inject, temp_spec, expect) in long_real_cases(sigma, adev, fs).items():
            if cases and case not in cases:
                continue
            for seed in seeds:
                pair = long_real_pair(g, a, fs, inject, temp_spec, seed, ATTRIBUTION)
                t0 = time.perf_counter()
                result, _ = diagnose(pair)
                key = f'{name[-4:]}/{case}'
                out[key] = _record(result, expect, {
                    'samples': len(pair), 'diagnose_s': time.perf_counter() - t0,
                    'sigma_dph': sigma, 'injected': {k: v for k, v in inject.items()},
                    'negligible_all': [(f['axis'], f['effect']) for f in
                                       result.get('negligible', [])],
                    'detection_limits_z': {d['effect']: d['parameters'] for d in
                                           result.get('detection_limits', [])
                                           if d['axis'] == 'z'}})
                print(f'real_long/{key}: {out[key]["findings"][:3]} nid '
                      f'{out[key]["not_identifiable"][:2]} '
                      f'({out[key]["diagnose_s"]:.1f} s)', file=sys.stderr)
    return out


# --------------------------------------------------------------------------- summary


def _summary(recs: dict) -> dict:
    pos = [r for r in recs.values() if r.get('right_first') is not None]
    par = [r for r in pos if r.get('params_ok') is not None]
    nul = [r for r in recs.values() if 'null_clean' in r]
    return {'cases': len(pos), 'right_first': sum(r['right_first'] for r in pos),
            'params_ok': f"{sum(bool(r['params_ok']) for r in par)}/{len(par)}",
            # a parameter the diagnosis states not identifiable, with the truth inside the
            # interval it reports, counted apart (never in params_ok)
            'params_ok_or_bounded':
                f"{sum(bool(r.get('params_ok_or_bounded')) for r in par)}/{len(par)}",
            'nulls_clean': f"{sum(r['null_clean'] for r in nul)}/{len(nul)}",
            'truth_in_stated_interval_95': '{}/{}'.format(*(lambda v: (sum(v), len(v)))([
                e['in_interval_95'] for r in par for e in r.get('param_errors', {}).values()
                if 'in_interval_95' in e])),
            'misses': [k for k, r in recs.items() if r.get('right_first') is False],
            'misses_below_stated_detection_limit': [
                k for k, r in recs.items()
                if r.get('right_first') is False and r.get('below_stated_detection_limit')],
            'param_misses': [k for k, r in recs.items() if r.get('params_ok') is False],
            'dirty_nulls': [k for k, r in recs.items() if r.get('null_clean') is False]}


def _record(result, expect, extra):
    rec = score_case(result, expect)
    if 'params' in expect and not expect['params']:
        rec['params_ok'] = None  # the real sensor's own value is unknown
        rec['params_ok_or_bounded'] = None
    rec['negligible'] = [(f['axis'], f['effect'], round(f['size']['relative'], 4))
                         for f in result.get('negligible', [])]
    rec.update(extra)
    return rec


def run_family_sim(name, quick):
    base = BASE if name == 'foreign' else {**BASE, **LONG}
    source = 'numpy' if name == 'foreign' else 'library'
    truth = None if name == 'foreign' else '/reference/angular_rate'
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for case, (real, sim, expect) in sim_cases(base, source, quick).items():
            result, t_gen, t_diag, n = run_bag_case(real, sim, truth, Path(tmp))
            out[case] = _record(result, expect, {'samples': n, 'generate_s': t_gen,
                                                 'diagnose_s': t_diag,
                                                 'notes': result['notes'][:1]})
            print(f'{name}/{case}: {out[case]["findings"][:3]} nid '
                  f'{out[case]["not_identifiable"][:2]} ({t_diag:.1f} s)', file=sys.stderr)
    return out


def run_family_real(seeds=(1,)):
    out = {}
    rests = broad_rests()
    for trial, (g, a, fs) in rests.items():
        if trial.startswith('26'):
            continue  # a vibrating phone attached: not a rest phase of the sensor alone
        sigma = float(np.std(np.diff(g[:, 2])) / np.sqrt(2.0))
        for case, (inject, expect) in real_cases(sigma).items():
            for seed in seeds:
                pair = real_pair(g, a, fs, inject, seed)
                t0 = time.perf_counter()
                result, _ = diagnose(pair)
                key = f'{trial[:2]}/{case}'
                out[key] = _record(result, expect, {'samples': len(pair),
                                                    'diagnose_s': time.perf_counter() - t0,
                                                    'sigma_dph': sigma})
                print(f'real/{key}: {out[key]["findings"][:3]} nid '
                      f'{out[key]["not_identifiable"][:2]}', file=sys.stderr)
    return out


def run_speed(directory: Path) -> dict:
    """1 h, 100 Hz, 3 axes through the CLI, as a ratio to generating the pair (foreign
    generator) and to simulating it with ``fogdc``'s simulator (``sim.simulate_config``);
    ``cli_cpu_s`` is the child's user + system CPU time (less dependent on other jobs than
    the wall time on a shared machine)."""
    from concealed_effects import REAL_SEED as R  # noqa: N811
    from concealed_effects import SIM_SEED as S
    from concealed_effects import cases
    from fog_drift_compensator.sim import simulate_config

    real, sim, _ = sim_cases(BASE, 'numpy', True)['shupe_during_ramps']
    t0 = time.perf_counter()
    gen.write_bag(directory / 'real.mcap', gen.generate(real, REAL_SEED))
    gen.write_bag(directory / 'sim.mcap', gen.generate(sim, SIM_SEED))
    t_gen = time.perf_counter() - t0
    sim_cfg, real_cfg, _ = cases()['shupe_during_ramps']
    t0 = time.perf_counter()
    simulate_config(real_cfg, seed=R)
    simulate_config(sim_cfg, seed=S)
    t_sim = time.perf_counter() - t0
    import resource

    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, '-m', 'fog_drift_compensator.cli', 'diagnose',
                           '--real', str(directory / 'real.mcap'), '--sim',
                           str(directory / 'sim.mcap'), '--json', str(directory / 'o.json')],
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    return {'cli_wall_s': wall, 'cli_cpu_s': cpu, 'returncode': proc.returncode,
            'stdout': proc.stdout.strip().splitlines()[:4],
            'generate_and_write_bags_s': t_gen, 'fogdc_simulate_pair_s': t_sim,
            'ratio_to_fogdc_simulate': wall / t_sim, 'target_s': 10.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--families', default='foreign,long_memory,real')
    ap.add_argument('--quick', action='store_true', help='no 12 h RRW case')
    ap.add_argument('--speed', action='store_true', help='time the CLI on 1 h, 100 Hz')
    ap.add_argument('--seed-offset', type=int, default=0,
                    help='add to both seeds (real 101, sim 202; real family: injection seed)')
    ap.add_argument('--imudata', default=None, metavar='DIR',
                    help='directory with the adis_16405_imu*.rda files of the R package '
                         'imudata (CC BY-NC-SA 4.0, not shipped): adds the real_long family')
    ap.add_argument('--imudata-records', type=int, default=None,
                    help='only the first N of those records')
    ap.add_argument('--imudata-cases', default=None, help='comma-separated case names')
    ap.add_argument('--out', default=None)
    args = ap.parse_args(argv)
    fams = [f for f in args.families.split(',') if f]
    if args.imudata and 'real_long' not in fams:
        fams.append('real_long')
    if 'real_long' in fams and not args.imudata:
        raise SystemExit('the real_long family needs --imudata DIR')
    global REAL_SEED, SIM_SEED
    REAL_SEED, SIM_SEED = REAL_SEED + args.seed_offset, SIM_SEED + args.seed_offset
    out: dict = {'benchmark': 'diagnose_families', 'families': {}, 'summary': {},
                 'seeds': {'real': REAL_SEED, 'sim': SIM_SEED},
                 'machine': {'cpus': os.cpu_count(), 'loadavg_1_5_15_start': os.getloadavg()}}
    t0 = time.perf_counter()
    for fam in fams:
        if fam == 'real_long':
            recs = run_family_real_long(
                args.imudata, (1 + args.seed_offset,), args.imudata_records,
                args.imudata_cases.split(',') if args.imudata_cases else None)
        elif fam == 'real':
            recs = run_family_real((1 + args.seed_offset,))
        else:
            recs = run_family_sim(fam, args.quick)
        out['families'][fam] = recs
        out['summary'][fam] = _summary(recs)
    if args.speed:
        with tempfile.TemporaryDirectory() as tmp:
            out['speed'] = run_speed(Path(tmp))
    out['attribution'] = BROAD_ATTRIBUTION
    if 'real_long' in fams:
        from imudata_reader import ATTRIBUTION

        out['attribution_real_long'] = ATTRIBUTION
    out['wall_s'] = time.perf_counter() - t0
    out['machine']['loadavg_1_5_15_end'] = os.getloadavg()
    text = json.dumps(out, indent=1, default=float)
    if args.out:
        Path(args.out).write_text(text)
    print(json.dumps({'summary': out['summary'], 'speed': out.get('speed'),
                      'machine': out['machine']}, indent=1, default=float))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
