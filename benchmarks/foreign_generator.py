"""A gyro generator that shares no code with ``fog_drift_compensator.physics`` (numpy only).

Written from the formulas of PHYSICS.md (model of one axis
ω̃ = (1 + s₀)·ω + Σ effects + white noise + quantization, Earth rate Ω_ie·[0, cos φ, sin φ]
in ENU rotated into the sensor frame) to test ``fogdc diagnose`` on simulations it did not
make: its own random streams, its own discretisations (GM by a plain Euler-free AR(1),
flicker by FFT shaping, quantization on the cumulated angle), its own motion profiles.
Only the bag writer of the project is used, to put the result on the wire (Imu +
Temperature topics, optionally a true-rate topic under a name of the caller's choice).

    rec = generate(spec, seed)          # dict of arrays (t_s, rate_dph, quat_xyzw, ...)
    write_bag(path, rec, truth_topic=None)
"""

from __future__ import annotations

import numpy as np

OMEGA_IE_DPH = 15.041067  # PHYSICS.md
DPH_PER_RADPS = 180.0 / np.pi * 3600.0


def yaw_quat(yaw_rad: np.ndarray) -> np.ndarray:
    """Sensor->ENU quaternion [x, y, z, w] of a rotation by ``yaw`` about the up axis."""
    yaw_rad = np.asarray(yaw_rad, dtype=np.float64)
    return np.stack([np.zeros_like(yaw_rad), np.zeros_like(yaw_rad), np.sin(yaw_rad / 2),
                     np.cos(yaw_rad / 2)], 1)


def profile(spec: dict, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(true body rate (N, 3) deg/h without Earth rate, yaw (N,) rad) of a motion profile.

    ``{'type': 'static', 'yaw_deg': a}``; ``{'type': 'table', 'steps_dps': [...],
    'step_s': [...]}`` (rate steps about z with 2 s linear ramps, repeated).
    """
    n = t.shape[0]
    w = np.zeros((n, 3))
    kind = spec.get('type', 'static')
    if kind == 'static':
        yaw = np.full(n, np.radians(spec.get('yaw_deg', 0.0)))
        return w, yaw
    if kind == 'headings':  # dwell at yaw positions, turning between them about z
        yaws = np.radians(np.asarray(spec['yaw_deg'], dtype=np.float64))
        dwell, turn = float(spec['dwell_s']), float(spec['transition_s'])
        period = len(yaws) * (dwell + turn)
        tp = np.mod(t, period)
        k = (tp // (dwell + turn)).astype(int)
        frac = np.clip((tp - k * (dwell + turn) - dwell) / turn, 0.0, 1.0)
        nxt = yaws[(k + 1) % len(yaws)]
        step = np.mod(nxt - yaws[k] + np.pi, 2 * np.pi) - np.pi
        yaw = yaws[k] + step * frac
        moving = (frac > 0) & (frac < 1)
        w[:, 2] = np.where(moving, np.degrees(step / turn) * 3600.0, 0.0)
        return w, yaw
    if kind != 'table':
        raise ValueError(kind)
    rates = np.asarray(spec['steps_dps'], dtype=np.float64)
    durs = np.asarray(spec['step_s'], dtype=np.float64)
    period = durs.sum()
    edges = np.concatenate(([0.0], np.cumsum(durs)))
    tp = np.mod(t, period)
    k = np.clip(np.searchsorted(edges, tp, side='right') - 1, 0, len(rates) - 1)
    target = rates[k]
    prev = rates[k - 1]
    ramp = np.clip((tp - edges[k]) / 2.0, 0.0, 1.0)
    wz_dps = prev + (target - prev) * ramp
    w[:, 2] = wz_dps * 3600.0
    dt = np.diff(t, prepend=t[0])
    yaw = np.radians(np.cumsum(wz_dps * dt))
    return w, yaw


def temperature(spec: dict | None, t: np.ndarray) -> np.ndarray:
    """degC: constant, sinusoid, or a trapezoid of ramps (rate degC/min, hold, repeat)."""
    spec = spec or {'type': 'constant', 'value_degC': 25.0}
    if spec['type'] == 'constant':
        return np.full(t.shape[0], float(spec['value_degC']))
    if spec['type'] == 'sinusoid':
        return spec['mean_degC'] + spec['amplitude_degC'] * np.sin(2 * np.pi * t
                                                                  / spec['period_s'])
    if spec['type'] == 'trapezoid':  # hold, heat, hold, cool at +-rate, repeated
        hold, ramp, r = spec['hold_s'], spec['ramp_s'], spec['rate_degC_per_min'] / 60.0
        period = 2 * (hold + ramp)
        tp = np.mod(t, period)
        up = np.clip(tp - hold, 0, ramp)
        down = np.clip(tp - 2 * hold - ramp, 0, ramp)
        return spec['start_degC'] + r * (up - down)
    raise ValueError(spec['type'])


def pink(n: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-variance-scaled 1/f noise by FFT shaping (PSD ∝ 1/f), zero mean."""
    f = np.fft.rfftfreq(2 * n)
    f[0] = f[1]
    spec = (rng.standard_normal(f.shape[0]) + 1j * rng.standard_normal(f.shape[0])) / np.sqrt(f)
    x = np.fft.irfft(spec)[:n]
    return x


def flicker_dph(n: int, fs: float, bi_dph: float, rng: np.random.Generator) -> np.ndarray:
    """Flicker noise whose Allan deviation floor is 0.664·B (IEEE 952: σ² = 2 ln2/π B²).

    A 1/f PSD S(f) = h₋₁/f has Allan variance 2 ln2 h₋₁; so h₋₁ = B²/π. The FFT-shaped
    series is scaled to that PSD level: its periodogram level is measured at mid-band.
    """
    x = pink(n, rng)
    # one-sided PSD level of x times f, averaged over the middle decades
    spec = np.abs(np.fft.rfft(x)) ** 2 * 2.0 / (fs * n)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    band = (f > fs * 1e-3) & (f < fs * 1e-1)
    h = float(np.mean(spec[band] * f[band]))
    return x * np.sqrt(bi_dph ** 2 / np.pi / h)


def _library_noise(kind: str, n: int, fs: float, value: float, seed: int) -> np.ndarray:
    """Flicker (1/f, ``colorednoise.powerlaw_psd_gaussian(1, n)``) or random walk
    (``allantools.noise.brown``) from well-kept libraries (not this generator), scaled to
    the PHYSICS.md magnitude (flicker: PSD h₋₁ = B²/π so that the ADEV floor is 0.664·B;
    random walk: increments K/60/√fs (deg/h)/sample)."""
    if kind == 'pink':
        import colorednoise

        x = colorednoise.powerlaw_psd_gaussian(1.0, n, random_state=seed)
        x = x - x.mean()
        spec = np.abs(np.fft.rfft(x)) ** 2 * 2.0 / (fs * n)
        f = np.fft.rfftfreq(n, 1.0 / fs)
        band = (f > fs * 1e-3) & (f < fs * 1e-1)
        return x * np.sqrt(value ** 2 / np.pi / float(np.mean(spec[band] * f[band])))
    import allantools.noise as an

    np.random.seed(seed % (2 ** 32))  # allantools draws from numpy's global generator
    x = an.brown(n, fs=fs)
    return (x - x[0]) * (value / 60.0 / np.sqrt(fs)) / float(np.std(np.diff(x)))


def generate(spec: dict, seed: int) -> dict:
    """One recording from ``spec``::

        {'rate_hz', 'duration_s', 'motion': {...}, 'temperature': {...}, 'latitude_deg',
         'axes': {'x'|'y'|'z'|'all': {name: value}}}

    axis terms (PHYSICS.md units): bias_dph, arw_deg_rt_h, sf_ppm, temp_coef_dph_per_degC
    (T_ref 25), shupe_dph_per_degC_per_min, warmup_amplitude_dph + warmup_tau_s,
    gm_sigma_dph + gm_tau_s, rrw_dph_rt_h, bi_dph, sine_amplitude_dph + sine_frequency_hz,
    q_urad.
    """
    rng = np.random.default_rng(seed)
    fs = float(spec['rate_hz'])
    n = int(round(spec['duration_s'] * fs))
    t = np.arange(n) / fs
    w_body, yaw = profile(spec.get('motion', {'type': 'static'}), t)
    temp = temperature(spec.get('temperature'), t)
    lat = np.radians(spec.get('latitude_deg', 45.0))
    # ENU Earth rate [0, Ω cos φ, Ω sin φ] into the sensor frame of a yaw rotation
    e_n, e_u = OMEGA_IE_DPH * np.cos(lat), OMEGA_IE_DPH * np.sin(lat)
    earth = np.stack([np.sin(yaw) * e_n, np.cos(yaw) * e_n, np.full(n, e_u)], 1)
    if not spec.get('earth_rate', True):
        earth[:] = 0.0
    truth = w_body + earth
    dtemp = np.gradient(temp, t) * 60.0  # degC/min
    out = np.empty((n, 3))
    for j, axis in enumerate('xyz'):
        p = {**spec.get('axes', {}).get('all', {}), **spec.get('axes', {}).get(axis, {})}
        y = (1.0 + p.get('sf_ppm', 0.0) * 1e-6) * w_body[:, j] + earth[:, j]
        y = y + p.get('bias_dph', 0.0)
        y = y + p.get('temp_coef_dph_per_degC', 0.0) * (temp - 25.0)
        y = y + p.get('shupe_dph_per_degC_per_min', 0.0) * dtemp
        if p.get('warmup_amplitude_dph'):
            y = y + p['warmup_amplitude_dph'] * np.exp(-t / p['warmup_tau_s'])
        if p.get('sine_amplitude_dph'):
            phase = p.get('sine_phase_rad', rng.uniform(0, 2 * np.pi))
            y = y + p['sine_amplitude_dph'] * np.sin(2 * np.pi * p['sine_frequency_hz'] * t
                                                     + phase)
        if p.get('vib_amplitude_dph'):  # a vibration line the sim also knows (fixed phase)
            y = y + p['vib_amplitude_dph'] * np.sin(2 * np.pi * p['vib_frequency_hz'] * t)
        if p.get('gm_sigma_dph'):
            a = np.exp(-1.0 / (fs * p['gm_tau_s']))
            e = rng.standard_normal(n) * p['gm_sigma_dph'] * np.sqrt(1 - a * a)
            b = np.empty(n)
            b[0] = rng.standard_normal() * p['gm_sigma_dph']
            for k in range(1, n):  # AR(1), exact discretisation of db/dt = -b/T + w
                b[k] = a * b[k - 1] + e[k]
            y = y + b
        lib = spec.get('noise_source') == 'library'
        sub = int(rng.integers(2 ** 31))
        if p.get('rrw_dph_rt_h'):
            y = y + (_library_noise('brown', n, fs, p['rrw_dph_rt_h'], sub) if lib else
                     np.cumsum(rng.standard_normal(n)) * p['rrw_dph_rt_h'] / 60.0 / np.sqrt(fs))
        if p.get('bi_dph'):
            y = y + (_library_noise('pink', n, fs, p['bi_dph'], sub + 1) if lib else
                     flicker_dph(n, fs, p['bi_dph'], rng))
        y = y + rng.standard_normal(n) * 60.0 * p.get('arw_deg_rt_h', 0.0) * np.sqrt(fs)
        if p.get('q_urad'):
            step_deg_h = p['q_urad'] * np.sqrt(12.0) * 1e-6 * DPH_PER_RADPS  # S in deg/h*s
            theta0 = rng.uniform()
            counts = np.floor(theta0 + np.cumsum(y / fs) / step_deg_h)
            y = np.diff(counts, prepend=np.floor(theta0)) * step_deg_h * fs
        out[:, j] = y
    accel = np.tile([0.0, 0.0, 9.80665], (n, 1)) + rng.standard_normal((n, 3)) * 0.002
    return {'t_s': t, 'rate_dph': out, 'truth_dph': truth, 'quat_xyzw': yaw_quat(yaw),
            'accel_mps2': accel, 'temperature_degC': temp}


def write_bag(path, rec: dict, truth_topic: str | None = None, imu_topic: str = '/imu/data',
              t0_ns: int = 1_767_225_600_000_000_000) -> None:
    """Imu + Temperature topics (and the true rate on ``truth_topic`` if given), SI units."""
    from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays
    from fog_drift_compensator.io.writer import McapWriter

    ns = np.int64(t0_ns) + np.round(rec['t_s'] * 1e9).astype(np.int64)
    with McapWriter(path) as w:
        w.write_imu(imu_topic, ImuArrays(ns, rec['quat_xyzw'], rec['rate_dph'] / DPH_PER_RADPS,
                                         rec['accel_mps2'], frame_id='imu'))
        w.write_temperature('/imu/temp', ScalarArrays(ns, rec['temperature_degC']))
        if truth_topic:
            w.write_vector3(truth_topic, Vector3Arrays(ns, rec['truth_dph'] / DPH_PER_RADPS))
