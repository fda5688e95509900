"""Sensor temperature profiles T(t), degC: constant, ramps, sinusoid, warm-up.

Each profile is a function of the time since power-on ``t_s`` and a validated parameter
dict (keys documented in ``config/sim/README.md``).
"""

from __future__ import annotations

import numpy as np

from fog_drift_compensator.errors import ConfigError

#: profile type -> {key: default (None = required)}
PROFILE_KEYS: dict[str, dict] = {
    'constant': {'value_degC': 25.0},
    'ramps': {'start_degC': 25.0, 'segments': None, 'repeat': False},
    'sinusoid': {'mean_degC': 25.0, 'amplitude_degC': None, 'period_s': None, 'phase_deg': 0.0},
    'warmup': {'start_degC': None, 'final_degC': None, 'tau_s': None},
}
SEGMENT_KEYS = {'rate_degC_per_min': None, 'duration_s': None}


def _ramps(t: np.ndarray, p: dict) -> np.ndarray:
    """Piecewise-linear T: segments of constant dT/dt (degC/min), holding after the last one
    (or cycling through them when ``repeat``)."""
    segs = p['segments']
    rates = np.array([s['rate_degC_per_min'] / 60.0 for s in segs])
    durs = np.array([float(s['duration_s']) for s in segs])
    if np.any(durs <= 0):
        raise ConfigError('temperature.segments[].duration_s must be > 0')
    period = durs.sum()
    edges = np.concatenate([[0.0], np.cumsum(durs)])
    temps = p['start_degC'] + np.concatenate([[0.0], np.cumsum(rates * durs)])
    if p['repeat']:
        cycles = np.floor(t / period)
        tau = t - cycles * period
        drift = cycles * (temps[-1] - temps[0])
    else:
        tau = np.minimum(t, period)
        drift = 0.0
    return np.interp(tau, edges, temps) + drift


def temperature_profile(t_s: np.ndarray, spec: dict) -> np.ndarray:
    """(N,) sensor temperature, degC, for a validated ``temperature`` config section."""
    t = np.asarray(t_s, dtype=np.float64)
    kind = spec['type']
    if kind == 'constant':
        return np.full(t.shape, float(spec['value_degC']))
    if kind == 'ramps':
        return _ramps(t, spec)
    if kind == 'sinusoid':
        if spec['period_s'] <= 0:
            raise ConfigError('temperature.period_s must be > 0')
        arg = 2.0 * np.pi * t / spec['period_s'] + np.deg2rad(spec['phase_deg'])
        return spec['mean_degC'] + spec['amplitude_degC'] * np.sin(arg)
    if kind == 'warmup':
        if spec['tau_s'] <= 0:
            raise ConfigError('temperature.tau_s must be > 0')
        return spec['final_degC'] + (spec['start_degC'] - spec['final_degC']) * np.exp(
            -t / spec['tau_s'])
    raise ConfigError(f'unknown temperature profile {kind!r} (known: {", ".join(PROFILE_KEYS)})')
