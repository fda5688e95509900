"""The node's parameter table as plain data: the core's ``PARAMETER_SPECS`` plus the node's own.

Names, types, defaults, ranges, descriptions and the runtime (not read-only) flag of every
parameter ``fog_drift_compensator`` declares. ``ros/params.py`` turns these into ROS
``ParameterDescriptor`` s; ``fogdc replay`` reads the node's names and defaults from here
(timeouts, topics, ``mounting``), so both drivers use one list. No ROS import.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from fog_drift_compensator.config import PARAMETER_SPECS, ParamSpec

__all__ = [
    'NODE_NAME',
    'NODE_PARAMETER_SPECS',
    'NodeParamSpec',
    'all_specs',
    'bag_topic',
    'node_defaults',
    'split',
    'ros_type_problem',
    'unknown_names_text',
    'validate_node_value',
]

#: Name of the node; its ``ros__parameters`` section is what ``fogdc replay --params`` reads.
NODE_NAME = 'fog_drift_compensator'

#: A parameter owned by the ROS layer: the same fields as the core's ``ParamSpec``
#: (``default=None`` declares a statically typed parameter without a value, "unset").
NodeParamSpec = ParamSpec

#: The node's own parameters (conversion, wiring, persistence): no algorithm setting here.
NODE_PARAMETER_SPECS: dict[str, NodeParamSpec] = {
    s.name: s
    for s in (
        NodeParamSpec(
            'imu_topic',
            'imu/data_raw',
            'string',
            'Input sensor_msgs/Imu topic (best effort, volatile, keep last imu_queue_depth).',
        ),
        NodeParamSpec(
            'imu_queue_depth',
            1000,
            'integer',
            'Depth of the imu_topic subscription queue (best effort, volatile: sensor-data '
            'QoS with a deeper queue; 1000 = 0.5 s at 2 kHz of slack for a stalled node: a '
            'lost IMU sample is a lost angle increment).',
            1,
            100000,
        ),
        NodeParamSpec(
            'max_batch',
            64,
            'integer',
            'Most queued Imu messages passed to the core in one call when the node fell '
            'behind (1 = always one at a time).',
            1,
            4096,
        ),
        NodeParamSpec(
            'stamp_source',
            'auto',
            'string',
            "Stamps of the inputs: header = the messages' header stamps; receive = the "
            "times the middleware received them (the system clock, for every subscribed "
            'topic; the outputs then carry them in their headers); auto = header, unless '
            'the header stamps of the first 100 Imu messages do not increase while their '
            'receive times do (a driver that leaves header.stamp at zero), then receive, '
            'said once in the log and in /diagnostics. fogdc replay reads receive as the '
            "bag's log times (--stamps log).",
            choices=('auto', 'header', 'receive'),
        ),
        NodeParamSpec(
            'temperature_topic',
            'imu/temperature',
            'string',
            "Input sensor_msgs/Temperature topic (degC); '' disables the temperature input.",
        ),
        NodeParamSpec(
            'reference_topic',
            '',
            'string',
            'Angular-rate reference from the INS stack (rad/s, in the IMU frame), used as '
            "the training truth while fresh; '' disables. Type chosen by reference_type.",
        ),
        NodeParamSpec(
            'reference_type',
            'twist',
            'string',
            'Message type of reference_topic: twist = geometry_msgs/TwistStamped '
            '(twist.angular), odometry = nav_msgs/Odometry (twist.twist.angular).',
            choices=('twist', 'odometry'),
        ),
        NodeParamSpec(
            'stationary_topic',
            '',
            'string',
            "std_msgs/Bool zero-velocity flag from the stack's detector; '' disables.",
        ),
        NodeParamSpec(
            'output_topic',
            'imu/data_corrected',
            'string',
            'Output sensor_msgs/Imu: input header, corrected angular_velocity, '
            'angular_velocity_covariance = input covariance + drift variance.',
        ),
        NodeParamSpec(
            'drift_topic',
            'imu/drift',
            'string',
            'Output geometry_msgs/Vector3Stamped: drift estimate (rad/s), input header.',
        ),
        NodeParamSpec(
            'output_reliability',
            'reliable',
            'string',
            'QoS reliability of the outputs (keep last 10). reliable reaches every '
            'subscriber; best_effort only best-effort ones.',
            choices=('reliable', 'best_effort'),
        ),
        NodeParamSpec(
            'state_file',
            '',
            'string',
            'Model state file: loaded at start (a corrupt or incompatible file is reported '
            'and ignored), saved every save_period_s, on ~/save_state and at shutdown, '
            "atomically. '' disables persistence.",
        ),
        NodeParamSpec(
            'save_period_s',
            60.0,
            'double',
            'Period of the automatic state save (wall time, s); 0 disables the periodic save.',
            0.0,
            86400.0,
            runtime=True,
        ),
        NodeParamSpec(
            'gyro_axes',
            'auto',
            'string',
            "Axes that carry a gyro: 'auto' (the axes whose rate is neither constant nor NaN "
            "over the first 10 s, decided at the end of that window) or a list such as "
            "'[z]' or 'x,y'. The other axes, and a gyro axis while it is dead (stuck for 10 s "
            'or NaN for 100 samples), are passed through: corrected = input (NaN as 0), '
            'drift 0, covariance diagonal + 1e6 (rad/s)^2 (unknown).',
        ),
        NodeParamSpec(
            'mounting',
            None,
            'double_array',
            'Fixed sensor->ENU orientation [x, y, z, w], used when the Imu message carries '
            'no orientation (orientation_covariance[0] == -1 or a zero quaternion). Unset by '
            'default.',
            runtime=True,
        ),
        NodeParamSpec(
            'reference_timeout_s',
            0.1,
            'double',
            'A reference older (by header stamp) than this is not fresh: no reference then.',
            0.0,
            3600.0,
            runtime=True,
        ),
        NodeParamSpec(
            'stationary_timeout_s',
            0.5,
            'double',
            'A stationary flag older than this (IMU time since it arrived) counts as False.',
            0.0,
            3600.0,
            runtime=True,
        ),
        NodeParamSpec(
            'temperature_timeout_s',
            5.0,
            'double',
            'A temperature older (by header stamp) than this is not available (NaN).',
            0.0,
            3600.0,
            runtime=True,
        ),
        NodeParamSpec(
            'time_jump_threshold_s',
            1.0,
            'double',
            'A stamp this much earlier than the previous one is a time jump (bag loop, '
            'clock reset): the time base is reset and the jump counted. Smaller backward '
            'or repeated stamps are rejected as samples.',
            1e-6,
            1e9,
            runtime=True,
        ),
        NodeParamSpec(
            'gap_factor',
            5.0,
            'double',
            'A stamp step above gap_factor times the nominal step is counted as a gap.',
            1.5,
            1e6,
            runtime=True,
        ),
    )
}


def all_specs() -> dict[str, ParamSpec]:
    """Every parameter the node declares, algorithm first, keyed by name."""
    overlap = set(PARAMETER_SPECS) & set(NODE_PARAMETER_SPECS)
    if overlap:  # a core parameter wins: the node must not redefine it
        node = {k: v for k, v in NODE_PARAMETER_SPECS.items() if k not in overlap}
    else:
        node = NODE_PARAMETER_SPECS
    return {**PARAMETER_SPECS, **node}


def node_defaults() -> dict[str, Any]:
    """``{name: default}`` of the node's own parameters (None = unset)."""
    return {name: spec.default for name, spec in NODE_PARAMETER_SPECS.items()}


def split(values: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split ``{name: value}`` into (algorithm parameters, node parameters)."""
    alg = {k: v for k, v in values.items() if k in PARAMETER_SPECS}
    node = {k: v for k, v in values.items() if k not in PARAMETER_SPECS}
    return alg, node


def validate_node_value(name: str, value: Any) -> str | None:
    """Check a node-owned parameter; return the reason it is refused, or None."""
    spec = NODE_PARAMETER_SPECS.get(name)
    if spec is None:
        return None
    if spec.choices and value not in spec.choices:
        return f'{name}={value!r}: must be one of {", ".join(spec.choices)}'
    if name == 'gyro_axes':
        from fog_drift_compensator.errors import ConfigError
        from fog_drift_compensator.gyro_axes import parse_gyro_axes

        try:
            parse_gyro_axes(value)
        except ConfigError as err:
            return f'gyro_axes={value!r}: {err}'
    if name == 'mounting' and value is not None:
        q = list(value)
        if len(q) != 4 or not all(math.isfinite(x) for x in q):
            return f'mounting={q!r}: must be a finite quaternion [x, y, z, w]'
        norm = math.sqrt(sum(x * x for x in q))
        if abs(norm - 1.0) > 1e-3:
            return f'mounting={q!r}: must be a unit quaternion (norm {norm:.6g})'
    if name.endswith('_topic') and value and any(c.isspace() for c in value):
        return f'{name}={value!r}: a topic name cannot contain white space'
    return None


#: The ROS type a YAML value of a parameter file takes in rclpy (``rcl_yaml_param_parser``):
#: an integer literal is INTEGER, a float literal DOUBLE, quotes a STRING, a list takes its
#: elements' type. A declared parameter refuses a value of another type.
def _yaml_kind(value: Any) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, (list, tuple)):
        kinds = {_yaml_kind(v) for v in value}
        return f'{kinds.pop()}_array' if len(kinds) == 1 else 'mixed list'
    return type(value).__name__


def ros_type_problem(name: str, value: Any) -> str | None:
    """Why the node would refuse ``value`` for parameter ``name`` from a parameter file
    (rclpy: "Trying to set parameter ... of type 'INTEGER', expecting type 'DOUBLE'"), or
    None: a typed parameter takes only a value of its own ROS type (``latitude_deg: 48``
    is an integer, ``48.0`` a double). ``fogdc replay --params`` checks what the node would
    refuse, so that a file checked by a replay also starts the node. Unknown names, null
    and empty lists (whose type YAML does not say) are not checked here.
    """
    spec = all_specs().get(name)
    if spec is None or value is None or (isinstance(value, (list, tuple)) and not value):
        return None
    kind = _yaml_kind(value)
    if kind == spec.type:
        return None
    hint = ''
    if spec.type == 'double' and kind == 'integer':
        hint = f' (write {float(value)!r})'
    elif spec.type == 'double_array' and kind in ('integer_array', 'mixed list'):
        hint = f' (write {[float(v) for v in value]!r})'
    return (f'{name}: {value!r} is of type {kind}, the node declares {spec.type}: '
            f'it refuses the file{hint}')


def unknown_names_text(names) -> str:
    """``names`` (not parameters of the node) for a warning, each with the nearest
    parameter name when one is close (a typo): ``hiden_neurons (did you mean
    hidden_neurons?)``."""
    import difflib

    specs = all_specs()
    out = []
    for name in names:
        near = difflib.get_close_matches(str(name), specs, 1)
        out.append(f'{name} (did you mean {near[0]}?)' if near else str(name))
    return ', '.join(out)


def bag_topic(name: str | None) -> str | None:
    """A topic parameter as a recording names it: relative names (the defaults,
    ``imu/data_raw``, which the node resolves in its namespace) get the root namespace,
    ``/imu/data_raw``, as a bag recorded without a namespace holds them."""
    if not name or name.startswith('/'):
        return name
    return '/' + name.lstrip('~/')


def params_files(argv: list[str]) -> list[str]:
    """The ``--params-file`` paths of the ``--ros-args`` parts of a command line."""
    out: list[str] = []
    in_ros = False
    it = iter(argv)
    for a in it:
        if a == '--ros-args':
            in_ros = True
        elif a == '--':
            in_ros = False
        elif in_ros and a == '--params-file':
            path = next(it, None)
            if path is not None:
                out.append(path)
    return out


def _section_matches(key: str, fqn: str) -> bool:
    """rcl's rule for a parameter file's node key: the fully qualified name, a relative one
    from the root, or a pattern with ``*`` (one name) and ``**`` (any names)."""
    import re

    key = key if key.startswith('/') else '/' + key
    pat = re.escape(key).replace(r'/\*\*/', '(/.*)?/').replace(r'\*\*', '.*')
    pat = pat.replace(r'\*', '[^/]*')
    return re.fullmatch(pat, fqn) is not None


def unmatched_params_sections(argv: list[str], fqn: str) -> list[str]:
    """Warnings for parameter files none of whose sections applies to the node ``fqn``
    (e.g. ``/left/fog_drift_compensator``) while one is keyed for a node of its name: rcl
    applies a section only to the node its key names, so the file written for the node at
    the root (``fog_drift_compensator:``, as the shipped one and ``--print-yaml``) is
    ignored without a word in a namespace or under a remapped name."""
    from fog_drift_compensator.fileio import read_yaml

    base = fqn.rsplit('/', 1)[-1]
    out = []
    for path in params_files(argv):
        try:
            doc = read_yaml(path, 'parameter file')
        except Exception:  # noqa: BLE001 - rcl reports a file it cannot read itself
            continue
        if not isinstance(doc, dict):
            continue
        keys = [k for k, v in doc.items()
                if isinstance(k, str) and isinstance(v, dict) and 'ros__parameters' in v]
        if not keys or any(_section_matches(k, fqn) for k in keys):
            continue
        mine = [k for k in keys if k.rsplit('/', 1)[-1] in (base, NODE_NAME)]
        for k in mine:
            n = len(doc[k]['ros__parameters'] or {})
            out.append(f'parameter file {path}: section {k!r} is not this node ({fqn}): '
                       f'its {n} value(s) are not applied (key it {fqn!r} or \'/**\' to '
                       'apply it to this node)')
    return out
