"""Simulate a sensor model on a context: the library behind ``fogdc simulate`` and diagnosis.

A *model* is ``{axis: {effect_id: params}}`` with axis in ``'x', 'y', 'z'`` and effect ids and
parameter names of shared PHYSICS.md. Per axis (PHYSICS.md):

    ω̃ = ω + Σ sensor effects + white noise + quantization,   ω = true rate (+ Earth rate)

where the scale-factor terms are sensor effects on the true rate; ``earth_rate`` belongs to
the true inertial rate; quantization acts last, on the angle increments of everything else.
``drift`` is everything the sensor adds except white noise (``angle_random_walk``) and
quantization.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.physics.context import AXES, SimContext
from fog_drift_compensator.physics.effects import (
    EFFECTS,
    NOISE_ONLY,
    TRUTH_EFFECTS,
    get_effect,
)

#: catalog order, fixed: child generators are drawn per (axis, effect) in this order so that
#: enabling one effect never changes the noise of another.
EFFECT_ORDER = tuple(EFFECTS)


@dataclass
class SimOutput:
    """Result of :func:`simulate_model` (deg/h).

    Attributes
    ----------
    measured_dph : (N, 3) what the gyro outputs.
    drift_dph : (N, 3) everything the sensor adds except white noise and quantization.
    true_dph : (N, 3) true inertial rate: the context's true rate plus Earth rate on the axes
        whose model has ``earth_rate``.
    contributions : {(axis, effect_id): (N,)} when requested (``keep_contributions``).
    """

    measured_dph: np.ndarray
    drift_dph: np.ndarray
    true_dph: np.ndarray
    contributions: dict = field(default_factory=dict)


def validate_model(model: dict) -> dict:
    """Model with every effect's parameters resolved (defaults filled, bounds checked)."""
    if not isinstance(model, dict):
        raise ConfigError('model must be a mapping {axis: {effect_id: params}}')
    unknown = sorted(set(model) - set(AXES))
    if unknown:
        raise ConfigError(f'model: unknown axis key(s) {", ".join(map(str, unknown))} '
                          f'(allowed: {", ".join(AXES)})')
    out = {}
    for axis, effects in model.items():
        if effects is None:
            effects = {}
        if not isinstance(effects, dict):
            raise ConfigError(f'model.{axis} must map effect ids to parameters')
        out[axis] = {}
        for effect_id, params in effects.items():
            eff = get_effect(effect_id)
            if params is not None and not isinstance(params, dict):
                raise ConfigError(f'{axis}.{effect_id} parameters must be a mapping')
            try:
                out[axis][effect_id] = eff.resolve(params)
            except ConfigError as err:
                raise ConfigError(f'{axis}.{err}') from None
            if effect_id == 'misalignment' and out[axis][effect_id]['from_axis'] == axis:
                raise ConfigError(f'{axis}.misalignment.from_axis must name another axis')
    return out


def simulate_model(model: dict, ctx: SimContext, rng: np.random.Generator,
                   keep_contributions: bool = False) -> SimOutput:
    """Simulate ``model`` ({axis: {effect_id: params}}) on ``ctx``.

    Parameters
    ----------
    model : per-axis effects, PHYSICS.md ids and parameter names; missing axes are ideal.
    ctx : time base, true rate (no Earth rate), orientation, temperature, specific force.
    rng : generator; 3 × len(catalog) child seeds are always drawn from it, so the output is
        a pure function of (model, ctx, rng state).
    keep_contributions : also return each effect's (N,) contribution.

    Returns
    -------
    SimOutput
    """
    model = validate_model(model)
    n = len(ctx)
    seeds = rng.integers(0, 2 ** 63, size=(len(AXES), len(EFFECT_ORDER)))
    measured = np.empty((n, 3))
    drift = np.zeros((n, 3))
    true = np.array(ctx.true_rate_dph, dtype=np.float64, copy=True)
    contributions = {}
    for i, axis in enumerate(AXES):
        effects = model.get(axis, {})
        white = np.zeros(n)
        for j, effect_id in enumerate(EFFECT_ORDER):
            if effect_id not in effects or effect_id == 'quantization':
                continue
            child = np.random.default_rng(int(seeds[i, j]))
            c = EFFECTS[effect_id].simulate(ctx, effects[effect_id], child, axis=axis)
            if keep_contributions:
                contributions[(axis, effect_id)] = c
            if effect_id in TRUTH_EFFECTS:
                true[:, i] += c
            elif effect_id in NOISE_ONLY:
                white += c
            else:
                drift[:, i] += c
        pre = true[:, i] + drift[:, i] + white
        if 'quantization' in effects:
            j = EFFECT_ORDER.index('quantization')
            child = np.random.default_rng(int(seeds[i, j]))
            q = EFFECTS['quantization'].simulate(ctx, effects['quantization'], child,
                                                 axis=axis, rate_dph=pre)
            if keep_contributions:
                contributions[(axis, 'quantization')] = q
            pre = pre + q
        measured[:, i] = pre
    return SimOutput(measured, drift, true, contributions)


def earth_rate_latitude(model: dict) -> float | None:
    """The latitude of the model's ``earth_rate`` (one value for all axes), or None."""
    lats = {p['latitude_deg'] for e in validate_model(model).values()
            for k, p in e.items() if k == 'earth_rate'}
    if len(lats) > 1:
        raise ConfigError(f'earth_rate.latitude_deg differs between axes: {sorted(lats)}')
    return lats.pop() if lats else None
