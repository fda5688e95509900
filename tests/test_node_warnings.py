"""The node's /diagnostics goes WARN with the reason fogdc replay prints (issue 15, item 2)."""

from __future__ import annotations

import time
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


def _diagnostics(ros_env, args, feed):
    ctx = Context()
    rclpy.init(args=['test', '--ros-args', '--params-file', str(YAML), *args], context=ctx)
    try:
        node = FogDriftCompensatorNode(context=ctx)
        try:
            feed(node._comp)
            node._last_input_wall = time.monotonic()  # input is live (not STALE)
            sent = []
            node._diag_pub.publish = sent.append
            node._publish_diagnostics()
            (status,) = sent[0].status
            return status, node._comp.warnings()
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _turning(comp, n=6000):
    rng = np.random.default_rng(5)
    t = np.arange(n) / 100.0
    gyro = 1e-4 * rng.standard_normal((n, 3))
    gyro[:, 2] += 0.2 * np.sin(2 * np.pi * 0.3 * t)
    accel = np.tile([0.0, 0.0, 9.81], (n, 1))
    comp.process(t, gyro, accel_mps2=accel)


def _still(comp, n=6000):
    rng = np.random.default_rng(6)
    t = np.arange(n) / 100.0
    comp.process(t, 1e-5 + 1e-4 * rng.standard_normal((n, 3)),
                 accel_mps2=np.tile([0.0, 0.0, 9.81], (n, 1)))


def test_never_stationary_is_warn_with_the_replay_reason(ros_env):
    from diagnostic_msgs.msg import DiagnosticStatus

    status, warnings = _diagnostics(
        ros_env, ['-p', 'sensor_grade:=fog', '-p', 'latitude_deg:=45.0'], _turning)
    assert status.level == DiagnosticStatus.WARN
    assert status.message == warnings[0]
    assert status.message.startswith('no training: never stationary')
    values = {kv.key: kv.value for kv in status.values}
    assert warnings[0] in values['warnings']


def test_trained_with_latitude_is_ok(ros_env):
    from diagnostic_msgs.msg import DiagnosticStatus

    status, warnings = _diagnostics(ros_env, ['-p', 'latitude_deg:=45.0'], _still)
    assert warnings == []
    assert status.level == DiagnosticStatus.OK
