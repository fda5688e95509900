"""The FOG error catalog of shared PHYSICS.md: one table of effects, ids and units exact.

Every effect is an :class:`Effect` with

- ``id`` and ``parameters`` (name -> :class:`Parameter` with unit and bounds), exactly as in
  PHYSICS.md;
- ``simulate(ctx, params, rng, axis=...)`` -> (N,) contribution to the measured rate of one
  axis, deg/h;
- deterministic effects: ``regressor(ctx, axis, nonlinear_params)`` -> (N, k) design
  columns and ``coefs(params)`` -> (k,) such that ``simulate == regressor @ coefs``
  (exact for every deterministic effect except ``time_offset``, whose regressor is the
  first-order linearisation), and ``params_from_coefs`` for the way back;
- effects with an Allan-variance signature: ``avar(tau_s, params)`` -> theoretical Allan
  variance, (deg/h)^2 (IEEE Std 952-1997, Annex C, eq. C.14 terms), ``magnitude`` the
  parameter whose square scales it;
- ``channels``: the :class:`SimContext` fields the regressor reads, ``channel`` the label of
  the signature channel in diagnosis reports, and ``grid(span_s, include)``: the grid of
  nonlinear parameters (lag times, time constants) an identification searches.

The diagnosis (``diagnose/candidates.py``) fits these regressors and Allan-variance terms;
it never rewrites them.

Model of one axis (PHYSICS.md): ω̃ = (1 + s₀ + s_a·sign ω)·ω + Σ effects + white noise +
quantization. ``quantization`` acts on the sum of everything else, so
:func:`fog_drift_compensator.sim.model.simulate_model` applies it last.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import AXES, DPH_PER_RADPS, EARTH_RATE_DPH
from fog_drift_compensator.physics.context import SimContext

#: the random generator of a stochastic effect (Effect.simulate requires one)
Gen = np.random.Generator

__all__ = ['ALLAN_TERMS', 'BI_FLOOR', 'EFFECTS', 'NOISE_ONLY', 'TRUTH_EFFECTS', 'Effect',
           'Parameter', 'SimContext', 'earth_rate_sensor_dph', 'first_order_lag',
           'gauss_markov_avar', 'get_effect', 'model_avar',
           'temperature_rate_degC_per_min']

#: sqrt(2 ln 2 / pi): ADEV floor of flicker noise per unit B (IEEE Std 952 eq. C.14).
BI_FLOOR = float(np.sqrt(2.0 * np.log(2.0) / np.pi))


@dataclass(frozen=True)
class Parameter:
    """One effect parameter: unit, inclusive bounds, default (``None`` = required)."""

    name: str
    unit: str
    low: float
    high: float
    default: float | str | None = None
    description: str = ''
    choices: tuple[str, ...] = ()

    @property
    def required(self) -> bool:
        return self.default is None


@dataclass(frozen=True)
class Effect:
    """A catalog entry (see module docstring)."""

    id: str
    parameters: dict[str, Parameter]
    kind: str  # 'deterministic' | 'stochastic'
    description: str
    _simulate: Callable = field(repr=False)
    _regressor: Callable | None = field(default=None, repr=False)
    #: names of the linear coefficients (PHYSICS.md parameters) the regressor columns carry
    linear: tuple[str, ...] = ()
    _avar: Callable | None = field(default=None, repr=False)
    regressor_exact: bool = True
    #: SimContext fields the regressor (or the simulation) reads
    channels: tuple[str, ...] = ()
    #: label of the signature channel in diagnosis reports (None: no channel of its own)
    channel: str | None = None
    #: (span_s) -> list of nonlinear-parameter dicts an identification searches
    _grid: Callable | None = field(default=None, repr=False)
    #: the parameter whose square scales the Allan variance (stochastic effects)
    magnitude: str = ''

    # -- parameters ---------------------------------------------------------------------
    def resolve(self, params: dict | None) -> dict:
        """Validated parameters with defaults filled in; raises ConfigError naming the key."""
        params = dict(params or {})
        unknown = sorted(set(params) - set(self.parameters))
        if unknown:
            raise ConfigError(f'{self.id}: unknown parameter(s) {", ".join(unknown)} '
                              f'(allowed: {", ".join(self.parameters)})')
        out = {}
        for name, spec in self.parameters.items():
            if name not in params:
                if spec.required:
                    raise ConfigError(f'{self.id}: missing parameter {name} ({spec.unit})')
                out[name] = spec.default
                continue
            value = params[name]
            if spec.choices:
                if value not in spec.choices:
                    raise ConfigError(f'{self.id}.{name} must be one of {spec.choices}, '
                                      f'got {value!r}')
                out[name] = value
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f'{self.id}.{name} must be a number ({spec.unit}), '
                                  f'got {value!r}')
            value = float(value)
            if not (np.isfinite(value) and spec.low <= value <= spec.high):
                raise ConfigError(f'{self.id}.{name} = {value} {spec.unit} is outside '
                                  f'[{spec.low}, {spec.high}]')
            out[name] = value
        return out

    # -- model --------------------------------------------------------------------------
    def simulate(self, ctx: SimContext, params: dict, rng: np.random.Generator | None = None,
                 axis: str | None = None, **kwargs: Any) -> np.ndarray:
        """(N,) contribution of this effect to the measured rate of ``axis``, deg/h."""
        p = self.resolve(params)
        if self.kind == 'stochastic' and rng is None:
            raise ConfigError(f'{self.id}: a stochastic effect needs an np.random.Generator')
        out = self._simulate(ctx, p, rng, axis, **kwargs)
        return np.asarray(out, dtype=np.float64).reshape(len(ctx))

    @property
    def nonlinear(self) -> tuple[str, ...]:
        """Parameters the regressor needs (all but the linear coefficients)."""
        return tuple(n for n in self.parameters if n not in self.linear)

    def regressor(self, ctx: SimContext, axis: str | None, params: dict | None = None
                  ) -> np.ndarray:
        """(N, k) design columns; the effect is ``regressor @ coefs(params)``."""
        if self._regressor is None:
            raise ConfigError(f'{self.id} is stochastic: it has no regressor')
        spec = {n: self.parameters[n] for n in self.nonlinear}
        p = {}
        for name, s in spec.items():
            p[name] = (params or {}).get(name, s.default)
            if p[name] is None:
                raise ConfigError(f'{self.id}.regressor needs {name} ({s.unit})')
        cols = np.asarray(self._regressor(ctx, p, axis), dtype=np.float64)
        return cols.reshape(len(ctx), -1)

    def coefs(self, params: dict) -> np.ndarray:
        """Linear coefficients multiplying :meth:`regressor`'s columns."""
        p = self.resolve(params)
        return np.asarray(_COEFS[self.id](p), dtype=np.float64)

    def params_from_coefs(self, coefs: ArrayLike, nonlinear: dict | None = None) -> dict:
        """PHYSICS.md parameters from fitted coefficients (inverse of :meth:`coefs`)."""
        out = dict(nonlinear or {})
        out.update(_FROM_COEFS[self.id](np.asarray(coefs, dtype=np.float64).reshape(-1)))
        return out

    def avar(self, tau_s: ArrayLike, params: dict) -> np.ndarray:
        """Theoretical Allan variance of this effect, (deg/h)^2, at ``tau_s``."""
        if self._avar is None:
            raise ConfigError(f'{self.id} has no Allan-variance model')
        tau = np.asarray(tau_s, dtype=np.float64)
        return self._avar(tau, self.resolve(params))

    @property
    def has_avar(self) -> bool:
        """True when the effect has a theoretical Allan variance (:meth:`avar`)."""
        return self._avar is not None

    def grid(self, span_s: float, include: dict | None = None) -> list[dict]:
        """Nonlinear-parameter sets an identification searches, ``[{}]`` if none.

        ``span_s``: the longest time scale the data resolves (record length for
        deterministic effects, largest Allan τ for stochastic ones). ``include``: a set of
        nonlinear parameters to add to the grid (e.g. the simulation's own lag); only the
        swept names are taken from it.
        """
        if self._grid is None:
            return [{}]
        out = [dict(g) for g in self._grid(float(span_s))]
        if include and out and out[0]:
            extra = {k: float(include[k]) for k in out[0] if include.get(k) is not None}
            if len(extra) == len(out[0]) and extra not in out:
                out.append(extra)
                out.sort(key=lambda g: tuple(g[k] for k in sorted(g)))
        return out


# ---------------------------------------------------------------------------------------------
# helpers


def axis_index(axis: str | None, effect: str) -> int:
    if axis not in AXES:
        raise ConfigError(f'{effect}: axis must be one of {AXES}, got {axis!r}')
    return AXES.index(axis)


def earth_rate_sensor_dph(ctx: SimContext, latitude_deg: float) -> np.ndarray:
    """(N, 3) Earth rate in the sensor frame: R(q)^T · Ω_ie [0, cos φ, sin φ], deg/h."""
    phi = np.deg2rad(latitude_deg)
    r = ctx.rotation_matrices()
    # ENU components on sensor axes: row j of R^T is column j of R
    return EARTH_RATE_DPH * (np.cos(phi) * r[:, 1, :] + np.sin(phi) * r[:, 2, :])


def first_order_lag(x: np.ndarray, t_s: np.ndarray, lag_s: float) -> np.ndarray:
    """First-order lag y' = (x − y)/lag, y(0) = x(0), for an input held between samples.

    Exact discretisation per step, y_k = a_k·y_{k−1} + (1 − a_k)·x_k with
    a_k = exp(−Δt_k/lag): on a uniform time base (Δt constant to 1e-9) one recursive filter
    with the common step, otherwise the per-step recursion (gaps and jitter of a real
    recording are followed exactly).
    """
    x = np.asarray(x, dtype=np.float64)
    if lag_s <= 0:
        return x
    t_s = np.asarray(t_s, dtype=np.float64)
    dts = np.diff(t_s)
    dt = float((t_s[-1] - t_s[0]) / (len(t_s) - 1))
    if np.ptp(dts) <= 1e-9 * dt:
        from scipy.signal import lfilter  # lazy: keeps `fogdc --help` fast

        a = 1.0 - np.exp(-dt / lag_s)
        y, _ = lfilter([a], [1.0, -(1.0 - a)], x, zi=np.array([(1.0 - a) * x[0]]))
        return np.asarray(y)
    return _lag_steps(x, np.exp(-dts / lag_s))


def _lag_steps(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """y_0 = x_0, y_k = a_k y_{k−1} + (1 − a_k) x_k (a: (N−1,) per-step factors)."""
    from fog_drift_compensator.physics._kernels import lag_recursion

    return lag_recursion(np.ascontiguousarray(x), np.ascontiguousarray(a))


def _dt(ctx: SimContext) -> float:
    return 1.0 / ctx.rate_hz


def _white(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.standard_normal(n)


_FLICKER_CACHE: dict = {}


def flicker_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """Unit flicker (1/f) noise by Kasdin & Walter's fractional-difference filter, α = 1.

    h₀ = 1, h_k = h_{k−1}(α/2 + k − 1)/k convolved (by FFT) with unit white noise. For unit
    white input the one-sided PSD is ≈ 1/(π f) (per Hz, f in units of the sample rate
    times fs), so scaling by B gives S(f) = B²/(π f) and the Allan floor sqrt(2 ln2/π)·B
    (IEEE Std 952 eq. C.14 with its two-sided PSD B²/(2π f)).
    Kasdin, Proc. IEEE 83(5):802 (1995), eq. 116.
    """
    from scipy import fft as sfft  # lazy; pocketfft C++ is faster than numpy.fft

    m = sfft.next_fast_len(2 * n, real=True)
    key = (n, m)
    spectrum = _FLICKER_CACHE.get(key)
    if spectrum is None:
        k = np.arange(1, n)
        h = np.empty(n)
        h[0] = 1.0
        h[1:] = np.cumprod((0.5 + k - 1.0) / k)
        spectrum = sfft.rfft(h, m)
        _FLICKER_CACHE.clear()  # one length at a time: bounded memory
        _FLICKER_CACHE[key] = spectrum
    w = rng.standard_normal(n)
    y = sfft.irfft(sfft.rfft(w, m) * spectrum, m)[:n]
    return y


# ---------------------------------------------------------------------------------------------
# the effects: simulate / regressor / coefs / avar


def _const_sim(ctx: SimContext, p: dict, rng: object, axis: str | None) -> np.ndarray:
    return np.full(len(ctx), p['bias_dph'])


def _arw_sim(ctx: SimContext, p: dict, rng: Gen, axis: str | None) -> np.ndarray:
    # σ per sample = 60·N·√fs deg/h (PHYSICS.md)
    return 60.0 * p['arw_deg_rt_h'] * np.sqrt(ctx.rate_hz) * _white(rng, len(ctx))


def _arw_avar(tau: np.ndarray, p: dict) -> np.ndarray:
    return (60.0 * p['arw_deg_rt_h']) ** 2 / tau  # N²/τ, N in deg/h·√s


def _bi_sim(ctx: SimContext, p: dict, rng: Gen, axis: str | None) -> np.ndarray:
    return p['bi_dph'] * flicker_noise(len(ctx), rng)


def _bi_avar(tau: np.ndarray, p: dict) -> np.ndarray:
    return np.full_like(tau, 2.0 * np.log(2.0) / np.pi * p['bi_dph'] ** 2)


def _rrw_sim(ctx: SimContext, p: dict, rng: Gen, axis: str | None) -> np.ndarray:
    k_s = p['rrw_dph_rt_h'] / 60.0  # (deg/h)/√s
    steps = k_s * np.sqrt(_dt(ctx)) * _white(rng, len(ctx))
    return np.cumsum(steps)


def _rrw_avar(tau: np.ndarray, p: dict) -> np.ndarray:
    return (p['rrw_dph_rt_h'] / 60.0) ** 2 * tau / 3.0


def _ramp_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    return ctx.t_s / 3600.0


def _ramp_avar(tau: np.ndarray, p: dict) -> np.ndarray:
    return (p['ramp_dph_per_h'] / 3600.0) ** 2 * tau ** 2 / 2.0


def q_lattice_urad(q_urad: float) -> float:
    """Angle-increment lattice step S (µrad) of quantization coefficient Q = S/√12."""
    return q_urad * np.sqrt(12.0)


def _quant_sim(ctx: SimContext, p: dict, rng: np.random.Generator, axis: str | None,
               rate_dph: np.ndarray | None = None) -> np.ndarray:
    """Quantize the angle increments of ``rate_dph`` (default: the true rate of ``axis``).

    The accumulated angle θ_k = θ₀ + Σ ω dt (random θ₀ ∈ [0, S)) is floored to the lattice
    S = Q·√12; the output rate is Δ(⌊θ/S⌋·S)/dt. The returned contribution is quantized
    minus unquantized rate.
    """
    if rate_dph is None:
        rate_dph = ctx.true_rate_dph[:, axis_index(axis, 'quantization')]
    rate_dph = np.asarray(rate_dph, dtype=np.float64)
    s_rad = q_lattice_urad(p['q_urad']) * 1e-6
    if s_rad == 0:
        return np.zeros(len(ctx))
    dt = np.diff(ctx.t_s, prepend=ctx.t_s[0] - _dt(ctx))
    theta0 = rng.uniform(0.0, 1.0)  # in lattice steps
    theta = theta0 + np.cumsum(rate_dph / DPH_PER_RADPS * dt) / s_rad
    counts = np.floor(theta)
    dcounts = np.diff(counts, prepend=np.floor(theta0))
    return dcounts * s_rad * DPH_PER_RADPS / dt - rate_dph


def _quant_avar(tau: np.ndarray, p: dict) -> np.ndarray:
    q_dph_s = p['q_urad'] * 1e-6 * DPH_PER_RADPS  # Q in deg/h·s
    return 3.0 * q_dph_s ** 2 / tau ** 2


def _gm_sim(ctx: SimContext, p: dict, rng: Gen, axis: str | None) -> np.ndarray:
    """ḃ = −b/T + w, exact discretisation φ = e^{−dt/T}, stationary start."""
    from scipy.signal import lfilter

    n = len(ctx)
    phi = np.exp(-_dt(ctx) / p['tau_s'])
    w = p['sigma_dph'] * np.sqrt(1.0 - phi * phi) * _white(rng, n)
    b0 = p['sigma_dph'] * rng.standard_normal()
    y, _ = lfilter([1.0], [1.0, -phi], w, zi=np.array([phi * b0]))
    return y


def gauss_markov_avar(tau_s: ArrayLike, variance: float, tc_s: float) -> np.ndarray:
    """AVAR of a first-order Gauss-Markov process of variance σ², correlation time T.

    σ²(τ) = σ²·(2x − 3 + 4e^{−x} − e^{−2x})/x², x = τ/T, i.e.
    (2σ²T/τ)·[1 − (T/2τ)(3 − 4e^{−τ/T} + e^{−2τ/T})]; → 2σ²τ/(3T) for τ ≪ T (series below
    x = 1e-3, where the closed form cancels), → 2σ²T/τ for τ ≫ T (IEEE Std 952 Annex C,
    correlated noise). Any consistent time unit (s, or samples).
    """
    x = np.asarray(tau_s, dtype=np.float64) / float(tc_s)
    g = np.empty_like(x)
    small = x < 1e-3
    xs = x[~small]
    g[~small] = (2.0 * xs - 3.0 + 4.0 * np.exp(-xs) - np.exp(-2.0 * xs)) / xs ** 2
    g[small] = (2.0 / 3.0) * x[small] - 0.5 * x[small] ** 2
    return float(variance) * g


def _gm_avar(tau: np.ndarray, p: dict) -> np.ndarray:
    return gauss_markov_avar(tau, p['sigma_dph'] ** 2, p['tau_s'])


def _lagged_temp(ctx: SimContext, p: dict) -> np.ndarray:
    return first_order_lag(ctx.temperature_degC, ctx.t_s, p.get('lag_s') or 0.0)


def _temp_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    d = _lagged_temp(ctx, p) - p['t_ref_degC']
    return np.column_stack([d, d * d])


def temperature_rate_degC_per_min(ctx: SimContext, lag_s: float = 0.0) -> np.ndarray:
    """dT/dt of the lagged sensor temperature, degC/min (Shupe, Appl. Opt. 19:654).

    The Shupe bias follows the rate of change of the *coil* temperature, which trails the
    measured one: the lag acts on T, then T is differentiated (PHYSICS.md
    ``thermal_gradient_bias``).
    """
    temp = first_order_lag(ctx.temperature_degC, ctx.t_s, lag_s)
    return np.gradient(temp, ctx.t_s) * 60.0


def _shupe_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    return temperature_rate_degC_per_min(ctx, p['lag_s'])


def _warmup_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    return np.exp(-ctx.t_s / p['tau_s'])


def _earth_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    """Columns: north and up Earth-rate components on the axis; coefs Ω·[cos φ, sin φ]/Ω."""
    i = axis_index(axis, 'earth_rate')
    r = ctx.rotation_matrices()
    return EARTH_RATE_DPH * np.column_stack([r[:, 1, i], r[:, 2, i]])


def _rate(ctx: SimContext, axis: str | None, effect: str) -> np.ndarray:
    return ctx.true_rate_dph[:, axis_index(axis, effect)]


def _sf_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    return _rate(ctx, axis, 'scale_factor') * 1e-6


def _asym_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    return np.abs(_rate(ctx, axis, 'scale_factor_asymmetry')) * 1e-6


def _g_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    return ctx.accel_g[:, axis_index(axis, 'g_sensitivity')]


def _sin_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    arg = 2.0 * np.pi * p['frequency_hz'] * ctx.t_s
    return np.column_stack([np.sin(arg), np.cos(arg)])


def _sin_avar(tau: np.ndarray, p: dict) -> np.ndarray:
    """A² sin⁴(πfτ)/(πfτ)² (IEEE Std 952 eq. C.14, sinusoidal term)."""
    x = np.pi * p['frequency_hz'] * tau
    return p['amplitude_dph'] ** 2 * np.sin(x) ** 4 / np.maximum(x, 1e-300) ** 2


def _mag_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    if ctx.mag_gauss is None:
        raise ConfigError('magnetic_sensitivity needs a magnetic field in the context '
                          '(scenario magnetometer: true)')
    return ctx.mag_gauss[:, axis_index(axis, 'magnetic_sensitivity')]


def _mis_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    src = p['from_axis']
    if src == axis:
        raise ConfigError(f'misalignment.from_axis must differ from the axis ({axis})')
    return ctx.true_rate_dph[:, axis_index(src, 'misalignment')] * 1e-3


def hermite_interp(x_new: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation with ``np.gradient`` slopes (held constant outside)."""
    slope = np.gradient(y, x)
    step = (x[-1] - x[0]) / (x.shape[0] - 1)
    if np.ptp(np.diff(x)) <= 1e-9 * step:  # uniform time base: the interval by arithmetic
        j = np.floor((x_new - x[0]) / step).astype(np.int64)
        j = np.clip(j - (x[np.clip(j, 0, x.shape[0] - 1)] > x_new), 0, x.shape[0] - 2)
    else:
        j = np.clip(np.searchsorted(x, x_new, side='right') - 1, 0, x.shape[0] - 2)
    h = x[j + 1] - x[j]
    s = np.clip((x_new - x[j]) / h, 0.0, 1.0)
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * y[j] + (s3 - 2 * s2 + s) * h * slope[j]
            + (-2 * s3 + 3 * s2) * y[j + 1] + (s3 - s2) * h * slope[j + 1])


def _toff_sim(ctx: SimContext, p: dict, rng: object, axis: str | None) -> np.ndarray:
    """real(t) = sim(t − δ): the true rate seen δ late (cubic Hermite between samples),
    minus the true rate."""
    w = _rate(ctx, axis, 'time_offset')
    if p['offset_s'] == 0:
        return np.zeros_like(w)
    return hermite_interp(ctx.t_s - p['offset_s'], ctx.t_s, w) - w


def _toff_reg(ctx: SimContext, p: dict, axis: str | None) -> np.ndarray:
    """First-order linearisation: ω(t − δ) − ω(t) ≈ −δ·ω̇(t)."""
    return -np.gradient(_rate(ctx, axis, 'time_offset'), ctx.t_s)


def _linear_sim(effect_id: str, reg: Callable) -> Callable:
    """simulate = regressor @ coefs for the exactly linear deterministic effects."""
    def sim(ctx: SimContext, p: dict, rng: np.random.Generator | None,
            axis: str | None) -> np.ndarray:
        cols = np.asarray(reg(ctx, p, axis), dtype=np.float64).reshape(len(ctx), -1)
        return cols @ np.asarray(_COEFS[effect_id](p), dtype=np.float64)
    return sim


P = Parameter
_BIG = 1e6
EFFECTS: dict[str, Effect] = {}
_COEFS: dict[str, Callable] = {}
_FROM_COEFS: dict[str, Callable] = {}


def _add(effect_id: str, kind: str, description: str, params: list[Parameter],
         simulate: Callable | None = None, regressor: Callable | None = None,
         linear: tuple[str, ...] = (), coefs: Callable | None = None,
         from_coefs: Callable | None = None, avar: Callable | None = None, exact: bool = True,
         channels: tuple[str, ...] = (), channel: str | None = None,
         grid: Callable | None = None, magnitude: str = '') -> None:
    if regressor is not None:
        assert coefs is not None and from_coefs is not None
        _COEFS[effect_id] = coefs
        _FROM_COEFS[effect_id] = from_coefs
        if simulate is None:
            simulate = _linear_sim(effect_id, regressor)
    assert simulate is not None, effect_id
    EFFECTS[effect_id] = Effect(effect_id, {x.name: x for x in params}, kind, description,
                                simulate, regressor, tuple(linear), avar, exact,
                                tuple(channels), channel, grid, magnitude)


def _warmup_grid(span_s: float) -> list[dict]:
    """τ on a log grid up to a quarter of the record (the decay is < 2 % by its end); a
    record shorter than 4 min: from 2 % of the record to the record length."""
    if span_s < 240.0:
        return [{'tau_s': float(v)} for v in np.geomspace(span_s / 50.0, span_s, 18)]
    hi = max(60.0, span_s / 4.0)
    return [{'tau_s': float(v)} for v in np.geomspace(min(20.0, hi / 4.0), hi, 18)]


def _gm_grid(span_s: float) -> list[dict]:
    """Correlation times from 1 s (a record shorter than 100 s: 1 % of it) to the longest
    Allan τ."""
    lo = 1.0 if span_s >= 100.0 else max(span_s / 100.0, 1e-3)
    return [{'tau_s': float(v)} for v in np.geomspace(lo, max(10.0, span_s), 25)]


_add('constant_bias', 'deterministic', 'b: mean offset; ADEV unaffected',
     [P('bias_dph', 'deg/h', -_BIG, _BIG)],
     regressor=lambda ctx, p, axis: np.ones(len(ctx)), linear=('bias_dph',), channels=('t_s',),
     coefs=lambda p: [p['bias_dph']], from_coefs=lambda c: {'bias_dph': c[0]})
_add('angle_random_walk', 'stochastic', 'white rate noise, σ per sample = 60·N·√fs deg/h',
     [P('arw_deg_rt_h', 'deg/sqrt(h)', 0.0, 1e3)], simulate=_arw_sim, avar=_arw_avar,
     magnitude='arw_deg_rt_h', channels=('t_s',))
_add('bias_instability', 'stochastic', 'flicker (1/f) bias; ADEV floor ≈ 0.664·B',
     [P('bi_dph', 'deg/h', 0.0, 1e4)], simulate=_bi_sim, avar=_bi_avar, magnitude='bi_dph',
     channels=('t_s',))
_add('rate_random_walk', 'stochastic', 'integrated white noise; ADEV slope +1/2',
     [P('rrw_dph_rt_h', '(deg/h)/sqrt(h)', 0.0, 1e4)], simulate=_rrw_sim, avar=_rrw_avar,
     magnitude='rrw_dph_rt_h', channels=('t_s',))
_add('rate_ramp', 'deterministic', 'R·t (t in h); ADEV slope +1',
     [P('ramp_dph_per_h', '(deg/h)/h', -_BIG, _BIG)],
     regressor=_ramp_reg, linear=('ramp_dph_per_h',), avar=_ramp_avar, channels=('t_s',),
     channel='time', magnitude='ramp_dph_per_h',
     coefs=lambda p: [p['ramp_dph_per_h']], from_coefs=lambda c: {'ramp_dph_per_h': c[0]})
_add('quantization', 'stochastic', 'angle increments on a lattice S, Q = S/√12',
     [P('q_urad', 'urad', 0.0, 1e6)], simulate=_quant_sim, avar=_quant_avar, magnitude='q_urad',
     channels=('t_s', 'true_rate_dph'))
_add('gauss_markov', 'stochastic', 'first-order Markov ḃ = −b/τ + w, stationary σ',
     [P('sigma_dph', 'deg/h', 0.0, 1e4), P('tau_s', 's', 1e-6, 1e9)],
     simulate=_gm_sim, avar=_gm_avar, magnitude='sigma_dph', grid=_gm_grid, channels=('t_s',))
_add('temperature_bias', 'deterministic',
     'c₁(T−T_ref) + c₂(T−T_ref)², T through a first-order lag',
     [P('coef_dph_per_degC', 'deg/h/degC', -_BIG, _BIG),
      P('coef2_dph_per_degC2', 'deg/h/degC^2', -_BIG, _BIG, 0.0),
      P('lag_s', 's', 0.0, 1e7, 0.0), P('t_ref_degC', 'degC', -273.15, 1e3, 25.0)],
     regressor=_temp_reg, linear=('coef_dph_per_degC', 'coef2_dph_per_degC2'),
     channels=('t_s', 'temperature_degC'), channel='temperature',
     grid=lambda span: [{'lag_s': v} for v in (0.0, 30.0, 120.0, 600.0)],
     coefs=lambda p: [p['coef_dph_per_degC'], p['coef2_dph_per_degC2']],
     from_coefs=lambda c: {'coef_dph_per_degC': c[0],
                           'coef2_dph_per_degC2': c[1] if c.size > 1 else 0.0})
_add('thermal_gradient_bias', 'deterministic', 'Shupe: k·dT/dt, dT/dt in degC/min',
     [P('coef_dph_per_degC_per_min', 'deg/h/(degC/min)', -_BIG, _BIG),
      P('lag_s', 's', 0.0, 1e7, 0.0)],
     regressor=_shupe_reg, linear=('coef_dph_per_degC_per_min',),
     channels=('t_s', 'temperature_degC'), channel='temperature_rate',
     grid=lambda span: [{'lag_s': v} for v in (0.0, 60.0)],
     coefs=lambda p: [p['coef_dph_per_degC_per_min']],
     from_coefs=lambda c: {'coef_dph_per_degC_per_min': c[0]})
_add('warmup_transient', 'deterministic', 'A·exp(−t/τ) from power-on',
     [P('amplitude_dph', 'deg/h', -_BIG, _BIG), P('tau_s', 's', 1e-6, 1e9)],
     regressor=_warmup_reg, linear=('amplitude_dph',), channels=('t_s',), channel='time',
     grid=_warmup_grid,
     coefs=lambda p: [p['amplitude_dph']], from_coefs=lambda c: {'amplitude_dph': c[0]})
_add('earth_rate', 'deterministic', 'Ω_ie·[0, cos φ, sin φ] (ENU) rotated into the sensor',
     [P('latitude_deg', 'deg', -90.0, 90.0)],
     regressor=_earth_reg, linear=('latitude_deg',), channels=('orientation_xyzw',),
     channel='orientation',
     coefs=lambda p: [np.cos(np.deg2rad(p['latitude_deg'])),
                      np.sin(np.deg2rad(p['latitude_deg']))],
     from_coefs=lambda c: {'latitude_deg': float(np.rad2deg(np.arctan2(c[1], c[0])))})
_add('scale_factor', 'deterministic', 's₀·ω (ω: true rate excluding Earth rate)',
     [P('sf_ppm', 'ppm', -_BIG, _BIG)],
     regressor=_sf_reg, linear=('sf_ppm',), channels=('true_rate_dph',), channel='angular_rate',
     coefs=lambda p: [p['sf_ppm']], from_coefs=lambda c: {'sf_ppm': c[0]})
_add('scale_factor_asymmetry', 'deterministic', 's_a·|ω|',
     [P('asym_ppm', 'ppm', -_BIG, _BIG)],
     regressor=_asym_reg, linear=('asym_ppm',), channels=('true_rate_dph',),
     channel='abs_angular_rate',
     coefs=lambda p: [p['asym_ppm']], from_coefs=lambda c: {'asym_ppm': c[0]})
_add('g_sensitivity', 'deterministic', 'k·a along the axis (specific force, g)',
     [P('coef_dph_per_g', 'deg/h/g', -_BIG, _BIG)],
     regressor=_g_reg, linear=('coef_dph_per_g',), channels=('accel_g',), channel='accel',
     coefs=lambda p: [p['coef_dph_per_g']], from_coefs=lambda c: {'coef_dph_per_g': c[0]})
_add('sinusoidal', 'deterministic', 'A·sin(2πft + ϕ) (aliases if f > fs/2)',
     [P('amplitude_dph', 'deg/h', -_BIG, _BIG), P('frequency_hz', 'Hz', 0.0, 1e9),
      P('phase_rad', 'rad', -1e3, 1e3, 0.0, 'optional phase ϕ (extension, default 0)')],
     regressor=_sin_reg, linear=('amplitude_dph', 'phase_rad'), avar=_sin_avar,
     channels=('t_s',), magnitude='amplitude_dph',
     coefs=lambda p: [p['amplitude_dph'] * np.cos(p['phase_rad']),
                      p['amplitude_dph'] * np.sin(p['phase_rad'])],
     from_coefs=lambda c: {'amplitude_dph': float(np.hypot(c[0], c[1])),
                           'phase_rad': float(np.arctan2(c[1], c[0]))})
_add('magnetic_sensitivity', 'deterministic', 'k·B along the axis (gauss)',
     [P('coef_dph_per_gauss', 'deg/h/gauss', -_BIG, _BIG)],
     regressor=_mag_reg, linear=('coef_dph_per_gauss',), channels=('mag_gauss',),
     channel='mag',
     coefs=lambda p: [p['coef_dph_per_gauss']],
     from_coefs=lambda c: {'coef_dph_per_gauss': c[0]})
_add('misalignment', 'deterministic', "cross-coupling of another axis' rate",
     [P('angle_mrad', 'mrad', -1e3, 1e3),
      P('from_axis', '', 0, 0, choices=AXES)],
     regressor=_mis_reg, linear=('angle_mrad',), channels=('true_rate_dph',),
     channel='rate_{from_axis}',
     coefs=lambda p: [p['angle_mrad']], from_coefs=lambda c: {'angle_mrad': c[0]})
_add('time_offset', 'deterministic', 'real(t) = sim(t − δ); residual ≈ −δ·ω̇',
     [P('offset_s', 's', -1e3, 1e3)], simulate=_toff_sim,
     regressor=_toff_reg, linear=('offset_s',), exact=False, channels=('true_rate_dph',),
     channel='angular_acceleration',
     coefs=lambda p: [p['offset_s']], from_coefs=lambda c: {'offset_s': c[0]})

#: Effects the sensor adds that are not part of "drift" (PHYSICS.md: white noise, quantization).
NOISE_ONLY = ('angle_random_walk', 'quantization')
#: Effects that belong to the true inertial rate rather than to the sensor.
TRUTH_EFFECTS = ('earth_rate',)
#: Allan-variance terms of IEEE Std 952 (five-term model) by PHYSICS.md id.
ALLAN_TERMS = ('quantization', 'angle_random_walk', 'bias_instability', 'rate_random_walk',
               'rate_ramp')


def get_effect(effect_id: str) -> Effect:
    """Catalog entry by PHYSICS.md id; ConfigError naming the unknown id otherwise."""
    try:
        return EFFECTS[effect_id]
    except KeyError:
        raise ConfigError(f'unknown effect {effect_id!r} (known: {", ".join(EFFECTS)})'
                          ) from None


def model_avar(tau_s: ArrayLike, effects: dict[str, dict]) -> np.ndarray:
    """Sum of the theoretical Allan variances of ``effects`` ({id: params}) at ``tau_s``."""
    tau = np.asarray(tau_s, dtype=np.float64)
    total = np.zeros_like(tau)
    for effect_id, params in effects.items():
        eff = get_effect(effect_id)
        if eff._avar is not None:
            total = total + eff.avar(tau, params)
    return total
