"""ROS parameters of the node: the core's ``PARAMETER_SPECS`` plus the node's own (topics, state).

The algorithm parameters are declared from the core's table, so the node, ``fogdc replay`` and
``config/fog_drift_compensator.yaml`` share one list of names, defaults and ranges. rclpy
enforces the types, the ranges (``FloatingPointRange`` / ``IntegerRange``) and ``read_only``;
the node's on-set callback does the cross-field checks through ``CompensatorConfig``.

This module imports only message definitions (``rcl_interfaces``), not rclpy's node API, so the
parameter table can be listed (``fog-drift-node --list-parameters``) without a ROS graph.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)

from fog_drift_compensator.compensator import PARAMETER_SPECS
from fog_drift_compensator.errors import ConfigError

_DOUBLE_MAX = sys.float_info.max
_INT64_MIN = -(2**63)
_INT64_MAX = 2**63 - 1

#: Core ``ParamSpec.type`` -> ROS parameter type.
ROS_TYPES = {
    'double': ParameterType.PARAMETER_DOUBLE,
    'integer': ParameterType.PARAMETER_INTEGER,
    'string': ParameterType.PARAMETER_STRING,
    'bool': ParameterType.PARAMETER_BOOL,
    'string_array': ParameterType.PARAMETER_STRING_ARRAY,
    'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'integer_array': ParameterType.PARAMETER_INTEGER_ARRAY,
}


@dataclass(frozen=True)
class NodeParamSpec:
    """A parameter owned by the ROS layer (same fields as the core's ``ParamSpec``).

    ``default=None`` declares a statically typed parameter without a value ("unset").
    """

    name: str
    default: Any
    type: str
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    runtime: bool = False


#: The node's own parameters (conversion, wiring, persistence): no algorithm setting here.
NODE_PARAMETER_SPECS: dict[str, NodeParamSpec] = {
    s.name: s
    for s in (
        NodeParamSpec(
            'imu_topic',
            '/imu/data_raw',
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
            'temperature_topic',
            '/imu/temperature',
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
            '/imu/data_corrected',
            'string',
            'Output sensor_msgs/Imu: input header, corrected angular_velocity, '
            'angular_velocity_covariance = input covariance + drift variance.',
        ),
        NodeParamSpec(
            'drift_topic',
            '/imu/drift',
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


def all_specs() -> dict[str, Any]:
    """Every parameter the node declares, algorithm first, keyed by name."""
    overlap = set(PARAMETER_SPECS) & set(NODE_PARAMETER_SPECS)
    if overlap:  # a core parameter wins: the node must not redefine it
        node = {k: v for k, v in NODE_PARAMETER_SPECS.items() if k not in overlap}
    else:
        node = NODE_PARAMETER_SPECS
    return {**PARAMETER_SPECS, **node}


def ros_type(spec) -> int:
    """ROS ``ParameterType`` of a spec; ConfigError for a type the node cannot declare."""
    try:
        return ROS_TYPES[spec.type]
    except KeyError as err:
        raise ConfigError(f'parameter {spec.name}: unsupported type {spec.type!r}') from err


def descriptor(spec) -> ParameterDescriptor:
    """``ParameterDescriptor`` of a spec: description, range, read_only = not runtime."""
    kind = ros_type(spec)
    text = spec.description.rstrip()
    constraints = []
    if spec.choices:
        word = 'values from' if spec.type.endswith('_array') else 'one of'
        constraints.append(f'{word}: ' + ', '.join(str(c) for c in spec.choices))
    d = ParameterDescriptor(
        name=spec.name,
        type=kind,
        read_only=not spec.runtime,
    )
    if kind == ParameterType.PARAMETER_DOUBLE and (spec.min is not None or spec.max is not None):
        lo = -_DOUBLE_MAX if spec.min is None else float(spec.min)
        hi = _DOUBLE_MAX if spec.max is None else float(spec.max)
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
        constraints.append(f'range [{_fmt(spec.min, "-inf")}, {_fmt(spec.max, "inf")}]')
    elif kind == ParameterType.PARAMETER_INTEGER and (
        spec.min is not None or spec.max is not None
    ):
        lo = _INT64_MIN if spec.min is None else int(math.ceil(spec.min))
        hi = _INT64_MAX if spec.max is None else int(math.floor(spec.max))
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
        constraints.append(f'range [{_fmt(spec.min, "-inf")}, {_fmt(spec.max, "inf")}]')
    constraints.append('runtime-tunable' if spec.runtime else 'read-only (set at start)')
    d.description = text
    d.additional_constraints = '; '.join(constraints)
    return d


def _fmt(v, unbounded: str) -> str:
    if v is None:
        return unbounded
    return str(v) if isinstance(v, int) else f'{v:g}'


def default_value(spec):
    """The default as rclpy wants it: tuples become lists, None stays None (unset)."""
    v = spec.default
    if isinstance(v, tuple):
        v = list(v)
    if isinstance(v, float) and math.isnan(v):
        return None  # NaN means "unset" in the core table: declare typed, without a value
    return v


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


def parameter_table_markdown() -> str:
    """A Markdown table of every parameter (for docs/ros.md and ``--list-parameters``)."""
    rows = [
        '| name | type | default | constraints | description |',
        '| --- | --- | --- | --- | --- |',
    ]
    for name, spec in all_specs().items():
        d = descriptor(spec)
        default = default_value(spec)
        shown = 'unset' if default is None else repr(default)
        rows.append(
            f'| `{name}` | {spec.type} | `{shown}` | {d.additional_constraints} | '
            f'{d.description.replace("|", "/")} |'
        )
    return '\n'.join(rows) + '\n'


#: Example values shown (commented out) in the YAML for parameters that are unset by default.
_UNSET_EXAMPLES = {'latitude_deg': '45.0', 'mounting': '[0.0, 0.0, 0.0, 1.0]'}


def _yaml_value(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, str):
        return "'" + v.replace("'", "''") + "'"
    if isinstance(v, float):
        r = repr(v)
        return r if ('.' in r or 'e' in r or 'n' in r) else r + '.0'
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_yaml_value(x) for x in v) + ']'
    return str(v)


def parameters_yaml(node_name: str = 'fog_drift_compensator') -> str:
    """``config/fog_drift_compensator.yaml``: every declared parameter at its default.

    Parameters that are unset by default appear as a commented-out example line.
    """
    import textwrap

    lines = [
        '# Parameters of the fog_drift_compensator node: every declared parameter, at its',
        '# default. Generated by `fog-drift-node --print-yaml`; tests/test_ros_params.py checks',
        '# it against the declared set. Table with ranges: docs/ros.md.',
        '# Run: fog-drift-node --ros-args --params-file config/fog_drift_compensator.yaml',
        f'{node_name}:',
        '  ros__parameters:',
        '    # --- compensator (core, fog_drift_compensator.compensator.PARAMETER_SPECS) ---',
    ]
    in_node = False
    for name, spec in all_specs().items():
        if name not in PARAMETER_SPECS and not in_node:
            lines.append('    # --- node: topics, inputs, persistence ---')
            in_node = True
        tag = 'runtime' if spec.runtime else 'read-only'
        for line in textwrap.wrap(f'{spec.description} [{spec.type}, {tag}]', 91):
            lines.append('    # ' + line)
        value = default_value(spec)
        if value is None:
            example = _UNSET_EXAMPLES.get(name, '...')
            lines.append(f'    # {name}: {example}  # unset by default')
        else:
            lines.append(f'    {name}: {_yaml_value(value)}')
    return '\n'.join(lines) + '\n'
