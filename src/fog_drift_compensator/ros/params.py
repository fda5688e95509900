"""ROS parameters of the node: the table of ``node_params`` as ROS ``ParameterDescriptor`` s.

The table itself (the core's ``PARAMETER_SPECS`` plus the node's own: topics, timeouts,
state) is plain data in :mod:`fog_drift_compensator.node_params`, so the node, ``fogdc
replay`` and ``config/fog_drift_compensator.yaml`` share one list of names, defaults and
ranges. rclpy enforces the types, the ranges (``FloatingPointRange`` / ``IntegerRange``) and
``read_only``; the node's on-set callback does the cross-field checks through
``CompensatorConfig`` and :func:`validate_node_value`.

This module imports only message definitions (``rcl_interfaces``), not rclpy's node API, so the
parameter table can be listed (``fog-drift-node --list-parameters``) without a ROS graph.
"""

from __future__ import annotations

import math
import sys

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)

from fog_drift_compensator.compensator import PARAMETER_SPECS
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.node_params import (  # noqa: F401 - the node's table, re-exported
    NODE_PARAMETER_SPECS,
    NodeParamSpec,
    all_specs,
    node_defaults,
    split,
    validate_node_value,
)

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
