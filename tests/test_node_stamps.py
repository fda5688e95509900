"""The node's ``stamp_source``: a driver that leaves ``header.stamp`` at zero.

Replay reads such a bag on its log times (``--stamps auto``, ``tests/test_replay.py``); the
node takes the arrival times of the messages by the same rule
(``inputs.header_stamps_unusable``) over its first ``STAMPS_PEEK`` Imu messages. These tests
drive the node's batch path directly (``_process`` with the arrival times), its outputs and
diagnostics captured instead of published; one test goes through a live ROS graph under
each executor.
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Imu, Temperature  # noqa: E402

from fog_drift_compensator.inputs import header_stamps_unusable  # noqa: E402
from fog_drift_compensator.ros import node as node_module  # noqa: E402
from fog_drift_compensator.ros.node import STAMPS_PEEK  # noqa: E402
from test_node_warnings import _node  # noqa: E402 - the node with its outputs captured

pytestmark = [
    pytest.mark.ros,
    pytest.mark.filterwarnings('ignore:module .sre_(parse|constants). is deprecated'),
]

NS = 1_000_000_000
T0_NS = 1_800_000_000 * NS  # receive times: the system clock of a day in 2027


def _messages(n, stamped, rate_hz=100.0, seed=0):
    """``n`` serialised Imu messages (header stamps at ``rate_hz`` or all zero) and their
    receive times (ns, ``rate_hz`` with 0.2 ms of transport jitter)."""
    rng = np.random.default_rng(seed)
    m = Imu()
    m.header.frame_id = 'imu'
    m.orientation_covariance[0] = -1.0
    m.linear_acceleration.z = 9.81
    step = round(NS / rate_hz)
    out, recv = [], []
    for k in range(n):
        if stamped:
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(T0_NS - NS + k * step, NS)
        w = 1e-6 + 2e-6 * rng.standard_normal(3)
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (float(v) for v in w)
        out.append(serialize_message(m))
        recv.append(T0_NS + k * step + int(rng.integers(0, 200_000)))
    return out, recv


def _feed(node, raws, recv, batch=7):
    for i in range(0, len(raws), batch):
        node._process(list(raws[i : i + batch]), list(recv[i : i + batch]))


def _status(node):
    node._last_input_wall = time.monotonic()
    node._publish_diagnostics()
    (status,) = node.sent[-1].status
    return status, {kv.key: kv.value for kv in status.values}


def _stamp_ns(cdr: bytes, kind=Imu) -> int:
    h = deserialize_message(cdr, kind).header.stamp
    return h.sec * NS + h.nanosec


def test_rule_is_replays():
    """One rule for both drivers: most header stamps not increasing, the arrivals
    increasing."""
    n = 50
    arrivals = np.arange(n) * 10_000_000
    assert header_stamps_unusable(np.zeros(n, np.int64), arrivals) == n - 1
    assert header_stamps_unusable(arrivals + 5, arrivals) is None
    coarse = (arrivals // 40_000_000) * 40_000_000  # a 25 Hz clock on 100 Hz samples
    assert header_stamps_unusable(coarse, arrivals) == 37
    # arrivals that do not increase either (a bag of one burst): keep the header stamps
    assert header_stamps_unusable(np.zeros(n, np.int64), np.zeros(n, np.int64)) is None
    assert header_stamps_unusable([0, 0], [1, 2]) is None


def test_auto_takes_the_receive_times_of_a_driver_that_does_not_stamp(ros_env):
    from diagnostic_msgs.msg import DiagnosticStatus

    raws, recv = _messages(900, stamped=False)
    with _node() as node:
        _feed(node, raws[:600], recv[:600])
        status, values = _status(node)
        # the zero stamps before the decision are held back (no output stamped 1970), and
        # every sample from the deciding one (the STAMPS_PEEK-th) on is published
        assert int(values['events_zero_stamp']) == STAMPS_PEEK - 1
        assert len(node.out) == 600 - (STAMPS_PEEK - 1)
        _feed(node, raws[600:], recv[600:])
        status, values = _status(node)
        assert len(node.out) == len(raws) - (STAMPS_PEEK - 1)
        stamps = [_stamp_ns(c) for c in node.out]
        assert stamps == recv[STAMPS_PEEK - 1 :]  # the outputs carry the receive times
        assert [_stamp_ns(c, node_module.Vector3Stamped) for c in node.drift] == stamps
        assert values['stamps'] == 'receive'
        assert values['stamp_source'] == 'auto'
        assert status.level == DiagnosticStatus.WARN
        assert status.message.startswith(f'header stamps of /imu/data_raw do not increase on '
                                         f'{STAMPS_PEEK - 1} of the first {STAMPS_PEEK} '
                                         'messages (all zero)')
        assert status.message in values['warnings']
        for c in node.out:  # the rest of each message is the input's
            m = deserialize_message(c, Imu)
            assert m.header.frame_id == 'imu' and m.linear_acceleration.z == 9.81
            assert np.isfinite([m.angular_velocity.x, m.angular_velocity.y,
                                m.angular_velocity.z]).all()


def test_auto_keeps_header_stamps_that_increase(ros_env):
    from diagnostic_msgs.msg import DiagnosticStatus

    raws, recv = _messages(600, stamped=True)
    with _node() as node:
        _feed(node, raws, recv)
        status, values = _status(node)
        assert [_stamp_ns(c) for c in node.out] == [_stamp_ns(c) for c in raws]
        assert values['stamps'] == 'header'
        assert status.level == DiagnosticStatus.OK
        assert 'header stamps' not in values['warnings']


def test_header_keeps_zero_stamps_and_says_what_is_refused(ros_env):
    from diagnostic_msgs.msg import DiagnosticStatus

    raws, recv = _messages(600, stamped=False)
    with _node(['-p', 'stamp_source:=header']) as node:
        _feed(node, raws, recv)
        status, values = _status(node)
        assert len(node.out) == 1
        assert values['stamps'] == 'header'
        assert status.level == DiagnosticStatus.WARN
        assert status.message.startswith('input rejected: 599 of 600 samples')


def test_receive_stamps_every_input_and_holds_temperature_by_them(ros_env, monkeypatch):
    """Explicit ``receive``: from the first message, the temperature too (its header stamp
    zero as well), and no WARN: the user chose it."""
    from diagnostic_msgs.msg import DiagnosticStatus

    raws, recv = _messages(400, stamped=False)
    with _node(['-p', 'stamp_source:=receive']) as node:
        temps = []
        for i in range(0, len(raws), 10):  # 10 Hz temperature, received just before
            t = Temperature()
            t.temperature = 30.0 + i / 100.0
            monkeypatch.setattr(node_module.time, 'time_ns', lambda i=i: recv[i] - 1000)
            node._on_temperature(t)  # the system clock at its arrival
            temps.append(t.temperature)
            _feed(node, raws[i : i + 10], recv[i : i + 10], batch=10)
        status, values = _status(node)
        assert [_stamp_ns(c) for c in node.out] == recv
        assert values['stamps'] == 'receive'
        assert status.level == DiagnosticStatus.OK, status.message
        assert not any(w.startswith('temperature input') for w in node._comp.warnings())
        # each sample held the temperature received before it
        assert np.array_equal(node._temp[:10], np.repeat(temps[-1], 10))


def test_stamp_source_is_checked(ros_env):
    from fog_drift_compensator.errors import ConfigError

    with pytest.raises(ConfigError, match="stamp_source='arrival': must be one of"):
        with _node(['-p', 'stamp_source:=arrival']):
            pass


SOURCE = r'''
import sys, time
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
rclpy.init()
node = rclpy.create_node('zero_stamp_driver')
pub = node.create_publisher(Imu, '/imu/data_raw', qos_profile_sensor_data)
out = []
node.create_subscription(Imu, '/imu/data_corrected', out.append, 1000)
deadline = time.monotonic() + 60
while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
m = Imu()  # header.stamp left at zero, as some drivers do
m.header.frame_id = 'imu'
m.orientation_covariance[0] = -1.0
m.linear_acceleration.z = 9.81
for k in range(400):  # 100 Hz
    m.angular_velocity.z = 1e-6 * (k % 3)
    pub.publish(m)
    t_next = time.monotonic() + 0.01
    while time.monotonic() < t_next:
        rclpy.spin_once(node, timeout_sec=max(t_next - time.monotonic(), 0.0))
end = time.monotonic() + 10
while len(out) < 301 and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
stamps = [o.header.stamp.sec + o.header.stamp.nanosec * 1e-9 for o in out]
print(len(out), min(stamps, default=0), max(stamps, default=0), time.time(), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


@pytest.mark.parametrize('executor', node_module.EXECUTORS)
def test_live_zero_stamp_driver_is_compensated_on_receive_times(ros_env, tmp_path, executor):
    """Through DDS, under either executor: a publisher whose stamps are zero gets its
    samples compensated and stamped with the times the node received them (the system
    clock)."""
    from test_ros_node import NODE_EXE, stop_node

    log = open(tmp_path / 'node.log', 'w')  # noqa: SIM115 - closed below
    proc = subprocess.Popen([str(NODE_EXE), '--executor', executor], env=ros_env, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)
    try:
        done = subprocess.run([sys.executable, '-c', SOURCE], env=ros_env, text=True,
                              capture_output=True, timeout=120)
        assert done.returncode == 0, done.stderr
        n, first, last, now = (float(v) for v in done.stdout.split())
        # those from the STAMPS_PEEK-th on, 301 of 400 (a best-effort stream may lose a few
        # on a loaded machine); with the header stamps: 1
        assert n >= 250
        assert 0 < now - first < 120 and 0 <= now - last < 120  # stamped by the system clock
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        log.close()
        sys.stderr.write((tmp_path / 'node.log').read_text()[-4000:])
