"""Simulator: scenarios, temperature profiles, config validation, simulate_model contract."""

import copy
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial.transform import Rotation

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import EARTH_RATE_DPH as OMEGA_IE_DPH
from fog_drift_compensator.sim import (
    SimContext,
    load_config,
    simulate_config,
    simulate_model,
    validate_config,
)
from fog_drift_compensator.sim.temperature import temperature_profile

CONFIG_DIR = Path(__file__).resolve().parents[1] / 'config' / 'sim'

BASE = {
    'rate_hz': 50.0,
    'duration_s': 200.0,
    'seed': 7,
    'scenario': {'type': 'static', 'yaw_deg': 30.0},
    'temperature': {'type': 'constant', 'value_degC': 30.0},
    'effects': {
        'all': {
            'constant_bias': {'bias_dph': 0.5},
            'angle_random_walk': {'arw_deg_rt_h': 0.05},
            'bias_instability': {'bi_dph': 0.1},
            'earth_rate': {'latitude_deg': 45.0},
        },
        'z': {'constant_bias': {'bias_dph': -1.0}, 'quantization': {'q_urad': 0.1}},
    },
}


def _cfg(**changes):
    cfg = copy.deepcopy(BASE)
    cfg.update(changes)
    return cfg


def test_same_seed_bit_identical_and_seed_override():
    ctx1, out1 = simulate_config(_cfg())
    ctx2, out2 = simulate_config(_cfg())
    assert_array_equal(out1.measured_dph, out2.measured_dph)
    assert_array_equal(out1.drift_dph, out2.drift_dph)
    _, out3 = simulate_config(_cfg(), seed=8)
    assert not np.array_equal(out1.measured_dph, out3.measured_dph)
    _, out4 = simulate_config(_cfg(seed=8))
    assert_array_equal(out3.measured_dph, out4.measured_dph)


def test_drift_excludes_white_noise_and_quantization():
    ctx, out = simulate_config(_cfg())
    # truth includes Earth rate (static: R^T Ω), drift = bias + flicker, noise is the rest
    q = Rotation.from_euler('z', 30.0, degrees=True)
    omega = OMEGA_IE_DPH * np.array([0.0, np.cos(np.pi / 4), np.sin(np.pi / 4)])
    assert_allclose(out.true_dph, np.tile(q.inv().apply(omega), (len(ctx), 1)), atol=1e-12)
    assert_allclose(np.mean(out.drift_dph, axis=0), [0.5, 0.5, -1.0], atol=0.2)
    noise = out.measured_dph - out.true_dph - out.drift_dph
    assert_allclose(noise[:, 0].std(), 60 * 0.05 * np.sqrt(50.0), rtol=0.05)
    # only white noise + quantization in `noise`: no flicker (lag-1 correlation ~ 0)
    r = np.corrcoef(noise[:-1, 0], noise[1:, 0])[0, 1]
    assert abs(r) < 0.05


def test_adding_an_effect_keeps_other_noise():
    ctx, out = simulate_config(_cfg())
    cfg = _cfg()
    cfg['effects']['x'] = {'rate_random_walk': {'rrw_dph_rt_h': 1.0}}
    model = validate_config(cfg)['effects']
    rng = np.random.default_rng(np.random.SeedSequence(7).spawn(2)[1])
    out2 = simulate_model(model, ctx, rng, keep_contributions=True)
    # y and z unchanged, x differs only by the RRW contribution
    assert_array_equal(out.measured_dph[:, 1:], out2.measured_dph[:, 1:])
    assert_allclose(out2.measured_dph[:, 0] - out.measured_dph[:, 0],
                    out2.contributions[('x', 'rate_random_walk')], atol=1e-9)


def test_simulate_model_on_recorded_context(rng):
    # a context as the diagnosis builds it from a recording: irregular true rate, no Earth
    n = 2000
    t = np.arange(n) * 0.01 + 3.0
    true = np.column_stack([np.zeros(n), 3600.0 * np.sin(t), np.zeros(n)])
    ctx = SimContext(t, true, np.tile([0, 0, 0, 1.0], (n, 1)), 20 + 0.01 * t,
                     np.tile([0, 0, 1.0], (n, 1)))
    model = {'y': {'scale_factor': {'sf_ppm': 1000.0}, 'constant_bias': {'bias_dph': 2.0}}}
    out = simulate_model(model, ctx, rng)
    assert_allclose(out.measured_dph[:, 1], true[:, 1] * (1 + 1e-3) + 2.0, rtol=1e-12)
    assert_array_equal(out.measured_dph[:, 0], 0.0)
    assert_allclose(out.drift_dph[:, 1], true[:, 1] * 1e-3 + 2.0, rtol=1e-12)
    with pytest.raises(ConfigError, match='w'):
        simulate_model({'w': {}}, ctx, rng)
    with pytest.raises(ConfigError, match='from_axis'):
        simulate_model({'x': {'misalignment': {'angle_mrad': 1.0, 'from_axis': 'x'}}}, ctx, rng)


def test_multi_position_earth_rate_per_position():
    cfg = _cfg(scenario={'type': 'multi_position', 'transition_s': 5.0, 'positions': [
        {'yaw_deg': 0.0, 'dwell_s': 40.0}, {'yaw_deg': 90.0, 'dwell_s': 40.0},
        {'yaw_deg': 0.0, 'pitch_deg': 90.0, 'dwell_s': 40.0},
        {'roll_deg': 180.0, 'dwell_s': 40.0}]},
        effects={'all': {'earth_rate': {'latitude_deg': 60.0}}})
    ctx, out = simulate_config(cfg)
    lat = np.deg2rad(60.0)
    omega = OMEGA_IE_DPH * np.array([0.0, np.cos(lat), np.sin(lat)])
    checks = [(20.0, (0, 0, 0)), (65.0, (90, 0, 0)), (110.0, (0, 90, 0)), (155.0, (0, 0, 180))]
    for t_check, (yaw, pitch, roll) in checks:
        k = np.searchsorted(ctx.t_s, t_check)
        rot = Rotation.from_euler('ZYX', [yaw, pitch, roll], degrees=True)
        assert_allclose(ctx.orientation_xyzw[k] * np.sign(ctx.orientation_xyzw[k, 3] or 1),
                        rot.as_quat() * np.sign(rot.as_quat()[3] or 1), atol=1e-12)
        assert_allclose(out.true_dph[k], rot.inv().apply(omega), atol=1e-9)
        assert_array_equal(ctx.true_rate_dph[k], 0.0)  # dwell: static
    # during the first transition the sensor turns 90 deg about z in 5 s
    k = np.searchsorted(ctx.t_s, 42.5)
    assert_allclose(ctx.true_rate_dph[k], [0, 0, 18.0 * 3600], rtol=1e-9)


def test_rate_table_steps_and_sines():
    cfg = _cfg(scenario={'type': 'rate_table', 'axis': 'x', 'profile': 'steps', 'ramp_s': 1.0,
                         'steps': [{'rate_dps': 10.0, 'duration_s': 20.0},
                                   {'rate_dps': -10.0, 'duration_s': 20.0}]},
               effects={'all': {'scale_factor': {'sf_ppm': 200.0},
                                'scale_factor_asymmetry': {'asym_ppm': 50.0}}})
    ctx, out = simulate_config(cfg)
    t = ctx.t_s
    plateau_pos = (np.mod(t, 40) > 2) & (np.mod(t, 40) < 19)
    plateau_neg = (np.mod(t, 40) > 22) & (np.mod(t, 40) < 39)
    assert_allclose(ctx.true_rate_dph[plateau_pos, 0], 36000.0, rtol=1e-12)
    assert_allclose(ctx.true_rate_dph[plateau_neg, 0], -36000.0, rtol=1e-12)
    assert_allclose(ctx.true_rate_dph[:, 1:], 0.0, atol=1e-9)
    # scale factor ∝ ω, asymmetry same sign both directions
    err = out.measured_dph[:, 0] - out.true_dph[:, 0]
    assert_allclose(err[plateau_pos], 36000.0 * (250e-6), rtol=1e-9)
    assert_allclose(err[plateau_neg], -36000.0 * 200e-6 + 36000.0 * 50e-6, rtol=1e-9)
    # orientation consistent with the rate: x axis stays up
    r = Rotation.from_quat(ctx.orientation_xyzw)
    assert_allclose(r.apply([1.0, 0, 0]), np.tile([0, 0, 1.0], (len(t), 1)), atol=1e-12)
    cfg['scenario'] = {'type': 'rate_table', 'axis': 'z', 'profile': 'sines',
                       'sines': [{'amplitude_dps': 5.0, 'frequency_hz': 0.1}]}
    ctx, _ = simulate_config(cfg)
    assert_allclose(ctx.true_rate_dph[:, 2], 5.0 * 3600 * np.sin(2 * np.pi * 0.1 * ctx.t_s),
                    atol=1e-6)


def _integrated_rotation(ctx, k0, k1):
    """Orientation change predicted by integrating the body rate (midpoint rule)."""
    rot = Rotation.identity()
    for k in range(k0, k1):
        w = 0.5 * (ctx.true_rate_dph[k] + ctx.true_rate_dph[k + 1]) / 3600 * np.pi / 180
        rot = rot * Rotation.from_rotvec(w * (ctx.t_s[k + 1] - ctx.t_s[k]))
    return rot


def test_vehicle_rate_consistent_with_orientation_and_stops_static():
    cfg = _cfg(rate_hz=100.0, duration_s=300.0,
               scenario={'type': 'vehicle', 'stop_s': 30.0, 'drive_s': 100.0},
               magnetometer=True, effects={})
    ctx, _ = simulate_config(cfg)
    r = Rotation.from_quat(ctx.orientation_xyzw)
    for k0 in (3500, 8000, 16000):
        k1 = k0 + 300
        rel = r[k0].inv() * r[k1]
        pred = _integrated_rotation(ctx, k0, k1)
        assert (rel.inv() * pred).magnitude() < 2e-4  # rad over 3 s of motion
    stopped = np.mod(ctx.t_s, 130.0) < 29.0
    assert_array_equal(ctx.true_rate_dph[stopped], 0.0)
    assert_allclose(np.linalg.norm(ctx.accel_g[stopped], axis=1), 1.0, rtol=1e-12)
    moving = ~stopped
    assert np.max(np.abs(ctx.true_rate_dph[moving, 2])) > 3600  # turns of several deg/s
    # magnetometer: fixed ENU field rotated into the sensor
    b_enu = np.array([0.0, 0.22, -0.42])
    assert_allclose(ctx.mag_gauss, r.inv().apply(b_enu), atol=1e-12)


@pytest.mark.parametrize('spec, checks', [
    ({'type': 'constant', 'value_degC': 21.0}, [(0.0, 21.0), (99.0, 21.0)]),
    ({'type': 'ramps', 'start_degC': 10.0, 'repeat': False, 'segments': [
        {'rate_degC_per_min': 6.0, 'duration_s': 60.0},
        {'rate_degC_per_min': 0.0, 'duration_s': 30.0}]}, [(30.0, 13.0), (75.0, 16.0),
                                                            (500.0, 16.0)]),
    ({'type': 'sinusoid', 'mean_degC': 20.0, 'amplitude_degC': 2.0, 'period_s': 40.0,
      'phase_deg': 0.0}, [(10.0, 22.0), (30.0, 18.0)]),
    ({'type': 'warmup', 'start_degC': 20.0, 'final_degC': 40.0, 'tau_s': 100.0},
     [(0.0, 20.0), (100.0, 40.0 - 20.0 / np.e)]),
])
def test_temperature_profiles(spec, checks):
    t = np.array([c[0] for c in checks])
    assert_allclose(temperature_profile(t, spec), [c[1] for c in checks], rtol=1e-12)


@pytest.mark.parametrize('change, match', [
    ({'rate_hz': 50.0, 'colour': 'red'}, 'colour'),
    ({'scenario': {'type': 'static', 'yaw': 3.0}}, 'yaw'),
    ({'scenario': {'type': 'spinning'}}, 'spinning'),
    ({'temperature': {'type': 'constant', 'value_degF': 3.0}}, 'value_degF'),
    ({'effects': {'all': {'shupe': {'k': 1.0}}}}, 'shupe'),
    ({'effects': {'x': {'constant_bias': {'bias_dps': 1.0}}}}, 'bias_dps'),
    ({'effects': {'q': {}}}, 'q'),
    ({'effects': {'x': {'angle_random_walk': {'arw_deg_rt_h': -1.0}}}}, 'arw_deg_rt_h'),
    ({'effects': {'x': {'magnetic_sensitivity': {'coef_dph_per_gauss': 1.0}}}}, 'magnetometer'),
    ({'effects': {'x': {'earth_rate': {'latitude_deg': 10.0}},
                  'y': {'earth_rate': {'latitude_deg': 20.0}}}}, 'latitude'),
    ({'effects': {'x': {'earth_rate': {'latitude_deg': 10.0}}}}, 'every axis'),
    ({'seed': -1}, 'seed'),
    ({'duration_s': 'long'}, 'duration_s'),
    ({'scenario': {'type': 'multi_position', 'positions': [{'yaw_deg': 1.0}]}}, 'dwell_s'),
])
def test_config_errors_name_the_key(change, match):
    cfg = _cfg(**change)
    with pytest.raises(ConfigError, match=match):
        validate_config(cfg)


def test_example_configs_are_valid_and_documented():
    files = sorted(CONFIG_DIR.glob('*.yaml'))
    kinds = {load_config(f)['scenario']['type'] for f in files}
    assert kinds == {'static', 'multi_position', 'rate_table', 'vehicle'}
    readme = (CONFIG_DIR / 'README.md').read_text()
    for key in ('rate_hz', 'duration_s', 'seed', 'start_time_s', 'frame_id', 'scenario',
                'temperature', 'magnetometer', 'effects', 'positions', 'steps', 'sines',
                'segments', 'stop_s', 'drive_s', 'field_enu_gauss'):
        assert f'`{key}`' in readme, key


def test_load_config_errors(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        load_config(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('rate_hz: [1, 2\n')
    with pytest.raises(ConfigError, match='YAML'):
        load_config(bad)


SMALL = """\
rate_hz: 100.0
duration_s: 30.0
seed: 5
scenario: {type: rate_table, axis: z, profile: sines,
           sines: [{amplitude_dps: 20.0, frequency_hz: 0.2}]}
temperature: {type: sinusoid, amplitude_degC: 3.0, period_s: 20.0}
magnetometer: true
effects:
  all:
    earth_rate: {latitude_deg: 45.0}
    constant_bias: {bias_dph: 2.0}
    angle_random_walk: {arw_deg_rt_h: 0.1}
    quantization: {q_urad: 0.2}
    scale_factor: {sf_ppm: 1000.0}
"""


def _run_cli(argv):
    from fog_drift_compensator.cli import main

    return main(argv)


def test_fogdc_simulate_bag(tmp_path, capsys):
    from fog_drift_compensator.io.reader import read_bag

    cfg = tmp_path / 'small.yaml'
    cfg.write_text(SMALL)
    out = tmp_path / 'a.mcap'
    assert _run_cli(['simulate', str(cfg), '-o', str(out), '--quiet']) == 0
    bag = read_bag(out)
    assert bag.topics == {
        '/imu/data_raw': 'sensor_msgs/msg/Imu',
        '/imu/temperature': 'sensor_msgs/msg/Temperature',
        '/imu/mag': 'sensor_msgs/msg/MagneticField',
        '/truth/angular_velocity': 'geometry_msgs/msg/Vector3Stamped',
        '/truth/drift': 'geometry_msgs/msg/Vector3Stamped',
    }
    imu = bag.imu['/imu/data_raw']
    truth = bag.vector3['/truth/angular_velocity']
    drift = bag.vector3['/truth/drift']
    assert len(imu) == 3000 and imu.frame_id == 'imu_link'
    assert_array_equal(imu.stamp_ns, truth.stamp_ns)
    assert imu.stamp_ns[0] == 1_767_225_600 * 10**9
    assert_array_equal(np.diff(imu.stamp_ns), 10_000_000)
    # same numbers as the library, in SI
    ctx, sim = simulate_config(load_config(cfg))
    dph = 180 / np.pi * 3600
    assert_allclose(imu.angular_velocity * dph, sim.measured_dph, rtol=1e-15, atol=0)
    assert_allclose(truth.xyz * dph, sim.true_dph, rtol=1e-15, atol=0)
    assert_allclose(drift.xyz * dph, sim.drift_dph, rtol=1e-15, atol=0)
    assert_allclose(imu.linear_acceleration, ctx.accel_g * 9.80665, rtol=1e-15)
    assert_allclose(imu.orientation, ctx.orientation_xyzw, rtol=0, atol=0)
    assert_allclose(bag.temperature['/imu/temperature'].value, ctx.temperature_degC)
    assert_allclose(bag.magnetic_field['/imu/mag'].xyz, ctx.mag_gauss * 1e-4)
    # measured - truth - drift is the white noise + quantization only
    noise = (imu.angular_velocity - truth.xyz - drift.xyz) * dph
    assert_allclose(noise.std(axis=0), 60 * 0.1 * 10.0, rtol=0.15)
    # truth includes Earth rate: the z axis (up) sees Ω sin φ on top of the table rate
    table = 20.0 * 3600 * np.sin(2 * np.pi * 0.2 * ctx.t_s)
    assert_allclose(truth.xyz[:, 2] * dph, table + OMEGA_IE_DPH * np.sin(np.pi / 4),
                    atol=1e-6)
    # same config + seed: byte-identical file; --seed changes it
    out2 = tmp_path / 'b.mcap'
    assert _run_cli(['simulate', str(cfg), '-o', str(out2), '--quiet']) == 0
    assert out.read_bytes() == out2.read_bytes()
    out3 = tmp_path / 'c.mcap'
    assert _run_cli(['simulate', str(cfg), '-o', str(out3), '--seed', '6', '--quiet']) == 0
    assert out.read_bytes() != out3.read_bytes()


def test_fogdc_simulate_bad_input(tmp_path, capsys):
    cfg = tmp_path / 'bad.yaml'
    cfg.write_text(SMALL.replace('constant_bias', 'constant_bais'))
    out = tmp_path / 'x.mcap'
    assert _run_cli(['simulate', str(cfg), '-o', str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith('error:') and 'constant_bais' in err and 'Traceback' not in err
    assert list(tmp_path.iterdir()) == [cfg]
    assert _run_cli(['simulate', str(tmp_path / 'none.yaml'), '-o', str(out)]) == 1
    assert _run_cli(['simulate', str(cfg).replace('bad', 'none'), '-o', str(out),
                     '--seed', '-3']) == 1
    assert list(tmp_path.iterdir()) == [cfg]


def test_fogdc_simulate_keeps_existing_files(tmp_path, capsys):
    """An existing output is replaced only with --overwrite, and the output is an .mcap
    (as ``fogdc convert``): a CSV named by mistake is refused and left as it was."""
    from fog_drift_compensator.io.reader import read_bag

    cfg = tmp_path / 'small.yaml'
    cfg.write_text(SMALL)
    victim = tmp_path / 'data.csv'
    victim.write_text('t,gx,gy,gz\n0,1,2,3\n')
    bag = tmp_path / 'old.mcap'
    bag.write_bytes(b'an earlier recording')
    for out, match in ((victim, 'the output must end in .mcap'),
                       (bag, 'exists; pass --overwrite to replace it')):
        assert _run_cli(['simulate', str(cfg), '-o', str(out), '--quiet']) == 1
        err = capsys.readouterr().err
        assert err == f'error: {out}{":" if out == victim else ""} {match}\n', err
    # a wrong extension is refused with --overwrite too
    assert _run_cli(['simulate', str(cfg), '-o', str(victim), '--overwrite', '--quiet']) == 1
    assert '.mcap' in capsys.readouterr().err
    assert victim.read_text() == 't,gx,gy,gz\n0,1,2,3\n'
    assert bag.read_bytes() == b'an earlier recording'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['data.csv', 'old.mcap', 'small.yaml']
    # --overwrite replaces the bag
    assert _run_cli(['simulate', str(cfg), '-o', str(bag), '--overwrite', '--quiet']) == 0
    assert len(read_bag(bag, ['/imu/data_raw']).imu['/imu/data_raw']) == 3000


def test_sample_bags_match_their_configs():
    """bags/sim_<scenario>.mcap are the output of `fogdc simulate config/sim/<scenario>.yaml`."""
    from fog_drift_compensator.io.reader import read_bag

    bags = Path(__file__).resolve().parents[1] / 'bags'
    for cfg_file in sorted(CONFIG_DIR.glob('*.yaml')):
        bag_file = bags / f'sim_{cfg_file.stem}.mcap'
        assert bag_file.exists(), bag_file
        assert bag_file.stat().st_size < 5_000_000
        contents = read_bag(bag_file, ['/imu/data_raw'])
        _, sim = simulate_config(load_config(cfg_file))
        got = contents.imu['/imu/data_raw'].angular_velocity * (180 / np.pi * 3600)
        assert_allclose(got, sim.measured_dph, rtol=1e-15, atol=0)


def test_vehicle_specific_force_integrates_to_speed():
    cfg = _cfg(rate_hz=100.0, duration_s=130.0,
               scenario={'type': 'vehicle', 'stop_s': 30.0, 'drive_s': 100.0,
                         'cruise_mps': 12.0, 'accel_s': 10.0},
               effects={})
    ctx, _ = simulate_config(cfg)
    r = Rotation.from_quat(ctx.orientation_xyzw)
    a_enu = r.apply(ctx.accel_g * 9.80665) - np.array([0.0, 0.0, 9.80665])
    dt = np.diff(ctx.t_s)[:, None]
    v = np.vstack([np.zeros(3), np.cumsum(0.5 * (a_enu[1:] + a_enu[:-1]) * dt, axis=0)])
    speed = np.linalg.norm(v, axis=1)
    mid = (ctx.t_s > 45) & (ctx.t_s < 115)  # cruising
    assert_allclose(speed[mid], 12.0, rtol=2e-3)
    assert_allclose(v[:, 2], 0.0, atol=1e-6)  # level ground
    assert speed[-1] < 0.05  # stopped again
