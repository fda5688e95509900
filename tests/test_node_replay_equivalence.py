"""One bag, two drivers: the live node and ``fogdc replay`` give the same numbers, per sample.

DESIGN.md "one pipeline, two drivers". The bag is built here with the project's MCAP writer
from a short synthetic FOG record that has the three things where the drivers used to
disagree: a clock reset (the header stamps jump 5 s back, into the range already seen), a
gap in the Imu stream, and a stale temperature (the topic stops for longer than
``temperature_timeout_s``). The temperature is recorded ahead of the Imu samples it belongs
to (each message 1 s before the Imu stream reaches its stamp, across the reset too), so the
look-back-only timeout and the clock epochs of ``inputs.HeldInput`` are exercised.

The live node is fed the bag's messages in log-time order from this process (the Imu with
flow control, as in ``test_ros_node``, so that the best-effort input loses nothing), and the
corrected rate and drift it publishes must equal ``replay_bag``'s to 1e-12 rad/s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from test_ros_node import SRE, Driver, _outputs, start_node, stop_node

DPH = math.pi / 180.0 / 3600.0
FS_HZ = 200.0
STEP_NS = 5_000_000
PARAMS = {
    'training_mode': 'always',
    'window_size': 96,
    'window_hop': 16,
    'window_lag': 32,
    'stationary_window': 20,
    'temperature_timeout_s': 0.5,
    'time_jump_threshold_s': 1.0,
    'save_period_s': 0.0,
}


def _record(rng):
    """Stamps (clock reset, gap), gyro, accel, and the temperature messages (stale stretch).

    Returns (imu_stamp_ns, imu_log_ns, gyro, accel, temp_stamp_ns, temp_log_ns, temp_value).
    """
    t0 = 1_000 * 10**9
    a = t0 + np.arange(600) * STEP_NS  # 1000.0 .. 1003.0 s
    b = a[-1] + 100 * STEP_NS + np.arange(500) * STEP_NS  # a 0.5 s gap, then 2.5 s
    c = t0 + 10**9 + np.arange(600) * STEP_NS  # clock reset: back to 1001.0 s
    stamp = np.concatenate([a, b, c])
    n = stamp.shape[0]
    # log time: the recorder's own clock, monotonic through the reset (the gap is real time)
    real = np.concatenate([np.arange(600), 700 + np.arange(500), 1200 + np.arange(600)])
    log = 5 * 10**9 + real * STEP_NS
    k = np.arange(n)
    drift = (np.array([60.0, -45.0, 90.0]) + np.outer(k / n, [300.0, -200.0, 400.0])) * DPH
    gyro = drift + rng.normal(0.0, 30.0 * DPH, (n, 3))
    accel = np.tile([0.0, 0.0, 9.80665], (n, 1)) + rng.normal(0.0, 2e-3, (n, 3))
    # temperature at 10 Hz (every 20th Imu stamp), silent for 2 s of segment b (stale)
    idx = np.arange(0, n, 20)
    stale = (idx >= 700) & (idx < 1100)
    idx = idx[~stale]
    t_stamp = stamp[idx]
    t_value = 25.0 + 0.5 * np.sin(idx / 150.0)
    # published 1 s (200 Imu samples) ahead of the Imu sample with its stamp; those of the
    # first second before the first Imu sample
    early = idx < 200
    t_log = log[np.maximum(idx - 200, 0)] - 1
    t_log[early] = log[0] - 1_000_000 * (np.count_nonzero(early) - np.arange(np.sum(early)))
    return stamp, log, gyro, accel, t_stamp, t_log, t_value


def _imu_msg(stamp_ns, gyro, accel):
    from sensor_msgs.msg import Imu

    m = Imu()
    m.header.frame_id = 'fog'
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), 10**9)
    m.orientation_covariance[0] = -1.0
    m.angular_velocity_covariance[:] = np.diag([(30.0 * DPH) ** 2] * 3).ravel()
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (float(v) for v in gyro)
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = (
        float(v) for v in accel
    )
    return m


def _temp_msg(stamp_ns, value):
    from sensor_msgs.msg import Temperature

    m = Temperature()
    m.header.frame_id = 'fog'
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), 10**9)
    m.temperature = float(value)
    return m


def _write_bag(path, rec):
    from rclpy.serialization import serialize_message

    from fog_drift_compensator.io.writer import McapWriter

    stamp, log, gyro, accel, t_stamp, t_log, t_value = rec
    with McapWriter(path) as w:  # write_raw: log time given apart from the header stamp
        w.write_raw('/imu/data_raw', 'sensor_msgs/msg/Imu', log,
                    [serialize_message(_imu_msg(*r)) for r in zip(stamp, gyro, accel,
                                                                     strict=True)])
        w.write_raw('/imu/temperature', 'sensor_msgs/msg/Temperature', t_log,
                    [serialize_message(_temp_msg(s, v)) for s, v in zip(t_stamp, t_value,
                                                                        strict=True)])


def _params_yaml(path):
    lines = ['fog_drift_compensator:', '  ros__parameters:']
    lines += [f'    {k}: {v!r}' for k, v in PARAMS.items()]
    path.write_text('\n'.join(lines) + '\n')
    return path


def _feed(driver, rec, window=20, timeout_s=120.0):
    """Publish the bag's messages in log-time order; at most ``window`` Imu samples unanswered."""
    import time

    stamp, log, gyro, accel, t_stamp, t_log, t_value = rec
    deadline = time.monotonic() + 30.0  # the temperature link too, not only the Imu one
    while driver.temp_pub.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            raise AssertionError('the node did not subscribe to /imu/temperature')
        time.sleep(0.05)
    # Discovery is not symmetric: the first best-effort messages after the match can still
    # go nowhere. Prime the link with temperatures stamped long before the bag (never held:
    # older than the timeout for every Imu stamp, and no clock jump: the bag's come later).
    for k in range(10):
        driver.temp_pub.publish(_temp_msg((k + 1) * 10**9, -273.0))
        time.sleep(0.1)
    order = sorted([(int(t), 0, i) for i, t in enumerate(t_log)]
                   + [(int(t), 1, i) for i, t in enumerate(log)])
    sent = 0
    deadline = time.monotonic() + timeout_s
    previous = None
    for _, kind, i in order:
        if kind == 0:
            if previous == 0:  # the node's temperature input keeps the last 5: no bursts
                time.sleep(0.02)
            driver.temp_pub.publish(_temp_msg(t_stamp[i], t_value[i]))
            previous = kind
            continue
        if sent == 0:
            time.sleep(0.2)  # the temperatures logged before the first Imu sample are in
        previous = kind
        with driver.cond:
            while len(driver.out) < sent - window:
                if time.monotonic() > deadline:
                    raise AssertionError(f'node stopped answering at Imu sample {sent}')
                driver.cond.wait(0.5)
        driver.pub.publish(_imu_msg(stamp[i], gyro[i], accel[i]))
        sent += 1
    driver.wait_for(lambda: len(driver.out) >= sent, 30.0, 'last outputs')
    driver.wait_for(lambda: len(driver.drift) >= sent, 10.0, 'last drift messages')


@pytest.mark.ros
@SRE
def test_node_and_replay_agree_sample_by_sample(ros_env, tmp_path, rng):
    from fog_drift_compensator.replay import load_params, replay_bag

    rec = _record(rng)
    stamp = rec[0]
    bag = tmp_path / 'reset_gap_stale.mcap'
    _write_bag(bag, rec)

    # replay
    res = replay_bag(bag, params=load_params(_params_yaml(tmp_path / 'p.yaml')), collect=True)
    s = res.series
    assert res.n_valid == len(stamp)
    assert_array_equal(s['stamp_ns'], stamp)  # log order kept across the reset
    assert any('clock jump' in note for note in res.warnings), res.warnings
    assert any('gap' in note for note in res.warnings), res.warnings
    temp = s['temperature_degC']
    assert np.all(np.isnan(temp[800:1100])) and np.all(np.isfinite(temp[:700]))
    assert np.all(np.isfinite(temp[1100:]))  # post-reset temperatures, early-published
    assert res.stats['samples_trained'] > 0

    # live node
    driver = Driver()
    log = open(tmp_path / 'node.log', 'w')  # noqa: SIM115 - closed in finally
    proc = start_node(ros_env, *(f'{k}:={v}' for k, v in PARAMS.items()), log=log)
    try:
        driver.wait_connected()
        _feed(driver, rec)
        out = _outputs(driver)
        with driver.cond:
            drift = np.array([d[1:] for d in driver.drift])
            drift_stamp = np.array([d[0] for d in driver.drift], dtype=np.int64)
        d = driver.latest_diag(lambda d: int(d['samples_published']) == len(stamp))
        assert int(d['events_time_jump_backwards']) == 1
        assert int(d['events_gap']) >= 1
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        driver.close()
        log.close()

    assert out.shape[0] == len(stamp)
    assert_array_equal(out[:, 0].astype(np.int64), stamp)
    assert_array_equal(drift_stamp, stamp)
    assert_allclose(out[:, 1:4], s['corrected_radps'], rtol=0, atol=1e-12)
    assert_allclose(drift, s['drift_radps'], rtol=0, atol=1e-12)
