"""Candidate effects of the shared PHYSICS.md catalog, as the diagnosis tests them.

Deterministic effects are linear in their amplitude once their nonlinear parameters (lags,
time constants) are fixed, so each candidate gives design columns for a grid of nonlinear
parameters, and a map from the fitted coefficients back to PHYSICS.md parameters (ids,
names and units exactly as in the catalog). Stochastic effects contribute additive terms
to the Allan variance (IEEE Std 952-1997, Annex C, eq. C.13 and the Gauss-Markov form).

The regressors here mirror the catalog's models; they are written out (rather than taken
from ``physics/``) because the diagnosis needs the *design* of each term on a recording's
channels, including the nonlinear-parameter grid, and must run on recordings with no
simulator model at all.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from fog_drift_compensator.diagnose.pair import DiagnosisPair
from fog_drift_compensator.frames import AXES

#: Earth rotation rate, deg/h (shared PHYSICS.md).
EARTH_RATE_DPH = 15.041067
#: Reference temperature when the sim model does not give one, degC.
DEFAULT_T_REF_DEGC = 25.0
#: Smoothing window for dT/dt, s (a noisy temperature channel differentiated raw would
#: bias the Shupe coefficient towards zero: errors in variables).
DTDT_SMOOTH_S = 20.0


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


def _sim_params(pair: DiagnosisPair, axis: str, effect: str) -> dict:
    if not pair.sim_model:
        return {}
    return dict((pair.sim_model.get(axis) or {}).get(effect) or {})


def first_order_lag(x: np.ndarray, t_s: np.ndarray, lag_s: float) -> np.ndarray:
    """First-order lag ``y' = (x - y) / lag`` (exact discretisation, uniform steps)."""
    if lag_s <= 0:
        return np.asarray(x, dtype=np.float64)
    dt = float(np.median(np.diff(t_s)))
    a = np.exp(-dt / lag_s)
    y, _ = signal.lfilter([1 - a], [1, -a], x, zi=[a * x[0]])
    return y


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    if width <= 1:
        return np.asarray(x, dtype=np.float64)
    c = np.concatenate(([0.0], np.cumsum(x)))
    half = width // 2
    n = x.shape[0]
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)


def rotation_rows(q_xyzw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows 1 (North) and 2 (Up) of the sensor->ENU rotation matrix, (N, 3) each.

    The ENU unit vector e_N seen in the sensor frame is ``R^T e_N = R[1, :]``.
    """
    q = q_xyzw / np.linalg.norm(q_xyzw, axis=1, keepdims=True)
    x, y, z, w = q.T
    north = np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], 1)
    up = np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], 1)
    return north, up


def deterministic_candidates(pair: DiagnosisPair, axis: str,
                             warmup_taus_s: np.ndarray | None = None) -> list[Candidate]:
    """All deterministic candidates testable on ``axis`` with the channels of ``pair``."""
    i = AXES.index(axis)
    t = pair.t_s - pair.t_s[0] * 0.0
    n = len(pair)
    duration = float(t[-1] - t[0])
    out: list[Candidate] = []
    sp = lambda eff: _sim_params(pair, axis, eff)  # noqa: E731

    # constant_bias
    b0 = float(sp('constant_bias').get('bias_dph', 0.0))
    out.append(Candidate(
        'constant_bias', None, lambda th: np.ones((n, 1)),
        lambda b, th, b0=b0: {'bias_dph': b0 + float(b[0])}))

    # rate_ramp
    r0 = float(sp('rate_ramp').get('ramp_dph_per_h', 0.0))
    out.append(Candidate(
        'rate_ramp', 'time', lambda th: (t / 3600.0)[:, None],
        lambda b, th, r0=r0: {'ramp_dph_per_h': r0 + float(b[0])}))

    # warmup_transient: A exp(-t / tau), tau on a log grid
    if warmup_taus_s is None:
        hi = max(60.0, duration / 4.0)  # decays to < 2 % within the record
        warmup_taus_s = np.geomspace(min(20.0, hi / 4), hi, 18)
    w0 = sp('warmup_transient')

    def _warm_params(b, th, w0=w0):
        return {'amplitude_dph': float(b[0]), 'tau_s': float(th['tau_s'])}

    out.append(Candidate(
        'warmup_transient', 'time', lambda th: np.exp(-t / th['tau_s'])[:, None], _warm_params,
        grid=[{'tau_s': float(v)} for v in warmup_taus_s]))
    if w0:
        # an existing warm-up with a wrong amplitude: same tau, amplitude correction
        out.append(Candidate(
            'warmup_transient', 'time',
            lambda th, w0=w0: np.exp(-t / float(w0['tau_s']))[:, None],
            lambda b, th, w0=w0: {'amplitude_dph': float(w0.get('amplitude_dph', 0.0))
                                  + float(b[0]), 'tau_s': float(w0['tau_s'])},
            key='warmup_transient_amplitude'))

    if pair.temperature_degC is not None and np.ptp(pair.temperature_degC) > 0.05:
        temp = pair.temperature_degC
        tb = sp('temperature_bias')
        t_ref = float(tb.get('t_ref_degC', DEFAULT_T_REF_DEGC))
        c10 = float(tb.get('coef_dph_per_degC', 0.0))
        lag0 = float(tb.get('lag_s', 0.0))
        lags = sorted({0.0, 30.0, 120.0, 600.0, lag0})
        cache: dict[float, np.ndarray] = {}

        def _tlag(lag):
            if lag not in cache:
                cache[lag] = first_order_lag(temp, t, lag)
            return cache[lag]

        def _temp_params(b, th, c10=c10, t_ref=t_ref):
            p = {'coef_dph_per_degC': c10 + float(b[0]), 't_ref_degC': t_ref}
            if th['lag_s'] > 0:
                p['lag_s'] = float(th['lag_s'])
            return p

        out.append(Candidate(
            'temperature_bias', 'temperature',
            lambda th: (_tlag(th['lag_s']) - t_ref)[:, None], _temp_params,
            grid=[{'lag_s': v} for v in lags]))

        tg = sp('thermal_gradient_bias')
        k0 = float(tg.get('coef_dph_per_degC_per_min', 0.0))
        glag0 = float(tg.get('lag_s', 0.0))
        width = max(1, int(round(DTDT_SMOOTH_S * pair.rate_hz)))
        smooth = moving_average(temp, width)
        dtdt = np.gradient(smooth, t) * 60.0  # degC/min

        def _grad_params(b, th, k0=k0):
            p = {'coef_dph_per_degC_per_min': k0 + float(b[0])}
            if th['lag_s'] > 0:
                p['lag_s'] = float(th['lag_s'])
            return p

        out.append(Candidate(
            'thermal_gradient_bias', 'temperature_rate',
            lambda th: first_order_lag(dtdt, t, th['lag_s'])[:, None], _grad_params,
            grid=[{'lag_s': v} for v in sorted({0.0, 60.0, glag0})]))

    if pair.orientation_xyzw is not None:
        north, up = rotation_rows(pair.orientation_xyzw)
        cols = EARTH_RATE_DPH * np.stack([north[:, i], up[:, i]], 1)
        er = sp('earth_rate')
        phi0 = np.deg2rad(float(er['latitude_deg'])) if 'latitude_deg' in er else None

        def _earth_params(b, th, phi0=phi0, cols=cols):
            a0 = np.cos(phi0) if phi0 is not None else 0.0
            s0 = np.sin(phi0) if phi0 is not None else 0.0
            ca, sa = a0 + float(b[0]), s0 + float(b[1])
            var_n = float(np.var(cols[:, 0]))
            var_u = float(np.var(cols[:, 1]))
            if var_u < 1e-6 * max(var_n, 1e-300) and var_n > 0:
                lat = np.degrees(np.arccos(np.clip(ca, -1.0, 1.0)))
            elif var_n < 1e-6 * max(var_u, 1e-300) and var_u > 0:
                lat = np.degrees(np.arcsin(np.clip(sa, -1.0, 1.0)))
            else:
                lat = np.degrees(np.arctan2(sa, ca))
            mag = float(np.hypot(ca, sa)) if var_n > 0 and var_u > 0 else None
            out = {'latitude_deg': float(lat)}
            if mag is not None:
                out['_magnitude'] = mag  # |fit| / Omega_ie, checked, not reported
            return out

        out.append(Candidate('earth_rate', 'orientation', lambda th, c=cols: c, _earth_params))

    w = pair.motion_rate_dph
    if np.ptp(w[:, i]) > 0:
        s0 = float(sp('scale_factor').get('sf_ppm', 0.0))
        a0 = float(sp('scale_factor_asymmetry').get('asym_ppm', 0.0))
        out.append(Candidate(
            'scale_factor', 'angular_rate', lambda th: (w[:, i] * 1e-6)[:, None],
            lambda b, th, s0=s0: {'sf_ppm': s0 + float(b[0])}))
        out.append(Candidate(
            'scale_factor_asymmetry', 'abs_angular_rate',
            lambda th: (np.abs(w[:, i]) * 1e-6)[:, None],
            lambda b, th, a0=a0: {'asym_ppm': a0 + float(b[0])}))
        wdot = np.gradient(w[:, i], t)  # deg/h per s

        out.append(Candidate(
            'time_offset', 'angular_acceleration', lambda th: (-wdot)[:, None],
            lambda b, th: {'offset_s': float(b[0])}))
    mis = sp('misalignment')
    for j, other in enumerate(AXES):
        if j == i or np.ptp(w[:, j]) <= 0:
            continue
        m0 = float(mis.get('angle_mrad', 0.0)) if mis.get('from_axis') == other else 0.0
        out.append(Candidate(
            'misalignment', f'rate_{other}', lambda th, j=j: (w[:, j] * 1e-3)[:, None],
            lambda b, th, m0=m0, other=other: {'angle_mrad': m0 + float(b[0]),
                                               'from_axis': other},
            key=f'misalignment_from_{other}'))

    if pair.accel_g is not None and np.ptp(pair.accel_g[:, i]) > 0:
        g0 = float(sp('g_sensitivity').get('coef_dph_per_g', 0.0))
        acc = pair.accel_g
        out.append(Candidate(
            'g_sensitivity', 'accel', lambda th: acc[:, i:i + 1],
            lambda b, th, g0=g0: {'coef_dph_per_g': g0 + float(b[0])}))
    if pair.mag_gauss is not None and np.ptp(pair.mag_gauss[:, i]) > 0:
        k0 = float(sp('magnetic_sensitivity').get('coef_dph_per_gauss', 0.0))
        mag = pair.mag_gauss
        out.append(Candidate(
            'magnetic_sensitivity', 'mag', lambda th: mag[:, i:i + 1],
            lambda b, th, k0=k0: {'coef_dph_per_gauss': k0 + float(b[0])}))
    return out


# --------------------------------------------------------------------------- stochastic

#: deg -> urad
_URAD_PER_DEG = np.pi / 180.0 * 1e6


def gm_avar_shape(tau_s: np.ndarray, tc_s: float) -> np.ndarray:
    """Allan variance of a first-order Gauss-Markov process of unit variance.

    sigma^2(tau) = (T^2/tau^2) (2 tau/T - 3 + 4 e^{-tau/T} - e^{-2 tau/T}) times the process
    variance (limits: (2/3) tau/T for tau << T, 2 T/tau for tau >> T).
    """
    x = np.asarray(tau_s, dtype=np.float64) / tc_s
    small = x < 1e-3
    g = np.empty_like(x)
    xs = x[~small]
    g[~small] = (2 * xs - 3 + 4 * np.exp(-xs) - np.exp(-2 * xs)) / xs ** 2
    g[small] = (2.0 / 3.0) * x[small] - 0.5 * x[small] ** 2
    return g


@dataclass
class StochasticCandidate:
    """An additive Allan-variance term ``c * shape(tau)``, c a squared magnitude."""

    effect: str
    shape: Callable[[np.ndarray], np.ndarray]
    params: Callable[[float, dict], dict | None]  # (c_total, theta) -> params, None if c < 0
    grid: list[dict] = field(default_factory=lambda: [{}])
    sim_c: Callable[[dict], float] = lambda th: 0.0  # the sim model's value of c


def _sqrt_or_none(c):
    return float(np.sqrt(c)) if c > 0 else None


def stochastic_candidates(sim_params: dict, tau_max_s: float) -> list[StochasticCandidate]:
    """ARW, RRW, bias instability, quantization and Gauss-Markov Allan-variance terms.

    Units (shared PHYSICS.md): AVAR in (deg/h)^2 with tau in s:
    ARW ``3600 N^2 / tau`` (N in deg/sqrt(h)); RRW ``K^2 tau / (3 * 3600)`` (K in
    (deg/h)/sqrt(h)); bias instability ``(2 ln 2 / pi) B^2``; quantization
    ``3 (3600 Q)^2 / tau^2`` with Q the angle quantization noise in deg, Q = S/sqrt(12)
    for a lattice step S; Gauss-Markov ``sigma^2 g(tau; T_c)``.
    """
    sp = sim_params or {}
    out: list[StochasticCandidate] = []

    arw0 = float((sp.get('angle_random_walk') or {}).get('arw_deg_rt_h', 0.0))
    out.append(StochasticCandidate(
        'angle_random_walk', lambda tau: 3600.0 / tau,
        lambda c, th: (None if c <= 0 else {'arw_deg_rt_h': float(np.sqrt(c))}),
        sim_c=lambda th, a=arw0: a * a))
    rrw0 = float((sp.get('rate_random_walk') or {}).get('rrw_dph_rt_h', 0.0))
    out.append(StochasticCandidate(
        'rate_random_walk', lambda tau: tau / (3.0 * 3600.0),
        lambda c, th: (None if c <= 0 else {'rrw_dph_rt_h': float(np.sqrt(c))}),
        sim_c=lambda th, a=rrw0: a * a))
    bi0 = float((sp.get('bias_instability') or {}).get('bi_dph', 0.0))
    out.append(StochasticCandidate(
        'bias_instability', lambda tau: np.full_like(tau, 2 * np.log(2) / np.pi),
        lambda c, th: (None if c <= 0 else {'bi_dph': float(np.sqrt(c))}),
        sim_c=lambda th, a=bi0: a * a))
    q0 = float((sp.get('quantization') or {}).get('q_urad', 0.0))
    # q_urad is the quantization coefficient Q (lattice step S = Q sqrt(12), PHYSICS.md;
    # as physics.effects): AVAR = 3 Q^2 / tau^2 with Q converted to (deg/h) s
    qfac = 3.0 * (3600.0 / _URAD_PER_DEG) ** 2
    out.append(StochasticCandidate(
        'quantization', lambda tau: qfac / tau ** 2,
        lambda c, th: (None if c <= 0 else {'q_urad': float(np.sqrt(c))}),
        sim_c=lambda th, a=q0: a * a))
    gm0 = sp.get('gauss_markov') or {}
    tcs = np.geomspace(1.0, max(10.0, tau_max_s), 25)
    out.append(StochasticCandidate(
        'gauss_markov', None,  # shape depends on theta
        lambda c, th: (None if c <= 0 else {'sigma_dph': float(np.sqrt(c)),
                                            'tau_s': float(th['tau_s'])}),
        grid=[{'tau_s': float(v)} for v in tcs],
        sim_c=lambda th, g=gm0: (float(g.get('sigma_dph', 0.0)) ** 2
                                 if g and abs(float(g.get('tau_s', 0)) - th['tau_s'])
                                 < 1e-9 else 0.0)))
    return out


def stochastic_shape(cand: StochasticCandidate, tau: np.ndarray, theta: dict) -> np.ndarray:
    if cand.effect == 'gauss_markov':
        return gm_avar_shape(tau, theta['tau_s'])
    return cand.shape(tau)


def sim_avar(sim_params: dict, tau: np.ndarray) -> np.ndarray:
    """Theoretical AVAR of the sim model's stochastic terms, (deg/h)^2."""
    total = np.zeros_like(np.asarray(tau, dtype=np.float64))
    for cand in stochastic_candidates(sim_params, float(np.max(tau))):
        if cand.effect == 'gauss_markov':
            g = (sim_params or {}).get('gauss_markov') or {}
            if g:
                total += float(g['sigma_dph']) ** 2 * gm_avar_shape(tau, float(g['tau_s']))
        else:
            total += cand.sim_c({}) * cand.shape(tau)
    return total
