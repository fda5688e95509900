"""``fog-drift-node --executor events|single``: the node corrects a live stream under either
rclpy executor and stops cleanly on Ctrl-C."""

from __future__ import annotations

import signal
import subprocess

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fog_drift_compensator.ros.node import DEFAULT_EXECUTOR, EXECUTORS, _parse_cli
from test_ros_node import NODE_EXE, SRE, Driver, _outputs, simulate_fog, stop_node


def test_executor_option_parsed():
    assert _parse_cli([]).executor == DEFAULT_EXECUTOR == 'events'
    assert _parse_cli(['--executor', 'events']).executor == 'events'
    assert set(EXECUTORS) == {'events', 'single'}
    with pytest.raises(SystemExit):
        _parse_cli(['--executor', 'multi'])


@pytest.mark.ros
@SRE
@pytest.mark.parametrize('executor', EXECUTORS)
def test_node_under_each_executor(ros_env, rng, tmp_path, executor):
    sim = simulate_fog(rng, duration_s=6.0)
    log = open(tmp_path / 'node.log', 'w')  # noqa: SIM115 - closed below
    proc = subprocess.Popen(
        [str(NODE_EXE), '--executor', executor, '--ros-args', '-p', 'save_period_s:=0.0',
         '-p', 'training_mode:=always'],
        env=ros_env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    driver = Driver()
    try:
        driver.wait_connected()
        driver.stream(sim)
        out = _outputs(driver)
        drift = np.array([d[1:] for d in driver.drift])
        assert out.shape[0] == len(sim.t)  # every sample corrected
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(drift))
        assert_allclose(out[:, 1:4] + drift, sim.gyro, rtol=0, atol=1e-15)
        assert driver.latest_diag()['_level'] in (0, 1)
        assert stop_node(proc, signal.SIGINT) == 0
    finally:
        driver.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
