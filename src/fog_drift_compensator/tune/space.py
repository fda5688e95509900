"""SPACE.yaml: which node parameters a study samples, checked against the parameter table.

Format (names are the node's parameter names, ``node_params.all_specs()``)::

    forgetting_factor: {low: 0.999, high: 0.999999, log: true}
    hidden_neurons: {low: 2, high: 12}
    window_size: {choices: [128, 256, 512]}
    evidence_shrink: {choices: [true, false]}

Numeric parameters take ``low``/``high`` (and optional ``log``, ``step``), inside the
table's range; any parameter takes ``choices`` (each allowed by the table).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.fileio import read_yaml, yaml_problem  # noqa: F401 - re-exported

__all__ = ['Dim', 'check_values', 'load_space', 'parse_space', 'read_yaml', 'suggest',
           'yaml_problem']


@dataclass(frozen=True)
class Dim:
    """One searched parameter: ``low``/``high``/``log``/``step`` or ``choices``."""

    name: str
    type: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: tuple | None = None


def _check_choice(name: str, spec, v: Any) -> Any:
    t = spec.type
    if t == 'bool':
        if not isinstance(v, bool):
            raise ConfigError(f'space: {name}: choice {v!r} must be true or false')
    elif t == 'integer':
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f'space: {name}: choice {v!r} must be an integer')
    elif t == 'double':
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f'space: {name}: choice {v!r} must be a number')
        v = float(v)
    elif t == 'string':
        if not isinstance(v, str):
            raise ConfigError(f'space: {name}: choice {v!r} must be a string')
        if spec.choices and v not in spec.choices:
            raise ConfigError(f'space: {name}: choice {v!r} is not one of '
                              f'{", ".join(spec.choices)}')
    elif t == 'string_array':
        if isinstance(v, str):
            v = [s.strip() for s in v.split(',') if s.strip()]
        if not isinstance(v, list) or not v or any(x not in spec.choices for x in v) \
                or len(set(v)) != len(v):
            raise ConfigError(f'space: {name}: choice {v!r} must be a list of distinct '
                              f'values of {", ".join(spec.choices)}')
        v = ','.join(v)  # optuna choices must be plain scalars
    else:
        raise ConfigError(f'space: {name}: parameters of type {t} cannot be tuned')
    if t in ('integer', 'double') and spec.min is not None:
        if not (spec.min <= v <= spec.max):
            raise ConfigError(f'space: {name}: choice {v!r} outside the allowed range '
                              f'[{spec.min:g}, {spec.max:g}]')
    return v


def parse_space(data: Any, where: str = 'space') -> list[Dim]:
    """Check a loaded SPACE mapping against the parameter table; ConfigError on any fault."""
    from fog_drift_compensator.node_params import all_specs

    specs = all_specs()
    if not isinstance(data, dict) or not data:
        raise ConfigError(f'{where}: expected a mapping of parameter names to '
                          '{low, high[, log]} or {choices: [...]}')
    dims = []
    for name, body in data.items():
        spec = specs.get(name)
        if spec is None:
            import difflib

            near = difflib.get_close_matches(str(name), specs, 1)
            hint = f' (did you mean {near[0]}?)' if near else ''
            raise ConfigError(f'space: {name!r} is not a node parameter{hint}')
        if not isinstance(body, dict):
            raise ConfigError(f'space: {name}: expected {{low, high}} or {{choices: [...]}}')
        extra = set(body) - {'low', 'high', 'log', 'step', 'choices'}
        if extra:
            raise ConfigError(f'space: {name}: unknown key(s) {", ".join(sorted(extra))} '
                              '(allowed: low, high, log, step, choices)')
        if 'choices' in body:
            if set(body) - {'choices'}:
                raise ConfigError(f'space: {name}: give either choices or low/high, not both')
            ch = body['choices']
            if not isinstance(ch, list) or not ch:
                raise ConfigError(f'space: {name}: choices must be a non-empty list')
            vals = tuple(_check_choice(name, spec, v) for v in ch)
            if len(set(vals)) != len(vals):
                raise ConfigError(f'space: {name}: repeated choices')
            dims.append(Dim(name, spec.type, choices=vals))
            continue
        if spec.type not in ('integer', 'double'):
            raise ConfigError(f'space: {name} is a {spec.type} parameter: give choices')
        if 'low' not in body or 'high' not in body:
            raise ConfigError(f'space: {name}: needs both low and high (or choices)')
        lo, hi = body['low'], body['high']
        for k, v in (('low', lo), ('high', hi)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f'space: {name}: {k} must be a finite number, got {v!r}')
            if spec.type == 'integer' and not float(v).is_integer():
                raise ConfigError(f'space: {name}: {k} must be an integer, got {v!r}')
        if not lo < hi:
            raise ConfigError(f'space: {name}: low ({lo}) must be below high ({hi})')
        if spec.min is not None and (lo < spec.min or hi > spec.max):
            raise ConfigError(f'space: {name}: [{lo}, {hi}] leaves the allowed range '
                              f'[{spec.min:g}, {spec.max:g}]')
        log = body.get('log', False)
        if not isinstance(log, bool):
            raise ConfigError(f'space: {name}: log must be true or false')
        if log and lo <= 0:
            raise ConfigError(f'space: {name}: log needs low > 0, got {lo}')
        step = body.get('step')
        if step is not None and (isinstance(step, bool) or not isinstance(step, (int, float))
                                 or step <= 0 or log):
            raise ConfigError(f'space: {name}: step must be a positive number (not with log)')
        if spec.type == 'integer':
            dims.append(Dim(name, 'integer', int(lo), int(hi), log,
                            int(step) if step else None))
        else:
            dims.append(Dim(name, 'double', float(lo), float(hi), log,
                            float(step) if step else None))
    return dims


def load_space(path: str | os.PathLike[str]) -> list[Dim]:
    """Read and check SPACE.yaml (see the module docstring)."""
    p = Path(path)
    return parse_space(read_yaml(p, 'space file'), f'space file {str(p)!r}')


def suggest(trial, dims: list[Dim]) -> dict[str, Any]:
    """Sample every dimension with an Optuna trial; string arrays come back as lists."""
    out: dict[str, Any] = {}
    for d in dims:
        if d.choices is not None:
            v = trial.suggest_categorical(d.name, list(d.choices))
            out[d.name] = v.split(',') if d.type == 'string_array' else v
        elif d.type == 'integer':
            out[d.name] = int(trial.suggest_int(d.name, int(d.low), int(d.high),
                                                step=int(d.step or 1), log=d.log))
        else:
            out[d.name] = float(trial.suggest_float(d.name, d.low, d.high, step=d.step,
                                                    log=d.log))
    return out


def check_values(values: dict[str, Any]) -> None:
    """Check a full set of node parameters against the table; ConfigError if refused.

    The algorithm parameters go through ``CompensatorConfig`` (ranges, choices, the
    cross-checks such as window geometry and ``initial_gain <= gain_limit``), the node's
    own through ``node_params.validate_node_value`` and their ranges.
    """
    from fog_drift_compensator.config import CompensatorConfig
    from fog_drift_compensator.node_params import NODE_PARAMETER_SPECS, split, validate_node_value

    alg, node = split(values)
    CompensatorConfig.from_params(alg)
    for k, v in node.items():
        spec = NODE_PARAMETER_SPECS.get(k)
        if spec is None:
            raise ConfigError(f'unknown parameter {k!r}')
        if spec.min is not None and isinstance(v, (int, float)) and not (
                spec.min <= v <= spec.max):
            raise ConfigError(f'{k} must be in [{spec.min:g}, {spec.max:g}], got {v!r}')
        why = validate_node_value(k, v)
        if why:
            raise ConfigError(why)
