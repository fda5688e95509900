"""The node's /diagnostics goes WARN with the reason fogdc replay prints (issue 15, item 2)."""

from __future__ import annotations

import math
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.context import Context  # noqa: E402

from fog_drift_compensator.ros.node import FogDriftCompensatorNode  # noqa: E402

pytestmark = [
    pytest.mark.ros,
    pytest.mark.filterwarnings('ignore:module .sre_(parse|constants). is deprecated'),
]

YAML = Path(__file__).resolve().parents[1] / 'config' / 'fog_drift_compensator.yaml'


@contextmanager
def _node(args=()):
    """A node on the shipped parameter file plus ``args``; its diagnostics, outputs and
    drift captured in the lists ``node.sent``, ``node.out`` and ``node.drift`` instead of
    published."""
    ctx = Context()
    rclpy.init(args=['test', '--ros-args', '--params-file', str(YAML), *args], context=ctx)
    try:
        node = FogDriftCompensatorNode(context=ctx)
        try:
            node.sent, node.out, node.drift = [], [], []
            node._diag_pub.publish = node.sent.append
            node._pub.publish = node.out.append
            node._drift_pub.publish = node.drift.append
            yield node
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _diagnostics(ros_env, args, feed):
    with _node(args) as node:
        feed(node._comp)
        node._last_input_wall = time.monotonic()  # input is live (not STALE)
        node._publish_diagnostics()
        (status,) = node.sent[0].status
        return status, node._comp.warnings()


#: identity orientations (sensor frame = ENU): the Earth rate is known with the latitude
_LEVEL = np.tile([0.0, 0.0, 0.0, 1.0], (6000, 1))


def _turning(comp, n=6000):
    rng = np.random.default_rng(5)
    t = np.arange(n) / 100.0
    gyro = 1e-4 * rng.standard_normal((n, 3))
    gyro[:, 2] += 0.2 * np.sin(2 * np.pi * 0.3 * t)
    accel = np.tile([0.0, 0.0, 9.81], (n, 1))
    comp.process(t, gyro, accel_mps2=accel, orientation_xyzw=_LEVEL[:n])


def _still(comp, n=6000):
    rng = np.random.default_rng(6)
    t = np.arange(n) / 100.0
    comp.process(t, 1e-5 + 1e-4 * rng.standard_normal((n, 3)),
                 accel_mps2=np.tile([0.0, 0.0, 9.81], (n, 1)), orientation_xyzw=_LEVEL[:n])


def test_never_stationary_is_warn_with_the_replay_reason(ros_env):
    from diagnostic_msgs.msg import DiagnosticStatus

    status, warnings = _diagnostics(
        ros_env, ['-p', 'sensor_grade:=fog', '-p', 'latitude_deg:=45.0'], _turning)
    assert status.level == DiagnosticStatus.WARN
    assert status.message == warnings[0]
    assert status.message.startswith('no training: never stationary')
    values = {kv.key: kv.value for kv in status.values}
    assert warnings[0] in values['warnings']


def _zero_stamps(comp, n=3000):
    rng = np.random.default_rng(7)
    comp.process(np.zeros(n), 1e-4 * rng.standard_normal((n, 3)),
                 accel_mps2=np.tile([0.0, 0.0, 9.81], (n, 1)))


def test_most_input_rejected_is_warn_with_the_reason(ros_env):
    """Header stamps all zero (a driver that never sets them): every sample after the first
    is refused as non-increasing; the status says so with the share and the reason (before
    any training warning, which a stream of refused samples never reaches)."""
    from diagnostic_msgs.msg import DiagnosticStatus

    status, warnings = _diagnostics(ros_env, ['-p', 'latitude_deg:=45.0'], _zero_stamps)
    assert status.level == DiagnosticStatus.WARN
    assert status.message.startswith('input rejected: 2999 of 3000 samples in the last ')
    assert 'header stamps zero or repeated' in status.message
    assert any(w.startswith('input rejected: 2999 of 3000 samples (') for w in warnings)


def _stale_temperature(comp, n=6000):
    rng = np.random.default_rng(8)
    t = np.arange(n) / 100.0
    comp.process(t, 1e-5 + 1e-4 * rng.standard_normal((n, 3)),
                 accel_mps2=np.tile([0.0, 0.0, 9.81], (n, 1)),
                 temperature_degC=np.full(n, np.nan), orientation_xyzw=_LEVEL[:n])


@pytest.mark.parametrize('received', [0, 12])
def test_stale_temperature_is_warn_only_when_temperature_arrives(ros_env, received):
    """Temperature messages that never fit the Imu stamps (another clock) make the status
    WARN with the core's line; with no temperature message at all (a sensor without one)
    the line is only listed, the status stays OK."""
    from diagnostic_msgs.msg import DiagnosticStatus

    with _node(['-p', 'latitude_deg:=45.0']) as node:
        _stale_temperature(node._comp)
        node._temp_received = received
        node._last_input_wall = time.monotonic()
        node._publish_diagnostics()
        (status,) = node.sent[0].status
    values = {kv.key: kv.value for kv in status.values}
    assert 'temperature input: NaN (missing or stale) on 6000 of 6000' in values['warnings']
    if received:
        assert status.level == DiagnosticStatus.WARN
        assert status.message.startswith('temperature input: NaN')
    else:
        assert status.level == DiagnosticStatus.OK


def test_trained_with_latitude_is_ok(ros_env):
    from diagnostic_msgs.msg import DiagnosticStatus

    status, warnings = _diagnostics(ros_env, ['-p', 'latitude_deg:=45.0'], _still)
    assert warnings == []
    assert status.level == DiagnosticStatus.OK


_NO_NEW_KERNELS = r'''
import json, sys, time
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu
from fog_drift_compensator import aiding, compensator, gyro_axes, inputs
from fog_drift_compensator.denoise import streaming
from fog_drift_compensator.jit import loaded_signatures
from fog_drift_compensator.ros.node import FogDriftCompensatorNode

def signatures():
    return loaded_signatures(aiding, compensator, gyro_axes, inputs, streaming)

ctx = Context()
rclpy.init(args=['test', '--ros-args', '--params-file', sys.argv[1]], context=ctx)
node = FogDriftCompensatorNode(context=ctx)
node._pub.publish = lambda m: None
if node._drift_pub is not None:
    node._drift_pub.publish = lambda m: None
before = signatures()
rng = np.random.default_rng(3)
m = Imu()
m.header.frame_id = 'imu'
m.linear_acceleration.z = 9.81
t0 = 1_800_000_000 * 10**9
k = 0
def raw(with_quat):
    global k
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(t0 + k * 1_000_000, 1_000_000_000)
    w = 1e-4 * rng.standard_normal(3)
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = w
    m.orientation_covariance[0] = 0.0 if with_quat else -1.0
    m.orientation.w = 1.0
    k += 1
    return serialize_message(m)
slow = []
def feed(batch):
    a = time.perf_counter()
    node._process(batch)
    slow.append(time.perf_counter() - a)
for i in range(3 * node._cfg.window_size):  # one per call, past several hop ends
    feed([raw(i % 7 == 0)])
for size in (2, 5, node._max_batch):
    for with_quat in (False, True):
        feed([raw(with_quat) for _ in range(size)])
# a gyro-only driver: acceleration marked absent (REP 145), NaN there
m.linear_acceleration_covariance[0] = -1.0
m.linear_acceleration.x = m.linear_acceleration.y = m.linear_acceleration.z = float('nan')
for size in (1, 1, 1, 5, node._max_batch):
    feed([raw(False) for _ in range(size)])
after = signatures()
new = {name: sorted(s - before.get(name, set())) for name, s in after.items()
       if s - before.get(name, set())}
node.destroy_node()
rclpy.try_shutdown(context=ctx)
print(json.dumps({'new': new, 'calls': len(slow)}))
'''


def test_live_path_loads_no_kernel_after_the_warm_up(ros_env):
    """The warm-up covers every compiled call the live stream makes (one sample per call
    past hop ends, batches, with and without an orientation): no kernel is built or
    loaded from numba's cache in the stream, where each costs 20-40 ms of latency. Run in
    a fresh interpreter, so that kernels loaded by other tests cannot hide a miss."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, '-c', _NO_NEW_KERNELS, str(YAML)], env=ros_env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res['calls'] > 100
    assert res['new'] == {}


def test_state_file_in_a_missing_directory_is_said_at_start(ros_env, tmp_path):
    """A ``state_file`` whose directory does not exist is reported when the node starts
    (a warning and the ``state_file_save`` diagnostics value), not only at the first save
    minutes later; the node still runs."""
    missing = tmp_path / 'no_such_dir' / 'state.npz'
    status, _ = _diagnostics(ros_env, ['-p', f'state_file:={missing}'], lambda comp: None)
    values = {kv.key: kv.value for kv in status.values}
    assert values['state_file_save'].startswith('will fail: directory')
    assert str(missing.parent) in values['state_file_save']
    ok, _ = _diagnostics(ros_env, ['-p', f'state_file:={tmp_path / "state.npz"}'],
                         lambda comp: None)
    assert {kv.key: kv.value for kv in ok.values}['state_file_save'] == 'not saved yet'


def test_configuration_faults_logged_once(ros_env):
    """A latitude without orientation (the core's 'Earth rate:' line) goes to the log once,
    not at every diagnostics period; /diagnostics keeps it in every status."""
    logged = []

    class _Log:
        def warning(self, msg):
            logged.append(msg)

        def info(self, msg):
            pass

    with _node(['-p', 'latitude_deg:=45.0']) as node:
        rng = np.random.default_rng(9)
        n = 3000
        node._comp.process(np.arange(n) / 100.0, 1e-4 * rng.standard_normal((n, 3)),
                           accel_mps2=np.tile([0.0, 0.0, 9.81], (n, 1)))
        node._last_input_wall = time.monotonic()
        node.get_logger = lambda: _Log()
        for _ in range(3):
            node._publish_diagnostics()
        sent = node.sent
    assert [m[:11] for m in logged] == ['Earth rate:']
    for arr in sent:
        values = {kv.key: kv.value for kv in arr.status[0].values}
        assert 'Earth rate: latitude_deg is set' in values['warnings']


def test_a_state_file_that_cannot_be_loaded_is_kept_aside(ros_env, tmp_path):
    """A state file of another model structure (or corrupt) is ignored at start and moved to
    ``<file>.rejected`` by the first save, not overwritten: the trained model it holds was
    lost at the shutdown save before."""
    from fog_drift_compensator.compensator import Compensator, CompensatorConfig
    from fog_drift_compensator.ros.node import REJECTED_SUFFIX

    path = tmp_path / 'state.npz'
    Compensator(CompensatorConfig(hidden_neurons=4)).save_state(path)
    original = path.read_bytes()
    with _node(['-p', f'state_file:={path}']) as node:  # the shipped file: 6 wavelons
        assert node._load_status.startswith('ignored:')
        assert path.read_bytes() == original  # untouched until a save
        ok, message = node.save_state()
        assert ok, message
    kept = tmp_path / ('state.npz' + REJECTED_SUFFIX)
    assert kept.read_bytes() == original
    assert path.exists() and path.read_bytes() != original
    fresh = Compensator(CompensatorConfig())  # the new file is the node's own structure
    fresh.load_state(path)


def test_gyro_only_driver_acceleration_marked_absent_is_compensated(ros_env, rng):
    """A gyro-only FOG driver marks the acceleration absent (REP 145:
    linear_acceleration_covariance[0] = -1) and leaves NaN there: every sample is
    published, with a finite rate (all were refused as non-finite before)."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Imu

    m = Imu()
    m.header.frame_id = 'fog'
    m.orientation_covariance[0] = -1.0
    m.linear_acceleration_covariance[0] = -1.0
    m.linear_acceleration.x = m.linear_acceleration.y = m.linear_acceleration.z = math.nan
    raws = []
    for k in range(3000):
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(10**18 + k * 10**7, 10**9)
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = (
            float(v) for v in 1e-6 + 1e-6 * rng.standard_normal(3))
        raws.append(serialize_message(m))
    with _node([]) as node:
        out = []
        node._pub.publish = out.append
        for i in range(0, len(raws), 10):
            node._process(raws[i:i + 10])
        assert len(out) == len(raws)
        assert node._comp.stats['rejected'].get('non_finite', 0) == 0
        rates = np.array([[o.angular_velocity.x, o.angular_velocity.y, o.angular_velocity.z]
                          for o in (deserialize_message(c, Imu) for c in out)])
        assert np.all(np.isfinite(rates))
