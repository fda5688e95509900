"""The managed (lifecycle) node: ``python -m fog_drift_compensator.ros.lifecycle_node``
(also ``fog-drift-node --lifecycle``), ordered through the standard ``change_state`` /
``get_state`` services (issue 13, item 3).

The node runs as a real process on its own domain (``ros_env``); the driver of
tests/test_ros_node.py publishes a simulated FOG and reads the outputs.
"""

from __future__ import annotations

import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from test_ros_node import SRE, Driver, simulate_fog, stop_node

NODE = '/fog_drift_compensator'


@pytest.fixture
def driver(ros_env):
    d = Driver()
    yield d
    d.close()


def _start(env, *params, log=None):
    args = [sys.executable, '-m', 'fog_drift_compensator.ros.lifecycle_node', '--ros-args']
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(args, env=env, stdout=log or subprocess.DEVNULL,
                            stderr=subprocess.STDOUT, start_new_session=True)


def _state(driver) -> str:
    from lifecycle_msgs.srv import GetState

    # generous: the first call waits for the process to import and start (a loaded machine)
    return driver.call(GetState, f'{NODE}/get_state', GetState.Request(),
                       timeout_s=90.0).current_state.label


def _change(driver, transition_id, label='') -> bool:
    from lifecycle_msgs.srv import ChangeState

    req = ChangeState.Request()
    req.transition.id = transition_id
    req.transition.label = label
    return driver.call(ChangeState, f'{NODE}/change_state', req, timeout_s=60.0).success


@pytest.mark.ros
@SRE
def test_lifecycle_configure_activate_deactivate_shutdown(ros_env, driver, tmp_path, rng):
    from lifecycle_msgs.msg import Transition

    state = tmp_path / 'state.bin'
    log = open(tmp_path / 'node.log', 'w')  # noqa: SIM115 - closed in finally
    proc = _start(ros_env, f'state_file:={state}', 'save_period_s:=0.0', log=log)
    try:
        assert _state(driver) == 'unconfigured'
        assert driver.pub.get_subscription_count() == 0
        # configure: parameters read, no topics yet
        assert _change(driver, Transition.TRANSITION_CONFIGURE)
        assert _state(driver) == 'inactive'
        assert driver.get_params('state_file') == [str(state)]
        time.sleep(1.5)
        assert driver.pub.get_subscription_count() == 0 and not driver.diag
        # activate: subscriptions, publishers and diagnostics live
        assert _change(driver, Transition.TRANSITION_ACTIVATE)
        assert _state(driver) == 'active'
        driver.wait_connected()
        sim = simulate_fog(rng, duration_s=2.0)
        driver.stream(sim)
        assert len(driver.out) == len(sim.t)
        assert not state.exists()
        # deactivate: state saved, topics gone
        assert _change(driver, Transition.TRANSITION_DEACTIVATE)
        assert _state(driver) == 'inactive'
        assert state.stat().st_size > 0
        deadline = time.monotonic() + 10.0
        while driver.pub.get_subscription_count() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert driver.pub.get_subscription_count() == 0
        # activate again: continues with the same model
        assert _change(driver, Transition.TRANSITION_ACTIVATE)
        driver.wait_connected()
        n0 = len(driver.out)
        later = simulate_fog(rng, duration_s=0.5, t0_s=sim.t[-1] + 1.0)
        driver.stream(later)
        assert len(driver.out) == n0 + len(later.t)
        # cleanup is refused while active (the standard machine), shutdown is not
        state.unlink()
        assert _change(driver, Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert _state(driver) == 'finalized'
        assert state.stat().st_size > 0  # saved on shutdown
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
        sys.stderr.write((tmp_path / 'node.log').read_text()[-3000:])


@pytest.mark.ros
@SRE
def test_lifecycle_bad_parameter_fails_configure(ros_env, driver, tmp_path):
    from lifecycle_msgs.msg import Transition

    proc = _start(ros_env, 'forgetting_factor:=1.5')  # out of its declared range
    try:
        assert _state(driver) == 'unconfigured'
        assert not _change(driver, Transition.TRANSITION_CONFIGURE)
        assert _state(driver) == 'unconfigured'
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@contextmanager
def _logged_node(env, path, *params):
    """The managed node with ``params``, its output in the file ``path``; killed if it is
    still running at the end, its log's tail shown on stderr."""
    with open(path, 'w') as log:
        proc = _start(env, *params, log=log)
        try:
            yield proc
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    sys.stderr.write(path.read_text()[-3000:])


@pytest.mark.ros
@SRE
def test_lifecycle_transition_not_available_is_refused_and_the_node_lives_on(
        ros_env, driver, tmp_path, rng):
    from lifecycle_msgs.msg import Transition

    path = tmp_path / 'node.log'
    with _logged_node(ros_env, path) as proc:
        assert _state(driver) == 'unconfigured'
        # activate before configure (as after a failed configure): refused, not fatal
        assert not _change(driver, Transition.TRANSITION_ACTIVATE)
        assert _state(driver) == 'unconfigured'
        assert _change(driver, Transition.TRANSITION_CONFIGURE)
        assert _change(driver, Transition.TRANSITION_ACTIVATE)
        # cleanup and configure are no transitions of the active state, by id or by label
        assert not _change(driver, Transition.TRANSITION_CLEANUP)
        assert not _change(driver, Transition.TRANSITION_CONFIGURE)
        assert not _change(driver, 0, label='cleanup')
        assert _state(driver) == 'active'
        assert proc.poll() is None
        driver.wait_connected()
        sim = simulate_fog(rng, duration_s=0.5)
        driver.stream(sim)
        assert len(driver.out) == len(sim.t)  # still compensating
        assert _change(driver, Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert not _change(driver, Transition.TRANSITION_CONFIGURE)  # finalized: none left
        assert _state(driver) == 'finalized'
        assert stop_node(proc) == 0
        text = path.read_text()
        assert ('change_state refused: transition 3 (activate) is not available in state '
                'unconfigured (available: configure (1), shutdown (5))') in text
        assert ('change_state refused: transition 2 (cleanup) is not available in state '
                'active (available: deactivate (4), shutdown (7))') in text
        assert ("change_state refused: transition 'cleanup' is not available in state "
                'active') in text
        assert "transition 1 (configure) is not available in state finalized" in text
        assert 'Traceback' not in text


@pytest.mark.ros
@SRE
def test_lifecycle_invalid_topic_name_fails_configure_with_the_reason(ros_env, driver, tmp_path):
    from lifecycle_msgs.msg import Transition

    path = tmp_path / 'node.log'
    with _logged_node(ros_env, path, "imu_topic:='bad topic'") as proc:
        assert _state(driver) == 'unconfigured'
        # refused at configure, as the plain node refuses it at start (not at activate)
        assert not _change(driver, Transition.TRANSITION_CONFIGURE)
        assert _state(driver) == 'unconfigured'
        assert not _change(driver, Transition.TRANSITION_CONFIGURE)  # again, with its reason
        assert _change(driver, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert stop_node(proc) == 0
        # the reason the plain node gives at start, logged as an error on one line
        plain = subprocess.run(
            [str(Path(sys.executable).with_name('fog-drift-node')), '--ros-args', '-p',
             "imu_topic:='bad topic'"], env=ros_env, capture_output=True, text=True,
            timeout=120)
        assert plain.returncode == 1
        reason = plain.stderr.strip().splitlines()[-1].removeprefix('error: ')
        assert "'bad topic'" in reason
        lines = [line for line in path.read_text().splitlines() if 'configure failed' in line]
        assert len(lines) == 2
        for line in lines:
            assert line.startswith('[ERROR]')
            assert line.endswith(f'configure failed: {reason}')


@pytest.mark.ros
@SRE
def test_lifecycle_failed_activate_says_why_and_rolls_back(ros_env, capfd):
    """In-process node; the creation of its first service fails (after its publishers and
    subscriptions): activate fails back to inactive with nothing left, then succeeds."""
    import rclpy
    from rclpy.context import Context
    from rclpy.lifecycle import TransitionCallbackReturn

    from fog_drift_compensator.ros.lifecycle_node import FogDriftCompensatorLifecycleNode

    ctx = Context()
    rclpy.init(args=['test'], context=ctx)
    node = FogDriftCompensatorLifecycleNode(context=ctx)
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS

        def graph():
            return (sorted(p.topic_name for p in node.publishers),
                    sorted(s.topic_name for s in node.subscriptions),
                    sorted(s.srv_name for s in node.services))

        inactive = graph()

        def failing(*args, **kwargs):
            raise RuntimeError('no service for you')

        node.create_service = failing  # type: ignore[method-assign]
        assert node.trigger_activate() == TransitionCallbackReturn.FAILURE
        assert node._state_machine.current_state[1] == 'inactive'
        assert graph() == inactive  # the publishers and subscriptions made are gone
        assert not node._lc_active
        err = capfd.readouterr().err
        assert 'activate failed: no service for you' in err
        del node.create_service
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert node._state_machine.current_state[1] == 'active'
        pubs, subs, srvs = graph()
        assert subs.count('/imu/data_raw') == 1 and pubs.count('/imu/data_corrected') == 1
        assert srvs.count('~/reset') == 1 and srvs.count('~/save_state') == 1
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert graph() == inactive
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.ros
@SRE
def test_lifecycle_cleanup_and_configure_again(ros_env, driver, rng):
    from lifecycle_msgs.msg import Transition

    proc = _start(ros_env, 'training_mode:=stationary')
    try:
        # declared before the first configure: read and set there, checked (they did not
        # exist until configure)
        assert _state(driver) == 'unconfigured'
        assert driver.get_params('training_mode') == ['stationary']
        assert driver.set_params(training_mode='always')[0].successful
        assert not driver.set_params(training_mode='bogus')[0].successful
        assert _change(driver, Transition.TRANSITION_CONFIGURE)
        assert _change(driver, Transition.TRANSITION_CLEANUP)
        assert _state(driver) == 'unconfigured'
        # the parameters stay declared with their values; configure builds anew from them
        assert driver.get_params('training_mode') == ['always']
        ok = driver.set_params(training_mode='never')
        assert ok[0].successful, ok[0].reason
        # unconfigured, a value the configure would fail on is refused now (was accepted)
        bad = driver.set_params(training_mode='bogus')
        assert not bad[0].successful and 'training_mode' in bad[0].reason
        assert driver.get_params('training_mode') == ['never']
        assert _change(driver, Transition.TRANSITION_CONFIGURE)
        assert _change(driver, Transition.TRANSITION_ACTIVATE)
        driver.wait_connected()
        sim = simulate_fog(rng, duration_s=0.5)
        driver.stream(sim)
        assert len(driver.out) == len(sim.t)
        d = driver.latest_diag(lambda d: int(d['samples_published']) == len(sim.t))
        assert int(d['samples_trained']) == 0  # training_mode never, as set
        assert _change(driver, Transition.TRANSITION_DEACTIVATE)
        assert _change(driver, Transition.TRANSITION_CLEANUP)
        assert _change(driver, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert _state(driver) == 'finalized'
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.ros
@SRE
def test_fog_drift_node_lifecycle_flag_starts_the_managed_node(ros_env, driver, rng):
    from lifecycle_msgs.msg import Transition

    exe = Path(sys.executable).with_name('fog-drift-node')
    proc = subprocess.Popen([str(exe), '--lifecycle', '--ros-args', '-p',
                             'training_mode:=always'], env=ros_env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                            start_new_session=True)
    try:
        assert _state(driver) == 'unconfigured'
        assert driver.pub.get_subscription_count() == 0
        assert _change(driver, Transition.TRANSITION_CONFIGURE)
        assert driver.get_params('training_mode') == ['always']  # --ros-args reach it
        assert _change(driver, Transition.TRANSITION_ACTIVATE)
        driver.wait_connected()
        sim = simulate_fog(rng, duration_s=0.5)
        driver.stream(sim)
        assert len(driver.out) == len(sim.t)
        assert _change(driver, Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert _state(driver) == 'finalized'
        assert stop_node(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_lifecycle_entry_point_takes_the_nodes_options(ros_env):
    """fog-drift-lifecycle-node --help started a node (its options were not parsed); it now
    takes the plain node's --help, --list-parameters and --print-yaml, and refuses the
    events executor, which a stop of the managed node was measured to interrupt with a FATAL
    log line, instead of ignoring --executor."""
    exe = Path(sys.executable).with_name('fog-drift-lifecycle-node')
    out = subprocess.run([str(exe), '--help'], env=ros_env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and out.stdout.startswith('usage: fog-drift-lifecycle-node')
    out = subprocess.run([str(exe), '--list-parameters'], env=ros_env, capture_output=True,
                         text=True, timeout=60)
    from fog_drift_compensator.ros.params import parameter_table_markdown

    assert out.returncode == 0 and out.stdout == parameter_table_markdown()
    out = subprocess.run([str(exe), '--executor', 'events'], env=ros_env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stderr.startswith('error: the lifecycle node runs')
    assert 'Traceback' not in out.stderr


@pytest.mark.ros
@SRE
def test_lifecycle_stopped_while_active_saves_without_a_rosout_error(ros_env, driver,
                                                                      tmp_path):
    """Ctrl-C on the active managed node: the state is saved and said once, and rcl no
    longer prints "Failed to publish log message to rosout" for that line (it was logged
    under the node's name after the context was gone)."""
    from lifecycle_msgs.msg import Transition

    state = tmp_path / 'state.npz'
    path = tmp_path / 'node.log'
    with _logged_node(ros_env, path, f'state_file:={state}', 'save_period_s:=0.0') as proc:
        assert _state(driver) == 'unconfigured'
        assert _change(driver, Transition.TRANSITION_CONFIGURE)
        assert _change(driver, Transition.TRANSITION_ACTIVATE)
        assert stop_node(proc) == 0
    text = path.read_text()
    assert f'state saved to {state}' in text and state.exists()
    assert 'Failed to publish log message to rosout' not in text, text[-2000:]
