"""Faults and bad input on the live node: parameters, files, a dying publisher, bursts.

Every test starts ``fog-drift-node`` as a real process on its own ``ROS_DOMAIN_ID`` with
discovery on loopback only (``ros_env``) and drives it with the graph driver of
``tests/test_ros_node.py`` (publisher, subscribers, service clients in this process); the
dying publisher and the slow subscriber are further processes. What is already covered
there is not repeated here (five refused parameter values, a garbage state file, kill -9
during saves); here:

- every declared parameter set out of its range (both ends), to a wrong choice or type, or
  written while read-only, through ``rcl_interfaces/srv/SetParameters``: refused with a
  reason, the values unchanged, the node still running and publishing every sample;
- a parameter file with unknown keys: the node starts and names them in its log;
- a truncated state file and a foreign one (another network layout; someone else's npz):
  reported in ``/diagnostics`` (``state_file_load: ignored: ...``), the node runs;
- the publisher killed (SIGKILL) and restarted: ``/diagnostics`` goes STALE during the
  silence, the gap is counted (``events_gap``), output resumes;
- a burst of 10 000 messages from a reliable publisher into the node's sensor-data
  (best-effort, depth ``imu_queue_depth``) input: what arrives is counted and printed, the
  node stays up and then answers a paced stream completely;
- a slow subscriber on the output: the fast one still receives every sample.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from fog_drift_compensator.ros import params as P  # noqa: E402
from test_ros_node import (  # noqa: E402  (tests/ is on sys.path under pytest)
    FS_HZ,
    NODE_EXE,
    Driver,
    simulate_fog,
    start_node,
    stop_node,
)

pytestmark = [
    pytest.mark.ros,
    pytest.mark.filterwarnings('ignore:module .sre_(parse|constants). is deprecated'),
]

#: (name, value) pairs tests/test_ros_node.py already sends; not repeated.
ALREADY_TESTED = {
    ('training_mode', repr('sometimes')),
    ('forgetting_factor', repr(1.5)),
    ('window_size', repr(1024)),
    ('gain_limit', repr('large')),
}
SKIP_NAMES = {'mounting'}  # quaternion checks: tests/test_ros_node.py


def bad_values() -> list[tuple[str, object, str]]:
    """(name, refused value, why) for every declared parameter, from its spec."""
    out = []
    for name, spec in P.all_specs().items():
        if name in SKIP_NAMES:
            continue
        cases = []
        if not spec.runtime:
            d = P.default_value(spec)
            cases.append((d if d not in (None, []) else 'x', 'read-only'))
        if spec.type in ('double', 'integer'):
            cast = float if spec.type == 'double' else int
            if spec.max is not None:
                hi = cast(spec.max * 2 + 1) if spec.max > 0 else cast(spec.max + 1)
                cases.append((hi, 'above max'))
            if spec.min is not None:
                lo = cast(spec.min - 1) if spec.type == 'integer' else (
                    cast(spec.min / 2 if spec.min > 0 else spec.min - 1))
                cases.append((lo, 'below min'))
            cases.append(('fast', 'wrong type'))
        elif spec.type == 'bool':
            cases.append(('yes', 'wrong type'))
        elif spec.type == 'string':
            if spec.choices:
                cases.append(('bogus_choice', 'not a choice'))
            cases.append((3.5, 'wrong type'))
        elif spec.type.endswith('_array'):
            if spec.choices:
                cases.append((['bogus_choice'], 'not a choice'))
            cases.append(('scalar', 'wrong type'))
        for value, why in cases:
            if (name, repr(value)) not in ALREADY_TESTED:
                out.append((name, value, why))
    return out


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
    sys.stderr.write(path.read_text()[-3000:])


def _kill(proc):
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()


def test_every_parameter_out_of_range_is_refused(ros_env, driver, node_log, rng,
                                                 record_property):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    cases = bad_values()
    names = sorted({n for n, _, _ in cases})
    proc = start_node(ros_env, 'save_period_s:=0.0', log=node_log)
    try:
        driver.wait_connected()
        sim = simulate_fog(rng, duration_s=1.0)
        driver.stream(sim)
        before = {n: driver.get_params(n) for n in names}
        client = driver.node.create_client(SetParameters, '/fog_drift_compensator/set_parameters')
        assert client.wait_for_service(timeout_sec=10.0)
        accepted = []
        for name, value, why in cases:
            req = SetParameters.Request()
            try:
                msg = Parameter(name, value=value).to_parameter_msg()
            except TypeError:
                continue  # rclpy cannot even express it
            req.parameters = [msg]
            future = client.call_async(req)
            deadline = time.monotonic() + 10.0
            while not future.done():
                assert time.monotonic() < deadline, f'{name}: no answer'
                time.sleep(0.002)
            (r,) = future.result().results
            if r.successful or not r.reason:
                accepted.append((name, value, why, r.reason))
        driver.node.destroy_client(client)
        assert not accepted, f'accepted or refused without a reason: {accepted}'
        for n in names:
            a, b = before[n], driver.get_params(n)
            same = (a == b) or (a and isinstance(a[0], float) and math.isnan(a[0])
                                and math.isnan(b[0]))
            assert same, f'{n} changed from {a!r} to {b!r}'
        # still running and publishing every sample
        sim2 = simulate_fog(rng, duration_s=1.0, t0_s=sim.t[-1] + 1.0 / FS_HZ)
        n0 = len(driver.out)
        driver.stream(sim2)
        assert len(driver.out) - n0 == len(sim2.t)
        assert proc.poll() is None
        print(f'{len(cases)} refused parameter values over {len(names)} parameters')
        record_property('cases_tried', len(cases))
        assert stop_node(proc) == 0
    finally:
        _kill(proc)


def test_params_file_with_unknown_keys_is_warned(ros_env, driver, node_log, tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text(
        'fog_drift_compensator:\n  ros__parameters:\n'
        '    forgetting_factor: 0.9999\n    windw_size: 128\n    not_a_parameter: 1\n'
    )
    proc = subprocess.Popen(
        [str(NODE_EXE), '--ros-args', '--params-file', str(params),
         '-p', 'save_period_s:=0.0'],
        env=ros_env, stdout=node_log, stderr=subprocess.STDOUT, start_new_session=True,
    )
    try:
        driver.wait_connected()
        assert driver.get_params('forgetting_factor') == [0.9999]  # the known key applied
        assert stop_node(proc) == 0
    finally:
        _kill(proc)
    node_log.flush()
    log = (tmp_path / 'node.log').read_text()
    warn = [ln for ln in log.splitlines() if 'WARN' in ln or 'warning' in ln.lower()]
    assert any('windw_size' in ln and 'not_a_parameter' in ln for ln in warn), log[-2000:]


def test_params_file_keyed_for_another_node_name_is_warned(ros_env, node_log, tmp_path):
    """The shipped file is keyed `fog_drift_compensator:` (the node at the root): in a
    namespace rcl applies none of it, and the node said nothing (docs/ros.md runs two
    FOGs in /left and /right). Now the node warns at start with the key to use."""
    import time

    params = tmp_path / 'params.yaml'
    params.write_text('fog_drift_compensator:\n  ros__parameters:\n'
                      '    forgetting_factor: 0.9999\n    training_mode: never\n')
    proc = subprocess.Popen(
        [str(NODE_EXE), '--ros-args', '--params-file', str(params), '-r', '__ns:=/left',
         '-p', 'save_period_s:=0.0'],
        env=ros_env, stdout=node_log, stderr=subprocess.STDOUT, start_new_session=True,
    )
    log_path = tmp_path / 'node.log'
    try:
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline and 'is not this node' not in log_path.read_text():
            assert proc.poll() is None, log_path.read_text()[-2000:]
            time.sleep(0.2)
        assert stop_node(proc) == 0
    finally:
        _kill(proc)
    node_log.flush()
    warn = [ln for ln in log_path.read_text().splitlines() if 'is not this node' in ln]
    assert len(warn) == 1, log_path.read_text()[-2000:]
    assert "'fog_drift_compensator'" in warn[0] and '/left/fog_drift_compensator' in warn[0]
    assert '2 value(s) are not applied' in warn[0]


def test_unmatched_params_sections_follow_rcls_keys(tmp_path):
    from fog_drift_compensator.node_params import unmatched_params_sections

    def check(text, fqn):
        f = tmp_path / 'p.yaml'
        f.write_text(text)
        return unmatched_params_sections(['n', '--ros-args', '--params-file', str(f)], fqn)

    body = '  ros__parameters:\n    forgetting_factor: 0.9999\n'
    assert check('fog_drift_compensator:\n' + body, '/fog_drift_compensator') == []
    assert len(check('fog_drift_compensator:\n' + body, '/left/fog_drift_compensator')) == 1
    assert check('/**:\n' + body, '/left/fog_drift_compensator') == []
    assert check('/left/fog_drift_compensator:\n' + body, '/left/fog_drift_compensator') == []
    # a file for both sides in two namespaces: the other side's section is not a mistake
    both = '/left/fog_drift_compensator:\n' + body + '/right/fog_drift_compensator:\n' + body
    assert check(both, '/left/fog_drift_compensator') == []
    # a renamed node (-r __node:=fog2) is told too
    assert len(check('fog_drift_compensator:\n' + body, '/fog2')) == 1
    assert check('other_node:\n' + body, '/left/fog_drift_compensator') == []


def _state_files(tmp_path):
    from fog_drift_compensator.compensator import Compensator
    from fog_drift_compensator.config import CompensatorConfig

    good = tmp_path / 'valid.npz'
    Compensator(CompensatorConfig()).save_state(good)
    raw = good.read_bytes()
    truncated = tmp_path / 'truncated.npz'
    truncated.write_bytes(raw[: len(raw) // 2])
    other = tmp_path / 'other_layout.npz'
    Compensator(CompensatorConfig().replace(hidden_neurons=4)).save_state(other)
    foreign = tmp_path / 'foreign.npz'
    np.savez(foreign, weights=np.ones(7), version='someone else')
    return {'truncated': truncated, 'other_layout': other, 'foreign_npz': foreign}


@pytest.mark.parametrize('kind', ['truncated', 'other_layout', 'foreign_npz'])
def test_corrupt_or_foreign_state_file_is_reported_and_ignored(
        ros_env, driver, node_log, tmp_path, rng, kind):
    state = _state_files(tmp_path)[kind]
    content = state.read_bytes()
    proc = start_node(ros_env, f'state_file:={state}', 'save_period_s:=0.0', log=node_log)
    try:
        driver.wait_connected()
        d = driver.latest_diag()
        assert d['state_file_load'].startswith('ignored'), d['state_file_load']
        assert int(d['events_state_file_errors']) == 1
        sim = simulate_fog(rng, duration_s=1.0)
        driver.stream(sim)
        assert len(driver.out) == len(sim.t)
        assert state.read_bytes() == content  # not overwritten while running
        stop_node(proc, signal.SIGKILL)
    finally:
        _kill(proc)
    node_log.flush()
    assert 'ignored' in (tmp_path / 'node.log').read_text()


PUBLISHER_SOURCE = r"""
import random, sys, time
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
rate = float(sys.argv[1])
rclpy.init()
node = rclpy.create_node('dying_publisher')
pub = node.create_publisher(Imu, '/imu/data_raw', qos_profile_sensor_data)
m = Imu()
m.header.frame_id = 'fog'
m.orientation_covariance[0] = -1.0
m.linear_acceleration.z = 9.80665
while pub.get_subscription_count() == 0:
    time.sleep(0.01)
print('ready', flush=True)
t0 = time.monotonic()
k = 0
while True:
    delay = t0 + k / rate - time.monotonic()
    if delay > 0:
        time.sleep(delay)
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
    av = m.angular_velocity  # noise: a constant rate would be rejected as a frozen sensor
    av.x, av.y, av.z = (random.gauss(1e-4, 1.5e-4) for _ in range(3))
    pub.publish(m)
    k += 1
"""


def _start_publisher(env, rate_hz=200.0):
    p = subprocess.Popen([sys.executable, '-c', PUBLISHER_SOURCE, str(rate_hz)], env=env,
                         stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert p.stdout.readline().strip() == 'ready'
    return p


def test_publisher_dies_and_comes_back(ros_env, driver, node_log):
    proc = start_node(ros_env, 'save_period_s:=0.0', log=node_log)
    pub = None
    try:
        driver.wait_for(lambda: bool(driver.diag), 30.0, 'node diagnostics')
        pub = _start_publisher(ros_env)
        driver.wait_for(lambda: len(driver.out) > 400, 30.0, 'first outputs')
        d = driver.latest_diag(lambda d: d['_level'] == 0)
        gaps0 = int(d['events_gap'])
        _kill(pub)  # SIGKILL: no goodbye
        n_dead = len(driver.out)
        stale = driver.latest_diag(lambda d: d['_level'] == 3, timeout_s=10.0)
        assert 'no input' in stale['_message']
        time.sleep(1.0)
        assert len(driver.out) - n_dead < 50  # nothing but in-flight samples after the kill
        pub = _start_publisher(ros_env)
        driver.wait_for(lambda: len(driver.out) > n_dead + 400, 30.0, 'outputs after restart')
        d = driver.latest_diag(lambda d: d['_level'] == 0, timeout_s=10.0)
        assert int(d['events_gap']) >= gaps0 + 1
        with driver.cond:
            out = np.array([o[:4] for o in driver.out], dtype=float)
        assert np.isfinite(out[:, 1:]).all()
        assert np.all(np.diff(out[:, 0]) > 0)
        assert proc.poll() is None
        print(f'gap events before {gaps0}, after {d["events_gap"]}; '
              f'{len(driver.out)} outputs in all')
        assert stop_node(proc) == 0
    finally:
        if pub is not None:
            _kill(pub)
        _kill(proc)


def test_burst_of_10000_messages(ros_env, driver, node_log, rng, record_property):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    n_burst = 10_000
    proc = start_node(ros_env, 'save_period_s:=0.0', log=node_log)
    try:
        pub = driver.node.create_publisher(
            driver.Imu, '/imu/data_raw', QoSProfile(depth=n_burst,
                                                    reliability=ReliabilityPolicy.RELIABLE))
        driver.wait_connected()
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        sim = simulate_fog(rng, duration_s=n_burst / FS_HZ)
        m = driver.msg
        t_start = time.monotonic()
        for k in range(n_burst):
            sec, nsec = divmod(int(round(sim.t[k] * 1e9)), 1_000_000_000)
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = sim.gyro[k]
            m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = (
                sim.accel[k])
            pub.publish(m)
        burst_s = time.monotonic() - t_start
        # settle: two diagnostics in a row with the same count
        last = None
        for _ in range(30):
            d = driver.latest_diag()
            if last is not None and d['samples_received'] == last['samples_received']:
                break
            last = d
        n_prev = n_prev_drift = -1
        while len(driver.out) != n_prev or len(driver.drift) != n_prev_drift:  # driver backlog
            n_prev, n_prev_drift = len(driver.out), len(driver.drift)
            time.sleep(1.0)
        received = int(d['samples_received'])
        published = int(d['samples_published'])
        got = len(driver.out)
        print(f'burst: {n_burst} sent in {burst_s:.2f} s, node received {received}, '
              f'published {published}, test subscriber received {got}, '
              f'largest batch {d["largest_batch"]}')
        record_property('burst_sent', n_burst)
        record_property('burst_node_received', received)
        record_property('burst_subscriber_received', got)
        assert 0 < received <= n_burst
        assert published <= received
        assert got <= published
        with driver.cond:
            out = np.array([o[:4] for o in driver.out], dtype=float)
        assert np.isfinite(out[:, 1:]).all()
        assert np.all(np.diff(out[:, 0]) > 0)
        # recovered: a paced stream afterwards comes back complete (outputs and drift were
        # lost independently in the burst: restart the driver's bookkeeping)
        with driver.cond:
            driver.out.clear()
            driver.drift.clear()
        after = simulate_fog(rng, duration_s=1.0, t0_s=sim.t[-1] + 1.0 / FS_HZ)
        driver.stream(after)
        assert len(driver.out) == len(after.t)
        assert proc.poll() is None
        assert stop_node(proc) == 0
    finally:
        _kill(proc)


SLOW_SUBSCRIBER_SOURCE = r"""
import signal, sys, time
import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import Imu
delay_s = float(sys.argv[1])
n = [0]
def on_out(m):
    n[0] += 1
    time.sleep(delay_s)
rclpy.init()
node = rclpy.create_node('slow_subscriber')
sub = node.create_subscription(Imu, '/imu/data_corrected', on_out, 10)
# 'ready' once the node's publisher is matched (endpoint matching, not only the graph:
# a subscriber seen in the graph can still be unmatched when a short stream ends)
deadline = time.monotonic() + 30.0
while sub.get_publisher_count() < 1 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
print('ready' if sub.get_publisher_count() >= 1 else 'not matched', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    print(n[0], flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
"""


def test_slow_subscriber_does_not_hold_up_the_others(ros_env, driver, node_log, rng):
    proc = start_node(ros_env, 'save_period_s:=0.0', log=node_log)
    slow = subprocess.Popen([sys.executable, '-c', SLOW_SUBSCRIBER_SOURCE, '0.02'],
                            env=ros_env, stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        assert slow.stdout.readline().strip() == 'ready'
        driver.wait_connected()
        deadline = time.monotonic() + 10.0
        while driver.node.count_subscribers('/imu/data_corrected') < 2:
            assert time.monotonic() < deadline, 'slow subscriber not matched'
            time.sleep(0.05)
        sim = simulate_fog(rng, duration_s=3.0)
        driver.stream(sim)
        assert len(driver.out) == len(sim.t)  # the fast subscriber got every sample
        d = driver.latest_diag(lambda d: int(d['samples_published']) == len(sim.t))
        assert int(d['samples_received']) == len(sim.t)
        slow.send_signal(signal.SIGINT)
        n_slow = int(slow.communicate(timeout=20)[0].split()[-1])
        print(f'slow subscriber (20 ms per message) received {n_slow} of {len(sim.t)}')
        assert 0 < n_slow <= len(sim.t)
        assert proc.poll() is None
        assert stop_node(proc) == 0
    finally:
        _kill(slow)
        _kill(proc)
