"""The online Compensator: convergence, causality, one pipeline for arrays and samples,
gates, Earth rate, rejection of bad samples, persistence, configuration errors."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from fog_drift_compensator.compensator import (
    PARAMETER_SPECS,
    RUNTIME_PARAMETERS,
    Compensator,
    CompensatorConfig,
)
from fog_drift_compensator.errors import ConfigError, StateFileError
from fog_drift_compensator.frames import DPH_PER_RADPS, earth_rate_sensor

DPH = 1.0 / DPH_PER_RADPS  # rad/s per deg/h
FS = 100.0


def fog(rng, n, drift_dph, arw=0.002, axes_gain=(1.0, 0.5, -1.0)):
    """A FOG recording: drift (n,) deg/h scaled per axis + ARW white noise (deg/rt h)."""
    sigma = 60.0 * arw * np.sqrt(FS)  # deg/h per sample (PHYSICS.md)
    d = drift_dph[:, None] * np.asarray(axes_gain)[None, :]
    return (d + sigma * rng.standard_normal((n, 3))) * DPH, d * DPH


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_converges_on_exponential_plus_ramp_to_1_percent(seed):
    rng = np.random.default_rng(seed)
    n = 360_000
    t = np.arange(n) / FS
    drift = 10.0 * np.exp(-t / 900.0) + 2.0 * t / 3600.0 + 1.0  # deg/h
    # navigation-grade ARW 0.001 deg/rt h: the estimation noise floor over the
    # 1/(1 - lambda) = 5000-sample memory is then ~0.5 % of the weakest axis' drift
    gyro, truth = fog(rng, n, drift, arw=0.001)
    cfg = CompensatorConfig(training_mode='always', inputs=('time',), hidden_neurons=4,
                            forgetting_factor=0.9998, initial_gain=0.1)
    res = Compensator(cfg).process(t, gyro)
    half = slice(n // 2, None)
    rel = np.sqrt(np.mean((res.drift_radps[half] - truth[half]) ** 2, axis=0)) / np.sqrt(
        np.mean(truth[half] ** 2, axis=0))
    assert np.all(rel < 0.01), rel
    # the corrected rate has the drift removed
    assert np.abs(np.mean(res.corrected_radps[half], axis=0)).max() < 0.02 * np.abs(
        np.mean(truth[half], axis=0)).max()


def test_thermal_drift_learned_from_temperature_inputs(rng):
    n = 360_000
    t = np.arange(n) / FS
    temp = 25.0 + 8.0 * np.sin(2 * np.pi * t / 1800.0)
    dtemp = np.gradient(temp, t) * 60.0
    drift = 3.0 + 0.1 * (temp - 25.0) + 0.5 * dtemp
    gyro, truth = fog(rng, n, drift, arw=0.005)
    res = Compensator(CompensatorConfig(training_mode='always')).process(
        t, gyro, temperature_degC=temp)
    half = slice(n // 2, None)
    err = np.sqrt(np.mean((res.drift_radps[half] - truth[half]) ** 2)) / DPH
    raw = np.sqrt(np.mean(truth[half] ** 2)) / DPH
    assert err < 0.2 * raw


def _signal(rng, n=20_000):
    t = np.arange(n) / FS
    gyro, _ = fog(rng, n, 5.0 + 0.001 * t, arw=0.01)
    temp = 20.0 + 0.001 * t
    return t, gyro, temp


def test_arrays_and_single_samples_give_identical_results(rng):
    """The replay (arrays) and the node (one sample at a time) drive the same arithmetic."""
    t, gyro, temp = _signal(rng, 3000)
    cfg = CompensatorConfig(training_mode='always')
    whole = Compensator(cfg).process(t, gyro, temperature_degC=temp)
    comp = Compensator(cfg)
    parts = []
    pos = 0
    sizes = [1, 1, 7, 64, 1, 300, 5, 1000]
    while pos < t.size:
        m = sizes[len(parts) % len(sizes)]
        parts.append(comp.process(t[pos:pos + m], gyro[pos:pos + m],
                                  temperature_degC=temp[pos:pos + m]))
        pos += m
    drift = np.concatenate([p.drift_radps for p in parts])
    assert_array_equal(drift, whole.drift_radps)
    assert_array_equal(np.concatenate([p.training for p in parts]), whole.training)
    assert comp.samples_trained > 0


def test_causal_perturbing_sample_k_plus_1_never_changes_output_k(rng):
    t, gyro, temp = _signal(rng, 4000)
    cfg = CompensatorConfig(training_mode='always')
    base = Compensator(cfg).process(t, gyro, temperature_degC=temp).drift_radps
    for k in (500, 1999, 3000):
        g2 = gyro.copy()
        g2[k + 1:] += 1e-2 * rng.standard_normal(g2[k + 1:].shape)
        temp2 = temp.copy()
        temp2[k + 1:] += 5.0
        out = Compensator(cfg).process(t, g2, temperature_degC=temp2).drift_radps
        assert_array_equal(out[:k + 1], base[:k + 1])
        assert not np.array_equal(out[k + 1:], base[k + 1:])


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_samples_rejected_without_touching_state(rng, bad):
    t, gyro, temp = _signal(rng, 3000)
    cfg = CompensatorConfig(training_mode='always')
    bad_idx = np.array([10, 700, 701, 2500])
    g2 = gyro.copy()
    g2[bad_idx, 1] = bad
    res = Compensator(cfg).process(t, g2, temperature_degC=temp)
    keep = np.setdiff1d(np.arange(t.size), bad_idx)
    clean = Compensator(cfg).process(t[keep], gyro[keep], temperature_degC=temp[keep])
    assert_array_equal(res.valid, np.isin(np.arange(t.size), keep))
    assert_array_equal(res.drift_radps[keep], clean.drift_radps)
    assert np.all(np.isfinite(res.drift_radps)) and np.all(np.isfinite(res.corrected_radps))


def test_backwards_and_duplicate_stamps_rejected_and_counted(rng):
    t, gyro, _ = _signal(rng, 1000)
    t2 = t.copy()
    t2[100] = t2[99]  # duplicate
    t2[200] = t2[150]  # backwards
    comp = Compensator(CompensatorConfig(training_mode='always'))
    res = comp.process(t2, gyro)
    assert not res.valid[100] and not res.valid[200] and res.valid.sum() == 998
    assert comp.stats['rejected'] == {'non_increasing_stamp': 2}
    res2 = comp.process(t[:5], gyro[:5])  # a whole chunk in the past
    assert not res2.valid.any()
    assert np.all(np.isfinite(res2.drift_radps))


def test_never_mode_does_not_learn_and_stationary_gate_ignores_motion(rng):
    n = 120_000
    t = np.arange(n) / FS
    gyro, truth = fog(rng, n, np.full(n, 20.0), arw=0.01)
    never = Compensator(CompensatorConfig(training_mode='never')).process(t, gyro)
    assert np.all(never.drift_radps == 0.0)
    # motion: 10 s turns of 0.5 rad/s every 60 s; gyro measures motion + drift
    motion = np.zeros((n, 3))
    phase = (t % 60.0) < 10.0
    motion[phase, 2] = 0.5
    accel = np.tile([0.0, 0.0, 9.81], (n, 1)) + 0.01 * rng.standard_normal((n, 3))
    comp = Compensator(CompensatorConfig(training_mode='stationary', inputs=('time',),
                                         hidden_neurons=2))
    res = comp.process(t, gyro + motion, accel_mps2=accel)
    assert not res.training[phase].any()
    assert res.training[~phase].mean() > 0.8
    late = t > 600
    err = np.abs(res.drift_radps[late, 2] - truth[late, 2]).max() / DPH
    assert err < 2.0, err  # deg/h: motion (1.0e5 deg/h) never learned as drift
    # 'always' (with the plausible-drift gate opened) would learn the motion
    bad = Compensator(CompensatorConfig(training_mode='always', inputs=('time',),
                                        hidden_neurons=2, drift_max_radps=10.0)).process(
        t, gyro + motion)
    assert np.abs(bad.drift_radps[late, 2] - truth[late, 2]).max() / DPH > 100.0


def test_reference_mode_trains_on_measured_minus_reference(rng):
    n = 60_000
    t = np.arange(n) / FS
    gyro, truth = fog(rng, n, np.full(n, 15.0), arw=0.005)
    true_rate = np.zeros((n, 3))
    true_rate[:, 2] = 0.3 * np.sin(2 * np.pi * t / 20.0)  # continuous motion
    ref = true_rate.copy()
    ref[(t % 100) > 80] = np.nan  # reference drops out sometimes
    res = Compensator(CompensatorConfig(training_mode='reference', inputs=('time',),
                                        hidden_neurons=2)).process(
        t, gyro + true_rate, reference_radps=ref)
    late = t > 300
    assert np.abs(res.drift_radps[late] - truth[late]).max() / DPH < 3.0
    assert_allclose(res.training, np.all(np.isfinite(ref), axis=1))


def test_earth_rate_removed_from_target_not_from_output(rng):
    n = 60_000
    t = np.arange(n) / FS
    gyro, truth = fog(rng, n, np.full(n, 1.0), arw=0.002)
    # sensor rotated 30 deg about z (heading) and tilted 10 deg about x
    from scipy.spatial.transform import Rotation
    q = Rotation.from_euler('zx', [30, 10], degrees=True).as_quat()  # [x, y, z, w]
    quat = np.tile(q, (n, 1))
    er = earth_rate_sensor(quat, 52.5)
    cfg = CompensatorConfig(training_mode='always', inputs=('time',), hidden_neurons=2,
                            latitude_deg=52.5)
    res = Compensator(cfg).process(t, gyro + er, orientation_xyzw=quat)
    late = t > 300
    assert np.abs(res.drift_radps[late] - truth[late]).max() / DPH < 0.5
    # corrected keeps the inertial (Earth) rate an INS integrates
    assert_allclose(res.corrected_radps[late].mean(axis=0), er[0], atol=0.3 * DPH)
    # without latitude the Earth rate is (wrongly, but as configured) learned as drift
    res2 = Compensator(cfg.replace(latitude_deg=float('nan'))).process(
        t, gyro + er, orientation_xyzw=quat)
    assert_allclose(res2.drift_radps[late].mean(axis=0), (truth[late] + er[late]).mean(axis=0),
                    atol=0.3 * DPH)


def test_runtime_parameters_apply_and_structural_refused(rng):
    comp = Compensator()
    comp.set_runtime(forgetting_factor=0.999, training_mode='never')
    assert comp.config.forgetting_factor == 0.999
    with pytest.raises(ConfigError, match='structural'):
        comp.set_runtime(hidden_neurons=3)
    with pytest.raises(ConfigError, match='forgetting_factor'):
        comp.set_runtime(forgetting_factor=1.5)
    assert comp.config.forgetting_factor == 0.999  # unchanged after a refusal
    assert 'forgetting_factor' in RUNTIME_PARAMETERS and 'wavelet' not in RUNTIME_PARAMETERS


def test_state_roundtrip_and_corrupt_files(rng, tmp_path):
    t, gyro, temp = _signal(rng, 5000)
    cfg = CompensatorConfig(training_mode='always')
    a = Compensator(cfg)
    a.process(t, gyro, temperature_degC=temp)
    path = tmp_path / 'state.npz'
    a.save_state(path)
    b = Compensator(cfg)
    b.load_state(path)
    assert_array_equal(a.w, b.w) and assert_array_equal(a.U, b.U)
    assert list(tmp_path.iterdir()) == [path]  # no temp file left behind
    (tmp_path / 'bad.npz').write_bytes(b'not a state at all')
    c = Compensator(cfg)
    with pytest.raises(StateFileError, match='corrupt'):
        c.load_state(tmp_path / 'bad.npz')
    assert np.all(c.w == 0)
    with pytest.raises(StateFileError, match='structural'):
        Compensator(cfg.replace(hidden_neurons=8)).load_state(path)
    with pytest.raises(StateFileError, match='not found'):
        c.load_state(tmp_path / 'missing.npz')
    truncated = tmp_path / 'trunc.npz'
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(StateFileError):
        c.load_state(truncated)


def test_state_file_keeps_training_support_and_bias_state(rng, tmp_path):
    """The training support (input_support: clamp) and the random-walk bias state are saved:
    a compensator loaded from the file predicts as the one that saved it, also for inputs
    outside the support (clipped to the saved range); without the saved support it would
    extrapolate."""
    n = 6000
    t = np.arange(n) / FS
    temp = np.linspace(20.0, 25.0, n)
    gyro = (2e-5 + 4e-6 * (temp - 20.0))[:, None] + 1e-5 * rng.standard_normal((n, 3))
    cfg = CompensatorConfig(training_mode='always', inputs=('temperature',),
                            latitude_deg=45.0)
    a = Compensator(cfg)
    a.process(t, gyro, temperature_degC=temp)
    a.set_runtime(training_mode='never')  # the targets still in the denoiser are trained
    a.process(t[-1] + (1 + np.arange(500)) / FS, gyro[:500], temperature_degC=temp[-500:])
    path = tmp_path / 'state.npz'
    a.save_state(path)
    with np.load(path) as z:
        assert {'support_lo', 'support_hi', 'bias_state'} <= set(z.files)
        assert z['support_lo'].shape == (1, 1)
        assert 20.0 <= z['support_lo'][0, 0] < z['support_hi'][0, 0] <= 25.0
        arrays = {k: z[k] for k in z.files}
    b = Compensator(cfg)
    b.load_state(path)
    assert_array_equal(b._bias_kf, a._bias_kf)
    no_support = tmp_path / 'no_support.npz'
    np.savez(no_support, **{k: v for k, v in arrays.items() if not k.startswith('support')})
    c = Compensator(cfg)
    c.load_state(no_support)
    later = t[-1] + 10.0 + np.arange(50) / FS
    hot = np.full(50, 40.0)  # outside the trained 20-25 degC
    y = {}
    for name, comp in (('a', a), ('b', b), ('c', c)):
        comp.set_runtime(training_mode='never')
        y[name] = comp.process(later, gyro[:50], temperature_degC=hot).drift_radps
    assert_allclose(y['b'], y['a'], rtol=0, atol=1e-15)
    assert np.all(np.ptp(y['a'], axis=0) == 0.0)  # held at the support's edge
    assert np.all(np.abs(y['c'] - y['a']) > 1e-9)  # extrapolated without the support
    arrays['support_lo'] = arrays['support_hi'] + 1.0
    bad = tmp_path / 'bad_support.npz'
    np.savez(bad, **arrays)
    with pytest.raises(StateFileError, match='training support'):
        Compensator(cfg).load_state(bad)


def test_stats_report_state_machine(rng):
    t, gyro, _ = _signal(rng, 2000)
    comp = Compensator(CompensatorConfig(training_mode='always'))
    comp.process(t[:50], gyro[:50])
    assert comp.stats['state'] == 'warming_up'
    comp.process(t[50:], gyro[50:])
    s = comp.stats
    assert s['state'] == 'training' and s['samples_seen'] == 2000
    assert s['input_rate_hz'] == pytest.approx(FS, rel=1e-6)
    assert all(np.isfinite(s['training_residual_radps']))
    comp.set_runtime(training_mode='never')
    t2 = t[-1] + np.arange(1, 1001) / FS
    comp.process(t2, gyro[:1000])
    assert comp.stats['state'] == 'predicting'


@pytest.mark.parametrize('kwargs,match', [
    (dict(forgetting_factor=0.0), 'forgetting_factor'),
    (dict(forgetting_factor=1.01), 'forgetting_factor'),
    (dict(wavelet='db99x'), 'wavelet'),
    (dict(decomposition_level=8), 'too deep'),
    (dict(hidden_neurons=0), 'hidden_neurons'),
    (dict(inputs=('time', 'pressure')), 'inputs'),
    (dict(training_mode='sometimes'), 'training_mode'),
    (dict(window_lag=5), 'window_lag'),
    (dict(temperature_min_degC=50.0, temperature_max_degC=40.0), 'temperature_max_degC'),
    (dict(initial_gain=100.0, gain_limit=10.0), 'initial_gain'),
    (dict(forgetting_factor=True), 'forgetting_factor must be a number'),  # was 1.0
    (dict(inputs=5), 'inputs must be a list'),  # was a TypeError
])
def test_bad_configuration_names_the_parameter(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        CompensatorConfig(**kwargs)


def test_configs_with_latitude_unset_compare_equal():
    """latitude_deg unset is NaN: configs built with another NaN object compared unequal
    (a YAML round trip, replace(latitude_deg=nan))."""
    import yaml

    c = CompensatorConfig()
    assert c == CompensatorConfig(latitude_deg=float('nan')) == c.replace(latitude_deg=np.nan)
    assert CompensatorConfig.from_params(yaml.safe_load(yaml.safe_dump(c.to_params()))) == c
    assert c != CompensatorConfig(latitude_deg=45.0)


def test_set_runtime_tells_unknown_from_structural():
    c = Compensator()
    with pytest.raises(ConfigError, match='unknown compensator parameter.*foo'):
        c.set_runtime(foo=1)
    with pytest.raises(ConfigError, match='not runtime-tunable.*window_size'):
        c.set_runtime(window_size=128)


def test_from_params_roundtrip_and_unknown_keys():
    cfg = CompensatorConfig.from_params({'hidden_neurons': 12, 'axes': ['z']})
    assert cfg.hidden_neurons == 12 and cfg.axes == ('z',)
    assert CompensatorConfig.from_params(cfg.to_params()) == cfg
    with pytest.raises(ConfigError, match='bogus'):
        CompensatorConfig.from_params({'bogus': 1})
    lenient = CompensatorConfig.from_params({'bogus': 1, 'imu_topic': 'x'}, ignore_unknown=True)
    assert lenient.unknown == ('bogus', 'imu_topic')
    assert set(PARAMETER_SPECS) == set(cfg.to_params())


def test_out_of_range_and_frozen_samples_rejected_and_counted(rng):
    t, gyro, _ = _signal(rng, 3000)
    g = gyro.copy()
    g[100] = [1e308, 0.0, 0.0]
    g[200, 2] = -40.0  # beyond max_rate_radps (35 rad/s)
    g[1000:1100] = g[1000]  # stuck sensor: 99 repetitions of one triad
    comp = Compensator(CompensatorConfig(training_mode='always', frozen_samples=50))
    res = comp.process(t[:1050], g[:1050])
    res2 = comp.process(t[1050:], g[1050:])  # the run continues across chunks
    valid = np.concatenate([res.valid, res2.valid])
    assert not valid[100] and not valid[200]
    assert valid[1000:1050].all() and not valid[1050:1100].any() and valid[1100:].all()
    assert comp.stats['rejected'] == {'out_of_range': 2, 'frozen': 50}
    drift = np.concatenate([res.drift_radps, res2.drift_radps])
    assert np.all(np.isfinite(drift)) and np.abs(drift).max() < 1e-3


def test_quantized_gyro_is_not_taken_for_a_stuck_one(rng):
    """A z-only gyro quantized at 0.01 deg/s (36 deg/h) with 5 deg/h of noise per sample
    repeats its triad for tens of samples as it lives: the frozen limit grows with the
    sensor's own repeat statistics (1e-6 false alarms per run) instead of refusing 5.6 % of
    the samples at 50 repeats; a stuck stretch after it is still refused, from that limit
    on."""
    n, stuck = 120_000, 3000
    t = np.arange(n + stuck) / 100.0
    z = np.round((10.0 + 5.0 * rng.standard_normal(n + stuck)) / 36.0) * 36.0
    z[n:] = z[n - 1]  # stuck for 30 s
    gyro = np.zeros((n + stuck, 3))
    gyro[:, 2] = z / DPH_PER_RADPS
    comp = Compensator(CompensatorConfig(training_mode='always'))
    for i in range(0, n, 7000):
        comp.process(t[i:min(i + 7000, n)], gyro[i:min(i + 7000, n)])
    live = comp.rejected.get('frozen', 0)
    assert live < 0.002 * n  # the first runs, before the repeat statistics
    # the noise floor comes from the windows that vary, not from those between two changes
    # of the output (a floor of 0 would make the axis look dead and every window not at rest)
    assert 0.004 < comp.rest_thresholds()['arw_deg_rt_h'] < 0.02
    limit = comp._frozen_state.last[5]
    assert 200 < limit < 300  # 1 + ln(1e-6) / ln(0.945): the zero quantum stays 94.5 %
    trailing = n - 1 - int(np.flatnonzero(z[:n] != z[n - 1])[-1])  # the run goes on
    comp.process(t[n:], gyro[n:])
    refused = comp.rejected['frozen'] - live
    assert refused == stuck - (limit - trailing)
    runs = np.flatnonzero(np.diff(z[:n]) != 0)
    lengths = np.diff(np.concatenate([[-1], runs, [n - 1]]))
    assert np.sum(np.clip(lengths - 50, 0, None)) > 0.04 * n  # what 50 alone refused


def test_uncompensated_axes_pass_through(rng):
    t, gyro, _ = _signal(rng, 3000)
    res = Compensator(CompensatorConfig(training_mode='always', axes=('z',))).process(t, gyro)
    assert np.all(res.drift_radps[:, :2] == 0.0)
    assert_array_equal(res.corrected_radps[:, :2], gyro[:, :2])


def test_state_file_layout_v1_loads(rng, tmp_path):
    """A state file in the version-1 layout (npz: version, config, w, U, resid (3, 3) =
    [sum e^2, count, 0] per axis, samples_trained) keeps loading."""
    cfg = CompensatorConfig(training_mode='always')
    comp = Compensator(cfg)
    L = comp.net.n_units
    w = rng.standard_normal((3, L)) * 1e-6
    U = np.full((3, L), 0.5)
    resid = np.array([[4e-12, 4.0, 0.0], [9e-12, 1.0, 0.0], [0.0, 0.0, 0.0]])
    path = tmp_path / 'v1.npz'
    np.savez(path, version=np.int64(1),
             config=np.array(repr(sorted(cfg.structural_key().items()))),
             w=w, U=U, resid=resid, samples_trained=np.int64(5))
    comp.load_state(path)
    assert_array_equal(comp.w, w) and assert_array_equal(comp.U, U)
    assert comp.samples_trained == 5
    assert_allclose(comp.training_residual_radps[:2], [1e-6, 3e-6], rtol=1e-12)
    assert np.isnan(comp.training_residual_radps[2])
    comp.save_state(tmp_path / 'again.npz')  # written back in the same layout
    with np.load(tmp_path / 'again.npz') as z:
        assert sorted(z.files) == sorted(['version', 'config', 'w', 'U', 'resid',
                                          'samples_trained'])
        assert_array_equal(z['resid'], resid) and int(z['version']) == 1


def test_invalid_sample_holds_the_drift_of_the_sample_before_it(rng):
    """An invalid sample's output is the drift of the last valid sample before it, also
    when it opens a chunk (causal: never the drift of a later sample)."""
    t, gyro, temp = _signal(rng, 3000)
    g = gyro.copy()
    g[[0, 1000, 2000, 2001]] = np.nan
    cfg = CompensatorConfig(training_mode='always')
    whole = Compensator(cfg).process(t, g, temperature_degC=temp)
    comp = Compensator(cfg)
    parts = [comp.process(t[a:b], g[a:b], temperature_degC=temp[a:b])
             for a, b in ((0, 1000), (1000, 2000), (2000, 3000))]
    drift = np.concatenate([p.drift_radps for p in parts])
    assert_array_equal(drift, whole.drift_radps)
    assert_array_equal(drift[0], [0.0, 0.0, 0.0])
    assert_array_equal(drift[1000], drift[999])
    assert_array_equal(drift[2000], drift[1999]) and assert_array_equal(drift[2001], drift[1999])


def test_state_file_written_atomically_with_the_usual_mode(rng, tmp_path):
    import os
    import stat

    from fog_drift_compensator.fileio import umask_mode
    comp = Compensator(CompensatorConfig(training_mode='always'))
    path = tmp_path / 'state.npz'
    comp.save_state(path)
    assert stat.S_IMODE(os.stat(path).st_mode) == umask_mode()
    with pytest.raises(StateFileError, match='state file directory'):
        comp.save_state(tmp_path / 'missing' / 'state.npz')
    assert list(tmp_path.iterdir()) == [path]


@pytest.mark.parametrize('seed', [20261213, 7])
def test_rate_state_follows_a_ramp_without_lag(seed):
    """bias_state_rate_tau_s: a drift ramping at 0.67 deg/h per s (a MEMS-like warm-up)
    over a 16 s record is followed with a mean error below 1.5 deg/h on every axis; the
    random-walk bias alone (rate state off) lags it by rate x elapsed time / 2 (>= 3 deg/h
    on the two steepest axes)."""
    rng = np.random.default_rng(seed)
    fs = 400.0
    n = int(16.0 * fs)
    t = 1000.0 + np.arange(n) / fs
    ramp = np.array([1800.0, -1200.0, 2400.0]) / 3600.0  # deg/h per s
    truth = (np.array([60.0, -45.0, 90.0]) + np.outer(t - t[0], ramp)) * DPH
    gyro = truth + 30.0 * DPH * rng.standard_normal((n, 3))
    accel = np.tile([0.0, 0.0, 9.80665], (n, 1)) + 2e-3 * rng.standard_normal((n, 3))
    temp = 25.0 + 0.01 * (t - t[0])
    tail = slice(n // 2, None)
    lag = {}
    for tau_r in (0.0, CompensatorConfig().bias_state_rate_tau_s):
        res = Compensator(CompensatorConfig(training_mode='always',
                                            bias_state_rate_tau_s=tau_r)).process(
            t, gyro, accel_mps2=accel, temperature_degC=temp)
        lag[tau_r] = np.abs(np.mean(res.drift_radps[tail] - truth[tail], axis=0)) / DPH
    assert np.all(lag[CompensatorConfig().bias_state_rate_tau_s] < 1.5), lag
    assert np.sort(lag[0.0])[-2] > 3.0, lag


def test_level_bias_state_carries_the_level(rng):
    """bias_state level: with constant network inputs the output is the bias state alone,
    so the network's gains do not change it (every network update is offset in the bias
    state); the bias state follows a random-walk bias to within its noise, better than the
    network alone when it is the model of the truth (a random walk, no rate state; the
    default's rate state costs ~25 % on this pure random walk: 0.20 vs 0.16 deg/h, the
    price of following ramps without lag, see the next test); cutting the stream into
    chunks changes nothing."""
    n = 60_000
    t = np.arange(n) / FS
    walk = np.cumsum(rng.standard_normal((n, 3)), axis=0) * 2e-3 * DPH / np.sqrt(FS)
    truth = (3.0 + np.array([0.0, 1.0, -2.0])) * DPH + walk  # rad/s
    gyro = truth + 12.0 * DPH * rng.standard_normal((n, 3))  # ARW 0.02 deg/rt h at 100 Hz
    base = dict(training_mode='always', inputs=('temperature',), latitude_deg=45.0,
                evidence_shrink=False)
    ys = [Compensator(CompensatorConfig(initial_gain=g, **base)).process(t, gyro).drift_radps
          for g in (1.0, 1e-3)]
    assert_allclose(ys[1], ys[0], rtol=0, atol=1e-12 * DPH)
    late = slice(n // 10, None)
    rms = np.sqrt(np.mean((ys[0][late] - truth[late]) ** 2)) / DPH
    off = Compensator(CompensatorConfig(bias_state='off', **base)).process(t, gyro)
    rms_off = np.sqrt(np.mean((off.drift_radps[late] - truth[late]) ** 2)) / DPH
    walk_only = Compensator(CompensatorConfig(bias_state_rate_tau_s=0.0, **base)).process(
        t, gyro).drift_radps
    rms_walk = np.sqrt(np.mean((walk_only[late] - truth[late]) ** 2)) / DPH
    assert rms < 0.5 and rms_walk < rms_off, (rms, rms_walk, rms_off)  # deg/h
    comp = Compensator(CompensatorConfig(**base))
    parts = [comp.process(t[i:i + 137], gyro[i:i + 137]).drift_radps
             for i in range(0, n, 137)]
    assert_array_equal(np.concatenate(parts), ys[0])


def test_single_axis_mems_gyro_is_not_taken_for_a_fog():
    """A single-axis unit (x and y exactly 0, as its driver fills them) of MEMS grade at
    rest: the constant axes do not count as the quietest gyro, so the grade is mems, the
    rest detector sees rest and the z drift is learned (it was: grade fog with ARW 1e-13
    deg/sqrt(h), never stationary, no training)."""
    rng = np.random.default_rng(5)
    fs = 285.7
    n = int(120 * fs)
    t = np.arange(n) / fs
    bias = np.radians(0.15)  # rad/s (540 deg/h)
    gyro = np.zeros((n, 3))
    gyro[:, 2] = bias + np.radians(0.14) * rng.standard_normal(n)
    accel = np.tile([0.0, 0.0, 9.81], (n, 1)) + 0.01 * rng.standard_normal((n, 3))
    comp = Compensator(CompensatorConfig())
    res = comp.process(t, gyro, accel_mps2=accel)
    th = comp.rest_thresholds()
    assert th['grade'] == 'mems', th
    assert 0.1 < th['arw_deg_rt_h'] < 2.0, th
    assert res.training.mean() > 0.5
    assert abs(res.drift_radps[-1, 2] - bias) < 0.05 * bias
    assert np.all(res.drift_radps[:, :2] == 0.0)
    assert not any('FOG-grade' in w for w in comp.warnings())


def test_anchored_level_at_rest_does_not_depend_on_the_network(rng):
    """bias_state_anchor: at continuous rest the output is the bias state's own filter of
    the training source, whatever the network does with its inputs (here time and a
    temperature ramp, trained fast): the output with the network trained equals the one
    with the network frozen (gain 1e-12) to rounding. Without the anchoring the bias state
    follows the source minus the network output, and the network's variation passes
    through its lag (the two differ by far more than rounding)."""
    n = 30_000
    t = np.arange(n) / FS
    temp = 20.0 + 10.0 * t / t[-1]
    gyro, _ = fog(rng, n, 4.0 + 0.2 * (temp - 20.0) + 2.0 * np.exp(-t / 60.0), arw=0.01)
    out = {}
    for anchor in (True, False):
        for gain in (1.0, 1e-12):
            cfg = CompensatorConfig(training_mode='always', bias_state_anchor=anchor,
                                    initial_gain=gain, gain_limit=max(gain, 1e-12) * 10.0)
            out[anchor, gain] = Compensator(cfg).process(
                t, gyro, temperature_degC=temp).drift_radps
    scale = np.abs(out[True, 1e-12]).max()
    assert_allclose(out[True, 1.0], out[True, 1e-12], rtol=0, atol=1e-9 * scale)
    assert np.abs(out[False, 1.0] - out[False, 1e-12]).max() > 1e-4 * scale


def _rate_weight(comp):
    from fog_drift_compensator.compensator import RATE_PRIOR_NATS

    return 1.0 / (1.0 + np.exp(RATE_PRIOR_NATS - comp._bias_kf[:, 9]))


def test_model_selection_takes_the_walk_on_a_level_and_the_rate_model_on_a_ramp(rng):
    """bias_state_rate_select_s: on a constant drift the random walk alone has the better
    evidence (the rate model's posterior weight below 1/2 on every axis at the end) and the
    mixture's error is below the rate model's alone (selection off); on a steep ramp (the
    MEMS-like warm-up of the ramp test) the rate model takes it (weight above 1/2 on every
    axis, above 0.95 on the two steepest, 0.5 and 0.67 deg/h per s)."""
    n = 60_000
    t = np.arange(n) / FS
    gyro, truth = fog(rng, n, np.full(n, 5.0), arw=0.01)
    res = {}
    comps = {}
    for name, kw in (('select', {}), ('walk', {'bias_state_rate_tau_s': 0.0}),
                     ('rate', {'bias_state_rate_select_s': 0.0})):
        comps[name] = Compensator(CompensatorConfig(training_mode='always', **kw))
        res[name] = comps[name].process(t, gyro).drift_radps
    assert np.all(_rate_weight(comps['select']) < 0.5), _rate_weight(comps['select'])
    late = slice(n // 2, None)
    err = {k: np.sqrt(np.mean((y[late] - truth[late]) ** 2)) for k, y in res.items()}
    assert err['walk'] < err['select'] < err['rate'], err
    fs = 400.0
    m = int(16.0 * fs)
    t2 = np.arange(m) / fs
    ramp = (np.array([60.0, -45.0, 90.0]) + np.outer(t2, [0.5, -0.33, 0.67])) * DPH
    g2 = ramp + 30.0 * DPH * rng.standard_normal((m, 3))
    comp = Compensator(CompensatorConfig(training_mode='always'))
    comp.process(t2, g2)
    p = _rate_weight(comp)
    assert np.all(p > 0.5) and np.all(p[[0, 2]] > 0.95), p  # soft: the slowest ramp less


def test_state_file_with_the_bias_state_before_the_selection_loads(rng, tmp_path):
    """A state file whose bias state has the six columns of the bias-rate model alone
    loads: the walk alone starts where the rate model is, with even odds and no previous
    network output; the full state round-trips bit for bit."""
    n = 6000
    t = np.arange(n) / FS
    gyro, _ = fog(rng, n, np.full(n, 5.0), arw=0.01)
    cfg = CompensatorConfig(training_mode='always')
    a = Compensator(cfg)
    a.process(t, gyro)
    path = tmp_path / 'state.npz'
    a.save_state(path)
    b = Compensator(cfg)
    b.load_state(path)
    assert_array_equal(b._bias_kf, a._bias_kf)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    assert arrays['bias_state'].shape == (3, 10)
    arrays['bias_state'] = arrays['bias_state'][:, :6]
    old = tmp_path / 'six_columns.npz'
    np.savez(old, **arrays)
    c = Compensator(cfg)
    c.load_state(old)
    kf = c._bias_kf
    assert kf.shape == (3, 10)
    assert_array_equal(kf[:, :6], a._bias_kf[:, :6])
    assert np.all(np.isnan(kf[:, 6]))
    assert_array_equal(kf[:, 7], kf[:, 0]) and assert_array_equal(kf[:, 8], kf[:, 1])
    assert np.all(kf[:, 9] == 0.0)
    more = c.process(t[-1] + (1 + np.arange(200)) / FS, gyro[:200]).drift_radps
    assert np.all(np.isfinite(more))
    arrays['bias_state'] = np.column_stack([a._bias_kf[:, :8], -np.ones(3), np.zeros(3)])
    bad = tmp_path / 'bad.npz'
    np.savez(bad, **arrays)
    with pytest.raises(StateFileError, match='invalid bias state'):
        Compensator(cfg).load_state(bad)


def test_a_diverging_network_is_bounded_and_fed_any_way_alike():
    """config/paper.yaml (eq. 15 exactly, lambda = 0.63) diverges on a thermal ramp. The
    output was finite there but reached 1e299 rad/s when the samples came in chunks (only
    non-finite values counted as divergence, and only at a chunk's end). Now a drift beyond
    DIVERGED_FACTOR x drift_max_radps restarts the axis at that sample: the output stays
    within the bound, and is the same fed in one call, in chunks or one sample per call."""
    from pathlib import Path

    from fog_drift_compensator.commands.demo import simulate_recording
    from fog_drift_compensator.compensator import DIVERGED_FACTOR
    from fog_drift_compensator.replay import load_params

    paper = load_params(Path(__file__).resolve().parents[1] / 'config' / 'paper.yaml').config
    r = simulate_recording('thermal_ramp', 40.0, 100.0, 0)
    # the paper's hop, and a hop of 1 (a target due at every sample, also right after a
    # divergence)
    for cfg, n in ((paper, 4000), (paper.replace(window_hop=1), 1500)):
        t, g, a, T = (r['t_s'][:n], r['gyro_radps'][:n], r['accel_mps2'][:n],
                      r['temperature_degC'][:n])
        runs = {}
        for step in (n, 333, 64, 1):
            c = Compensator(cfg)
            out = [c.process(t[i:i + step], g[i:i + step], accel_mps2=a[i:i + step],
                             temperature_degC=T[i:i + step]) for i in range(0, n, step)]
            runs[step] = (np.concatenate([o.drift_radps for o in out]), c.drls.sse.copy())
            assert c.state == 'degraded'
            assert any(w.startswith('degraded: the network diverged') for w in c.warnings())
        for step, (drift, sse) in runs.items():
            assert np.all(np.abs(drift) <= DIVERGED_FACTOR * cfg.drift_max_radps), step
            assert_array_equal(drift, runs[n][0])
            assert_array_equal(sse, runs[n][1])


def test_stamps_not_in_seconds_are_warned():
    """Stamps in ms or ns given as t_s (100 Hz read as 0.1 Hz or 1e-7 Hz) gave no warning
    and a drift error 10-20x larger; now warnings() names the interval."""
    rng = np.random.default_rng(5)
    n = 3000
    g = 1e-5 + 1e-6 * rng.standard_normal((n, 3))
    for scale, warned in ((1.0, False), (1e3, True), (1e9, True)):
        c = Compensator()
        c.process(np.arange(n) * 0.01 * scale, g)
        lines = [w for w in c.warnings() if w.startswith('sample interval')]
        assert bool(lines) == warned, (scale, c.warnings())
        if warned:
            assert f'{0.01 * scale:.6g} s' in lines[0]


def test_a_long_call_runs_in_pieces_with_the_same_result(monkeypatch):
    """A call longer than MAX_CALL_SAMPLES runs in pieces of that many (3.6 M samples in
    one call took 2 GB): bit for bit the result of one call and of the pieces fed by hand."""
    import fog_drift_compensator.compensator as comp_mod

    rng = np.random.default_rng(8)
    n = 2500
    t = np.arange(n) / FS
    g = 1e-5 + 1e-5 * rng.standard_normal((n, 3))
    a = np.array([0.0, 0.0, 9.81]) + 1e-3 * rng.standard_normal((n, 3))
    T = 20.0 + 0.001 * np.arange(n)
    whole = Compensator(CompensatorConfig(inputs=('temperature',))).process(
        t, g, accel_mps2=a, temperature_degC=T)
    monkeypatch.setattr(comp_mod, 'MAX_CALL_SAMPLES', 1000)
    pieces = Compensator(CompensatorConfig(inputs=('temperature',))).process(
        t, g, accel_mps2=a, temperature_degC=T)
    for name in ('drift_radps', 'corrected_radps', 'valid', 'training', 'drift_std_radps'):
        assert_array_equal(getattr(pieces, name), getattr(whole, name), err_msg=name)
    with pytest.raises(ValueError, match='gyro_radps must be'):  # checked whole
        Compensator().process(t, g.T.copy())


def test_an_axis_passed_through_may_carry_no_gyro():
    """axes: [z] with NaN on x and y (a one-axis FOG): every sample was refused as
    non-finite, z included. The passed-through axes now go in as 0, as the node's gyro_axes
    gate passes them: the same drift as with zeros there, fed whole or one sample a call."""
    rng = np.random.default_rng(11)
    n = 3000
    t = np.arange(n) / FS
    g = np.zeros((n, 3))
    g[:, 2] = 3e-5 + 1e-6 * rng.standard_normal(n)
    nan = g.copy()
    nan[:, :2] = np.nan
    cfg = CompensatorConfig(axes=('z',))
    ref = Compensator(cfg).process(t, g)
    got = Compensator(cfg).process(t, nan)
    assert got.valid.all()
    assert_array_equal(got.drift_radps, ref.drift_radps)
    assert_array_equal(got.corrected_radps, ref.corrected_radps)  # x, y: NaN as 0
    one = Compensator(cfg)
    drift = np.concatenate([one.process(t[k:k + 1], nan[k:k + 1]).drift_radps
                            for k in range(n)])
    assert_array_equal(drift, ref.drift_radps)


def test_ridge_layout_fed_one_sample_a_call_is_bit_identical():
    """layout: ridge computed its wavelons with a BLAS product, whose rounding depends on the
    number of rows: one sample per call differed from one array call by up to 3e-20 on
    3 737 of 4 000 rows. The compiled row-by-row sum gives one result however fed."""
    from fog_drift_compensator.commands.demo import simulate_recording

    r = simulate_recording('thermal_ramp', 40.0, 100.0, 0)
    t, g, a, T = r['t_s'], r['gyro_radps'], r['accel_mps2'], r['temperature_degC']
    cfg = CompensatorConfig(layout='ridge')
    whole = Compensator(cfg).process(t, g, accel_mps2=a, temperature_degC=T)
    c = Compensator(cfg)
    one = [c.process(t[k:k + 1], g[k:k + 1], accel_mps2=a[k:k + 1],
                     temperature_degC=T[k:k + 1]) for k in range(len(t))]
    assert_array_equal(np.concatenate([o.drift_radps for o in one]), whole.drift_radps)
