"""fogdc diagnose: statistics, concealed effects, null pairs, not-identifiable, CLI contract.

Pairs are simulated with ``sim.simulate_config`` (own noise realisation per side, seeds
fixed); records are short (10-20 min) and, where the effect lives on one axis, only that
axis is diagnosed, so that every case runs in a few seconds.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import yaml

from fog_drift_compensator.cli import main as fogdc
from fog_drift_compensator.diagnose import stats
from fog_drift_compensator.diagnose.bags import pair_from_sim_outputs
from fog_drift_compensator.diagnose.candidates import stochastic_candidates
from fog_drift_compensator.diagnose.engine import diagnose
from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays
from fog_drift_compensator.io.writer import McapWriter
from fog_drift_compensator.physics.effects import get_effect
from fog_drift_compensator.sim import load_config, simulate_config, validate_config

BASE = {'constant_bias': {'bias_dph': 0.3}, 'angle_random_walk': {'arw_deg_rt_h': 0.01},
        'earth_rate': {'latitude_deg': 45.0}}
STATIC = {'type': 'static', 'yaw_deg': 30.0}
RAMPS = {'type': 'ramps', 'start_degC': 20.0, 'repeat': True, 'segments': [
    {'rate_degC_per_min': 0.0, 'duration_s': 120.0},
    {'rate_degC_per_min': 1.0, 'duration_s': 240.0},
    {'rate_degC_per_min': 0.0, 'duration_s': 120.0},
    {'rate_degC_per_min': -1.0, 'duration_s': 240.0}]}
TABLE = {'type': 'rate_table', 'axis': 'z', 'profile': 'steps', 'ramp_s': 2.0,
         'repeat': True, 'steps': [
             {'rate_dps': 0.0, 'duration_s': 40.0}, {'rate_dps': 30.0, 'duration_s': 20.0},
             {'rate_dps': 0.0, 'duration_s': 40.0}, {'rate_dps': -30.0, 'duration_s': 20.0}]}
HEADINGS = {'type': 'multi_position', 'transition_s': 10.0, 'repeat': True, 'positions': [
    {'yaw_deg': 0.0, 'dwell_s': 140.0}, {'yaw_deg': 90.0, 'dwell_s': 140.0},
    {'yaw_deg': 180.0, 'dwell_s': 140.0}, {'yaw_deg': 270.0, 'dwell_s': 140.0}]}


def _cfg(scenario, effects, temperature=None, duration_s=1200.0, rate_hz=50.0, z=None):
    cfg = {'rate_hz': rate_hz, 'duration_s': duration_s, 'scenario': scenario,
           'temperature': temperature or {'type': 'constant', 'value_degC': 25.0},
           'effects': {'all': copy.deepcopy(effects)}}
    if z:
        cfg['effects']['z'] = copy.deepcopy(z)
    return cfg


def _pair(sim_cfg, real_cfg, real_seed=11, sim_seed=22):
    ctx_r, out_r = simulate_config(real_cfg, seed=real_seed)
    ctx_s, out_s = simulate_config(sim_cfg, seed=sim_seed)
    return pair_from_sim_outputs(ctx_r, out_r, out_s, ctx_s,
                                 sim_model=validate_config(sim_cfg)['effects'])


def _effects(result, axis=None):
    return [f['effect'] for f in result['findings'] if axis is None or f['axis'] == axis]


# ------------------------------------------------------------------ statistics


def test_fit_ar_recovers_ar1(rng):
    from scipy.signal import lfilter

    x = lfilter([1.0], [1.0, -0.7], rng.standard_normal(20000))
    ar = stats.fit_ar(x, long_memory=False)
    assert ar.order >= 1
    np.testing.assert_allclose(ar.phi[0], 0.7, atol=0.03)
    np.testing.assert_allclose(ar.sigma2, 1.0, rtol=0.05)


def test_long_memory_whitens_white_plus_gauss_markov(rng):
    from scipy.signal import lfilter

    n, phi = 40000, np.exp(-1.0 / 400.0)
    x = rng.standard_normal(n) + lfilter([1.0], [1.0, -phi], rng.standard_normal(n) * 0.06)
    ar = stats.fit_ar(x)
    assert ar.has_long
    mf, av_raw = stats._octave_avar(x)
    e = stats.whiten_full(x, ar)[100:]
    mf, av = stats._octave_avar(e)
    keep = mf <= n / 100
    # the raw series is far from white at 100-400 samples; the whitened one falls as 1/m
    assert np.max(av_raw * mf / av_raw[0]) > 2.0
    np.testing.assert_allclose((av * mf / av[0])[keep], 1.0, atol=0.15)


def test_noise_model_has_flicker(rng):
    """White + flicker (1/f) noise: the long-memory stage takes the fixed-shape flicker
    term (one coefficient) rather than free Gauss-Markov terms bending to it."""
    from fog_drift_compensator.physics.effects import flicker_noise

    n = 20000
    x = rng.standard_normal(n) + 0.3 * flicker_noise(n, rng)
    ar = stats.fit_ar(x)
    assert ar.components.get('flicker_var', 0.0) > 0
    assert 'flicker' in ar.describe()
    e = stats.whiten_full(x, ar)[100:]
    mf, av = stats._octave_avar(e)
    _, av_raw = stats._octave_avar(x)
    keep = mf <= 16
    np.testing.assert_allclose((av * mf / av[0])[keep], 1.0, atol=0.3)
    assert np.max(av_raw * mf / av_raw[0]) > 10.0


def _model_psd(ar, w):
    """Two-sided PSD (per sample) of the long-memory stage's white + GM + RW components."""
    c = ar.components
    z = np.exp(-1j * w)
    s = np.full(w.shape, c['white_var'])
    for gm in c['gm']:
        r = np.exp(-1.0 / gm['tc_blocks'])
        s = s + gm['var'] * (1 - r * r) / np.abs(1 - r * z) ** 2
    return s + c['rw_var'] / np.abs(1 - z) ** 2


def test_long_memory_whitening_filter_matches_its_model_with_flicker(rng):
    """With flicker (a GM per decade up to 4n samples) and a random walk, eight poles lie
    within 1e-2 of 1; the whitening filter must still be the model's inverse spectral
    factor: |H(f)|^2 S(f) = the innovation variance at every frequency (the roots of the
    expanded covariance polynomial lost them: H removed the low frequencies entirely)."""
    from scipy import signal

    from fog_drift_compensator.physics.effects import flicker_noise

    n = 20000
    x = (390.0 * rng.standard_normal(n) + 60.0 * flicker_noise(n, rng)
         + np.cumsum(rng.standard_normal(n)) * 1.5)
    ar = stats.fit_ar(x)
    assert ar.components.get('flicker_var', 0.0) > 0 and ar.components['rw_var'] > 0
    w = 2 * np.pi * np.geomspace(1e-5, 0.5, 12)
    _, h = signal.sosfreqz(ar.long_sos, worN=w)
    flat = np.abs(h) ** 2 * _model_psd(ar, w)
    np.testing.assert_allclose(flat, flat[-1], rtol=1e-6)
    # and the filter applied by whiten_full is that one
    imp = np.zeros(4096)
    imp[0] = 1.0
    ar0 = stats.ArModel(np.zeros(0), ar.sigma2, ar.long_b, ar.long_a, ar.components,
                        ar.long_sos)
    np.testing.assert_allclose(stats.whiten_full(imp, ar0), signal.sosfilt(ar.long_sos, imp))


def test_oadev_white_slope_and_ci(rng):
    x = rng.standard_normal(100000) * 6.0
    a = stats.oadev(x, 100.0)
    slope = np.polyfit(np.log(a.tau_s[:10]), np.log(a.adev[:10]), 1)[0]
    np.testing.assert_allclose(slope, -0.5, atol=0.03)
    assert np.all(a.ci_low <= a.adev) and np.all(a.adev <= a.ci_high)


def test_gm_avar_matches_catalog():
    """The diagnosis' Gauss-Markov term is the catalog's, with its two limits."""
    tau = np.geomspace(0.1, 1e4, 30)
    p = {'sigma_dph': 0.2, 'tau_s': 150.0}
    gm = next(c for c in stochastic_candidates({}, 1e4) if c.effect == 'gauss_markov')
    np.testing.assert_allclose(0.04 * gm.shape(tau, {'tau_s': 150.0}),
                               get_effect('gauss_markov').avar(tau, p), rtol=1e-12)
    np.testing.assert_allclose(stats._gm_shape(tau, 150.0), gm.shape(tau, {'tau_s': 150.0}),
                               rtol=1e-12)
    # 2 s^2 tau / (3 T) for tau << T, 2 s^2 T / tau for tau >> T (IEEE Std 952 Annex C)
    np.testing.assert_allclose(gm.shape(np.array([1e-3]), {'tau_s': 150.0}),
                               2.0 * 1e-3 / (3.0 * 150.0), rtol=1e-5)
    np.testing.assert_allclose(gm.shape(np.array([1e7]), {'tau_s': 150.0}),
                               2.0 * 150.0 / 1e7, rtol=1e-4)


# ------------------------------------------------------------------ Whittle (spectral.py)


def test_gm_block_psd_is_the_spectrum_of_block_means(rng):
    """The closed form equals the DFT of the exact block-mean covariances, and the mean
    periodogram of simulated block means (AR(1) per sample, averaged over m)."""
    from scipy.signal import lfilter

    from fog_drift_compensator.diagnose.spectral import gm_block_psd

    fs, tc, m, s2 = 100.0, 3.0, 50, 0.7
    dt_b = m / fs
    w = 2 * np.pi * np.arange(1, 64) / 128
    rho = np.exp(-dt_b / tc)
    r = tc / dt_b
    lags = np.arange(1, 4000)
    c = np.concatenate(([2 * s2 * r * r * (1 / r - 1 + rho)],
                        s2 * r * r * (1 - rho) ** 2 * rho ** (lags - 1)))
    direct = c[0] + 2 * np.sum(c[1:, None] * np.cos(lags[:, None] * w[None, :]), axis=0)
    np.testing.assert_allclose(gm_block_psd(w, s2, tc, dt_b), direct, rtol=1e-9)
    phi = np.exp(-1.0 / (fs * tc))
    n, nb = 128 * m * 200, 128
    x = lfilter([1.0], [1.0, -phi], rng.standard_normal(n) * np.sqrt(s2 * (1 - phi ** 2)))
    y = x.reshape(-1, nb, m).mean(axis=2)
    y = y - y.mean(axis=1, keepdims=True)
    # Hann-tapered (the untapered periodogram leaks the 1/f^2 tail above the knee, some
    # 10 % here; the diagnosis' records are dominated by white noise there)
    h = np.hanning(nb) / np.sqrt(np.mean(np.hanning(nb) ** 2))
    per = (np.abs(np.fft.rfft(h * y, axis=1)) ** 2 / nb).mean(axis=0)[1:64]
    # continuous-time formula vs a per-sample AR(1) (dt/T = 1/300), in groups of 7 bins
    # (1400 periodogram ordinates each: 3 % standard error); the first group holds the
    # knee, where the taper's window smooths the peak
    model = gm_block_psd(w, s2, tc, dt_b)
    np.testing.assert_allclose(per.reshape(9, 7).mean(axis=1)[1:],
                               model.reshape(9, 7).mean(axis=1)[1:], rtol=0.1)


def test_whittle_gm_fit_recovers_correlation_time(rng):
    """Maximum-likelihood correlation time of a Gauss-Markov term under white noise, on a
    record of 300 correlation times; the 95 % interval holds the truth."""
    from scipy.signal import lfilter

    from fog_drift_compensator.diagnose.spectral import gm_fit

    fs, n, tc, sig = 20.0, 120_000, 20.0, 1.0
    phi = np.exp(-1.0 / (fs * tc))
    gm = lfilter([1.0], [1.0, -phi], rng.standard_normal(n) * sig * np.sqrt(1 - phi ** 2))
    white = 5.0
    r = gm_fit(rng.standard_normal(n) * white + gm, rng.standard_normal(n) * white, fs,
               sigma0=0.5, tc0=60.0)
    assert r is not None and r['lr_nats'] > 50
    np.testing.assert_allclose(r['tau_s'], tc, rtol=0.25)
    np.testing.assert_allclose(r['sigma_dph'], sig, rtol=0.15)
    lo, hi = r['tau_s_ci95']
    assert lo is not None and lo < tc and (hi is None or hi > tc)


def test_oadev_caps_a_carried_phase_noise_exponent(rng):
    """Beyond 30 decimated points the noise type is carried forward; a phase-noise
    exponent there would give white noise 20 times its EDF at the longest tau."""
    from fog_drift_compensator.analysis.allan import edf_oadev

    n = 432_000
    for seed in range(3):
        x = np.random.default_rng(seed).standard_normal(n)
        a = stats.oadev(x, 10.0, min_clusters=2)
        m = np.round(a.tau_s * 10.0).astype(int)
        long = (n + 1) / m < 30
        white = np.array([edf_oadev(0, int(k), n + 1) for k in m[long]])
        assert np.all(a.edf[long] <= white * 1.0001)
        assert np.all(a.ci_low <= a.adev) and np.all(a.adev <= a.ci_high)


def test_gls_with_coloured_noise_does_not_fake_significance(rng):
    """A slow regressor in strongly coloured noise: OLS would call it significant."""
    from scipy.signal import lfilter

    n = 5000
    t = np.arange(n)
    x = np.sin(2 * np.pi * t / 2000.0)[:, None]
    hits_ols = hits_gls = 0
    for _ in range(20):
        y = lfilter([1.0], [1.0, -0.995], rng.standard_normal(n))
        fit = stats.gls(y, x)
        _, p = stats.wald_test(fit, np.array([0]))
        hits_gls += p < 1e-3
        beta, res, *_ = np.linalg.lstsq(x, y, rcond=None)
        se = np.sqrt(res[0] / (n - 1) / (x[:, 0] @ x[:, 0]))
        hits_ols += abs(beta[0] / se) > 3.3
    assert hits_ols >= 10
    assert hits_gls <= 1


# ------------------------------------------------------------------ concealed effects


def test_shupe_term_during_ramps_found_with_parameter():
    sim = _cfg(STATIC, BASE, RAMPS)
    real = _cfg(STATIC, BASE, RAMPS, z={'thermal_gradient_bias': {
        'coef_dph_per_degC_per_min': 0.2}})
    result, _ = diagnose(_pair(sim, real), axes=('z',))
    assert result['verdict'] == 'mismatch'
    top = result['findings'][0]
    assert top['effect'] == 'thermal_gradient_bias'
    assert top['where']['channel'] == 'temperature_rate'
    np.testing.assert_allclose(top['parameters']['coef_dph_per_degC_per_min'], 0.2, rtol=0.25)
    assert top['improvement']['held_out'] is True
    assert top['improvement']['after'] < top['improvement']['before']
    # the box-shaped term lives in the ramps: every window overlaps a ramp
    for t0, t1 in top['where']['time_s']:
        assert (t0 % 720.0) < 400.0 or (t1 % 720.0) > 480.0


def test_scale_factor_only_in_motion():
    sim = _cfg(TABLE, BASE)
    real = _cfg(TABLE, BASE, z={'scale_factor': {'sf_ppm': 150.0}})
    result, _ = diagnose(_pair(sim, real), axes=('z',))
    top = result['findings'][0]
    assert top['effect'] == 'scale_factor'
    np.testing.assert_allclose(top['parameters']['sf_ppm'], 150.0, rtol=0.1)
    # the 95 % interval of a one-coefficient parameter: the estimate +- 1.96 GLS SE
    lo, hi = top['intervals_95']['sf_ppm']
    assert lo < top['parameters']['sf_ppm'] < hi
    np.testing.assert_allclose(0.5 * (lo + hi), top['parameters']['sf_ppm'], rtol=1e-9)
    assert 0.0 < hi - lo < 0.5 * 150.0


def test_sinusoid_ten_times_below_per_sample_noise():
    sigma = 60 * 0.01 * np.sqrt(50.0)
    sim = _cfg(STATIC, BASE)
    real = _cfg(STATIC, BASE, z={'sinusoidal': {'amplitude_dph': sigma / 10,
                                                'frequency_hz': 0.73}})
    result, _ = diagnose(_pair(sim, real), axes=('z',))
    top = result['findings'][0]
    assert top['effect'] == 'sinusoidal'
    np.testing.assert_allclose(top['parameters']['frequency_hz'], 0.73, rtol=1e-3)
    np.testing.assert_allclose(top['parameters']['amplitude_dph'], sigma / 10, rtol=0.25)
    lo, hi = top['where']['frequency_hz']
    assert lo <= 0.73 <= hi


def test_wrong_arw_magnitude():
    sim = _cfg(STATIC, BASE, duration_s=600.0)
    real = _cfg(STATIC, BASE, duration_s=600.0,
                z={'angle_random_walk': {'arw_deg_rt_h': 0.013}})
    result, _ = diagnose(_pair(sim, real), axes=('z',))
    top = result['findings'][0]
    assert top['effect'] == 'angle_random_walk'
    np.testing.assert_allclose(top['parameters']['arw_deg_rt_h'], 0.013, rtol=0.1)
    assert top['where']['tau_s'][0] <= 0.1


def test_two_effects_found_as_two_findings():
    sim = _cfg(TABLE, BASE, RAMPS)
    real = _cfg(TABLE, BASE, RAMPS, z={
        'scale_factor': {'sf_ppm': 150.0},
        'thermal_gradient_bias': {'coef_dph_per_degC_per_min': 0.3}})
    result, _ = diagnose(_pair(sim, real), axes=('z',))
    assert sorted(_effects(result)[:2]) == ['scale_factor', 'thermal_gradient_bias']


def test_earth_rate_single_orientation_is_not_identifiable():
    no_earth = {k: v for k, v in BASE.items() if k != 'earth_rate'}
    result, _ = diagnose(_pair(_cfg(STATIC, no_earth, duration_s=600.0),
                               _cfg(STATIC, BASE, duration_s=600.0)), axes=('z',))
    assert result['findings'] == []
    assert result['verdict'] == 'mismatch'
    (entry,) = result['not_identifiable']
    assert entry['axis'] == 'z'
    assert entry['effects'] == ['constant_bias', 'earth_rate']


def test_earth_rate_identified_across_headings():
    no_earth = {k: v for k, v in BASE.items() if k != 'earth_rate'}
    result, _ = diagnose(_pair(_cfg(HEADINGS, no_earth), _cfg(HEADINGS, BASE)),
                         axes=('x',))
    top = result['findings'][0]
    assert top['effect'] == 'earth_rate'
    np.testing.assert_allclose(top['parameters']['latitude_deg'], 45.0, atol=3.0)


@pytest.mark.parametrize('scenario,temperature,extra', [
    (STATIC, RAMPS, {'gauss_markov': {'sigma_dph': 0.05, 'tau_s': 200.0},
                     'thermal_gradient_bias': {'coef_dph_per_degC_per_min': 0.2}}),
    (TABLE, None, {'scale_factor': {'sf_ppm': 200.0}, 'bias_instability': {'bi_dph': 0.02}}),
])
def test_null_pair_is_consistent(scenario, temperature, extra):
    cfg = _cfg(scenario, {**BASE, **extra}, temperature)
    result, _ = diagnose(_pair(cfg, cfg))
    assert result['verdict'] == 'consistent'
    assert result['findings'] == [] and result['not_identifiable'] == []
    # the record's RRW and warm-up detection limits are stated per axis and do not flip
    # the verdict
    limits = {(d['axis'], d['effect']): d for d in result['detection_limits']}
    assert set(limits) == {(a, e) for a in 'xyz'
                           for e in ('rate_random_walk', 'warmup_transient')}
    for (_, effect), d in limits.items():
        name = 'rrw_dph_rt_h' if effect == 'rate_random_walk' else 'amplitude_dph'
        assert d['parameters'][name] > 0


def test_warm_up_detection_limit_is_stated_where_none_is_found():
    """An axis without a warm-up finding states the smallest warm-up amplitude the record
    would show over the searched time constants; it follows the noise (twice the ARW: about
    twice the limit), and a warm-up well above it is found, with no limit then stated."""
    lim = {}
    for arw in (0.01, 0.02):
        cfg = _cfg(STATIC, {**BASE, 'angle_random_walk': {'arw_deg_rt_h': arw}})
        result, _ = diagnose(_pair(cfg, cfg), axes=('z',))
        (d,) = [d for d in result['detection_limits'] if d['effect'] == 'warmup_transient']
        lim[arw] = d['parameters']['amplitude_dph']
        by = d['by_tau']
        assert len(by['tau_s']) > 5 and min(by['amplitude_dph']) == lim[arw]
        assert by['tau_s'][by['amplitude_dph'].index(lim[arw])] == d['smallest_at_tau_s']
    assert 1.6 < lim[0.02] / lim[0.01] < 2.5
    real = _cfg(STATIC, {**BASE, 'warmup_transient': {'amplitude_dph': 5 * lim[0.01],
                                                      'tau_s': 120.0}})
    result, _ = diagnose(_pair(_cfg(STATIC, BASE), real), axes=('z',))
    assert result['findings'][0]['effect'] == 'warmup_transient'
    assert not [d for d in result['detection_limits'] if d['effect'] == 'warmup_transient']


# ------------------------------------------------------------------ CLI


def _write_bag(path, cfg, seed):
    ctx, out = simulate_config(cfg, seed=seed)
    ns = (1_767_225_600_000_000_000 + np.round(ctx.t_s * 1e9)).astype(np.int64)
    r = np.pi / 180.0 / 3600.0
    with McapWriter(path) as w:
        w.write_imu('/imu/data_raw', ImuArrays(ns, ctx.orientation_xyzw, out.measured_dph * r,
                                               ctx.accel_g * 9.80665, frame_id='imu_link'))
        w.write_temperature('/imu/temperature', ScalarArrays(ns, ctx.temperature_degC))
        w.write_vector3('/truth/angular_velocity', Vector3Arrays(ns, out.true_dph * r))


CONTRACT_FINDING = {'axis', 'effect', 'parameters', 'where', 'evidence', 'improvement'}


def test_cli_sim_bag_json_contract_and_report(tmp_path):
    sim = _cfg(STATIC, BASE, RAMPS, duration_s=960.0)
    real = _cfg(STATIC, BASE, RAMPS, duration_s=960.0,
                z={'thermal_gradient_bias': {'coef_dph_per_degC_per_min': 0.3}})
    _write_bag(tmp_path / 'real.mcap', real, 1)
    _write_bag(tmp_path / 'sim.mcap', sim, 2)
    out = tmp_path / 'out.json'
    rc = fogdc(['diagnose', '--real', str(tmp_path / 'real.mcap'), '--sim',
                str(tmp_path / 'sim.mcap'), '--axes', 'z', '--json', str(out),
                '--report', str(tmp_path / 'rep')])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res['verdict'] == 'mismatch'
    assert set(res) >= {'verdict', 'findings', 'not_identifiable'}
    f = res['findings'][0]
    assert set(f) >= CONTRACT_FINDING
    assert f['effect'] == 'thermal_gradient_bias'
    assert set(f['where']) == {'tau_s', 'frequency_hz', 'time_s', 'channel'}
    assert set(f['evidence']) >= {'statistic', 'value', 'p_value'}
    assert set(f['improvement']) >= {'metric', 'before', 'after', 'held_out'}
    page = (tmp_path / 'rep' / 'report.md').read_text()
    assert 'thermal_gradient_bias' in page
    assert (tmp_path / 'rep' / 'adev_z.png').stat().st_size > 1000


def test_cli_sim_config_model_out_loadable_and_improves(tmp_path):
    sim = _cfg(TABLE, BASE, duration_s=900.0)
    real = _cfg(TABLE, BASE, duration_s=900.0, z={'scale_factor': {'sf_ppm': 300.0}})
    _write_bag(tmp_path / 'real.mcap', real, 1)
    (tmp_path / 'sim.yaml').write_text(yaml.safe_dump(sim))
    model_out = tmp_path / 'model.yaml'
    out = tmp_path / 'out.json'
    rc = fogdc(['diagnose', '--real', str(tmp_path / 'real.mcap'), '--sim-config',
                str(tmp_path / 'sim.yaml'), '--axes', 'z', '--json', str(out),
                '--model-out', str(model_out)])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res['findings'][0]['effect'] == 'scale_factor'
    cfg = load_config(model_out)
    np.testing.assert_allclose(cfg['effects']['z']['scale_factor']['sf_ppm'], 300.0, rtol=0.1)
    assert 'scale_factor' not in cfg['effects']['x']
    z = res['resimulation']['axes']['z']
    assert res['resimulation']['held_out'] is True
    assert z['after'] < 0.5 * z['before']


def test_cli_sim_config_resimulation_improves_every_axis_with_earth_rate(tmp_path):
    """A static recording with Earth rate, a temperature-following bias on every axis in
    the real one only: the re-simulation of the found model improves every axis (it used
    the real true-rate topic, Earth rate included, as the context and added the model's
    Earth rate again: z 13.4 -> 13.3 deg/h while x 14.3 -> 8.6), and the re-simulated
    noise in the ADEV plot is the noise of the model, beside the real noise."""
    base = {'earth_rate': {'latitude_deg': 48.1}, 'constant_bias': {'bias_dph': 0.8},
            'angle_random_walk': {'arw_deg_rt_h': 0.02}}
    scenario = {'type': 'static', 'yaw_deg': 30.0}
    temp = {'type': 'sinusoid', 'mean_degC': 30.0, 'amplitude_degC': 8.0, 'period_s': 200.0}
    real = _cfg(scenario, {**base, 'temperature_bias': {'coef_dph_per_degC': 2.0}}, temp,
                duration_s=600.0, rate_hz=100.0)
    sim = _cfg(scenario, base, temp, duration_s=600.0, rate_hz=100.0)
    _write_bag(tmp_path / 'real.mcap', real, 11)
    (tmp_path / 'sim.yaml').write_text(yaml.safe_dump(sim))
    out = tmp_path / 'out.json'
    rc = fogdc(['diagnose', '--real', str(tmp_path / 'real.mcap'), '--sim-config',
                str(tmp_path / 'sim.yaml'), '--json', str(out), '--model-out',
                str(tmp_path / 'model.yaml'), '--report', str(tmp_path / 'rep')])
    assert rc == 0
    res = json.loads(out.read_text())
    assert {(f['axis'], f['effect']) for f in res['findings']} == {
        (a, 'temperature_bias') for a in 'xyz'}
    for axis, v in res['resimulation']['axes'].items():
        assert v['after'] < 0.6 * v['before'], (axis, v)
        assert v['adev_log_rms_error_after'] < 0.2 < v['adev_log_rms_error_before'], (axis, v)
    assert (tmp_path / 'rep' / 'psd_z.png').stat().st_size > 1000


def test_cli_bad_input_no_output(tmp_path, capsys):
    out = tmp_path / 'out.json'
    rc = fogdc(['diagnose', '--real', str(tmp_path / 'nope.mcap'), '--sim',
                str(tmp_path / 'nope2.mcap'), '--json', str(out)])
    assert rc != 0
    assert 'error:' in capsys.readouterr().err
    assert not out.exists()
    (tmp_path / 'x.mcap').write_bytes(b'not a bag')
    rc = fogdc(['diagnose', '--real', str(tmp_path / 'x.mcap'), '--sim',
                str(tmp_path / 'x.mcap'), '--json', str(out), '--axes', 'q'])
    assert rc != 0
    assert not out.exists()


# ------------------------------------------------------------------ axes that carry a gyro


def _write_bag_axes(path, cfg, seed, zero=(), nan_from=None):
    """A simulated bag whose ``zero`` axes are 0 (no gyro there) and whose axes in
    ``nan_from`` ({axis: t_s}) are NaN from that time on (the gyro goes dead)."""
    ctx, out = simulate_config(cfg, seed=seed)
    ns = (1_767_225_600_000_000_000 + np.round(ctx.t_s * 1e9)).astype(np.int64)
    r = np.pi / 180.0 / 3600.0
    rate = out.measured_dph * r
    for axis in zero:
        rate[:, 'xyz'.index(axis)] = 0.0
    for axis, t in (nan_from or {}).items():
        rate[ctx.t_s >= t, 'xyz'.index(axis)] = np.nan
    with McapWriter(path) as w:
        w.write_imu('/imu/data_raw', ImuArrays(ns, ctx.orientation_xyzw, rate,
                                               ctx.accel_g * 9.80665, frame_id='imu_link'))
        w.write_temperature('/imu/temperature', ScalarArrays(ns, ctx.temperature_degC))
        w.write_vector3('/truth/angular_velocity', Vector3Arrays(ns, out.true_dph * r))


def test_cli_single_axis_z_real_recording(tmp_path, capsys):
    sim = _cfg(STATIC, BASE, RAMPS, duration_s=960.0)
    real = _cfg(STATIC, BASE, RAMPS, duration_s=960.0,
                z={'thermal_gradient_bias': {'coef_dph_per_degC_per_min': 0.3}})
    _write_bag_axes(tmp_path / 'real.mcap', real, 1, zero=('x', 'y'))
    _write_bag(tmp_path / 'sim.mcap', sim, 2)
    out = tmp_path / 'out.json'
    rc = fogdc(['diagnose', '--real', str(tmp_path / 'real.mcap'), '--sim',
                str(tmp_path / 'sim.mcap'), '--json', str(out), '--report',
                str(tmp_path / 'rep')])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res['axes'] == ['z'] and set(res['compare']) == {'z'}
    assert set(res['skipped_axes']) == {'x', 'y'}
    assert any(n.startswith('axis x:') and 'left out' in n for n in res['notes'])
    assert res['findings'][0]['effect'] == 'thermal_gradient_bias'
    assert {f['axis'] for f in res['findings']} == {'z'}
    assert 'note: axis x:' in capsys.readouterr().out
    assert (tmp_path / 'rep' / 'adev_z.png').exists()
    assert not (tmp_path / 'rep' / 'adev_x.png').exists()


def test_cli_dead_axis_mid_record_left_out(tmp_path):
    cfg = _cfg(STATIC, BASE, duration_s=900.0)
    _write_bag_axes(tmp_path / 'real.mcap', cfg, 1, nan_from={'y': 400.0})
    _write_bag(tmp_path / 'sim.mcap', cfg, 2)
    out = tmp_path / 'out.json'
    rc = fogdc(['diagnose', '--real', str(tmp_path / 'real.mcap'), '--sim',
                str(tmp_path / 'sim.mcap'), '--gyro-axes', 'y,z', '--json', str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    assert res['axes'] == ['z']
    # NaN from 400 s, held at the last finite sample (399.98 s) for the alignment
    assert 'dead' in res['skipped_axes']['y'] and 't = 399.98 s' in res['skipped_axes']['y']
    assert any('not finite' in n for n in res['notes'])
    assert res['verdict'] == 'consistent'


def test_two_axis_xy_pair_diagnoses_x_and_y():
    from fog_drift_compensator.diagnose.engine import gyro_axes_of

    cfg = _cfg(STATIC, BASE, duration_s=600.0)
    ctx_r, out_r = simulate_config(cfg, seed=11)
    ctx_s, out_s = simulate_config(cfg, seed=22)
    out_r.measured_dph[:, 2] = 0.0  # a two-axis unit: no gyro on z
    pair = pair_from_sim_outputs(ctx_r, out_r, out_s, ctx_s)
    axes, notes = gyro_axes_of(pair)
    assert axes == ('x', 'y') and len(notes) == 1 and notes[0].startswith('axis z:')
    result, per_axis = diagnose(pair)
    assert set(per_axis) == {'x', 'y'} and result['axes'] == ['x', 'y']
    assert set(result['skipped_axes']) == {'z'}
    assert result['verdict'] == 'consistent'


def test_single_blas_thread_restores_the_thread_count():
    from fog_drift_compensator.diagnose import threads

    controls = threads._openblas_controls()
    if not controls:
        pytest.skip('no OpenBLAS loaded')
    before = [int(get()) for get, _ in controls]
    with threads.single_blas_thread():
        assert all(int(get()) == 1 for get, _ in controls)
        with threads.single_blas_thread():
            assert all(int(get()) == 1 for get, _ in controls)
        assert all(int(get()) == 1 for get, _ in controls)
    assert [int(get()) for get, _ in controls] == before


def test_gauss_markov_of_a_few_correlation_times_found_by_whittle(rng):
    """13 s at 285.7 Hz with a Gauss-Markov term of 0.5 s (26 correlation times; half the
    per-sample noise): the halves of the Allan-variance validation reach tau = 1.6 s only,
    the whole-record Whittle likelihood ratio names it, with its correlation time."""
    from scipy.signal import lfilter

    from fog_drift_compensator.diagnose.pair import DiagnosisPair

    fs, n, sig, tc = 285.714, 3800, 450.0, 0.5
    t = np.arange(n) / fs
    phi = np.exp(-1.0 / (fs * tc))
    gm = lfilter([1.0], [1.0, -phi], rng.standard_normal(n) * 0.5 * sig * np.sqrt(1 - phi ** 2))
    real = rng.standard_normal((n, 3)) * sig
    real[:, 2] += gm
    sim = rng.standard_normal((n, 3)) * sig
    pair = DiagnosisPair(t_s=t, real_dph=real, ref_dph=sim, true_rate_dph=np.zeros((n, 3)),
                         real_error_dph=real, sim_error_dph=sim, ref_noise_factor=2)
    result, _ = diagnose(pair, axes=('z',))
    assert _effects(result) == ['gauss_markov'], result['findings']
    f = result['findings'][0]
    np.testing.assert_allclose(f['parameters']['tau_s'], tc, rtol=0.35)
    assert f['evidence']['whittle']['loglik_gain_nats'] >= 20.0
    lo, hi = f['intervals_95']['tau_s']
    assert lo is not None and lo < tc and (hi is None or hi > tc)
    # 26 correlation times bound tau_c on both sides: identified, no not-identifiable entry
    assert hi is not None and f['parameters_not_identifiable'] == []
    assert result['not_identifiable'] == []
    null, _ = diagnose(DiagnosisPair(t_s=t, real_dph=real - gm[:, None] * [0, 0, 1],
                                     ref_dph=sim, true_rate_dph=np.zeros((n, 3)),
                                     real_error_dph=real - gm[:, None] * [0, 0, 1],
                                     sim_error_dph=sim, ref_noise_factor=2), axes=('z',))
    assert null['verdict'] == 'consistent', null['findings']


def test_flat_gauss_markov_tau_is_stated_not_identifiable():
    """A profile interval open on one side: tau_c not identifiable, with the reason; a
    bounded interval: identified."""
    from fog_drift_compensator.diagnose.engine import _flat_tau

    why = _flat_tau({'tau_s': 184.0, 'tau_s_ci95': [65.0, None]}, 3600.0)
    assert why is not None and 'unbounded' in why and '19.6 correlation times' in why
    assert 'below' in _flat_tau({'tau_s': 10.0, 'tau_s_ci95': [None, 30.0]}, 3600.0)
    assert _flat_tau({'tau_s': 120.0, 'tau_s_ci95': [60.0, 300.0]}, 3600.0) is None


def test_rrw_detection_limit_from_the_record(rng):
    """The smallest RRW excess the ADEV intervals would separate: at its tau the expected
    real ADEV times the real's lower factor equals the sim ADEV times its upper factor; a
    record four times longer states a smaller limit; a sim RRW is reported as the sim's."""
    from fog_drift_compensator.diagnose.engine import _detection_limits, _sim_avar_model

    fs = 10.0
    lims = []
    for n in (36_000, 144_000):
        ms = stats.adev_cluster_sizes(n, min_clusters=2)
        a_r = stats.oadev(rng.standard_normal(n) * 6.0, fs, ms=ms)
        a_s = stats.oadev(rng.standard_normal(n) * 6.0, fs, ms=ms)
        lim = _detection_limits(a_r, a_s, {'rate_random_walk': {'rrw_dph_rt_h': 0.01}})
        d = lim['rate_random_walk']
        k = int(np.flatnonzero(a_r.tau_s == d['tau_s'])[0])
        g = get_effect('rate_random_walk').avar(a_r.tau_s[k:k + 1], {'rrw_dph_rt_h': 1.0})[0]
        av = _sim_avar_model(a_s)[k]
        lhs = np.sqrt(av + d['rrw_dph_rt_h'] ** 2 * g) * d['real_lower_factor']
        np.testing.assert_allclose(lhs, np.sqrt(av) * d['sim_upper_factor'], rtol=1e-9)
        assert d['sim_value'] == 0.01
        lims.append(d['rrw_dph_rt_h'])
    assert lims[1] < lims[0]


def test_spectral_cov_matches_white_and_widens_for_unmodelled_slow_noise():
    """The frequency-domain sandwich: on white residuals it equals the model variance on
    average; with a slow Gauss-Markov component the model took for white, it follows the
    true sampling variance of the coefficient instead of the white-noise one."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(7)
    n = 4000
    t = np.arange(n)
    x = np.stack([np.sin(2 * np.pi * 2.4 * t / n), np.ones(n)], 1)
    ratio, est, rob, naive = [], [], [], []
    phi = np.exp(-1.0 / 300.0)
    for _ in range(120):
        e = rng.standard_normal(n)
        b = np.linalg.lstsq(x, e, rcond=None)[0]
        r = e - x @ b
        ratio.append(stats.spectral_cov(x, r)[0, 0] / (np.var(r) * np.linalg.inv(x.T @ x)[0, 0]))
        slow = e + lfilter([1.0], [1.0, -phi], rng.standard_normal(n) * 0.1)
        b = np.linalg.lstsq(x, slow, rcond=None)[0]
        r = slow - x @ b
        est.append(b[0])
        rob.append(stats.spectral_cov(x, r)[0, 0])
        naive.append(np.var(r) * np.linalg.inv(x.T @ x)[0, 0])
    assert 0.85 < np.mean(ratio) < 1.15
    true_var = np.var(est)
    assert np.mean(naive) < 0.5 * true_var  # the white model is over-confident here
    assert 0.6 < np.mean(rob) / true_var < 1.5


@pytest.mark.parametrize('seed', [1, 3])
def test_rrw_not_named_gauss_markov_of_a_long_correlation_time(seed):
    """A rate random walk over 5 000 s: a Gauss-Markov term of a correlation time near the
    record's longest tau fits its Allan variance almost as well, with one parameter more
    (tau_c). The Allan stage ranks its candidates by Akaike's criterion, so the walk is
    named, not the Gauss-Markov term (seeds on which the plain chi^2 ranking named a GM of
    tau_c 2 000-3 400 s)."""
    from fog_drift_compensator.diagnose.pair import DiagnosisPair

    rng = np.random.default_rng(seed)
    fs, n, k = 10.0, 50000, 16.0
    t = np.arange(n) / fs
    real = 30.0 * rng.standard_normal((n, 3))
    sim = 30.0 * rng.standard_normal((n, 3))
    real[:, 2] += np.cumsum(rng.standard_normal(n)) * k / 60.0 / np.sqrt(fs)
    pair = DiagnosisPair(t_s=t, real_dph=real, ref_dph=sim, true_rate_dph=np.zeros((n, 3)),
                         real_error_dph=real - real.mean(axis=0),
                         sim_error_dph=sim - sim.mean(axis=0), ref_noise_factor=2)
    result, _ = diagnose(pair, axes=('z',))
    assert _effects(result) == ['rate_random_walk'], result['findings']
    np.testing.assert_allclose(result['findings'][0]['parameters']['rrw_dph_rt_h'], k,
                               rtol=0.35)
