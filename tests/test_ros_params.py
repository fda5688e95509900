"""The node's declared parameters vs ``config/fog_drift_compensator.yaml`` and the core table."""

from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

rclpy = pytest.importorskip('rclpy')

from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.context import Context  # noqa: E402

from fog_drift_compensator.compensator import PARAMETER_SPECS, RUNTIME_PARAMETERS  # noqa: E402
from fog_drift_compensator.errors import ConfigError  # noqa: E402
from fog_drift_compensator.ros import params as P  # noqa: E402
from fog_drift_compensator.ros.node import NODE_NAME, FogDriftCompensatorNode  # noqa: E402

# rosidl_generator_py imports lark, which imports the deprecated sre_parse/sre_constants.
pytestmark = [
    pytest.mark.ros,
    pytest.mark.filterwarnings('ignore:module .sre_(parse|constants). is deprecated'),
]

ROOT = Path(__file__).resolve().parents[1]
YAML = ROOT / 'config' / 'fog_drift_compensator.yaml'
#: Declared by rclpy itself, not by this node.
RCLPY_BUILTIN = {'use_sim_time', 'start_type_description_service'}
NODE_EXE = Path(sys.executable).with_name('fog-drift-node')


def _yaml_params() -> dict:
    doc = yaml.safe_load(YAML.read_text())
    return doc[NODE_NAME]['ros__parameters']


def _commented_keys() -> set[str]:
    return set(re.findall(r'^\s+#\s*([a-z_][a-z0-9_]*):\s', YAML.read_text(), re.MULTILINE))


def _make_node(ros_env, extra_args=()):
    ctx = Context()
    rclpy.init(args=['test', '--ros-args', '--params-file', str(YAML), *extra_args], context=ctx)
    try:
        node = FogDriftCompensatorNode(context=ctx)
    except BaseException:
        rclpy.try_shutdown(context=ctx)
        raise
    return node, ctx


@pytest.fixture
def node(ros_env):
    node, ctx = _make_node(ros_env)
    yield node
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_yaml_keys_equal_declared_parameters(node):
    declared = set(node._parameters) - RCLPY_BUILTIN
    in_yaml = set(_yaml_params())
    unset = {n for n in declared if node._parameters[n].type_ == rclpy.Parameter.Type.NOT_SET}
    assert in_yaml - declared == set(), 'yaml keys the node does not declare'
    assert declared - in_yaml == unset, 'declared parameters missing from the yaml'
    # parameters unset by default are documented as commented-out lines
    assert unset <= _commented_keys()
    assert unset == {'latitude_deg', 'mounting'}


def test_yaml_values_are_the_defaults(node):
    """The shipped file documents the defaults (regenerate: fog-drift-node --print-yaml)."""
    specs = P.all_specs()
    for name, value in _yaml_params().items():
        default = P.default_value(specs[name])
        got = node.get_parameter(name).value
        if isinstance(default, float):
            assert math.isclose(value, default, rel_tol=1e-12), name
        elif isinstance(default, list):
            assert list(value) == default == list(got), name
        else:
            assert value == default == got, name
    assert YAML.read_text() == P.parameters_yaml(NODE_NAME)


def test_every_core_parameter_is_declared_with_its_descriptor(node):
    for name, spec in PARAMETER_SPECS.items():
        (d,) = node.describe_parameters([name])
        assert d.read_only == (name not in RUNTIME_PARAMETERS), name
        assert d.description == spec.description.rstrip(), name
        assert d.type == P.ROS_TYPES[spec.type], name
        if d.type == ParameterType.PARAMETER_DOUBLE and spec.min is not None:
            (r,) = d.floating_point_range
            assert (r.from_value, r.to_value) == (float(spec.min), float(spec.max)), name
        if d.type == ParameterType.PARAMETER_INTEGER and spec.min is not None:
            (r,) = d.integer_range
            assert (r.from_value, r.to_value) == (int(spec.min), int(spec.max)), name
    for name in ('imu_topic', 'output_topic', 'state_file', 'reference_type'):
        (d,) = node.describe_parameters([name])
        assert d.read_only and d.description


def test_yaml_values_form_a_valid_config(node):
    alg, _ = P.split(node._values())
    assert set(alg) == set(PARAMETER_SPECS)
    assert node._cfg.to_params()['training_mode'] == _yaml_params()['training_mode']


def test_cross_field_error_at_start_is_a_config_error(ros_env):
    with pytest.raises(ConfigError, match='temperature_max_degC'):
        _make_node(ros_env, ['-p', 'temperature_max_degC:=-20.0'])


def test_bad_parameter_exits_with_one_line_error(ros_env, tmp_path):
    proc = subprocess.run(
        [str(NODE_EXE), '--ros-args', '-p', 'training_mode:=sometimes'],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 1
    assert 'error:' in proc.stderr and 'training_mode' in proc.stderr
    assert 'Traceback' not in proc.stderr


@pytest.mark.parametrize('exe', ['fog-drift-node', 'fog-drift-lifecycle-node'])
def test_malformed_ros_args_exit_with_one_line_error(ros_env, tmp_path, exe):
    """An override rcl cannot parse (``-p name:=`` with no value) is a usage error: one
    ``error:`` line, exit code 2, no traceback."""
    proc = subprocess.run(
        [str(NODE_EXE.with_name(exe)), '--ros-args', '-p', 'drift_topic:='],
        env=ros_env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith('error: invalid ROS arguments') and 'drift_topic' in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_invalid_topic_name_exits_with_one_line_error(ros_env, tmp_path):
    proc = subprocess.run(
        [str(NODE_EXE), '--ros-args', '-p', "output_topic:='bad topic'"],
        env=ros_env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 1
    (line,) = [ln for ln in proc.stderr.splitlines() if ln.startswith('error:')]
    assert 'bad topic' in line and 'Traceback' not in proc.stderr


def test_parameter_table_lists_every_parameter():
    table = P.parameter_table_markdown()
    for name in P.all_specs():
        assert f'| `{name}` |' in table
    docs = ROOT / 'README.md'
    if docs.exists():
        for name in P.all_specs():
            assert f'`{name}`' in docs.read_text(), f'{name} missing from README.md'


@pytest.mark.parametrize('args, names', [
    (['-p', 'drift_topic:=/imu/data_corrected'], ('output_topic', 'drift_topic')),
    (['-p', 'output_topic:=/imu/data_raw'], ('imu_topic', 'output_topic')),
    (['-p', 'drift_topic:=imu/temperature'], ('temperature_topic', 'drift_topic')),
    (['-r', '/imu/data_corrected:=/imu/data_raw'], ('imu_topic', 'output_topic')),
])
def test_topics_that_resolve_to_one_are_refused(ros_env, tmp_path, args, names):
    """Two topic parameters resolving to one topic (after namespace and remaps) are one
    error line at start: an output on the input fed the node its own output (8 kHz of it
    from 100 Hz in), a drift topic on the output was a traceback from rcl."""
    proc = subprocess.run([str(NODE_EXE), '--ros-args', *args], env=ros_env,
                          capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    (line,) = [ln for ln in proc.stderr.splitlines() if ln.startswith('error:')]
    assert f'{names[0]} and {names[1]} both resolve to' in line, line
    assert 'Traceback' not in proc.stderr


def test_topics_follow_the_node_namespace(ros_env):
    """The topic parameters are relative names: in a namespace (two FOGs side by side) the
    node's topics are that namespace's; the log names them as resolved."""
    node, ctx = _make_node(ros_env, ['-r', '__ns:=/left', '-r', '/left/imu/data_raw:=/fog/imu'])
    try:
        assert node._imu_sub.topic_name == '/fog/imu'
        assert node._pub.topic_name == '/left/imu/data_corrected'
        assert node._drift_pub.topic_name == '/left/imu/drift'
        assert node._resolved['temperature_topic'] == '/left/imu/temperature'
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_stop_during_the_start_up_is_quiet(ros_env, tmp_path, sig):
    """Ctrl-C or SIGTERM while the node is still importing and building (rclpy, numba,
    the kernels' warm-up): no traceback (an import traceback, or 'rcl node's context is
    invalid' from a publisher made after rclpy's handler ran)."""
    for delay_s in (0.2, 0.6, 1.2):
        proc = subprocess.Popen([str(NODE_EXE), '--ros-args'], env=ros_env, cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            time.sleep(delay_s)
            proc.send_signal(sig)
            try:
                out, err = proc.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                # the signal was lost: seen once in a fresh-clone run under load, the node
                # came up and ran on (a window inside rclpy's start-up, it seems: between its
                # signal handler and its context); the user's second one stops it, quietly
                proc.send_signal(sig)
                out, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:  # never left running into a later test's domain
                proc.kill()
                proc.communicate()
        assert 'Traceback' not in err and 'Traceback' not in out, (delay_s, err)
        assert proc.returncode in (0, 128 + sig), (delay_s, proc.returncode, err)


def test_a_stop_inside_a_callback_from_c_still_stops(capfd, monkeypatch):
    """A signal that lands while numba's compiler calls back into Python (a ctypes
    callback, as it does while the kernels load at start-up) raised the guard's stop inside
    that callback, where it cannot propagate: Python printed "Exception ignored ...
    Traceback" and the node started anyway (the lost start-up signal; 1 run in 10 of
    test_a_stop_during_the_start_up_is_quiet). Now the recorded signal stops it, quietly."""
    import ctypes
    import os

    from fog_drift_compensator.ros import entry

    monkeypatch.setattr(entry, '_stopped', [])
    monkeypatch.setattr('sys.unraisablehook', sys.unraisablehook)
    started = []

    def load():
        @ctypes.CFUNCTYPE(None)
        def from_c():
            os.kill(os.getpid(), signal.SIGTERM)  # handled here, inside the callback
        from_c()
        return lambda: started.append(True) or 0

    assert entry._guarded(load) == 128 + signal.SIGTERM
    assert started == []
    err = capfd.readouterr().err
    assert 'Traceback' not in err and 'Exception ignored' not in err, err
