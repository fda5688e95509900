"""Simulation config files (YAML): load, validate, run. Format: ``config/sim/README.md``.

Top level::

    rate_hz, duration_s, seed, start_time_s, frame_id,
    scenario: {type: static|multi_position|rate_table|vehicle, ...},
    temperature: {type: constant|ramps|sinusoid|warmup, ...},
    magnetometer: {enabled, field_enu_gauss},
    effects: {all|x|y|z: {<PHYSICS.md id>: {<parameter>: value}}}

Unknown keys anywhere raise :class:`ConfigError` naming them; ``effects.all`` applies to
every axis, per-axis entries override it parameter by parameter.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.fileio import read_yaml
from fog_drift_compensator.physics.context import AXES, SimContext
from fog_drift_compensator.sim.model import (
    SimOutput,
    earth_rate_latitude,
    simulate_model,
    validate_model,
)
from fog_drift_compensator.sim.scenarios import (
    POSITION_KEYS,
    SCENARIO_KEYS,
    SINE_KEYS,
    STEP_KEYS,
    build_context,
)
from fog_drift_compensator.sim.temperature import (
    PROFILE_KEYS,
    SEGMENT_KEYS,
    temperature_profile,
)

#: default start stamp: 2026-01-01T00:00:00Z (no wall clock: output is reproducible)
DEFAULT_START_TIME_S = 1_767_225_600.0
TOP_KEYS = {'rate_hz': 400.0, 'duration_s': None, 'seed': 0,
            'start_time_s': DEFAULT_START_TIME_S, 'frame_id': 'imu_link',
            'scenario': None, 'temperature': {'type': 'constant'}, 'magnetometer': False,
            'effects': {}, 'description': ''}
MAG_KEYS = {'enabled': True, 'field_enu_gauss': [0.0, 0.22, -0.42]}
_LIST_KEYS = {'positions': POSITION_KEYS, 'steps': STEP_KEYS, 'sines': SINE_KEYS,
              'segments': SEGMENT_KEYS}
_STRINGS = {'type', 'axis', 'profile', 'frame_id', 'description'}
_BOOLS = {'repeat', 'enabled'}


def _check(section: dict, spec: dict, where: str) -> dict:
    if not isinstance(section, dict):
        raise ConfigError(f'{where} must be a mapping, got {type(section).__name__}')
    unknown = sorted(set(section) - set(spec))
    if unknown:
        raise ConfigError(f'{where}: unknown key(s) {", ".join(map(str, unknown))} '
                          f'(allowed: {", ".join(spec)})')
    out = {}
    for key, default in spec.items():
        value = section.get(key, default)
        if value is None:
            if key in _LIST_KEYS:  # optional list, required by some variants only
                out[key] = None
                continue
            raise ConfigError(f'{where}: missing key {key}')
        if key in _LIST_KEYS and value is not None:
            if not isinstance(value, list):
                raise ConfigError(f'{where}.{key} must be a list')
            value = [_check(v, _LIST_KEYS[key], f'{where}.{key}[{i}]')
                     for i, v in enumerate(value)]
        elif key in _BOOLS:
            if not isinstance(value, bool):
                raise ConfigError(f'{where}.{key} must be true or false, got {value!r}')
        elif key in _STRINGS:
            if not isinstance(value, str):
                raise ConfigError(f'{where}.{key} must be a string, got {value!r}')
        elif key == 'field_enu_gauss':
            arr = np.asarray(value, dtype=np.float64) if isinstance(value, list) else None
            if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise ConfigError(f'{where}.{key} must be [east, north, up] in gauss')
            value = [float(v) for v in arr]
        else:
            if isinstance(value, bool) or not isinstance(value, int | float) or \
                    not np.isfinite(value):
                raise ConfigError(f'{where}.{key} must be a finite number, got {value!r}')
            value = float(value)
        out[key] = value
    return out


def _typed(section, table: dict, where: str) -> dict:
    if not isinstance(section, dict) or 'type' not in section:
        raise ConfigError(f'{where} needs a type ({", ".join(table)})')
    kind = section['type']
    if kind not in table:
        raise ConfigError(f'{where}.type: unknown {kind!r} (known: {", ".join(table)})')
    out = _check({k: v for k, v in section.items() if k != 'type'}, table[kind], where)
    out['type'] = kind
    return out


def merge_effects(effects: dict) -> dict:
    """{all|x|y|z: {...}} -> {x: {...}, y: {...}, z: {...}} (per-axis over ``all``)."""
    if not isinstance(effects, dict):
        raise ConfigError('effects must map all|x|y|z to {effect_id: parameters}')
    unknown = sorted(set(effects) - {'all', *AXES})
    if unknown:
        raise ConfigError(f'effects: unknown key(s) {", ".join(map(str, unknown))} '
                          f'(allowed: all, x, y, z)')
    common = effects.get('all') or {}
    model = {}
    for axis in AXES:
        own = effects.get(axis) or {}
        if not isinstance(common, dict) or not isinstance(own, dict):
            raise ConfigError('effects.<axis> must map effect ids to parameters')
        merged = copy.deepcopy(common)
        for effect_id, params in own.items():
            base = merged.get(effect_id) or {}
            merged[effect_id] = {**base, **(params or {})}
        model[axis] = merged
    return model


def validate_config(config: dict) -> dict:
    """Validated config: defaults filled, ``effects`` merged per axis and resolved."""
    if not isinstance(config, dict):
        raise ConfigError('config must be a mapping')
    top = {k: v for k, v in config.items() if k not in ('scenario', 'temperature',
                                                      'magnetometer', 'effects', 'seed')}
    spec = {k: v for k, v in TOP_KEYS.items() if k not in ('scenario', 'temperature',
                                                           'magnetometer', 'effects', 'seed')}
    unknown = sorted(set(config) - set(TOP_KEYS))
    if unknown:
        raise ConfigError(f'config: unknown key(s) {", ".join(map(str, unknown))} '
                          f'(allowed: {", ".join(TOP_KEYS)})')
    out = _check(top, spec, 'config')
    if out['rate_hz'] <= 0 or out['duration_s'] <= 0 or out['start_time_s'] < 0:
        raise ConfigError('config: rate_hz and duration_s must be > 0, start_time_s >= 0')
    seed = config.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f'config.seed must be a non-negative integer, got {seed!r}')
    out['seed'] = seed
    if 'scenario' not in config:
        raise ConfigError('config: missing key scenario')
    out['scenario'] = _typed(config['scenario'], SCENARIO_KEYS, 'scenario')
    out['temperature'] = _typed(config.get('temperature', {'type': 'constant'}), PROFILE_KEYS,
                                'temperature')
    if out['temperature']['type'] == 'ramps' and not out['temperature']['segments']:
        raise ConfigError('temperature: ramps need segments [{rate_degC_per_min, duration_s}]')
    mag = config.get('magnetometer', False)
    if isinstance(mag, bool):
        mag = {'enabled': mag}
    out['magnetometer'] = _check(mag, MAG_KEYS, 'magnetometer')
    out['effects'] = validate_model(merge_effects(config.get('effects') or {}))
    uses_mag = any('magnetic_sensitivity' in e for e in out['effects'].values())
    if uses_mag and not out['magnetometer']['enabled']:
        raise ConfigError('effects: magnetic_sensitivity needs magnetometer.enabled: true')
    earth_rate_latitude(out['effects'])  # consistent latitude across axes
    with_earth = [a for a in AXES if 'earth_rate' in out['effects'][a]]
    if with_earth and len(with_earth) != len(AXES):
        raise ConfigError(f'effects: earth_rate is set on {", ".join(with_earth)} only; the '
                          'true inertial rate needs it on every axis (use effects.all)')
    return out


def load_config(path: str | Path) -> dict:
    """Read and validate a YAML simulation config."""
    path = Path(path)
    data = read_yaml(path, 'config')
    try:
        return validate_config(data)
    except ConfigError as err:
        raise ConfigError(f'{path}: {err}') from None


def build_sim_context(config: dict, rng: np.random.Generator) -> SimContext:
    """SimContext of a validated config (scenario motion, temperature, magnetic field)."""
    mag = config['magnetometer']
    ctx = build_context(config['scenario'], config['rate_hz'], config['duration_s'], rng,
                        mag['field_enu_gauss'] if mag['enabled'] else None)
    ctx.temperature_degC = temperature_profile(ctx.t_s, config['temperature'])
    return ctx


def simulate_config(config: dict, seed: int | None = None) -> tuple[SimContext, SimOutput]:
    """Run a (raw or validated) config; ``seed`` overrides ``config['seed']``.

    The seed feeds one ``SeedSequence``: child 0 drives the scenario (vehicle phases), child 1
    the sensor model. Same config and seed -> bit-identical output.
    """
    cfg = validate_config(config)  # idempotent on a validated config
    seed = cfg['seed'] if seed is None else int(seed)
    if seed < 0:
        raise ConfigError(f'seed must be >= 0, got {seed}')
    scen_ss, model_ss = np.random.SeedSequence(seed).spawn(2)
    ctx = build_sim_context(cfg, np.random.default_rng(scen_ss))
    out = simulate_model(cfg['effects'], ctx, np.random.default_rng(model_ss))
    return ctx, out

