"""Accelerometer-aided bias observation in motion (``accel_aiding``, module
fog_drift_compensator.aiding): a MEMS gyro whose bias changes while it moves (the rest
phases cannot see it) is tracked in its components perpendicular to gravity; chunking does
not change the result; a FOG gets no tilt updates from its grade preset; without an
accelerometer nothing changes; the optional scale-factor states find the sign of a
scale-factor error and lower the rate error in motion; with the bias random walk per
horizontal rotation (``accel_aiding_rotation_rw``) a bias change is tracked while the sensor
rocks, and a level car's sustained accelerations, which tilt the specific force without a
rotation, are not learned as bias; nor by the grade preset's random walk in time, which
grows only while the sensor tilts (``accel_aiding_tilt_rate_radps``; without that gate it
learns them)."""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from fog_drift_compensator.compensator import Compensator, CompensatorConfig

FS = 200.0
G = 9.80665


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _rot_t(q, v):
    """R(q)^T v (world -> body), q = [w, x, y, z] body -> world."""
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return R.T @ v


def _mems_record(rng, rest_s=20.0, move_s=120.0, bias_step=(0.001, -0.0008, 0.0006),
                 motion='turn'):
    """MEMS IMU: rest, then a turn about z (0.06 rad/s) wobbling by up to ~15 deg of tilt
    (``motion='rock'``: rocking about x, y, z in turn), with the bias stepping at the start
    of the motion, then rest again. Returns t, gyro, accel,
    true bias (n, 3), motion mask."""
    n = int((2 * rest_s + move_s) * FS)
    t = np.arange(n) / FS
    moving = (t >= rest_s) & (t < rest_s + move_s)
    tm = t - rest_s
    w = np.zeros((n, 3))
    if motion == 'turn':
        w[moving, 0] = 0.05 * np.sin(2 * np.pi * tm[moving] / 30.0)
        w[moving, 1] = 0.05 * np.sin(2 * np.pi * tm[moving] / 40.0)
        w[moving, 2] = 0.06
    else:  # rocking about every axis in turn (+-30 deg), the rates up to ~0.5 rad/s
        for j, (lo, hi) in enumerate(((0.0, 40.0), (40.0, 80.0), (80.0, 120.0))):
            sel = moving & (tm >= lo) & (tm < hi)
            w[sel, j] = 0.5 * np.sin(2 * np.pi * (tm[sel] - lo) / 4.0)
        w[moving] += 0.03  # never at rest
    q = np.array([1.0, 0.0, 0.0, 0.0])
    acc = np.empty((n, 3))
    for k in range(n):
        acc[k] = _rot_t(q, np.array([0.0, 0.0, G]))
        th = w[k] / FS
        a = np.linalg.norm(th)
        dq = (np.array([np.cos(a / 2), *(np.sin(a / 2) * th / a)]) if a > 0
              else np.array([1.0, 0.0, 0.0, 0.0]))
        q = _qmul(q, dq)
        q /= np.linalg.norm(q)
    bias = np.tile([0.003, -0.002, 0.004], (n, 1))
    bias[t >= rest_s + 5.0] += bias_step  # steps in motion: unseen at rest until the end
    gyro = w + bias + 0.002 * rng.standard_normal((n, 3))
    acc = acc + 0.02 * rng.standard_normal((n, 3))
    return t, gyro, acc, bias, moving


def _run(cfg, t, gyro, acc, chunk=None):
    comp = Compensator(cfg)
    if chunk is None:
        return comp.process(t, gyro, accel_mps2=acc).drift_radps, comp
    out = [comp.process(t[i:i + chunk], gyro[i:i + chunk],
                        accel_mps2=None if acc is None else acc[i:i + chunk]).drift_radps
           for i in range(0, t.size, chunk)]
    return np.concatenate(out), comp


def test_aiding_tracks_a_bias_change_in_motion(rng):
    """The random walk in time without the tilt gate: a step of the bias during a slow
    turn is followed (with the gate it is held there: a turn that hardly tilts the sensor
    cannot tell a bias change from a sustained acceleration)."""
    t, gyro, acc, bias, moving = _mems_record(rng)
    base = CompensatorConfig(accel_aiding=False)
    off, c_off = _run(base, t, gyro, acc)
    on, c_on = _run(base.replace(accel_aiding=True, accel_aiding_tilt_rate_radps=0.0), t,
                    gyro, acc)
    assert c_on.rest_thresholds()['grade'] == 'mems'
    late = moving & (t > t[moving][0] + 60.0)  # after the step, well into the motion
    # x and y: near the horizontal plane (z, near the vertical, is not observable)
    e_off = np.sqrt(np.mean((off[late, :2] - bias[late, :2]) ** 2))
    e_on = np.sqrt(np.mean((on[late, :2] - bias[late, :2]) ** 2))
    assert e_on < 0.5 * e_off, (e_on, e_off)
    rest_end = t > t[moving][-1] + 5.0  # back at rest: the rest estimate takes over
    assert np.sqrt(np.mean((on[rest_end, :2] - bias[rest_end, :2]) ** 2)) < 0.5 * e_off


ROTATION = CompensatorConfig(accel_aiding=True, accel_aiding_rotation_rw=1e-4)


def test_preset_tracks_a_bias_change_while_rocking(rng):
    """The MEMS preset with its tilt gate: while the sensor rocks the random walk grows."""
    t, gyro, acc, bias, moving = _mems_record(rng, motion='rock')
    off, _ = _run(CompensatorConfig(accel_aiding=False), t, gyro, acc)
    on, c_on = _run(CompensatorConfig(accel_aiding=True), t, gyro, acc)
    assert c_on.rest_thresholds()['grade'] == 'mems'
    late = moving & (t > t[moving][0] + 60.0)
    e_off = np.sqrt(np.mean((off[late, :2] - bias[late, :2]) ** 2))
    e_on = np.sqrt(np.mean((on[late, :2] - bias[late, :2]) ** 2))
    assert e_on < 0.5 * e_off, (e_on, e_off)


def test_rotation_random_walk_tracks_a_bias_change_while_rocking(rng):
    t, gyro, acc, bias, moving = _mems_record(rng, motion='rock')
    off, _ = _run(CompensatorConfig(accel_aiding=False), t, gyro, acc)
    on, c_on = _run(ROTATION, t, gyro, acc)
    assert c_on.rest_thresholds()['grade'] == 'mems'
    late = moving & (t > t[moving][0] + 60.0)
    e_off = np.sqrt(np.mean((off[late, :2] - bias[late, :2]) ** 2))
    e_on = np.sqrt(np.mean((on[late, :2] - bias[late, :2]) ** 2))
    assert e_on < 0.5 * e_off, (e_on, e_off)


def _car_record(rng, rest_s=20.0, drive_s=200.0):
    """MEMS IMU in a level car: rest, then every 60 s a speed ramp of 1.2 m/s^2 over 10 s,
    a turn of 0.2 rad/s (lateral acceleration v omega) and a braking ramp, with 0.3 deg of
    pitch / roll vibration; constant bias; rest again."""
    n = int((2 * rest_s + drive_s) * FS)
    t = np.arange(n) / FS
    moving = (t >= rest_s) & (t < rest_s + drive_s)
    ph = np.mod(t - rest_s, 60.0)
    a_long = np.zeros(n)
    a_long[moving & (ph < 10.0)] = 1.2
    a_long[moving & (ph >= 40.0) & (ph < 50.0)] = -1.2
    w = np.zeros((n, 3))
    w[moving & (ph >= 15.0) & (ph < 30.0), 2] = 0.2
    w[moving & (ph >= 30.0) & (ph < 35.0), 2] = -0.2
    vib = np.deg2rad(0.3) * 2 * np.pi * 1.5
    tm = t[moving] - rest_s
    w[moving, 0] = vib * np.cos(2 * np.pi * 1.5 * tm)
    w[moving, 1] = vib * np.sin(2 * np.pi * 1.7 * tm)
    acc = np.zeros((n, 3))
    acc[:, 0] = a_long
    acc[:, 1] = np.cumsum(a_long) / FS * w[:, 2]
    acc[:, 2] = G
    bias = np.tile([0.003, -0.002, 0.004], (n, 1))
    gyro = w + bias + 0.002 * rng.standard_normal((n, 3))
    acc = acc + 0.02 * rng.standard_normal((n, 3))
    return t, gyro, acc, bias, moving


def test_a_cars_accelerations_are_not_learned(rng):
    """Without the tilt gate the MEMS preset (a random walk in time, 1 s) learns the car's
    speed ramps and turns as x/y bias (several times the error without aiding); with it
    (the default) and with the random walk per horizontal rotation they are not (the car
    stays level): what remains (here +6 % and +14 %, on config/sim/vehicle_mems.yaml over
    1800 s within 0.4 %) is the rest estimate's remaining variance spent on the first tilt
    innovations."""
    t, gyro, acc, bias, moving = _car_record(rng)
    err = {}
    for name, cfg in (('off', CompensatorConfig(accel_aiding=False)),
                      ('ungated', CompensatorConfig(accel_aiding=True,
                                                    accel_aiding_tilt_rate_radps=0.0)),
                      ('preset', CompensatorConfig(accel_aiding=True)),
                      ('rotation', ROTATION)):
        d, comp = _run(cfg, t, gyro, acc)
        assert comp.rest_thresholds()['grade'] == 'mems'
        err[name] = np.sqrt(np.mean((d[moving, :2] - bias[moving, :2]) ** 2))
    assert err['ungated'] > 3.0 * err['off'], err
    for name in ('preset', 'rotation'):
        assert err[name] < 0.2 * err['ungated'], err
        assert err[name] < 1.5 * err['off'], err


def test_aiding_chunk_invariant_and_inert_without_accel_or_for_a_fog(rng):
    t, gyro, acc, _, _ = _mems_record(rng, move_s=40.0)
    cfg = CompensatorConfig(accel_aiding=True)
    whole, _ = _run(cfg, t, gyro, acc)
    chunked, _ = _run(cfg, t, gyro, acc, chunk=777)
    assert_array_equal(whole, chunked)
    whole, _ = _run(ROTATION, t, gyro, acc)
    chunked, _ = _run(ROTATION, t, gyro, acc, chunk=777)
    assert_array_equal(whole, chunked)
    no_acc_on, _ = _run(cfg, t, gyro, None)
    no_acc_off, _ = _run(CompensatorConfig(accel_aiding=False), t, gyro, None)
    assert_array_equal(no_acc_on, no_acc_off)
    # a FOG (ARW 0.01 deg/sqrt(h)): its grade preset has no tilt updates
    sig = 0.01 / 60.0 * np.pi / 180.0 * np.sqrt(FS)
    fog = 5e-6 + sig * rng.standard_normal(gyro.shape)
    fog[int(25 * FS):int(45 * FS), 2] += 0.2
    on, comp = _run(cfg, t, fog, acc)
    off, _ = _run(CompensatorConfig(accel_aiding=False), t, fog, acc)
    assert comp.rest_thresholds()['grade'] == 'fog'
    assert_array_equal(on, off)


@pytest.mark.parametrize('bad', [{'accel_aiding_tau_s': -1.0},
                                 {'accel_aiding_tilt_std_rad': 0.0}])
def test_aiding_parameters_validated(bad):
    from fog_drift_compensator.errors import ConfigError

    with pytest.raises(ConfigError):
        CompensatorConfig(**bad)


def test_scale_factor_states(rng):
    t, gyro, acc, bias, moving = _mems_record(rng, bias_step=(0.0, 0.0, 0.0), motion='rock')
    w_true = gyro - bias
    sf = np.array([0.01, -0.008, 0.006])
    meas = bias + w_true * (1.0 + sf)
    cfg = CompensatorConfig(accel_aiding=True)
    d0, c0 = _run(cfg, t, meas, acc)
    d1, c1 = _run(cfg.replace(accel_aiding_scale_std=0.01), t, meas, acc)
    assert np.all(c0._aiding.delta[3:] == 0.0)
    est = c1._aiding.delta[3:]
    assert np.all(np.sign(est) == np.sign(sf)), est
    e0 = np.sqrt(np.mean(((meas - d0) - w_true)[moving] ** 2, axis=0))
    e1 = np.sqrt(np.mean(((meas - d1) - w_true)[moving] ** 2, axis=0))
    assert np.all(e1 < 0.9 * e0), (e0, e1)
