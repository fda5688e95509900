"""fogdc diagnose on simulations it did not make (issue 11).

The pairs come from ``benchmarks/foreign_generator.py``: numpy only, written from the
PHYSICS.md formulas, sharing no code with ``physics/``; the bags carry only Imu and
Temperature topics (no true rate), or the true rate under a name other than
``/truth/angular_velocity``. Records are short (15-20 min at 50 Hz).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from fog_drift_compensator import cli
from fog_drift_compensator.diagnose.bags import motion_estimate, pair_from_bags, truth_topic
from fog_drift_compensator.diagnose.engine import diagnose
from fog_drift_compensator.errors import ConfigError

_GEN = Path(__file__).resolve().parents[1] / 'benchmarks' / 'foreign_generator.py'
_spec = importlib.util.spec_from_file_location('foreign_generator', _GEN)
gen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gen)

BASE = {'bias_dph': 0.3, 'arw_deg_rt_h': 0.01}
TABLE = {'type': 'table', 'steps_dps': [0.0, 30.0, 0.0, -30.0, 0.0, 90.0, 0.0, -90.0],
         'step_s': [40.0, 20.0, 40.0, 20.0, 40.0, 10.0, 40.0, 10.0]}


def _spec_of(motion, extra_z=None, duration_s=1200.0, temperature=None):
    axes = {'all': dict(BASE)}
    if extra_z:
        axes['z'] = dict(extra_z)
    return {'rate_hz': 50.0, 'duration_s': duration_s, 'motion': motion,
            'temperature': temperature, 'latitude_deg': 45.0, 'axes': axes}


def _bags(tmp_path, real_spec, sim_spec, truth=None):
    gen.write_bag(tmp_path / 'real.mcap', gen.generate(real_spec, 101))
    gen.write_bag(tmp_path / 'sim.mcap', gen.generate(sim_spec, 202), truth_topic=truth)
    return pair_from_bags(tmp_path / 'real.mcap', tmp_path / 'sim.mcap')


def test_truth_topic_common_names():
    assert truth_topic({'/ground_truth/imu_rate': 0, '/imu/mag': 0}) == '/ground_truth/imu_rate'
    assert truth_topic({'/reference/gyro': 0}) == '/reference/gyro'
    assert truth_topic({'/odom': 0}) == '/odom'
    assert truth_topic({'/truth/angular_velocity': 0, '/truth/drift': 0}) == (
        '/truth/angular_velocity')
    assert truth_topic({'/truth/drift': 0, '/imu/mag': 0, '/movement': 0}) is None


def test_motion_estimate_drops_static_axes(rng):
    import numpy as np

    t = np.arange(20000) / 50.0
    real = rng.standard_normal((20000, 3)) * 6.0
    sim = rng.standard_normal((20000, 3)) * 6.0
    real[:, 2] += 3600.0 * 30 * np.sin(t / 20)
    sim[:, 2] += 3600.0 * 30 * np.sin(t / 20)
    m, moving, static = motion_estimate(t, real, sim)
    assert moving == ['z'] and static == ['x', 'y']
    assert np.ptp(m[:, :2]) == 0.0


@pytest.mark.parametrize('motion,temperature', [
    ({'type': 'static', 'yaw_deg': 30.0}, None),
    (TABLE, None),
    ({'type': 'static', 'yaw_deg': 30.0}, {'type': 'sinusoid', 'mean_degC': 25.0,
                                           'amplitude_degC': 5.0, 'period_s': 600.0}),
])
def test_foreign_null_pair_without_truth_has_no_findings(tmp_path, motion, temperature):
    spec = _spec_of(motion, duration_s=900.0, temperature=temperature)
    pair = _bags(tmp_path, spec, spec)
    result, _ = diagnose(pair)
    assert result['findings'] == [], result['findings']
    assert result['not_identifiable'] == []
    assert result['verdict'] == 'consistent'
    assert any('motion source: no true-rate topic' in n for n in result['notes'])


def test_foreign_scale_factor_in_motion_found_without_truth(tmp_path):
    pair = _bags(tmp_path, _spec_of(TABLE, {'sf_ppm': 150.0}), _spec_of(TABLE))
    result, _ = diagnose(pair, ('z',))
    f = result['findings'][0]
    assert (f['axis'], f['effect']) == ('z', 'scale_factor')
    assert f['parameters']['sf_ppm'] == pytest.approx(150.0, rel=0.25)
    assert any('moving axes: z' in n for n in result['notes'])


def test_foreign_truth_topic_under_another_name(tmp_path):
    pair = _bags(tmp_path, _spec_of(TABLE, {'sf_ppm': 150.0}), _spec_of(TABLE),
                 truth='/ground_truth/angular_velocity')
    assert any("'/ground_truth/angular_velocity'" in n for n in pair.notes)
    result, _ = diagnose(pair, ('z',))
    f = result['findings'][0]
    assert (f['axis'], f['effect']) == ('z', 'scale_factor')
    assert f['parameters']['sf_ppm'] == pytest.approx(150.0, rel=0.25)


def test_fit_beyond_physical_range_rejected(tmp_path):
    """The simulated rate as motion regressor (errors-in-variables): the "-100 % scale
    factor" fitted on its own noise is rejected, not reported."""
    spec = _spec_of({'type': 'static', 'yaw_deg': 30.0}, duration_s=900.0)
    pair = _bags(tmp_path, spec, spec)
    pair.true_rate_dph = pair.ref_dph.copy()
    pair.real_error_dph = pair.sim_error_dph = None
    result, _ = diagnose(pair, ('z',))
    assert result['findings'] == [] and result['not_identifiable'] == []
    rej = result['compare']['z']['rejected']
    assert rej[0]['effect'] == 'scale_factor'
    assert rej[0]['parameters']['sf_ppm'] == pytest.approx(-1e6, rel=0.05)


def test_significant_but_negligible_noise_difference(tmp_path):
    """ARW 4 % over the sim's on an hour at 100 Hz: significant (a finding with
    ``--min-relative 0``), practically nothing by default (the ``negligible`` list; the
    verdict stays consistent)."""
    import json

    from fog_drift_compensator.cli import main as fogdc

    def spec(arw):
        return {'rate_hz': 100.0, 'duration_s': 3600.0,
                'motion': {'type': 'static', 'yaw_deg': 30.0}, 'latitude_deg': 45.0,
                'axes': {'all': dict(BASE), 'z': {'arw_deg_rt_h': arw}}}

    gen.write_bag(tmp_path / 'real.mcap', gen.generate(spec(0.0104), 101))
    gen.write_bag(tmp_path / 'sim.mcap', gen.generate(spec(0.01), 202))
    base = ['diagnose', '--real', str(tmp_path / 'real.mcap'), '--sim',
            str(tmp_path / 'sim.mcap'), '--axes', 'z']
    assert fogdc(base + ['--json', str(tmp_path / 'a.json')]) == 0
    res = json.loads((tmp_path / 'a.json').read_text())
    assert res['verdict'] == 'consistent' and res['findings'] == []
    (neg,) = res['negligible']
    assert neg['effect'] == 'angle_random_walk'
    assert neg['size']['relative'] == pytest.approx(0.04, abs=0.02)
    assert neg['parameters']['arw_deg_rt_h'] == pytest.approx(0.0104, rel=0.05)
    assert fogdc(base + ['--json', str(tmp_path / 'b.json'), '--min-relative', '0']) == 0
    res = json.loads((tmp_path / 'b.json').read_text())
    assert res['verdict'] == 'mismatch'
    assert [f['effect'] for f in res['findings']] == ['angle_random_walk']
    assert res['negligible'] == []


def test_overlapping_temperature_bias_and_warmup_two_findings(tmp_path):
    """A temperature-following bias under a warm-up of many block-noise sigmas on one axis:
    two findings (the noise model is re-fitted once the warm-up is taken out), never
    ``consistent``."""
    temp = {'type': 'sinusoid', 'mean_degC': 25.0, 'amplitude_degC': 6.0, 'period_s': 1500.0}
    real = _spec_of({'type': 'static', 'yaw_deg': 30.0}, {
        'temp_coef_dph_per_degC': 0.05, 'warmup_amplitude_dph': 6.0, 'warmup_tau_s': 300.0},
        duration_s=3000.0, temperature=temp)
    sim = _spec_of({'type': 'static', 'yaw_deg': 30.0}, duration_s=3000.0, temperature=temp)
    result, _ = diagnose(_bags(tmp_path, real, sim), ('z',))
    assert result['verdict'] == 'mismatch'
    got = {f['effect']: f['parameters'] for f in result['findings']}
    assert set(got) == {'warmup_transient', 'temperature_bias'}, result['findings']
    assert got['warmup_transient']['amplitude_dph'] == pytest.approx(6.0, rel=0.25)
    assert got['warmup_transient']['tau_s'] == pytest.approx(300.0, rel=0.35)
    assert got['temperature_bias']['coef_dph_per_degC'] == pytest.approx(0.05, rel=0.25)


def test_warmup_under_flicker_and_random_walk_is_found(tmp_path):
    """A warm-up (0.8 deg/h, 300 s) under flicker bias instability (colorednoise), a rate
    random walk (allantools), quantization and a vibration line on both sides (the
    long-memory family of benchmarks/diagnose_families.py), 1 h at 100 Hz, the true rate on
    /reference/angular_rate. With the slow shapes left out of its largest model
    (``slow_in_noise_fit=False``, the earlier round 0) the noise model takes the decay for
    a random walk and nothing is reported; the same pair without the warm-up stays
    consistent."""
    pytest.importorskip('colorednoise')
    pytest.importorskip('allantools')
    from fog_drift_compensator.diagnose.engine import DiagnoseOptions

    long = {**BASE, 'bi_dph': 0.02, 'rrw_dph_rt_h': 0.002, 'q_urad': 0.05,
            'vib_amplitude_dph': 2.0, 'vib_frequency_hz': 12.5}

    def spec(z=None):
        axes = {'all': dict(long), **({'z': dict(z)} if z else {})}
        return {'rate_hz': 100.0, 'duration_s': 3600.0, 'motion': {'type': 'static'},
                'latitude_deg': 45.0, 'axes': axes, 'noise_source': 'library'}

    warm = {'warmup_amplitude_dph': 0.8, 'warmup_tau_s': 300.0}
    pair = _bags(tmp_path, spec(warm), spec(), '/reference/angular_rate')
    result, _ = diagnose(pair, axes=('z',))
    assert [f['effect'] for f in result['findings']][:1] == ['warmup_transient'], (
        result['findings'], result['not_identifiable'])
    found = result['findings'][0]['parameters']
    assert abs(found['amplitude_dph'] - 0.8) <= 0.25 * 0.8
    assert abs(found['tau_s'] - 300.0) <= 0.35 * 300.0
    old, _ = diagnose(pair, axes=('z',), opts=DiagnoseOptions(slow_in_noise_fit=False))
    assert not old['findings']
    null, _ = diagnose(_bags(tmp_path, spec(), spec(), '/reference/angular_rate'),
                       axes=('z',))
    assert null['verdict'] == 'consistent', (null['findings'], null['not_identifiable'])


@pytest.mark.parametrize('real_motion,sim_motion', [
    ({'type': 'static', 'yaw_deg': 30.0}, TABLE),
    (TABLE, {'type': 'static', 'yaw_deg': 30.0}),
])
def test_pair_of_different_motions_is_refused_without_truth(tmp_path, real_motion,
                                                            sim_motion):
    """A sim of another scenario (a rate table against a static bench, either way round) is
    no diagnosis: no gyro error makes the two rates differ by the whole motion, so it is
    refused, not fitted."""
    pair = _bags(tmp_path, _spec_of(real_motion, duration_s=300.0),
                 _spec_of(sim_motion, duration_s=300.0))
    with pytest.raises(ConfigError, match='do not share their motion on z'):
        diagnose(pair)


def test_bags_of_different_scenarios_are_refused_by_the_cli(tmp_path, capsys):
    """The same with true-rate topics in both bags (the project's sample bags, a static
    bench against a rate table): one error line, exit 1, no JSON."""
    bags = Path(__file__).resolve().parents[1] / 'bags'
    with pytest.raises(ConfigError, match='do not share their motion on z'):
        diagnose(pair_from_bags(bags / 'sim_static.mcap', bags / 'sim_rate_table.mcap'))
    out = tmp_path / 'd.json'
    rc = cli.main(['diagnose', '--real', str(bags / 'sim_rate_table.mcap'), '--sim',
                   str(bags / 'sim_static.mcap'), '--json', str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith('error: ') and 'do not share their motion' in err
    assert not out.exists()


def test_bag_without_header_stamps_is_refused_with_the_reason(tmp_path, capsys):
    """A recording whose driver leaves header.stamp at zero: diagnose and allan say so (the
    count), instead of "the recordings do not overlap in time"."""
    import numpy as np

    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter

    n = 3000
    rng = np.random.default_rng(3)
    imu = ImuArrays(np.zeros(n, dtype=np.int64), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
                    1e-5 * rng.standard_normal((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)))
    real = tmp_path / 'real.mcap'
    with McapWriter(real) as w:
        w.write_imu('/imu/data_raw', imu,
                    log_time_ns=(10**18 + np.arange(n) * 10_000_000).astype(np.int64))
    sim = Path(__file__).resolve().parents[1] / 'bags' / 'sim_static.mcap'
    with pytest.raises(ConfigError, match='2999 of 3000 Imu messages repeat an earlier header'):
        pair_from_bags(real, sim)
    assert cli.main(['allan', str(real), '--json', str(tmp_path / 'a.json')]) == 1
    err = capsys.readouterr().err
    assert 'header stamps are not strictly increasing (2999 of 3000 messages; all zero' in err


def _sim_config(path, arw_deg_rt_h, duration_s=1200.0):
    """A ``fogdc simulate`` config of a static 50 Hz FOG: bias 0.3 deg/h, Earth rate at
    45 deg, the given ARW (the project simulator: what --sim-config runs)."""
    import yaml

    path.write_text(yaml.safe_dump({
        'rate_hz': 50.0, 'duration_s': duration_s, 'scenario': {'type': 'static'},
        'effects': {'all': {'earth_rate': {'latitude_deg': 45.0},
                            'constant_bias': {'bias_dph': 0.3},
                            'angle_random_walk': {'arw_deg_rt_h': arw_deg_rt_h}}}}))
    return path


@pytest.mark.parametrize('real_arw, found', [(0.05, True), (0.01, False)])
def test_sim_config_against_a_static_bag_without_truth_compares_the_noise(
        tmp_path, capsys, real_arw, found):
    """--sim-config on a static recording without a true-rate topic (the independent
    generator's bag, Imu + Temperature only): simulated on a constant true rate, the noise
    compared on the measured rates. Before, the real measured rate stood in for the true
    rate: real minus sim then held the sim's terms only, and a 5x ARW came out
    'consistent'."""
    import json

    spec = _spec_of({'type': 'static'})
    spec['axes']['all']['arw_deg_rt_h'] = real_arw
    gen.write_bag(tmp_path / 'real.mcap', gen.generate(spec, 101))
    cfg = _sim_config(tmp_path / 'sim.yaml', 0.01)
    out = tmp_path / 'd.json'
    assert cli.main(['diagnose', '--real', str(tmp_path / 'real.mcap'), '--sim-config',
                     str(cfg), '--json', str(out)]) == 0
    res = json.loads(out.read_text())
    assert any('static on every axis' in n for n in res['notes'])
    arw = {f['axis']: f['parameters']['arw_deg_rt_h'] for f in res['findings']
           if f['effect'] == 'angle_random_walk'}
    if found:
        assert set(arw) == {'x', 'y', 'z'} and res['verdict'] == 'mismatch'
        for v in arw.values():
            assert v == pytest.approx(real_arw, rel=0.15)
    else:
        noise = {'angle_random_walk', 'rate_random_walk', 'gauss_markov', 'quantization',
                 'bias_instability'}
        assert not [f for f in res['findings'] if f['effect'] in noise], res['findings']


def test_sim_config_against_a_moving_bag_without_truth_is_refused(tmp_path, capsys):
    gen.write_bag(tmp_path / 'real.mcap', gen.generate(_spec_of(TABLE, duration_s=600.0), 101))
    cfg = _sim_config(tmp_path / 'sim.yaml', 0.01, duration_s=600.0)
    out = tmp_path / 'd.json'
    assert cli.main(['diagnose', '--real', str(tmp_path / 'real.mcap'), '--sim-config',
                     str(cfg), '--json', str(out)]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith('error: ') and 'moves on axis z' in line and '--sim' in line
    assert not out.exists()
