"""Live-graph tests of the ``fog_drift_compensator`` node, plus unit tests of its conversions.

Each live test starts the node as a real process (entry point ``fog-drift-node``) on its own
``ROS_DOMAIN_ID`` with discovery limited to localhost (``ros_env``), and drives it from a
second process: this test process, which publishes a simulated FOG recording (bias + ramp +
white noise, 400 Hz, faster than real time, with flow control so that no sample is dropped
by the best-effort input QoS) and subscribes to the outputs.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fog_drift_compensator.ros import conversions as conv

DPH = math.pi / 180.0 / 3600.0  # 1 deg/h in rad/s
FS_HZ = 400.0
NODE_EXE = Path(sys.executable).with_name('fog-drift-node')
SRE = pytest.mark.filterwarnings('ignore:module .sre_(parse|constants). is deprecated')


# ---------------------------------------------------------------- unit tests (no graph)
# The time base moved to the core with its tests: tests/test_inputs.py.


def _random_imu(rng, frame_id):
    from sensor_msgs.msg import Imu

    m = Imu()
    m.header.frame_id = frame_id
    m.header.stamp.sec, m.header.stamp.nanosec = 1_700_000_123, 456_789
    vals = rng.normal(size=conv.IMU_DOUBLES)
    o, av, la = m.orientation, m.angular_velocity, m.linear_acceleration
    o.x, o.y, o.z, o.w = vals[0:4]
    m.orientation_covariance[:] = vals[4:13]
    av.x, av.y, av.z = vals[13:16]
    m.angular_velocity_covariance[:] = vals[16:25]
    la.x, la.y, la.z = vals[25:28]
    m.linear_acceleration_covariance[:] = vals[28:37]
    return m, vals


@SRE
@pytest.mark.parametrize('frame_id', ['', 'a', 'fog', 'imu_link', 'x' * 13, 'ünï'])
def test_cdr_imu_read_and_patch_match_rclpy(rng, frame_id):
    """The raw-CDR hot path agrees with rclpy's (de)serialiser for every header alignment."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Imu

    m, vals = _random_imu(rng, frame_id)
    raw = serialize_message(m)
    off = conv.imu_cdr_offset(raw)
    assert off > 0
    sec, nsec, d = conv.imu_cdr_unpack(raw, off)
    assert (sec, nsec) == (1_700_000_123, 456_789)
    assert_allclose(d, vals, rtol=0, atol=0)
    assert conv.imu_cdr_frame_id(raw) == frame_id
    cov = [float(x) for x in range(1, 10)]
    out = deserialize_message(conv.imu_cdr_with_rate(raw, off, (1.5, -2.5, 3.5), cov), Imu)
    assert out.header == m.header
    assert (out.angular_velocity.x, out.angular_velocity.y, out.angular_velocity.z) == (
        1.5,
        -2.5,
        3.5,
    )
    assert list(out.angular_velocity_covariance) == cov
    assert out.orientation == m.orientation and out.linear_acceleration == m.linear_acceleration
    assert_allclose(out.linear_acceleration_covariance, m.linear_acceleration_covariance)
    v = conv.vector3_stamped_cdr(raw, off, 4.0, 5.0, 6.0)
    ref = Vector3Stamped()
    ref.header = m.header
    ref.vector.x, ref.vector.y, ref.vector.z = 4.0, 5.0, 6.0
    assert deserialize_message(v, Vector3Stamped) == ref
    assert len(v) == len(serialize_message(ref))
    assert v[16 + len(frame_id.encode()) + 1 : off] == bytes(off - 17 - len(frame_id.encode()))
    # not little-endian XCDR1 -> not this layout (the node falls back to rclpy)
    assert conv.imu_cdr_offset(b'\x00\x00\x00\x00' + raw[4:]) == -1
    assert conv.imu_cdr_offset(raw[:-8]) == -1


def test_orientation_and_covariance_rules():
    d = [0.0] * conv.IMU_DOUBLES
    d[0:4] = [0.0, 0.0, 0.6, 0.8]
    assert conv.orientation_valid(d)
    d[conv.IMU_QCOV] = -1.0
    assert not conv.orientation_valid(d)
    d[conv.IMU_QCOV] = 0.0
    d[0:4] = [0.0, 0.0, 0.0, 0.0]
    assert not conv.orientation_valid(d)
    d[0:4] = [math.nan, 0.0, 0.0, 1.0]
    assert not conv.orientation_valid(d)
    var = [0.0] * 3
    conv.drift_variance_into(np.array([1e-4, 2e-4, math.nan]), var)
    assert_allclose(var, [1e-8, 4e-8, conv.UNKNOWN_VARIANCE])
    cov = list(np.diag([1e-8, 2e-8, 3e-8]).ravel())
    conv.add_drift_variance(cov, var)
    assert_allclose(np.reshape(cov, (3, 3)).diagonal(), [2e-8, 6e-8, 3e-8 + 1e6])
    assert np.all(np.isfinite(cov)) and cov[1] == 0.0
    no_rate = [-1.0] + [0.0] * 8
    conv.add_drift_variance(no_rate, var)
    assert no_rate == [-1.0] + [0.0] * 8
    # a driver's NaN covariance: unknown on the diagonal, 0 off it, never non-finite
    nan_cov = [math.nan] * 9
    conv.add_drift_variance(nan_cov, var)
    assert_allclose(np.reshape(nan_cov, (3, 3)),
                    np.diag([1e6 + 1e-8, 1e6 + 4e-8, 2e6]))


# ---------------------------------------------------------------- simulated recording
def simulate_fog(rng, duration_s=30.0, fs_hz=FS_HZ, t0_s=1000.0):
    """Static FOG: per-axis bias + ramp (the drift truth) + white rate noise, rad/s."""
    n = int(duration_s * fs_hz)
    t = t0_s + np.arange(n) / fs_hz
    bias = np.array([60.0, -45.0, 90.0]) * DPH
    ramp = np.array([1800.0, -1200.0, 2400.0]) * DPH / 3600.0  # (deg/h)/s -> rad/s per s
    drift = bias + np.outer(t - t0_s, ramp)
    noise = rng.normal(0.0, 30.0 * DPH, (n, 3))  # ~0.07 deg/rt(h) ARW at 400 Hz
    gyro = drift + noise
    accel = np.tile([0.0, 0.0, 9.80665], (n, 1)) + rng.normal(0.0, 2e-3, (n, 3))
    temp = 25.0 + 0.01 * (t - t0_s)
    return SimpleNamespace(
        t=t, gyro=gyro, accel=accel, drift=drift, temp=temp, noise_std=30.0 * DPH
    )


# ---------------------------------------------------------------- the graph driver
class Driver:
    """Publisher, subscribers and service clients in this (second) process."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Vector3Stamped
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import Imu, Temperature
        from std_msgs.msg import Bool

        self.rclpy = rclpy
        self.Imu, self.Temperature, self.Bool = Imu, Temperature, Bool
        self.ctx = Context()
        rclpy.init(args=[], context=self.ctx)
        self.node = rclpy.create_node('fogdc_test_driver', context=self.ctx)
        self.cond = threading.Condition()
        self.out: list[tuple] = []
        self.drift: list[tuple] = []
        self.diag: list[dict] = []
        self.node.create_subscription(Imu, '/imu/data_corrected', self._on_out, 10000)
        self.node.create_subscription(Vector3Stamped, '/imu/drift', self._on_drift, 10000)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)
        self.pub = self.node.create_publisher(Imu, '/imu/data_raw', qos_profile_sensor_data)
        self.temp_pub = self.node.create_publisher(Temperature, '/imu/temperature', 10)
        self.stat_pub = self.node.create_publisher(Bool, '/zupt', 10)
        self.ref_pub = None
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.msg = Imu()
        self.msg.header.frame_id = 'fog'
        self.msg.orientation_covariance[0] = -1.0
        self.msg.angular_velocity_covariance[:] = np.diag([(30.0 * DPH) ** 2] * 3).ravel()

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)
        self.thread.join(timeout=2.0)

    def _on_out(self, m):
        av = m.angular_velocity
        c = m.angular_velocity_covariance
        with self.cond:
            self.out.append(
                (
                    m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                    av.x,
                    av.y,
                    av.z,
                    c[0],
                    c[4],
                    c[8],
                    m.header.frame_id,
                )
            )
            self.cond.notify_all()

    def _on_drift(self, m):
        v = m.vector
        with self.cond:
            self.drift.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, v.x, v.y, v.z))
            self.cond.notify_all()

    def _on_diag(self, m):
        for st in m.status:
            if st.name.startswith('fog_drift_compensator'):
                d = {kv.key: kv.value for kv in st.values}
                d['_level'] = (
                    int.from_bytes(st.level, 'little')
                    if isinstance(st.level, bytes)
                    else int(st.level)
                )
                d['_message'] = st.message
                with self.cond:
                    self.diag.append(d)
                    self.cond.notify_all()

    def wait_for(self, predicate, timeout_s=30.0, what='condition'):
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0:
                    last = self.diag[-1] if self.diag else {}
                    keys = ('samples_received', 'samples_published', 'largest_batch', 'state')
                    raise AssertionError(
                        f'timed out waiting for {what} ({len(self.out)} outputs; node: '
                        + ', '.join(f'{k}={last.get(k)}' for k in keys)
                        + ')'
                    )
                self.cond.wait(min(left, 0.2))

    def wait_connected(self, timeout_s=30.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.pub.get_subscription_count() > 0 and self.diag:
                return
            time.sleep(0.05)
        raise AssertionError('node did not come up (no subscription / diagnostics)')

    def publish(self, t_s, gyro, accel=None, quat=None):
        m = self.msg
        sec, nsec = conv.s_to_stamp_fields(float(t_s))
        m.header.stamp.sec = int(sec)
        m.header.stamp.nanosec = int(nsec)
        m.angular_velocity.x = float(gyro[0])
        m.angular_velocity.y = float(gyro[1])
        m.angular_velocity.z = float(gyro[2])
        if accel is not None:
            m.linear_acceleration.x = float(accel[0])
            m.linear_acceleration.y = float(accel[1])
            m.linear_acceleration.z = float(accel[2])
        self.pub.publish(m)

    def publish_temperature(self, t_s, value):
        m = self.Temperature()
        sec, nsec = conv.s_to_stamp_fields(float(t_s))
        m.header.stamp.sec, m.header.stamp.nanosec = int(sec), int(nsec)
        m.temperature = float(value)
        self.temp_pub.publish(m)

    def publish_reference(self, t_s, rate):
        from nav_msgs.msg import Odometry

        if self.ref_pub is None:
            self.ref_pub = self.node.create_publisher(Odometry, '/ins/odom', 100)
            deadline = time.monotonic() + 10.0
            while self.ref_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                time.sleep(0.02)
        m = Odometry()
        sec, nsec = conv.s_to_stamp_fields(float(t_s))
        m.header.stamp.sec, m.header.stamp.nanosec = int(sec), int(nsec)
        a = m.twist.twist.angular
        a.x, a.y, a.z = (float(v) for v in rate)
        self.ref_pub.publish(m)

    def stream(self, sim, start=0, stop=None, window=50, timeout_s=60.0):
        """Publish samples [start, stop) keeping at most ``window`` unanswered in flight.

        ``window`` stays well below the node's input queue (``imu_queue_depth``, 1000), so the
        best-effort input never overflows and every sample must come back.
        """
        stop = len(sim.t) if stop is None else stop
        base = len(self.out)
        deadline = time.monotonic() + timeout_s
        for k in range(start, stop):
            if k % 40 == 0:
                self.publish_temperature(sim.t[k], sim.temp[k])
            need = base + (k - start) - window
            with self.cond:
                while len(self.out) < need:
                    if time.monotonic() > deadline:
                        raise AssertionError(f'node stopped answering at sample {k}')
                    self.cond.wait(0.5)
            flag = getattr(sim, 'stationary', None)
            if flag is not None and k % 20 == 0:  # a detector publishes continuously
                self.stat_pub.publish(self.Bool(data=bool(flag)))
            ref = getattr(sim, 'ref', None)
            if ref is not None and np.all(np.isfinite(ref[k])):
                self.publish_reference(sim.t[k], ref[k])
            self.publish(sim.t[k], sim.gyro[k], sim.accel[k])
        self.wait_for(lambda: len(self.out) >= base + (stop - start), 30.0, 'last outputs')
        self.wait_for(lambda: len(self.drift) >= len(self.out), 10.0, 'last drift messages')

    def latest_diag(self, predicate=lambda d: True, timeout_s=10.0):
        n0 = len(self.diag)
        self.wait_for(
            lambda: len(self.diag) > n0 and predicate(self.diag[-1]), timeout_s, 'diagnostics'
        )
        return self.diag[-1]

    def call(self, srv_type, name, request, timeout_s=10.0):
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise AssertionError(f'service {name} not available')
            future = client.call_async(request)
            deadline = time.monotonic() + timeout_s
            while not future.done():
                if time.monotonic() > deadline:
                    raise AssertionError(f'service {name} did not answer')
                time.sleep(0.01)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_params(self, **values):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        res = self.call(SetParameters, '/fog_drift_compensator/set_parameters', req)
        return res.results

    def get_params(self, *names):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        req = GetParameters.Request()
        req.names = list(names)
        res = self.call(GetParameters, '/fog_drift_compensator/get_parameters', req)
        return [parameter_value_to_python(v) for v in res.values]

    def trigger(self, name):
        from std_srvs.srv import Trigger

        return self.call(Trigger, f'/fog_drift_compensator/{name}', Trigger.Request())


def start_node(env, *params, log=None):
    args = [str(NODE_EXE), '--ros-args']
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(
        args,
        env=env,
        stdout=log or subprocess.DEVNULL,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def stop_node(proc, sig=signal.SIGINT, timeout_s=20.0):
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise
    return proc.returncode


@pytest.fixture
def driver(ros_env):
    d = Driver()
    yield d
    d.close()


@pytest.fixture
def node_log(tmp_path):
    path = tmp_path / 'node.log'
    with open(path, 'w') as f:
        yield f
    sys.stderr.write(path.read_text()[-4000:])


def _outputs(driver):
    with driver.cond:
        a = np.array([o[:7] for o in driver.out], dtype=float)
    return a


# ---------------------------------------------------------------- live tests
@pytest.mark.ros
@SRE
def test_live_stream_is_corrected_and_drift_converges(ros_env, driver, node_log, rng):
    sim = simulate_fog(rng, duration_s=20.0)
    proc = start_node(ros_env, 'training_mode:=always', 'save_period_s:=0.0', log=node_log)
    try:
        driver.wait_connected()
        driver.stream(sim)
        out = _outputs(driver)
        drift = np.array([d[1:] for d in driver.drift])

        # every sample corrected, in order, with its own header, finite, honest covariance
        stamps = np.array([conv.s_to_stamp_fields(x) for x in sim.t])
        assert_allclose(out[:, 0], stamps[:, 0] * 1e9 + stamps[:, 1], rtol=0, atol=0.5)
        assert {o[7] for o in driver.out} == {'fog'}
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(drift))
        assert np.all(out[:, 4:7] >= sim.noise_std**2)
        assert_allclose(out[:, 1:4] + drift, sim.gyro, rtol=0, atol=1e-15)

        # the drift estimate converges to the truth (last third, noise-averaged)
        tail = slice(2 * len(sim.t) // 3, None)
        err = np.abs(drift[tail] - sim.drift[tail]).mean(axis=0)
        assert np.all(err < 0.1 * np.abs(sim.drift[tail]).mean(axis=0)), err / DPH
        # corrected heading drifts less than the raw one (integrated z over the last third)
        dt = 1.0 / FS_HZ
        heading_raw = abs(np.sum(sim.gyro[tail, 2]) * dt)
        heading_corr = abs(np.sum(out[tail, 3]) * dt)
        assert heading_corr < 0.2 * heading_raw

        d = driver.latest_diag(lambda d: int(d['samples_published']) == len(sim.t))
        assert d['state'] in ('training', 'predicting')
        assert int(d['samples_seen']) == len(sim.t)

        # input handling: duplicate, backwards, non-finite, bag loop, gap
        n0 = len(driver.out)
        last = sim.t[-1]
        driver.publish(last, sim.gyro[-1])  # duplicate stamp
        driver.publish(last - 0.5 / FS_HZ, sim.gyro[-1])  # small step back
        driver.publish(last + 1.0 / FS_HZ, [math.nan, 0.0, 0.0])  # non-finite
        driver.stream(sim, 0, 200)  # bag loop: stamps restart from the first one
        # a 2 s gap, then the recording goes on (fresh noise: repeated values are 'frozen')
        resume = simulate_fog(rng, duration_s=59 / FS_HZ, t0_s=last + 2.0)
        driver.stream(resume)
        driver.wait_for(lambda: len(driver.out) >= n0 + 259, 20.0, 'outputs after loop')
        d = driver.latest_diag(lambda d: int(d['samples_published']) == len(sim.t) + 259)
        assert int(d['events_duplicate_stamp']) == 1
        assert int(d['events_backwards_stamp']) == 1
        assert int(d['events_time_jump_backwards']) == 1
        assert int(d['events_gap']) >= 1
        assert sum(int(v) for k_, v in d.items() if k_.startswith('rejected_')) >= 3
        assert np.all(np.isfinite(_outputs(driver)))
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.ros
@SRE
def test_parameters_services_and_corrupt_state(ros_env, driver, node_log, tmp_path, rng):
    state = tmp_path / 'state.bin'
    state.write_bytes(b'not a compensator state\x00\xff')
    proc = start_node(
        ros_env,
        f'state_file:={state}',
        'save_period_s:=0.0',
        'stationary_topic:=/zupt',
        'training_mode:=stationary',
        log=node_log,
    )
    try:
        driver.wait_connected()
        d = driver.latest_diag()
        assert d['state_file_load'].startswith('ignored'), d['state_file_load']
        assert int(d['events_state_file_errors']) == 1

        # training_mode stationary with the external flag: trains only while it says so
        def trained_after(flag, sim):
            sim.stationary = flag
            driver.stream(sim)
            n_out = len(driver.out)
            return int(
                driver.latest_diag(lambda d: int(d['samples_published']) == n_out)[
                    'samples_trained'
                ]
            )

        still = simulate_fog(rng, duration_s=2.0)
        assert trained_after(False, still) == 0
        still2 = simulate_fog(rng, duration_s=2.0, t0_s=still.t[-1] + 1.0 / FS_HZ)
        assert trained_after(True, still2) > 0.5 * len(still2.t)
        driver.out.clear()
        driver.drift.clear()

        ok = driver.set_params(
            forgetting_factor=0.999, training_mode='always', latitude_deg=48.1, save_period_s=30.0
        )
        assert [r.successful for r in ok] == [True] * 4, [r.reason for r in ok]
        assert driver.get_params('forgetting_factor', 'training_mode', 'latitude_deg') == [
            0.999,
            'always',
            48.1,
        ]
        refused = {
            'training_mode': 'sometimes',  # not a choice: the on-set callback refuses
            'forgetting_factor': 1.5,  # out of the declared range: rclpy refuses
            'window_size': 1024,  # structural: read-only
            'mounting': [0.0, 0.0, 0.0, 2.0],  # not a unit quaternion
            'gain_limit': 'large',  # wrong type
        }
        for name, value in refused.items():
            (r,) = driver.set_params(**{name: value})
            assert not r.successful and r.reason, name
        (r,) = driver.set_params(training_mode='sometimes')
        assert 'training_mode' in r.reason
        assert driver.get_params('training_mode', 'forgetting_factor', 'window_size') == [
            'always',
            0.999,
            driver.get_params('window_size')[0],
        ]

        # still running on the old values: every sample corrected
        sim = simulate_fog(rng, duration_s=3.0)
        driver.stream(sim)
        assert len(driver.out) == len(sim.t)
        drift_before = np.array(driver.drift[-1][1:])
        assert np.all(np.abs(drift_before) > 0)

        res = driver.trigger('save_state')
        assert res.success, res.message
        assert state.stat().st_size > 0 and state.read_bytes()[:8] != b'not a co'
        # the corrupt file is kept beside, not overwritten; no temp file is left
        assert (tmp_path / 'state.bin.rejected').read_bytes() == b'not a compensator state\x00\xff'
        assert not [p for p in tmp_path.iterdir()
                    if p.name not in ('state.bin', 'state.bin.rejected', 'node.log')]

        res = driver.trigger('reset')
        assert res.success
        n0 = len(driver.out)
        driver.set_params(training_mode='never')
        later = simulate_fog(rng, duration_s=0.5, t0_s=sim.t[-1] + 1.0)
        driver.stream(later)
        drift_after = np.array(driver.drift[n0][1:])
        assert np.all(np.abs(drift_after) < 0.5 * np.abs(drift_before))
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.ros
@SRE
def test_state_survives_kill_9_and_restart(ros_env, driver, node_log, tmp_path, rng):
    state = tmp_path / 'state.bin'
    sim = simulate_fog(rng, duration_s=8.0)
    params = (f'state_file:={state}', 'save_period_s:=0.5', 'training_mode:=always')
    proc = start_node(ros_env, *params, log=node_log)
    try:
        driver.wait_connected()
        driver.stream(sim)
        trained = np.array(driver.drift[-1][1:])
        # wait for a periodic save after the last sample, then crash hard
        t_end = time.time()
        driver.wait_for(
            lambda: state.exists() and state.stat().st_mtime > t_end + 0.1,
            10.0,
            'a save after the last sample',
        )
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()

    n0 = len(driver.out)
    proc = start_node(
        ros_env, f'state_file:={state}', 'save_period_s:=0.0', 'training_mode:=never', log=node_log
    )
    try:
        driver.wait_for(
            lambda: driver.diag and driver.diag[-1].get('state_file_load') == 'loaded',
            30.0,
            'restarted node with loaded state',
        )
        after = simulate_fog(rng, duration_s=0.5, t0_s=sim.t[-1] + 1.0 / FS_HZ)
        # after a kill -9 the dead node's endpoint can linger in discovery, so the first
        # best-effort samples may go nowhere until the new subscription is matched: publish
        # one sample at a time until the restarted node answers, then stream the rest
        k = 0
        while len(driver.out) == n0 and k < 150:
            driver.publish(after.t[k], after.gyro[k], after.accel[k])
            k += 1
            with driver.cond:
                driver.cond.wait(0.1)
        assert len(driver.out) > n0, 'restarted node never answered'
        driver.wait_for(lambda: len(driver.drift) > n0, 10.0, 'first drift after restart')
        driver.stream(after, start=k)
        resumed = np.array(driver.drift[n0][1:])
        # the restarted node predicts with the saved model, not from scratch (zero)
        assert_allclose(resumed, trained, rtol=0.2, atol=5 * DPH)
        # no periodic save now (save_period_s 0): the file changes only by the shutdown save
        before = state.stat().st_mtime_ns
        assert stop_node(proc, signal.SIGTERM) == 0
        assert state.stat().st_mtime_ns > before
        assert [p.name for p in tmp_path.iterdir() if p.name != 'node.log'] == ['state.bin']
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _write_play_bag(path, sim, n_imu):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Bool

    from fog_drift_compensator.io.types import ImuArrays, ScalarArrays
    from fog_drift_compensator.io.writer import McapWriter

    stamp = np.round(sim.t[:n_imu] * 1e9).astype(np.int64)
    imu = ImuArrays(
        stamp_ns=stamp,
        orientation=np.tile([0.0, 0.0, 0.0, 1.0], (n_imu, 1)),
        angular_velocity=sim.gyro[:n_imu],
        linear_acceleration=sim.accel[:n_imu],
        frame_id='fog',
    )
    temp = ScalarArrays(stamp_ns=stamp[::40], value=sim.temp[:n_imu:40])
    flags = [serialize_message(Bool(data=bool(k % 2))) for k in range(len(stamp[::100]))]
    with McapWriter(path) as w:
        w.write_imu('/imu/data_raw', imu)
        w.write_temperature('/imu/temperature', temp)
        w.write_raw('/zupt', 'std_msgs/msg/Bool', stamp[::100], flags)
    return stamp


@pytest.mark.ros
@SRE
def test_play_publishes_a_bag_through_the_node_with_its_timing(
    ros_env, driver, node_log, tmp_path, rng
):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Bool

    sim = simulate_fog(rng, duration_s=4.0)
    n = 800  # 2 s of bag time at 400 Hz
    bag = tmp_path / 'fog.mcap'
    stamp = _write_play_bag(bag, sim, n)
    clocks, flags = [], []
    driver.node.create_subscription(
        Clock, '/clock', lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 1000
    )
    driver.node.create_subscription(Bool, '/zupt', lambda m: flags.append(m.data), 100)
    # the driver is the only /zupt subscriber: play waits for one subscriber per topic
    proc = start_node(ros_env, 'training_mode:=always', 'use_sim_time:=true', log=node_log)
    try:
        driver.wait_connected()
        fogdc = Path(sys.executable).with_name('fogdc')
        t0 = time.monotonic()
        play = subprocess.run(
            [str(fogdc), 'play', str(bag), '--rate', '1.5', '--clock', '50', '--delay', '20'],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        wall = time.monotonic() - t0
        assert play.returncode == 0, play.stderr
        assert f'played {n + n // 40 + n // 100} messages' in play.stderr
        # the node's Imu input is best effort (sensor-data QoS, as the issue asks): on a
        # loaded host DDS may drop a sample between play and the node (seen: 799 of 800 in
        # a full-suite run). Wait for all of them, or for the flow to stop; then every
        # sample the node received must be corrected and published, in order, and what
        # the transport lost is at most 1 %.
        deadline = time.monotonic() + 20.0
        last, still = -1, 0.0
        while len(driver.out) < n and time.monotonic() < deadline and still < 2.0:
            time.sleep(0.1)
            still = still + 0.1 if len(driver.out) == last else 0.0
            last = len(driver.out)
        out = _outputs(driver)
        assert len(out) >= n - n // 100, f'only {len(out)} of {n} played samples arrived'
        pos = np.searchsorted(stamp, out[:, 0] - 0.5)
        assert_allclose(out[:, 0], stamp[pos], rtol=0, atol=0.5)  # bag samples, in order
        assert np.all(np.diff(pos) > 0)
        driver.wait_for(lambda: driver.diag and driver.diag[-1].get('samples_published')
                        == driver.diag[-1].get('samples_received'), 10.0,
                        'every received sample published')
        # timing: 2 s of bag at --rate 1.5 takes 1.33 s (+ discovery and start-up)
        assert wall >= (stamp[-1] - stamp[0]) * 1e-9 / 1.5
        driver.wait_for(lambda: len(flags) >= n // 100, 10.0, 'stationary flags')
        assert flags == [bool(k % 2) for k in range(n // 100)]
        # /clock in bag time, at most 50 Hz of bag time, non-decreasing
        clocks_a = np.array(clocks)
        assert len(clocks_a) >= 0.9 * 50 * 2 and np.all(np.diff(clocks_a) >= 20_000_000 - 1)
        assert stamp[0] <= clocks_a[0] and clocks_a[-1] <= stamp[-1]

        # --loop: the stamps jump back at every pass; the node resets its time base and
        # goes on correcting (the bag is longer than time_jump_threshold_s)
        n1 = len(driver.out)
        looping = subprocess.Popen(
            [
                str(fogdc),
                'play',
                str(bag),
                '--loop',
                '--rate',
                '2',
                '--topics',
                '/imu/data_raw',
                '--delay',
                '20',
            ],
            env=ros_env,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            driver.wait_for(lambda: len(driver.out) >= n1 + n + 100, 30.0, 'a second pass')
        finally:
            looping.send_signal(signal.SIGINT)
            _, err = looping.communicate(timeout=20)
        assert looping.returncode == 0 and 'stopped after' in err, err
        time.sleep(0.5)
        d = driver.latest_diag()
        assert int(d['events_time_jump_backwards']) >= 2
        published = int(d['samples_published'])
        driver.wait_for(lambda: len(driver.out) >= published, 20.0, 'outputs in flight')
        assert np.all(np.isfinite(_outputs(driver)))
    finally:
        stop_node(proc)


STREAM_1KHZ = r'''
import sys, time
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
rclpy.init()
node = rclpy.create_node('stream_1khz')
pub = node.create_publisher(Imu, '/imu/data_raw', qos_profile_sensor_data)
deadline = time.monotonic() + 60
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.05)
print('streaming', flush=True)
m = Imu()
m.header.frame_id = 'imu'
m.linear_acceleration.z = 9.81
t0 = time.time_ns()
end = time.monotonic() + float(sys.argv[1])
k = 0
while time.monotonic() < end:
    ns = t0 + k * 1_000_000
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    m.angular_velocity.z = 1e-6 * (k % 7)
    pub.publish(m)
    k += 1
    time.sleep(max(0.0, (t0 + k * 1_000_000 - time.time_ns()) * 1e-9))
node.destroy_node()
rclpy.try_shutdown()
'''


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_node_stops_cleanly_on_a_signal_while_data_flows(ros_env, tmp_path, sig):
    """Ctrl-C or SIGTERM while a 1 kHz stream is published: exit 0, no traceback, no FATAL
    line, the state saved and no rosout error after it (a publish in flight raised
    'publisher's context is invalid' in most such stops, and the final save's log line
    went to a rosout that no longer was)."""
    log_path = tmp_path / 'node.log'
    state = tmp_path / 'state.npz'
    with open(log_path, 'w') as log:
        proc = start_node(ros_env, f'state_file:={state}', log=log)
        stream = subprocess.Popen([sys.executable, '-c', STREAM_1KHZ, '20'], env=ros_env,
                                  stdout=subprocess.PIPE, text=True, start_new_session=True)
        try:
            assert stream.stdout.readline().strip() == 'streaming'
            time.sleep(3.0)
            rc = stop_node(proc, sig)
        finally:
            stream.kill()
            stream.communicate()
            if proc.poll() is None:
                proc.kill()
    text = log_path.read_text()
    assert rc == 0, text
    assert 'Traceback' not in text and 'FATAL' not in text, text
    assert 'rosout' not in text, text
    assert f'state saved to {state}' in text and state.exists()


def test_a_final_save_that_fails_is_said_once_without_a_rosout_error(ros_env, tmp_path):
    """state_file in a directory that does not exist, then Ctrl-C: the failed final save is
    logged once as an error, after the context is gone, without rcl's "Failed to publish
    log message to rosout" (it was logged under the node's name inside the save)."""
    log_path = tmp_path / 'node.log'
    state = tmp_path / 'missing' / 'state.npz'
    with open(log_path, 'w') as log:
        proc = start_node(ros_env, f'state_file:={state}', 'save_period_s:=0.0', log=log)
        try:
            deadline = time.monotonic() + 60.0
            while 'compensating' not in log_path.read_text():
                assert proc.poll() is None and time.monotonic() < deadline
                time.sleep(0.1)
            rc = stop_node(proc)
        finally:
            if proc.poll() is None:
                proc.kill()
    text = log_path.read_text()
    assert rc == 0, text
    lines = [ln for ln in text.splitlines() if 'cannot save state to' in ln]
    assert len(lines) == 1 and lines[0].startswith('[ERROR]'), text
    assert 'rosout' not in text and 'Traceback' not in text, text


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_play_stops_cleanly_on_a_signal(ros_env, sig):
    """SIGTERM (timeout, systemd, docker stop) and a SIGINT sent to a background player:
    'stopped after N messages', exit 0, no traceback (rclpy's handler shuts the context
    down, and a publish in flight used to raise 'publisher's context is invalid')."""
    bag = Path(__file__).resolve().parents[1] / 'bags' / 'sim_static.mcap'
    fogdc = Path(sys.executable).with_name('fogdc')
    player = subprocess.Popen([str(fogdc), 'play', str(bag), '--delay', '0.2'], env=ros_env,
                              stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        time.sleep(3.0)
        player.send_signal(sig)
        _, err = player.communicate(timeout=20)
    finally:
        if player.poll() is None:
            player.kill()
    assert player.returncode == 0, err
    assert 'Traceback' not in err and 'stopped after' in err, err


def test_play_refuses_bad_input(tmp_path):
    fogdc = Path(sys.executable).with_name('fogdc')
    for args in (['play', str(tmp_path / 'missing.mcap')], ['play', str(tmp_path), '--rate', '0']):
        proc = subprocess.run([str(fogdc), *args], capture_output=True, text=True, timeout=60)
        assert proc.returncode != 0
        assert proc.stderr.startswith('error:') and 'Traceback' not in proc.stderr


@pytest.mark.ros
@SRE
def test_reference_trains_through_motion_and_only_while_fresh(ros_env, driver, node_log, rng):
    """A fresh Odometry reference lets the core learn the drift while the vehicle turns."""
    sim = simulate_fog(rng, duration_s=12.0)
    n = len(sim.t)
    seg = (np.arange(n) // int(2 * FS_HZ)) % 3  # piecewise constant turn rates (rad/s)
    true_rate = np.zeros((n, 3))
    true_rate[:, 2] = np.array([0.1, -0.05, 0.15])[seg]
    sim.gyro = sim.gyro + true_rate
    sim.ref = true_rate.copy()
    part = int(8 * FS_HZ)
    sim.ref[part:] = np.nan  # the reference stops; the motion goes on
    proc = start_node(
        ros_env,
        'reference_topic:=/ins/odom',
        'reference_type:=odometry',
        'training_mode:=auto',
        'reference_timeout_s:=0.05',
        log=node_log,
    )
    try:
        driver.wait_connected()
        driver.stream(sim, 0, part)
        d1 = driver.latest_diag(lambda d: int(d['samples_published']) == part)
        drift = np.array([x[1:] for x in driver.drift])
        # learned the drift, not the motion (0.05-0.15 rad/s, 1000x the drift)
        tail = slice(part - int(2 * FS_HZ), part)
        err = np.abs(drift[tail] - sim.drift[tail]).mean(axis=0)
        assert np.all(err < 0.2 * np.abs(sim.drift[tail]).mean(axis=0)), err / DPH
        driver.stream(sim, part, n)
        d2 = driver.latest_diag(lambda d: int(d['samples_published']) == n)
        # no fresh reference and turning: no training in the second part (beyond the
        # denoiser lag of targets of the first part)
        assert int(d2['samples_trained']) - int(d1['samples_trained']) < 0.1 * (n - part)
        out = _outputs(driver)
        # corrected = measured - drift: the motion passes through untouched
        assert_allclose(out[part:, 3].mean(), true_rate[part:, 2].mean(), rtol=0.02)
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.ros
@SRE
def test_earth_rate_removed_with_latitude_and_mounting(ros_env, driver, node_log, rng):
    """Imu without orientation + ``mounting`` + ``latitude_deg``: Earth rate is not drift."""
    lat = 45.0
    omega_ie = 15.041067 * DPH
    el = math.radians(lat)
    earth_enu = omega_ie * np.array([0.0, math.cos(el), math.sin(el)])
    sim = simulate_fog(rng, duration_s=16.0)
    sim.gyro = sim.gyro + earth_enu  # sensor axes = ENU (identity mounting)
    proc = start_node(
        ros_env,
        'training_mode:=always',
        f'latitude_deg:={lat}',
        'mounting:=[0.0, 0.0, 0.0, 1.0]',
        log=node_log,
    )
    try:
        driver.wait_connected()
        driver.stream(sim)
        drift = np.array([d[1:] for d in driver.drift])
        out = _outputs(driver)
        tail = slice(len(sim.t) // 2, None)
        err = np.abs(drift[tail] - sim.drift[tail]).mean(axis=0)
        err_if_learned = np.abs(drift[tail] - sim.drift[tail] - earth_enu).mean(axis=0)
        assert np.all(err[1:] < 0.5 * err_if_learned[1:]), (err / DPH, err_if_learned / DPH)
        # the corrected rate keeps the inertial (Earth) rate an INS integrates
        assert_allclose(out[tail, 2:4].mean(axis=0), earth_enu[1:], rtol=0, atol=3 * DPH)
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize('kind', ['mcap', 'rosbag2_sqlite3', 'ros1'])
def test_play_reads_every_bag_kind_as_cdr_in_log_time_order(tmp_path, kind):
    """``fogdc play``'s reader: stored payloads as ROS 2 CDR, merged in log-time order."""
    from rosbags.typesys import Stores, get_typestore

    from fog_drift_compensator.commands.play import RawBag
    from fog_drift_compensator.ros.player import message_class

    ts = get_typestore(Stores.ROS2_JAZZY)
    Bool = ts.types['std_msgs/msg/Bool']
    Temperature = ts.types['sensor_msgs/msg/Temperature']
    Header = ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']
    msgs = []
    for k in range(10):
        t_ns = 1_000_000_000 + k * 10_000_000
        if k % 3 == 0:
            msgs.append((t_ns, '/flag', 'std_msgs/msg/Bool', Bool(data=bool(k % 2))))
        else:
            hdr = Header(stamp=Time(sec=1, nanosec=k * 10_000_000), frame_id='fog')
            msgs.append(
                (
                    t_ns,
                    '/temp',
                    'sensor_msgs/msg/Temperature',
                    Temperature(header=hdr, temperature=20.0 + k, variance=0.0),
                )
            )
    if kind == 'mcap':
        from fog_drift_compensator.io.writer import McapWriter

        path = tmp_path / 'b.mcap'
        with McapWriter(path) as w:
            for topic, msgtype in (
                ('/flag', 'std_msgs/msg/Bool'),
                ('/temp', 'sensor_msgs/msg/Temperature'),
            ):
                sel = [m for m in msgs if m[1] == topic]
                w.write_raw(
                    topic,
                    msgtype,
                    [m[0] for m in sel],
                    [bytes(ts.serialize_cdr(m[3], msgtype)) for m in sel],
                )
    elif kind == 'rosbag2_sqlite3':
        from rosbags.rosbag2 import Writer

        path = tmp_path / 'b2'
        with Writer(path, version=8) as w:
            conns = {
                t: w.add_connection(t, m, typestore=ts) for t, m in {(x[1], x[2]) for x in msgs}
            }
            for t_ns, topic, msgtype, m in msgs:
                w.write(conns[topic], t_ns, ts.serialize_cdr(m, msgtype))
    else:  # ROS 1 types: Header has a seq field that ROS 2 dropped
        from rosbags.rosbag1 import Writer

        ts1 = get_typestore(Stores.ROS1_NOETIC)
        path = tmp_path / 'b.bag'
        with Writer(path) as w:
            conns = {
                t: w.add_connection(t, m, typestore=ts1) for t, m in {(x[1], x[2]) for x in msgs}
            }
            for t_ns, topic, msgtype, m in msgs:
                if msgtype.endswith('Temperature'):
                    T1 = ts1.types[msgtype]
                    h = m.header
                    m = T1(
                        header=ts1.types['std_msgs/msg/Header'](
                            seq=7, stamp=h.stamp, frame_id=h.frame_id
                        ),
                        temperature=m.temperature,
                        variance=m.variance,
                    )
                w.write(conns[topic], t_ns, ts1.serialize_ros1(m, msgtype))
    bag = RawBag(path)
    assert bag.topics == {'/flag': 'std_msgs/msg/Bool', '/temp': 'sensor_msgs/msg/Temperature'}
    got = list(bag)
    assert [(t, topic) for t, topic, _ in got] == [(m[0], m[1]) for m in msgs]
    for (_t, _topic, raw), (_t2, _topic2, msgtype, m) in zip(got, msgs, strict=True):
        assert ts.deserialize_cdr(raw, msgtype) == m
        assert message_class(msgtype) is not None
    assert [topic for _, topic, _ in RawBag(path, ['/flag'])] == ['/flag'] * 4
    from fog_drift_compensator.errors import BagReadError

    with pytest.raises(BagReadError, match='/nope'):
        RawBag(path, ['/nope'])


@pytest.mark.ros
@SRE
def test_node_never_publishes_non_finite_and_outlives_a_core_error(ros_env, rng):
    """In-process node, core replaced by stubs: NaN results and exceptions are not published."""
    import rclpy
    from rclpy.context import Context
    from rclpy.serialization import serialize_message

    from fog_drift_compensator.ros.node import FogDriftCompensatorNode

    ctx = Context()
    rclpy.init(args=['test', '--ros-args', '-p', 'max_batch:=8'], context=ctx)
    node = FogDriftCompensatorNode(context=ctx)
    try:
        sent = []
        node._pub.publish = sent.append  # capture what would go on the wire
        m, _ = _random_imu(rng, 'fog')

        def raw(k):
            m.header.stamp.sec = 100 + k
            return serialize_message(m)

        class Stub:
            def __init__(self, corrected=None, fail=False):
                self.corrected, self.fail = corrected, fail

            def process(self, t, g, **kw):
                if self.fail:
                    raise RuntimeError('core bug')
                k = len(t)
                c = g.copy() if self.corrected is None else np.full((k, 3), self.corrected)
                return SimpleNamespace(
                    valid=np.ones(k, bool),
                    corrected_radps=c,
                    drift_radps=np.zeros((k, 3)),
                    drift_std_radps=np.full(3, math.nan),
                )

        node._comp = Stub(fail=True)
        node._process([raw(0), raw(1)])
        assert node._events['core_errors'] == 2 and not sent
        node._comp = Stub(corrected=math.nan)
        node._process([raw(2)])
        assert node._events['non_finite_output'] == 1 and not sent
        node._comp = Stub()
        node._process([raw(3)])
        assert len(sent) == 1
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import Imu

        out = deserialize_message(sent[0], Imu)
        cov = np.asarray(out.angular_velocity_covariance)
        # unknown drift std (NaN): a huge but finite variance on the diagonal
        expected = np.asarray(m.angular_velocity_covariance).copy()
        expected[[0, 4, 8]] += 1e6
        assert np.all(np.isfinite(cov))
        assert_allclose(cov, expected, rtol=1e-12)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _rss_mb(pid):
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    return math.nan


@pytest.mark.slow
@pytest.mark.ros
@SRE
def test_soak_looped_bag_with_bad_samples(ros_env, driver, node_log, tmp_path, rng):
    """90 s of a looped 1 kHz bag with NaN and repeated samples: outputs stay finite, the node
    keeps up with the player and its memory does not grow."""
    sim = simulate_fog(rng, duration_s=5.0, fs_hz=1000.0)
    sim.gyro[::997] = np.nan  # non-finite samples
    sim.gyro[500:520] = sim.gyro[499]  # a frozen stretch
    bag = tmp_path / 'soak.mcap'
    _write_play_bag(bag, sim, len(sim.t))
    proc = start_node(
        ros_env, f'state_file:={tmp_path / "state.bin"}', 'save_period_s:=5.0', log=node_log
    )
    fogdc = Path(sys.executable).with_name('fogdc')
    player = None
    try:
        driver.wait_connected()
        player = subprocess.Popen(
            [str(fogdc), 'play', str(bag), '--loop', '--delay', '20', '--topics', '/imu/data_raw'],
            env=ros_env,
            stderr=subprocess.PIPE,
            text=True,
        )
        time.sleep(20.0)
        rss0 = _rss_mb(proc.pid)
        time.sleep(70.0)
        rss1 = _rss_mb(proc.pid)
        player.send_signal(signal.SIGINT)
        _, err = player.communicate(timeout=20)
        played = int(re.search(r'stopped after (\d+) messages', err).group(1))
        time.sleep(1.5)
        d = driver.latest_diag()
        assert np.all(np.isfinite(_outputs(driver)))
        assert int(d['events_time_jump_backwards']) >= 10
        assert int(d['events_core_errors']) == 0 and int(d['events_non_finite_output']) == 0
        assert d['_level'] in (0, 1), d['_message']  # OK or WARN, never ERROR
        assert rss1 - rss0 < 30.0, (rss0, rss1)
        # the node kept up with the player (the test's own subscriber may not: not checked)
        assert int(d['samples_received']) >= 0.99 * played, (d['samples_received'], played)
    finally:
        if player is not None and player.poll() is None:
            player.kill()
            player.wait()
        stop_node(proc)


@pytest.mark.ros
@SRE
def test_gyro_axes_single_axis_and_a_dead_axis_live_equals_replay(
        ros_env, driver, node_log, tmp_path, rng):
    """gyro_axes on a live node: x without a gyro (0 throughout), y dead (NaN) from 15 s, z a
    FOG. The node passes x and y through (corrected = input, NaN as 0, drift 0, covariance
    + 1e6), compensates z, never publishes a non-finite value, says so in /diagnostics, and
    gives fogdc replay's numbers for the same samples."""
    from fog_drift_compensator.io.reader import read_bag
    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter
    from fog_drift_compensator.replay import load_params, replay_bag

    sim = simulate_fog(rng, duration_s=25.0)
    n = len(sim.t)
    sim.gyro[:, 0] = 0.0
    dead = int(15.0 * FS_HZ)
    sim.gyro[dead:, 1] = math.nan
    lost = 99  # NaN runs shorter than 100 samples are the core's: the sample is rejected
    expected = np.ones(n, dtype=bool)
    expected[dead:dead + lost] = False
    params = {'training_mode': 'always', 'save_period_s': 0.0, 'max_batch': 16}
    proc = start_node(ros_env, *(f'{k}:={v}' for k, v in params.items()), log=node_log)
    try:
        driver.wait_connected()
        want = np.cumsum(expected)
        deadline = time.monotonic() + 120.0
        for k in range(n):
            with driver.cond:  # flow control on the outputs expected so far
                while len(driver.out) < want[k] - 50:
                    assert time.monotonic() < deadline, f'node stopped answering at {k}'
                    driver.cond.wait(0.5)
            driver.publish(sim.t[k], sim.gyro[k], sim.accel[k])
        driver.wait_for(lambda: len(driver.out) >= want[-1], 30.0, 'last outputs')
        driver.wait_for(lambda: len(driver.drift) >= len(driver.out), 10.0, 'drift')
        time.sleep(0.5)
        out = _outputs(driver)
        drift = np.array([d[1:] for d in driver.drift])
        assert out.shape[0] == n - lost  # nothing else lost
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(drift))
        g = sim.gyro[expected]
        win = int(10.0 * FS_HZ)  # the auto decision: the first 10 s
        var = (30.0 * DPH) ** 2
        assert np.all(out[win:, 1] == 0.0) and np.all(drift[win:, 0] == 0.0)
        assert_allclose(out[win:, 4], var + 1e6, rtol=1e-12)
        assert np.all(out[dead:, 2] == 0.0) and np.all(drift[dead:, 1] == 0.0)
        assert_allclose(out[dead:, 5], var + 1e6, rtol=1e-12)
        assert np.all(out[:, 6] < 1.0)  # z: the drift variance, not 'unknown'
        assert_allclose(out[:, 3] + drift[:, 2], g[:, 2], rtol=0, atol=1e-15)
        assert np.count_nonzero(drift[:, 2]) > n // 2
        d = driver.latest_diag(lambda d: int(d['samples_published']) == n - lost)
        assert d['gyro_axes'] == 'z' and d['gyro_axes_setting'] == 'auto'
        assert d['gyro_axes_status'] == 'x: no gyro, y: dead, z: gyro'
        assert d['_level'] == 1 and d['_message'].startswith('gyro axis y dead')
        assert int(d['samples_passed_through_y']) == n - dead - lost
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    log = Path(node_log.name).read_text()
    assert 'axis x: rate constant' in log and 'axis y: rate NaN for 100 samples' in log
    # the same samples through fogdc replay: the same numbers
    bag = tmp_path / 'in.mcap'
    st = np.array([conv.s_to_stamp_fields(x) for x in sim.t])
    stamp_ns = st[:, 0] * 10**9 + st[:, 1]
    cov = np.tile(np.diag([var] * 3).ravel(), (n, 1))
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', ImuArrays(
            stamp_ns, np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), sim.gyro, sim.accel,
            np.tile([-1.0] + [0.0] * 8, (n, 1)), cov, frame_id='fog'))
    yaml_path = tmp_path / 'params.yaml'
    yaml_path.write_text('fog_drift_compensator:\n  ros__parameters:\n' + ''.join(
        f'    {k}: {v!r}\n' for k, v in params.items()))
    replay_bag(bag, tmp_path / 'out.mcap', params=load_params(yaml_path))
    b = read_bag(tmp_path / 'out.mcap')
    assert_allclose(b.imu['/imu/data_corrected'].angular_velocity, out[:, 1:4], rtol=0,
                    atol=1e-12)
    assert_allclose(b.vector3['/imu/drift'].xyz, drift, rtol=0, atol=1e-12)
    assert_array_equal = np.testing.assert_array_equal
    assert_array_equal(b.imu['/imu/data_corrected'].stamp_ns, out[:, 0].astype(np.int64))
