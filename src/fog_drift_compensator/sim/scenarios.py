"""Motion scenarios: static, multi_position, rate_table, vehicle -> SimContext.

Every scenario produces ZYX Euler angles (yaw ψ about ENU up, pitch θ, roll φ; sensor->ENU
rotation R = Rz(ψ)·Ry(θ)·Rx(φ); yaw 0 = sensor x pointing East, REP 103) and their rates;
the orientation quaternion follows from the angles and the body rate from the Euler
kinematics ω = [φ̇ − ψ̇ sin θ, θ̇ cos φ + ψ̇ cos θ sin φ, −θ̇ sin φ + ψ̇ cos θ cos φ], so the
true rate and the orientation are consistent by construction. Specific force is
Rᵀ(a_ENU + g·up) in g; the magnetic field Rᵀ·B_ENU in gauss.
"""

from __future__ import annotations

import numpy as np

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import G0
from fog_drift_compensator.physics.context import AXES, SimContext

DPH_PER_DPS = 3600.0
#: scenario type -> {key: default (None = required)}
SCENARIO_KEYS: dict[str, dict] = {
    'static': {'yaw_deg': 0.0, 'pitch_deg': 0.0, 'roll_deg': 0.0},
    'multi_position': {'positions': None, 'transition_s': 10.0, 'repeat': True},
    'rate_table': {'axis': 'z', 'yaw_deg': 0.0, 'profile': 'steps', 'steps': None,
                   'sines': None, 'ramp_s': 1.0, 'repeat': True},
    'vehicle': {'yaw_deg': 0.0, 'stop_s': 60.0, 'drive_s': 120.0, 'cruise_mps': 10.0,
                'accel_s': 10.0, 'turn_rate_dps': 10.0, 'turn_period_s': 30.0,
                'vibration_deg': 0.5, 'vibration_hz': 1.5},
}
POSITION_KEYS = {'yaw_deg': 0.0, 'pitch_deg': 0.0, 'roll_deg': 0.0, 'dwell_s': None}
STEP_KEYS = {'rate_dps': None, 'duration_s': None}
SINE_KEYS = {'amplitude_dps': None, 'frequency_hz': None, 'phase_deg': 0.0}
#: sensor axis pointing up on the rate table -> (pitch, roll) in degrees
_TABLE_MOUNT = {'z': (0.0, 0.0), 'x': (-90.0, 0.0), 'y': (0.0, 90.0)}


def euler_to_quat(yaw, pitch, roll) -> np.ndarray:
    """(N, 4) [x, y, z, w] of R = Rz(yaw)·Ry(pitch)·Rx(roll), angles in rad."""
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    return np.stack(np.broadcast_arrays(
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy), axis=-1)


def euler_rates_to_body(pitch, roll, dyaw, dpitch, droll) -> np.ndarray:
    """(N, 3) body angular rate from ZYX Euler angles and rates (same units as the rates)."""
    sp, cp = np.sin(pitch), np.cos(pitch)
    sr, cr = np.sin(roll), np.cos(roll)
    return np.stack(np.broadcast_arrays(
        droll - dyaw * sp,
        dpitch * cr + dyaw * cp * sr,
        -dpitch * sr + dyaw * cp * cr), axis=-1)


def _matrix(q):
    from fog_drift_compensator.frames import quat_to_matrix

    return quat_to_matrix(q)


def _build(t, yaw, pitch, roll, dyaw, dpitch, droll, acc_enu, mag_enu) -> SimContext:
    """Angles in rad, rates in rad/s, acc_enu (N, 3) m/s² without gravity."""
    n = t.shape[0]
    q = euler_to_quat(*(np.broadcast_to(a, (n,)) for a in (yaw, pitch, roll)))
    w_radps = euler_rates_to_body(np.broadcast_to(pitch, (n,)), np.broadcast_to(roll, (n,)),
                                  np.broadcast_to(dyaw, (n,)), np.broadcast_to(dpitch, (n,)),
                                  np.broadcast_to(droll, (n,)))
    r = _matrix(q)
    f_enu = np.broadcast_to(acc_enu, (n, 3)) / G0 + np.array([0.0, 0.0, 1.0])
    accel = np.einsum('nji,nj->ni', r, f_enu)  # Rᵀ f
    mag = None
    if mag_enu is not None:
        mag = np.einsum('nji,j->ni', r, np.asarray(mag_enu, dtype=np.float64))
    ctx = SimContext(t, np.rad2deg(w_radps) * DPH_PER_DPS, q, np.zeros(n), accel, mag)
    ctx._cache['rotation'] = (id(ctx.orientation_xyzw), r)  # computed once
    return ctx


def _time_base(rate_hz: float, duration_s: float) -> np.ndarray:
    n = int(round(duration_s * rate_hz))
    if n < 2:
        raise ConfigError(f'duration_s * rate_hz must give >= 2 samples, got {n}')
    return np.arange(n, dtype=np.float64) / rate_hz


def static(t, p, rng, mag_enu):
    n = t.shape[0]
    z = np.zeros(n)
    return _build(t, np.deg2rad(p['yaw_deg']), np.deg2rad(p['pitch_deg']),
                  np.deg2rad(p['roll_deg']), z, z, z, np.zeros(3), mag_enu)


def multi_position(t, p, rng, mag_enu):
    """Dwell at each position, then rotate to the next at constant Euler rates over
    ``transition_s`` (cycling through the list when ``repeat``)."""
    pos = p['positions']
    if not pos:
        raise ConfigError('scenario.positions must list at least one position')
    ang = np.deg2rad([[q['yaw_deg'], q['pitch_deg'], q['roll_deg']] for q in pos])
    dwell = np.array([float(q['dwell_s']) for q in pos])
    if np.any(dwell <= 0) or p['transition_s'] < 0:
        raise ConfigError('scenario.positions[].dwell_s must be > 0 and transition_s >= 0')
    # knots: (time, angles) at the start and end of every dwell
    knots_t, knots_a = [], []
    tk, k = 0.0, 0
    while tk <= t[-1]:
        i = k % len(pos)
        if k >= len(pos) and not p['repeat']:
            break
        knots_t += [tk, tk + dwell[i]]
        knots_a += [ang[i], ang[i]]
        tk += dwell[i] + p['transition_s']
        k += 1
    knots_t = np.asarray(knots_t)
    knots_a = np.asarray(knots_a)
    if p['transition_s'] == 0:  # instantaneous: keep the knots distinct
        knots_t[2::2] += 1e-9
    angles = np.column_stack([np.interp(t, knots_t, knots_a[:, j]) for j in range(3)])
    slopes = np.diff(knots_a, axis=0) / np.diff(knots_t)[:, None]
    seg = np.clip(np.searchsorted(knots_t, t, side='right') - 1, 0, len(slopes) - 1)
    rates = slopes[seg]
    rates[t >= knots_t[-1]] = 0.0
    return _build(t, angles[:, 0], angles[:, 1], angles[:, 2], rates[:, 0], rates[:, 1],
                  rates[:, 2], np.zeros(3), mag_enu)


def rate_table(t, p, rng, mag_enu):
    """Single-axis table: the chosen sensor axis points up; steps or a sum of sines (deg/s)."""
    if p['axis'] not in AXES:
        raise ConfigError(f"scenario.axis must be one of {AXES}, got {p['axis']!r}")
    pitch, roll = (np.deg2rad(v) for v in _TABLE_MOUNT[p['axis']])
    if p['profile'] == 'steps':
        steps = p['steps']
        if not steps:
            raise ConfigError('scenario.steps must list at least one {rate_dps, duration_s}')
        rates = np.array([s['rate_dps'] for s in steps], dtype=np.float64)
        durs = np.array([s['duration_s'] for s in steps], dtype=np.float64)
        if np.any(durs <= 0) or p['ramp_s'] < 0:
            raise ConfigError('scenario.steps[].duration_s must be > 0, ramp_s >= 0')
        # knots of a piecewise-linear rate: from the previous rate to r_i over ramp_s
        ramp = min(float(p['ramp_s']), float(durs.min()))
        kt, kr, t0, i = [0.0], [0.0], 0.0, 0
        while t0 <= t[-1]:
            if i >= len(rates) and not p['repeat']:
                break
            r_i, d_i = rates[i % len(rates)], durs[i % len(rates)]
            kt += [t0 + max(ramp, 1e-9), t0 + d_i]
            kr += [r_i, r_i]
            t0, i = t0 + d_i, i + 1
        w_dps = np.interp(t, kt, kr)
        yaw = np.deg2rad(p['yaw_deg']) + np.deg2rad(_cumtrapz(w_dps, t))
    elif p['profile'] == 'sines':
        sines = p['sines']
        if not sines:
            raise ConfigError('scenario.sines must list at least one {amplitude_dps, '
                              'frequency_hz}')
        w_dps = np.zeros_like(t)
        ang = np.zeros_like(t)
        for s in sines:
            f, a, ph = s['frequency_hz'], s['amplitude_dps'], np.deg2rad(s['phase_deg'])
            if f <= 0:
                raise ConfigError('scenario.sines[].frequency_hz must be > 0')
            w_dps += a * np.sin(2 * np.pi * f * t + ph)
            ang += a / (2 * np.pi * f) * (np.cos(ph) - np.cos(2 * np.pi * f * t + ph))
        yaw = np.deg2rad(p['yaw_deg'] + ang)
    else:
        raise ConfigError(f"scenario.profile must be 'steps' or 'sines', got {p['profile']!r}")
    z = np.zeros_like(t)
    return _build(t, yaw, pitch, roll, np.deg2rad(w_dps), z, z, np.zeros(3), mag_enu)


def _cumtrapz(y, t):
    out = np.zeros_like(y)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))
    return out


def vehicle(t, p, rng, mag_enu):
    """Ground vehicle: stops of ``stop_s`` alternating with drives of ``drive_s``.

    During a drive the speed rises to ``cruise_mps`` and back over ``accel_s`` (raised-cosine
    ramps), the yaw rate is a random sum of two sines of ``turn_rate_dps`` amplitude and
    about ``turn_period_s`` period, and pitch/roll vibrate by ``vibration_deg`` at
    ``vibration_hz``; all windowed by sin² so that every stop is truly static. Random phases
    come from the scenario generator (seeded: reproducible).
    """
    stop, drive = float(p['stop_s']), float(p['drive_s'])
    if stop < 0 or drive <= 0 or p['accel_s'] <= 0 or p['accel_s'] * 2 > drive:
        raise ConfigError('scenario: need stop_s >= 0, drive_s > 0 and 0 < 2*accel_s <= drive_s')
    period = stop + drive
    tau = np.mod(t, period) - stop  # time into the drive (<0: stopped)
    k = np.floor(t / period).astype(np.int64)
    ncyc = int(k.max()) + 1
    driving = tau >= 0
    u = np.clip(tau / drive, 0.0, 1.0)
    win = np.where(driving, np.sin(np.pi * u) ** 2, 0.0)
    dwin = np.where(driving, np.pi / drive * np.sin(2 * np.pi * u), 0.0)
    # speed: raised-cosine ramps of accel_s at both ends of the drive (analytic derivative)
    acc_s = p['accel_s']
    up = np.clip(tau / acc_s, 0.0, 1.0)
    down = np.clip((drive - tau) / acc_s, 0.0, 1.0)
    x = np.minimum(up, down)
    dx = np.where(x >= 1.0, 0.0, np.where(up <= down, 1.0 / acc_s, -1.0 / acc_s))
    speed = np.where(driving, p['cruise_mps'] * 0.5 * (1 - np.cos(np.pi * x)), 0.0)
    dspeed = np.where(driving, p['cruise_mps'] * 0.5 * np.pi * np.sin(np.pi * x) * dx, 0.0)
    phases = rng.uniform(0, 2 * np.pi, size=(ncyc, 4))
    f1 = 1.0 / p['turn_period_s']
    f2 = 1.7 * f1
    dyaw_dps = p['turn_rate_dps'] * win * (
        0.6 * np.sin(2 * np.pi * f1 * tau + phases[k, 0])
        + 0.4 * np.sin(2 * np.pi * f2 * tau + phases[k, 1]))
    yaw = np.deg2rad(p['yaw_deg']) + np.deg2rad(_cumtrapz(dyaw_dps, t))
    amp = np.deg2rad(p['vibration_deg'])
    w_p = 2 * np.pi * p['vibration_hz']
    w_r = 1.3 * w_p
    arg_p = w_p * tau + phases[k, 2]
    arg_r = w_r * tau + phases[k, 3]
    pitch = amp * win * np.sin(arg_p)
    roll = amp * win * np.sin(arg_r)
    dpitch = amp * (dwin * np.sin(arg_p) + win * w_p * np.cos(arg_p))
    droll = amp * (dwin * np.sin(arg_r) + win * w_r * np.cos(arg_r))
    dyaw = np.deg2rad(dyaw_dps)
    c, s = np.cos(yaw), np.sin(yaw)
    acc = np.column_stack([dspeed * c - speed * dyaw * s, dspeed * s + speed * dyaw * c,
                           np.zeros_like(t)])
    return _build(t, yaw, pitch, roll, dyaw, dpitch, droll, acc, mag_enu)


SCENARIOS = {'static': static, 'multi_position': multi_position, 'rate_table': rate_table,
             'vehicle': vehicle}


def build_context(scenario: dict, rate_hz: float, duration_s: float,
                  rng: np.random.Generator, mag_enu=None) -> SimContext:
    """SimContext of a validated ``scenario`` section (temperature set separately)."""
    t = _time_base(rate_hz, duration_s)
    kind = scenario['type']
    if kind not in SCENARIOS:
        raise ConfigError(f'unknown scenario {kind!r} (known: {", ".join(SCENARIOS)})')
    return SCENARIOS[kind](t, scenario, rng, mag_enu)
