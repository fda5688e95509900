"""Allan deviation against Stable32 reference values (allantools sdist) and allantools."""

import gzip
import math
from pathlib import Path

import allantools
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from fog_drift_compensator.analysis.allan import (
    ALPHA_RISE_MIN_POINTS,
    AllanResult,
    allan_deviation,
    carried_alpha,
    cluster_sizes,
    edf_oadev,
    fit_ieee952,
    ieee952_avar,
    kalibr_gyro_noise,
    kalibr_imu_yaml,
    noise_id_phase,
    noise_id_phase_numpy,
    oadev_phase,
    second_difference_sums,
    second_difference_sums_numpy,
)
from fog_drift_compensator.errors import ConfigError

REF = Path(__file__).parent / 'data' / 'allantools_ref'


def _table(name):
    rows = [[float(v) for v in line.split()] for line in (REF / name).read_text().splitlines()
            if line.strip() and not line.startswith('#')]
    return np.array(rows)


def _series(name):
    opener = gzip.open if name.endswith('.gz') else open
    with opener(REF / name, 'rt') as fh:
        return np.array([float(v) for v in fh if v.strip() and not v.startswith('#')])


def _check_stable32(res: AllanResult, table, n_phase, ci_rtol=1e-3):
    # columns: AF, tau, #, alpha, min sigma, sigma, max sigma (5 significant digits)
    assert_array_equal(res.m, table[:, 0].astype(int))
    assert_array_equal(res.n, table[:, 2].astype(int))
    assert_allclose(res.adev, table[:, 5], rtol=6e-5)
    # noise identification (lag-1 ACF) needs >= 30 decimated points; Stable32 then
    # switches to the B1 ratio, which is not implemented here
    ok = (n_phase + res.m - 1) // res.m >= 30
    assert ok.sum() >= len(ok) - 3
    assert_array_equal(res.alpha[ok], table[ok, 3].astype(int))
    assert_allclose(res.ci_low[ok], table[ok, 4], rtol=ci_rtol)
    assert_allclose(res.ci_high[ok], table[ok, 6], rtol=ci_rtol)


def test_stable32_phase_dat_octave():
    x = _series('PHASE.DAT')
    table = _table('phase_dat_oadev_octave.txt')
    res = oadev_phase(x, 1.0, table[:, 0].astype(int))
    _check_stable32(res, table, len(x))


def test_stable32_phase_dat_many_taus():
    x = _series('PHASE.DAT')
    table = _table('phase_dat_oadev.txt')
    res = oadev_phase(x, 1.0, 'all')
    idx = table[:, 0].astype(int) - 1
    assert_allclose(res.adev[idx], table[:, 5], rtol=6e-5)
    assert_array_equal(res.n[idx], table[:, 2].astype(int))


def test_stable32_pink_frequency():
    y = _series('pink_frequency.txt')
    table = _table('pink_s32_oadev_octave.txt')
    res = allan_deviation(y, 1.0, table[:, 0].astype(int))
    _check_stable32(res, table, len(y) + 1)


def test_stable32_ocxo_fractional_frequency():
    f = _series('ocxo_frequency.txt.gz')
    y = (f - f.mean()) / f.mean()
    table = _table('ocxo_s32_oadev_octave.txt')
    res = allan_deviation(y, 1.0, table[:, 0].astype(int))
    # Stable32 read the same counter data through its own text conversion: 5e-4 agreement
    assert_allclose(res.adev, table[:, 5], rtol=1.5e-3)
    ok = (len(y) + res.m) // res.m >= 30
    assert_array_equal(res.alpha[ok], table[ok, 3].astype(int))
    assert_allclose(res.ci_low[ok], table[ok, 4], rtol=2e-3)
    assert_allclose(res.ci_high[ok], table[ok, 6], rtol=2e-3)


def test_lag1_identification_on_few_points_errs_toward_white_pm():
    """The figures behind ALPHA_RISE_MIN_POINTS: white FM (the phase a random walk) on 30
    decimated points is taken for alpha 1 or 2 in about a quarter of draws, on 100 points
    rarely and never for 2."""
    rng = np.random.default_rng(0)
    ids = {n: np.array([noise_id_phase(np.cumsum(rng.standard_normal(n)), 1)
                        for _ in range(4000)]) for n in (30, ALPHA_RISE_MIN_POINTS)}
    assert 0.2 < np.mean(ids[30] >= 1) < 0.35 and np.mean(ids[30] == 2) > 0.08
    assert np.mean(ids[ALPHA_RISE_MIN_POINTS] >= 1) < 0.06
    assert not np.any(ids[ALPHA_RISE_MIN_POINTS] == 2)


def test_alpha_rises_only_on_enough_points():
    n = [60001, 118, 59, 30, 15]
    assert carried_alpha([0, 0, 0, 2, None], n).tolist() == [0, 0, 0, 0, 0]
    assert carried_alpha([0, 1, 2, 2, None], n).tolist() == [0, 1, 1, 1, 1]
    assert carried_alpha([2, 0, -1, -2, None], n).tolist() == [2, 0, -1, -2, -2]  # falls taken
    assert carried_alpha([None, 0, 1], [10, 200, 150]).tolist() == [0, 0, 1]


def test_white_noise_intervals_do_not_collapse_at_long_tau():
    """10 min of white rate noise at 100 Hz: the lag-1 rule alone takes the 30 points of
    m = 2048 (tau 20 s) for white PM on this draw, whose EDF (29 303 there, 13 616 carried
    to m = 16384) made +-0.4 % intervals and pulled the ARW fit; white FM is carried instead
    (EDF 41.7 and 3.6)."""
    y = np.random.default_rng(0).standard_normal(60_000)
    res = allan_deviation(y, 100.0)
    k = int(np.flatnonzero(res.m == 2048)[0])
    assert noise_id_phase(np.concatenate([[0.0], np.cumsum(y)]), 2048) == 2
    assert np.all(res.alpha == 0)
    assert res.edf[k] == pytest.approx(edf_oadev(0, 2048, 60_001)) and res.edf[k] < 50
    assert (res.ci_high[k] - res.ci_low[k]) / res.adev[k] > 0.2
    assert res.edf[-1] < 5


@pytest.mark.parametrize('taus', ['octave', 'decade', 'all'])
def test_matches_allantools_oadev(rng, taus):
    n = 3000 if taus == 'all' else 50_000
    y = rng.standard_normal(n) + 0.01 * np.cumsum(rng.standard_normal(n)) + 5.0
    res = allan_deviation(y, 20.0, taus)
    t_ref, d_ref, _, n_ref = allantools.oadev(y, rate=20.0, data_type='freq', taus=res.tau_s)
    k = len(t_ref)  # allantools drops the last size with a single term
    assert k >= len(res.tau_s) - 1
    assert_allclose(t_ref, res.tau_s[:k], rtol=1e-12)
    assert_allclose(res.adev[:k], d_ref, rtol=1e-9)
    assert_array_equal(res.n[:k], n_ref)


def test_kernel_matches_numpy_reference(rng):
    x = np.cumsum(rng.standard_normal(5000))
    ms = cluster_sizes(len(x), 'all')
    assert_allclose(second_difference_sums(x, ms), second_difference_sums_numpy(x, ms),
                    rtol=1e-12)
    for m in (1, 2, 7, 50):
        for z in (x, np.cumsum(x), rng.standard_normal(5000)):
            assert noise_id_phase(z, m) == noise_id_phase_numpy(z, m)


@pytest.mark.parametrize('alpha', [-2, -1, 0, 1, 2])
def test_edf_matches_allantools_greenhall(alpha):
    checked = 0
    for n_phase in (101, 1001, 100_001):
        for m in (1, 2, 5, 10, 33, 34, 100, 1000, 20000):
            if 2 * m >= n_phase - 1:
                continue
            try:
                ref = allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n_phase,
                                               overlapping=True, modified=False)
            except NotImplementedError:
                continue
            assert_allclose(edf_oadev(alpha, m, n_phase), ref, rtol=1e-9)
            checked += 1
    assert checked >= 15


def test_tau_selection():
    assert_array_equal(cluster_sizes(1001, 'octave'), [1, 2, 4, 8, 16, 32, 64, 128, 256])
    assert_array_equal(cluster_sizes(1001, 'decade'), [1, 2, 4, 10, 20, 40, 100, 200, 400])
    assert len(cluster_sizes(1001, 'all')) == 500
    m = cluster_sizes(100_001, 12)
    assert len(m) == 12 and m[0] == 1 and m[-1] <= 50_000
    assert_array_equal(cluster_sizes(101, '5'), cluster_sizes(101, 5))
    with pytest.raises(ConfigError):
        cluster_sizes(1001, 'weekly')
    with pytest.raises(ConfigError, match='log-spaced'):
        cluster_sizes(10_000_001, 'all')
    with pytest.raises(ConfigError):
        allan_deviation([1.0, 2.0], 1.0)
    with pytest.raises(ConfigError):
        allan_deviation([1.0, np.nan, 2.0, 3.0], 1.0)


def test_one_series_only_and_checked_arguments(rng):
    """An (N, 3) array was flattened into one series (the three axes interleaved, 3N
    samples); a confidence of 95 (a percent) or an infinite rate gave NaN silently."""
    from fog_drift_compensator.analysis.allan import StreamingAllan

    y = rng.standard_normal((1000, 3))
    with pytest.raises(ConfigError, match='allan_deviation_columns'):
        allan_deviation(y, 10.0)
    with pytest.raises(ConfigError, match='allan_deviation_columns'):
        StreamingAllan(10.0, 100).update(y)
    col = allan_deviation(y[:, :1], 10.0)  # a column is one series
    assert_array_equal(col.adev, allan_deviation(y[:, 0], 10.0).adev)
    with pytest.raises(ConfigError, match='fraction'):
        allan_deviation(y[:, 0], 10.0, confidence=95)
    with pytest.raises(ConfigError, match='finite'):
        allan_deviation(y[:, 0], np.inf)
    # taus: 10 is a count, 10.0 was taken for one cluster size; fractions were truncated;
    # sizes all beyond the record gave an empty result
    with pytest.raises(ConfigError, match='count of log-spaced'):
        cluster_sizes(1001, 10.0)
    with pytest.raises(ConfigError, match='whole numbers'):
        cluster_sizes(1001, [1.5, 3])
    with pytest.raises(ConfigError, match='above 500'):
        cluster_sizes(1001, [600, 900])
    assert_array_equal(cluster_sizes(1001, [4, 2.0, 800]), [2, 4])


def test_slopes_white_and_random_walk(rng):
    w = rng.standard_normal(2 ** 16)
    res = allan_deviation(w, 1.0)
    sel = res.tau_s <= 1000
    assert abs(np.polyfit(np.log(res.tau_s[sel]), np.log(res.adev[sel]), 1)[0] + 0.5) < 0.05
    assert np.all(res.alpha[sel] == 0)  # white FM identified
    r = np.cumsum(rng.standard_normal(2 ** 16))
    res = allan_deviation(r, 1.0)
    sel = res.tau_s <= 1000
    assert abs(np.polyfit(np.log(res.tau_s[sel]), np.log(res.adev[sel]), 1)[0] - 0.5) < 0.1
    assert np.all(res.alpha[sel] == -2)  # random-walk FM


def _sim(rng, n, rate_hz, q_urad=0.0, arw=0.0, bi=0.0, rrw=0.0, ramp=0.0):
    from fog_drift_compensator.physics.context import SimContext
    from fog_drift_compensator.sim.model import simulate_model

    t = np.arange(n) / rate_hz
    ctx = SimContext(t, np.zeros((n, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), np.full(n, 25.0),
                     np.tile([0.0, 0.0, 1.0], (n, 1)))
    model = {'x': {}}
    if arw:
        model['x']['angle_random_walk'] = {'arw_deg_rt_h': arw}
    if bi:
        model['x']['bias_instability'] = {'bi_dph': bi}
    if rrw:
        model['x']['rate_random_walk'] = {'rrw_dph_rt_h': rrw}
    if ramp:
        model['x']['rate_ramp'] = {'ramp_dph_per_h': ramp}
    if q_urad:
        model['x']['quantization'] = {'q_urad': q_urad}
    return simulate_model(model, ctx, rng).measured_dph[:, 0]


def test_ieee952_fit_white_noise_only(rng):
    y = _sim(rng, 200_000, 100.0, arw=0.1)
    fit = fit_ieee952(allan_deviation(y, 100.0))
    arw = fit.terms['arw_deg_rt_h']
    assert_allclose(fit.readoff['arw_deg_rt_h_at_1s'], 0.1, rtol=0.05)  # N read at 1 s
    assert arw['supported']
    assert arw['ci_low'] <= 0.1 <= arw['ci_high'] or abs(arw['value'] / 0.1 - 1) < 0.02
    assert_allclose(arw['value'], 0.1, rtol=0.03)
    for name in ('q_urad', 'bi_dph', 'rrw_dph_rt_h', 'ramp_dph_per_h'):
        term = fit.terms[name]
        assert term['value'] is None and not term['supported']
        assert term['reason']


def test_ieee952_fit_three_terms(rng):
    rate_hz = 10.0
    y = _sim(rng, 2 ** 20, rate_hz, arw=0.005, bi=0.05, rrw=0.05)
    res = allan_deviation(y, rate_hz)
    fit = fit_ieee952(res)
    t = fit.terms
    assert t['arw_deg_rt_h']['supported']
    assert_allclose(t['arw_deg_rt_h']['value'], 0.005, rtol=0.05)
    assert t['bi_dph']['supported']
    assert_allclose(t['bi_dph']['value'], 0.05, rtol=0.3)
    # RRW region is reached only at the last few taus of a 29 h record: either a fair
    # estimate or an honest flag, never a wild number
    rrw = t['rrw_dph_rt_h']
    if rrw['supported']:
        assert_allclose(rrw['value'], 0.05, rtol=0.6)
    else:
        assert rrw['reason'] and rrw['upper_bound_95'] > 0.025
    assert t['q_urad']['value'] is None
    # the model curve follows the measured ADEV within the intervals at most taus
    inside = (res.ci_low * 0.97 <= fit.model_adev) & (fit.model_adev <= res.ci_high * 1.03)
    assert inside.mean() > 0.7


def test_ieee952_fit_quantization_and_ramp(rng):
    rate_hz = 100.0
    y = _sim(rng, 400_000, rate_hz, q_urad=0.5, arw=0.02, ramp=20.0)
    fit = fit_ieee952(allan_deviation(y, rate_hz))
    assert fit.terms['q_urad']['supported']
    assert_allclose(fit.terms['q_urad']['value'], 0.5, rtol=0.1)
    assert fit.terms['ramp_dph_per_h']['supported']
    assert_allclose(fit.terms['ramp_dph_per_h']['value'], 20.0, rtol=0.2)
    # model AVAR formula consistent with the physics catalog
    from fog_drift_compensator.physics import model_avar

    tau = np.logspace(-2, 3, 20)
    p = {'q_urad': 0.5, 'arw_deg_rt_h': 0.02, 'bi_dph': 0.1, 'rrw_dph_rt_h': 0.3,
         'ramp_dph_per_h': 20.0}
    cat = model_avar(tau, {'quantization': {'q_urad': 0.5},
                           'angle_random_walk': {'arw_deg_rt_h': 0.02},
                           'bias_instability': {'bi_dph': 0.1},
                           'rate_random_walk': {'rrw_dph_rt_h': 0.3},
                           'rate_ramp': {'ramp_dph_per_h': 20.0}})
    assert_allclose(ieee952_avar(tau, p), cat, rtol=1e-12)


def test_kalibr_units():
    fit = type('F', (), {})()
    fit.terms = {'arw_deg_rt_h': {'value': 0.1, 'upper_bound_95': 0.2, 'reason': None},
                 'rrw_dph_rt_h': {'value': None, 'upper_bound_95': 2.0, 'reason': 'short'}}
    noise = kalibr_gyro_noise([fit])
    assert_allclose(noise['gyroscope_noise_density'], 0.1 * math.pi / 180 / 60, rtol=1e-12)
    assert_allclose(noise['gyroscope_random_walk'], 2.0 * math.pi / 180 / 3600 / 60,
                    rtol=1e-12)
    assert noise['notes']
    text = kalibr_imu_yaml([fit], 400.0, '/imu/data_raw')
    import yaml

    doc = yaml.safe_load(text)
    assert_allclose(doc['gyroscope_noise_density'], 0.1 * math.pi / 180 / 60, rtol=1e-6)
    assert doc['rostopic'] == '/imu/data_raw' and doc['update_rate'] == 400


def _bag_with_rates(path, rng, n=60_000, rate_hz=100.0):
    from fog_drift_compensator.io.types import ImuArrays, Vector3Arrays
    from fog_drift_compensator.io.writer import McapWriter

    stamps = 10**18 + np.arange(n, dtype=np.int64) * int(1e9 / rate_hz)
    # ARW 0.05 deg/sqrt(h) on all axes, in rad/s on the wire
    w = 60 * 0.05 * np.sqrt(rate_hz) * rng.standard_normal((n, 3)) / (180 / np.pi * 3600)
    with McapWriter(path) as writer:
        # accelerometer white noise of 2e-3 m/s^2/sqrt(Hz): sigma per sample = nd·sqrt(fs)
        acc = np.array([0, 0, 9.8]) + 2e-3 * np.sqrt(rate_hz) * rng.standard_normal((n, 3))
        writer.write_imu('/imu/data_raw', ImuArrays(stamps, np.tile([0, 0, 0, 1.0], (n, 1)), w,
                                                    acc))
        writer.write_vector3('/truth/drift', Vector3Arrays(stamps, w * 0.5))
    return w * (180 / np.pi * 3600)


def test_fogdc_allan_outputs(tmp_path, rng, capsys):
    import json

    import yaml

    from fog_drift_compensator.cli import main

    bag = tmp_path / 'in.mcap'
    w = _bag_with_rates(bag, rng)
    out = tmp_path / 'a.json'
    png = tmp_path / 'a.png'
    kal = tmp_path / 'imu.yaml'
    assert main(['allan', str(bag), '--json', str(out), '--plot', str(png),
                 '--kalibr-yaml', str(kal)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc) == {'rate_hz', 'axes'}
    assert_allclose(doc['rate_hz'], 100.0, rtol=1e-12)
    assert set(doc['axes']) == {'x', 'y', 'z'}
    for i, axis in enumerate('xyz'):
        ax = doc['axes'][axis]
        assert set(ax) == {'tau_s', 'adev_dph', 'ci_low_dph', 'ci_high_dph', 'fit',
                           'dropped_samples'}
        assert ax['dropped_samples'] == 0
        ref = allan_deviation(w[:, i], 100.0)
        assert_allclose(ax['tau_s'], ref.tau_s)
        assert_allclose(ax['adev_dph'], ref.adev, rtol=1e-12)
        assert_allclose(ax['ci_low_dph'], ref.ci_low, rtol=1e-12)
        terms = ax['fit']['terms']
        assert set(terms) == {'q_urad', 'arw_deg_rt_h', 'bi_dph', 'rrw_dph_rt_h',
                              'ramp_dph_per_h'}
        assert_allclose(terms['arw_deg_rt_h']['value'], 0.05, rtol=0.05)
        assert terms['rrw_dph_rt_h']['value'] is None and terms['rrw_dph_rt_h']['reason']
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    kalibr = yaml.safe_load(kal.read_text())
    assert_allclose(kalibr['gyroscope_noise_density'], 0.05 * math.pi / 180 / 60, rtol=0.06)
    assert kalibr['gyroscope_random_walk'] > 0 and kalibr['update_rate'] == 100
    assert_allclose(kalibr['accelerometer_noise_density'], 2e-3, rtol=0.06)
    assert kalibr['accelerometer_random_walk'] > 0
    # --taus and --topic
    out2 = tmp_path / 'b.json'
    assert main(['allan', str(bag), '--json', str(out2), '--taus', '7',
                 '--topic', '/truth/drift']) == 0
    doc2 = json.loads(out2.read_text())
    assert len(doc2['axes']['x']['tau_s']) == 7
    assert_allclose(doc2['axes']['x']['adev_dph'][0], 0.5 * doc['axes']['x']['adev_dph'][0],
                    rtol=1e-9)


def test_fogdc_allan_bad_input(tmp_path, rng, capsys):
    from fog_drift_compensator.cli import main

    bag = tmp_path / 'in.mcap'
    _bag_with_rates(bag, rng, n=1000)
    out = tmp_path / 'a.json'
    assert main(['allan', str(bag), '--json', str(out), '--topic', '/nope']) == 1
    err = capsys.readouterr().err
    assert err.startswith('error:') and '/nope' in err and 'Traceback' not in err
    assert main(['allan', str(tmp_path / 'missing.mcap'), '--json', str(out)]) == 1
    with pytest.raises(SystemExit) as exc:
        main(['allan', str(bag), '--json', str(out), '--taus', 'weekly'])
    assert exc.value.code == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ['in.mcap']


def test_welch_psd_level_and_lines(rng):
    from fog_drift_compensator.analysis.psd import detect_lines, welch_psd

    fs, sigma = 50.0, 2.0
    x = sigma * rng.standard_normal(2 ** 16)
    res = welch_psd(x, fs, segment_s=40.0)
    # one-sided white PSD = 2σ²/fs; the 68 % interval covers it at most frequencies
    level = 2 * sigma ** 2 / fs
    inner = slice(2, -2)
    assert_allclose(np.mean(res.psd[inner]), level, rtol=0.03)
    cover = np.mean((res.ci_low[inner] <= level) & (level <= res.ci_high[inner]))
    assert 0.5 < cover < 0.9
    assert detect_lines(x, fs, segment_s=40.0) == []  # no line in white noise
    t = np.arange(x.size) / fs
    lines = detect_lines(x + 1.0 * np.sin(2 * np.pi * 3.3 * t), fs, segment_s=40.0)
    assert len(lines) == 1 and abs(lines[0].frequency_hz - 3.3) < 0.02
    assert_allclose(lines[0].amplitude, 1.0, rtol=0.15)


def test_streaming_twin_equals_batch(rng):
    from fog_drift_compensator.analysis.allan import StreamingAllan

    y = 3.0 * rng.standard_normal(100_000) + np.cumsum(0.01 * rng.standard_normal(100_000))
    y += 15.0
    batch = allan_deviation(y, 50.0, 'octave')
    twin = StreamingAllan(50.0, batch.m)
    for chunk in np.array_split(y, [1, 7, 5000, 5001, 60_000]):  # uneven, incl. tiny chunks
        twin.update(chunk)
    res = twin.result()
    assert_array_equal(res.m, batch.m)
    assert_array_equal(res.n, batch.n)
    assert_allclose(res.adev, batch.adev, rtol=1e-9)
    # intervals: alpha from the slope instead of the lag-1 ACF, close to the batch ones
    assert_allclose(res.ci_low, batch.ci_low, rtol=0.05)
    assert_allclose(res.ci_high, batch.ci_high, rtol=0.1)
    # partial results grow with the data
    part = StreamingAllan(50.0, batch.m)
    part.update(y[:1000])
    assert part.result().m[-1] <= 499
    with pytest.raises(ConfigError):
        StreamingAllan(50.0, batch.m).result()


def _write_rates(path, rates_radps, rate_hz, accel=None):
    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter

    n = rates_radps.shape[0]
    stamps = 10**18 + np.arange(n, dtype=np.int64) * int(round(1e9 / rate_hz))
    acc = np.tile([0.0, 0.0, 9.8], (n, 1)) if accel is None else accel
    with McapWriter(path) as writer:
        writer.write_imu('/imu/data_raw', ImuArrays(stamps, np.tile([0, 0, 0, 1.0], (n, 1)),
                                                    rates_radps, acc))


def test_fogdc_allan_stable32_ocxo_single_axis(tmp_path, capsys):
    """The Stable32 OCXO check through ``fogdc allan``: the OCXO fractional frequency on x
    (as rad/s), zero y and z (a single-axis unit in a 3-axis message): x is analysed and
    matches Stable32, y and z are left out with a warning, and the command succeeds."""
    import json

    from fog_drift_compensator.cli import main
    from fog_drift_compensator.frames import DPH_PER_RADPS

    f = _series('ocxo_frequency.txt.gz')
    y = (f - f.mean()) / f.mean()
    table = _table('ocxo_s32_oadev_octave.txt')
    rates = np.zeros((y.size, 3))
    rates[:, 0] = y
    bag = tmp_path / 'ocxo.mcap'
    _write_rates(bag, rates, 1.0)
    out = tmp_path / 'ocxo.json'
    png = tmp_path / 'ocxo.png'
    kal = tmp_path / 'imu.yaml'
    assert main(['allan', str(bag), '--json', str(out), '--plot', str(png),
                 '--kalibr-yaml', str(kal)]) == 0
    err = capsys.readouterr().err
    assert 'warning: axis y:' in err and 'warning: axis z:' in err and 'error' not in err
    doc = json.loads(out.read_text())
    assert set(doc['axes']) == {'x'}
    assert set(doc['skipped_axes']) == {'y', 'z'}
    assert 'constant' in doc['skipped_axes']['y']
    ax = doc['axes']['x']
    k = table.shape[0]
    assert_allclose(np.array(ax['tau_s'][:k]), table[:, 1], rtol=1e-12)
    adev = np.array(ax['adev_dph'][:k]) / DPH_PER_RADPS
    assert_allclose(adev, table[:, 5], rtol=1.5e-3)
    # the intervals where the lag-1 ACF identification has >= 30 points (as above)
    m = table[:, 0].astype(int)
    ok = (len(y) + m) // m >= 30
    assert_allclose(np.array(ax['ci_low_dph'][:k])[ok] / DPH_PER_RADPS, table[ok, 4],
                    rtol=2e-3)
    assert_allclose(np.array(ax['ci_high_dph'][:k])[ok] / DPH_PER_RADPS, table[ok, 6],
                    rtol=2e-3)
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'gyroscope_noise_density' in kal.read_text()
