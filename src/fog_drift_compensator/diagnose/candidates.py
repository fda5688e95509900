"""Candidate effects of the diagnosis: a thin adapter over the physics catalog.

Every regressor, nonlinear-parameter grid, parameter mapping and Allan-variance term comes
from :mod:`fog_drift_compensator.physics` (shared PHYSICS.md ids, names and units); this
module only decides which effects a recording's channels can express and turns a fitted
coefficient vector into the catalog parameters of the *total* effect (the simulation's value
plus the fitted correction).

- Deterministic effects are linear in their coefficients once their nonlinear parameters
  (lags, time constants) are fixed: a :class:`Candidate` carries the catalog's grid of
  nonlinear parameters and, per grid point, the catalog regressor evaluated on a
  :class:`~fog_drift_compensator.physics.SimContext` built from the recording
  (:func:`pair_context`). An effect with a choice parameter (``misalignment.from_axis``)
  gives one candidate per choice.
- Stochastic effects contribute additive terms ``c · avar(τ; magnitude = 1)`` to the Allan
  variance (IEEE Std 952-1997, Annex C, eq. C.14 and the Gauss-Markov form), ``c`` the
  square of the effect's magnitude parameter.

``sinusoidal`` is found by the spectral-line stage of the engine (its frequency is not on a
grid), not here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fog_drift_compensator.diagnose.pair import DiagnosisPair
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import AXES
from fog_drift_compensator.physics import EFFECTS, Effect, SimContext, get_effect

#: Smoothing window of the measured temperature channel, s: a noisy temperature
#: differentiated raw would bias the Shupe coefficient towards zero (errors in variables).
#: The catalog's regressors see the smoothed channel (window at most 2 % of the record).
DTDT_SMOOTH_S = 20.0
#: Smallest temperature excursion, degC, for temperature effects to be testable.
MIN_TEMPERATURE_SPAN_DEGC = 0.05
#: Deterministic effects handled elsewhere in the engine, with the reason.
NOT_CANDIDATES = {'sinusoidal': 'found by the spectral-line stage (frequency not on a grid)'}


@dataclass
class Candidate:
    """One deterministic candidate effect on one axis.

    ``grid`` lists the nonlinear parameter sets; ``columns(theta)`` gives the (N, k)
    full-rate design; ``params(beta, theta)`` the PHYSICS.md parameters of the *total*
    effect (sim value plus the fitted correction).
    """

    effect: str
    channel: str | None
    columns: Callable[[dict], np.ndarray]
    params: Callable[[np.ndarray, dict], dict]
    grid: list[dict] = field(default_factory=lambda: [{}])
    key: str = ''  # unique key (effect plus variant, e.g. misalignment from x)

    def __post_init__(self) -> None:
        if not self.key:
            self.key = self.effect


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over ``width`` samples (shrinking at the ends)."""
    if width <= 1:
        return np.asarray(x, dtype=np.float64)
    c = np.concatenate(([0.0], np.cumsum(x)))
    half = width // 2
    n = x.shape[0]
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)


def pair_context(pair: DiagnosisPair) -> SimContext:
    """The recording as a catalog context: time base, motion rate, orientation, temperature
    (smoothed over :data:`DTDT_SMOOTH_S`), specific force and field; absent channels are
    neutral (identity orientation, zeros) and :func:`channel_available` reports them."""
    n = len(pair)
    temp = pair.temperature_degC
    if temp is not None:
        # at most 2 % of the record: a 20 s window would flatten a short record's channel
        span = float(pair.t_s[-1] - pair.t_s[0])
        width = min(DTDT_SMOOTH_S, 0.02 * span)
        temp = moving_average(temp, max(1, int(round(width * pair.rate_hz))))
    q = pair.orientation_xyzw
    if q is None:
        q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return SimContext(pair.t_s, pair.motion_rate_dph, q,
                      temp if temp is not None else np.zeros(n),
                      pair.accel_g if pair.accel_g is not None else np.zeros((n, 3)),
                      pair.mag_gauss)


def channel_available(pair: DiagnosisPair, channel: str, i: int) -> bool:
    """Does ``pair`` carry a usable (varying) ``channel`` for axis index ``i``?"""
    if channel == 't_s':
        return True
    if channel == 'temperature_degC':
        return (pair.temperature_degC is not None
                and float(np.ptp(pair.temperature_degC)) > MIN_TEMPERATURE_SPAN_DEGC)
    if channel == 'orientation_xyzw':
        return pair.orientation_xyzw is not None
    if channel == 'true_rate_dph':
        return bool(np.ptp(pair.motion_rate_dph[:, i]) > 0)
    if channel == 'accel_g':
        return pair.accel_g is not None and bool(np.ptp(pair.accel_g[:, i]) > 0)
    if channel == 'mag_gauss':
        return pair.mag_gauss is not None and bool(np.ptp(pair.mag_gauss[:, i]) > 0)
    raise ConfigError(f'unknown context channel {channel!r}')


def sim_params(pair: DiagnosisPair, axis: str, effect: str) -> dict:
    """The simulation's resolved parameters of ``effect`` on ``axis`` ({} if absent)."""
    if not pair.sim_model:
        return {}
    raw = (pair.sim_model.get(axis) or {}).get(effect)
    if raw is None:
        return {}
    try:
        return get_effect(effect).resolve(raw)
    except ConfigError:
        return dict(raw)


def _earth_latitude(total: np.ndarray, cols: np.ndarray) -> dict:
    """Latitude from the fitted Ω·[cos φ, sin φ] coefficients, honest about what the
    orientation history resolves: with only the north (or only the up) component varying,
    the latitude comes from that one coefficient; ``_magnitude`` (|fit| / Ω_ie) is checked
    by the engine, not reported."""
    ca, sa = float(total[0]), float(total[1])
    var_n = float(np.var(cols[:, 0]))
    var_u = float(np.var(cols[:, 1]))
    if var_u < 1e-6 * max(var_n, 1e-300) and var_n > 0:
        lat = np.degrees(np.arccos(np.clip(ca, -1.0, 1.0)))
    elif var_n < 1e-6 * max(var_u, 1e-300) and var_u > 0:
        lat = np.degrees(np.arcsin(np.clip(sa, -1.0, 1.0)))
    else:
        lat = get_effect('earth_rate').params_from_coefs(total)['latitude_deg']
    out = {'latitude_deg': float(lat)}
    if var_n > 0 and var_u > 0:
        out['_magnitude'] = float(np.hypot(ca, sa))
    return out


def _candidate(eff: Effect, ctx: SimContext, axis: str, fixed: dict, grid: list[dict],
               sim: dict, key: str) -> Candidate:
    cache: dict = {}

    def nonlinear(theta: dict) -> dict:
        return {**fixed, **theta}

    def columns(theta: dict) -> np.ndarray:
        k = tuple(sorted(theta.items()))
        if k not in cache:
            cache[k] = eff.regressor(ctx, axis, nonlinear(theta))
        return cache[k]

    def params(beta: np.ndarray, theta: dict) -> dict:
        nl = nonlinear(theta)
        beta = np.asarray(beta, dtype=np.float64).reshape(-1)
        same = bool(sim) and all(sim.get(k) == v for k, v in nl.items())
        total = eff.coefs(sim) + beta if same else beta
        if eff.id == 'earth_rate':
            return _earth_latitude(total, columns(theta))
        out = dict(nl)
        out.update(eff.params_from_coefs(total, nl))
        return {k: (float(v) if isinstance(v, float | np.floating) else v)
                for k, v in out.items()}

    label = eff.channel.format(**fixed) if eff.channel else None
    return Candidate(eff.id, label, columns, params, grid, key)


def deterministic_candidates(pair: DiagnosisPair, axis: str) -> list[Candidate]:
    """All deterministic catalog effects testable on ``axis`` with the channels of ``pair``.

    Per effect: its regressor on :func:`pair_context`, its grid of nonlinear parameters
    (spanning the record length, plus the simulation's own value), the non-swept
    nonlinear parameters from the simulation or the catalog default (``t_ref_degC``).
    """
    i = AXES.index(axis)
    ctx = pair_context(pair)
    duration = float(pair.t_s[-1] - pair.t_s[0])
    out: list[Candidate] = []
    for eff in EFFECTS.values():
        if eff.kind != 'deterministic' or eff.id in NOT_CANDIDATES:
            continue
        sim = sim_params(pair, axis, eff.id)
        grid = eff.grid(duration, sim)
        swept = set(grid[0])
        choices = [n for n in eff.nonlinear if eff.parameters[n].choices]
        fixed = {n: sim.get(n, eff.parameters[n].default) for n in eff.nonlinear
                 if n not in swept and n not in choices}
        if choices:  # one candidate per choice (misalignment from each other axis)
            (name,) = choices
            variants = [{name: c} for c in eff.parameters[name].choices if c != axis]
        else:
            variants = [{}]
        for var in variants:
            if 'true_rate_dph' in eff.channels and var.get('from_axis'):
                ok = channel_available(pair, 'true_rate_dph', AXES.index(var['from_axis']))
            else:
                ok = all(channel_available(pair, c, i) for c in eff.channels)
            if not ok:
                continue
            key = eff.id + ''.join(f'_from_{v}' for v in var.values())
            out.append(_candidate(eff, ctx, axis, {**fixed, **var}, grid, sim, key))
    return out


# --------------------------------------------------------------------------- stochastic


@dataclass
class StochasticCandidate:
    """An additive Allan-variance term ``c · shape(τ, θ)``, c the squared magnitude."""

    effect: str
    grid: list[dict] = field(default_factory=lambda: [{}])
    sim_c: Callable[[dict], float] = lambda th: 0.0  # the sim model's value of c

    def shape(self, tau: np.ndarray, theta: dict | None = None) -> np.ndarray:
        """The catalog Allan variance at unit magnitude, (deg/h)^2 per unit^2."""
        eff = get_effect(self.effect)
        return eff.avar(tau, {eff.magnitude: 1.0, **(theta or {})})

    def params(self, c: float, theta: dict) -> dict | None:
        """Catalog parameters of a total squared magnitude ``c`` (None if c <= 0)."""
        if c <= 0:
            return None
        return {get_effect(self.effect).magnitude: float(np.sqrt(c)),
                **{k: float(v) for k, v in theta.items()}}


def stochastic_candidates(sim_model_axis: dict, tau_max_s: float
                          ) -> list[StochasticCandidate]:
    """The catalog's stochastic Allan-variance terms (ARW, bias instability, RRW,
    quantization, Gauss-Markov on its τ_c grid up to ``tau_max_s``).

    ``sim_model_axis``: ``{effect_id: params}`` of the simulation on this axis; ``sim_c``
    gives its squared magnitude (for Gauss-Markov only at its own correlation time).
    """
    sp = sim_model_axis or {}
    out: list[StochasticCandidate] = []
    for eff in EFFECTS.values():
        if eff.kind != 'stochastic' or not eff.has_avar:
            continue
        p0 = sp.get(eff.id) or {}
        m0 = float(p0.get(eff.magnitude, 0.0))
        out.append(StochasticCandidate(eff.id, eff.grid(tau_max_s), _sim_c(p0, m0)))
    return out


def _sim_c(p0: dict, m0: float) -> Callable[[dict], float]:
    """The sim's squared magnitude at grid point θ: only where θ is the sim's own value."""
    def sim_c(theta: dict) -> float:
        match = all(abs(float(p0.get(k, np.nan)) - v) < 1e-9 for k, v in theta.items())
        return m0 * m0 if match else 0.0
    return sim_c


def stochastic_shape(cand: StochasticCandidate, tau: np.ndarray, theta: dict) -> np.ndarray:
    """``cand.shape(tau, theta)`` (kept as a function for the engine's loops)."""
    return cand.shape(tau, theta)
