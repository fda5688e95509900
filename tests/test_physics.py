"""Physics catalog: ids/parameters exactly as PHYSICS.md, and each effect's signature."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial.transform import Rotation

from fog_drift_compensator.analysis.allan import allan_deviation
from fog_drift_compensator.analysis.psd import detect_lines
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import EARTH_RATE_DPH as OMEGA_IE_DPH
from fog_drift_compensator.physics import BI_FLOOR, EFFECTS, get_effect
from fog_drift_compensator.physics.context import SimContext
from fog_drift_compensator.sim.scenarios import build_context
from fog_drift_compensator.sim.temperature import temperature_profile

# The PHYSICS.md table (ids -> parameter names), written out: a change there must show here.
PHYSICS_TABLE = {
    'constant_bias': {'bias_dph'},
    'angle_random_walk': {'arw_deg_rt_h'},
    'bias_instability': {'bi_dph'},
    'rate_random_walk': {'rrw_dph_rt_h'},
    'rate_ramp': {'ramp_dph_per_h'},
    'quantization': {'q_urad'},
    'gauss_markov': {'sigma_dph', 'tau_s'},
    'temperature_bias': {'coef_dph_per_degC', 'coef2_dph_per_degC2', 'lag_s', 't_ref_degC'},
    'thermal_gradient_bias': {'coef_dph_per_degC_per_min', 'lag_s'},
    'warmup_transient': {'amplitude_dph', 'tau_s'},
    'earth_rate': {'latitude_deg'},
    'scale_factor': {'sf_ppm'},
    'scale_factor_asymmetry': {'asym_ppm'},
    'g_sensitivity': {'coef_dph_per_g'},
    'sinusoidal': {'amplitude_dph', 'frequency_hz'},
    'magnetic_sensitivity': {'coef_dph_per_gauss'},
    'misalignment': {'angle_mrad', 'from_axis'},
    'time_offset': {'offset_s'},
}
EXTENSIONS = {'sinusoidal': {'phase_rad'}}  # optional extras beyond the table, documented

EXAMPLE = {
    'constant_bias': {'bias_dph': 1.5},
    'rate_ramp': {'ramp_dph_per_h': 0.7},
    'temperature_bias': {
        'coef_dph_per_degC': 0.03,
        'coef2_dph_per_degC2': -0.002,
        'lag_s': 120.0,
        't_ref_degC': 22.0,
    },
    'thermal_gradient_bias': {'coef_dph_per_degC_per_min': 0.4, 'lag_s': 30.0},
    'warmup_transient': {'amplitude_dph': 3.0, 'tau_s': 200.0},
    'earth_rate': {'latitude_deg': 48.1},
    'scale_factor': {'sf_ppm': 400.0},
    'scale_factor_asymmetry': {'asym_ppm': 60.0},
    'g_sensitivity': {'coef_dph_per_g': 0.2},
    'sinusoidal': {'amplitude_dph': 0.3, 'frequency_hz': 3.3, 'phase_rad': 0.4},
    'magnetic_sensitivity': {'coef_dph_per_gauss': 0.8},
    'misalignment': {'angle_mrad': 2.0, 'from_axis': 'z'},
    'time_offset': {'offset_s': 0.002},
}


def _static(n=4000, rate_hz=100.0, temp=None, **angles):
    scen = {'type': 'static', 'yaw_deg': 0.0, 'pitch_deg': 0.0, 'roll_deg': 0.0, **angles}
    ctx = build_context(scen, rate_hz, n / rate_hz, np.random.default_rng(0))
    if temp is not None:
        ctx.temperature_degC = temp(ctx.t_s)
    return ctx


def _vehicle(duration_s=400.0, rate_hz=50.0):
    scen = {
        'type': 'vehicle',
        'yaw_deg': 10.0,
        'stop_s': 30.0,
        'drive_s': 90.0,
        'cruise_mps': 8.0,
        'accel_s': 10.0,
        'turn_rate_dps': 15.0,
        'turn_period_s': 25.0,
        'vibration_deg': 0.3,
        'vibration_hz': 0.7,
    }
    ctx = build_context(scen, rate_hz, duration_s, np.random.default_rng(1), [0.0, 0.2, -0.4])
    ctx.temperature_degC = temperature_profile(
        ctx.t_s,
        {
            'type': 'sinusoid',
            'mean_degC': 30.0,
            'amplitude_degC': 5.0,
            'period_s': 300.0,
            'phase_deg': 0.0,
        },
    )
    return ctx


def test_catalog_matches_physics_md():
    assert set(EFFECTS) == set(PHYSICS_TABLE)
    for effect_id, names in PHYSICS_TABLE.items():
        eff = EFFECTS[effect_id]
        assert eff.id == effect_id
        assert set(eff.parameters) == names | EXTENSIONS.get(effect_id, set())
        for p in eff.parameters.values():
            assert p.unit is not None


def test_parameter_validation_names_the_key():
    with pytest.raises(ConfigError, match='bias_dhp'):
        EFFECTS['constant_bias'].resolve({'bias_dhp': 1.0})
    with pytest.raises(ConfigError, match='arw_deg_rt_h'):
        EFFECTS['angle_random_walk'].resolve({})
    with pytest.raises(ConfigError, match='outside'):
        EFFECTS['angle_random_walk'].resolve({'arw_deg_rt_h': -1.0})
    with pytest.raises(ConfigError, match='from_axis'):
        EFFECTS['misalignment'].resolve({'angle_mrad': 1.0, 'from_axis': 'w'})
    with pytest.raises(ConfigError, match='unknown effect'):
        get_effect('shupe')
    assert EFFECTS['temperature_bias'].resolve({'coef_dph_per_degC': 0.1})['lag_s'] == 0.0


@pytest.mark.parametrize('effect_id', sorted(EXAMPLE))
def test_deterministic_simulate_equals_regressor_times_coefs(effect_id):
    ctx = _vehicle()
    eff = EFFECTS[effect_id]
    params = EXAMPLE[effect_id]
    sim = eff.simulate(ctx, params, None, axis='x')
    nonlin = {k: v for k, v in params.items() if k in eff.nonlinear}
    design = eff.regressor(ctx, 'x', nonlin)
    pred = design @ eff.coefs(params)
    scale = np.max(np.abs(sim))
    assert scale > 0
    if eff.regressor_exact:
        assert_allclose(pred, sim, rtol=0, atol=1e-12 * scale)
    else:  # time_offset: first-order linearisation of a 2 ms delay
        assert np.sqrt(np.mean((pred - sim) ** 2)) < 0.05 * np.sqrt(np.mean(sim**2))
    back = eff.params_from_coefs(eff.coefs(params), nonlin)
    for k, v in params.items():
        if isinstance(v, float):
            assert_allclose(back[k], v, rtol=1e-12, atol=1e-12)
    # the fit recovers the coefficients from the columns
    coef, *_ = np.linalg.lstsq(design, sim, rcond=None)
    if eff.regressor_exact:
        assert_allclose(coef, eff.coefs(params), rtol=1e-8, atol=1e-10)


def test_earth_rate_projection_exact():
    lat = 45.0
    eff = EFFECTS['earth_rate']
    up = _static(n=10)
    assert_allclose(
        eff.simulate(up, {'latitude_deg': lat}, axis='z'),
        OMEGA_IE_DPH * np.sin(np.deg2rad(lat)),
        rtol=1e-14,
    )
    assert_allclose(OMEGA_IE_DPH * np.sin(np.deg2rad(lat)), 10.6357, atol=1e-4)  # PHYSICS.md
    assert_allclose(eff.simulate(up, {'latitude_deg': lat}, axis='x'), 0.0, atol=1e-12)
    # yaw 0 = x east: y points north and sees Ω cos φ
    assert_allclose(
        eff.simulate(up, {'latitude_deg': lat}, axis='y'),
        OMEGA_IE_DPH * np.cos(np.deg2rad(lat)),
        rtol=1e-14,
    )
    # arbitrary orientation: R^T Ω_ENU, computed independently by scipy
    ctx = _static(n=10, yaw_deg=33.0, pitch_deg=-12.0, roll_deg=71.0)
    omega_enu = OMEGA_IE_DPH * np.array([0.0, np.cos(np.deg2rad(lat)), np.sin(np.deg2rad(lat))])
    expected = Rotation.from_quat(ctx.orientation_xyzw[0]).inv().apply(omega_enu)
    got = [eff.simulate(ctx, {'latitude_deg': lat}, axis=a)[0] for a in 'xyz']
    assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert_allclose(np.linalg.norm(got), OMEGA_IE_DPH, rtol=1e-14)
    # tilt sensitivity of the vertical axis at 45 deg: about 0.19 deg/h per degree
    tilted = _static(n=10, pitch_deg=1.0)
    z1 = eff.simulate(tilted, {'latitude_deg': lat}, axis='z')[0]
    y1 = eff.simulate(_static(n=10, roll_deg=1.0), {'latitude_deg': lat}, axis='z')[0]
    assert 0.17 < abs(z1 - 10.6357) + abs(y1 - 10.6357) < 0.21


def test_arw_slope_and_level(rng):
    n_arw = 0.05
    ctx = _static(n=200_000, rate_hz=200.0)
    w = EFFECTS['angle_random_walk'].simulate(ctx, {'arw_deg_rt_h': n_arw}, rng)
    # σ per sample = 60·N·√fs
    assert_allclose(w.std(), 60 * n_arw * np.sqrt(200.0), rtol=0.01)
    res = allan_deviation(w, 200.0, 'octave')
    theory = np.sqrt(EFFECTS['angle_random_walk'].avar(res.tau_s, {'arw_deg_rt_h': n_arw}))
    inside = (res.ci_low <= theory) & (theory <= res.ci_high)
    assert inside.mean() >= 0.6  # 68 % intervals
    k = np.searchsorted(res.tau_s, 1.0)  # N read near tau = 1 s: ADEV(τ)·√τ = 60·N
    assert_allclose(res.adev[k] * np.sqrt(res.tau_s[k]), 60 * n_arw, rtol=0.05)
    slope = np.polyfit(np.log(res.tau_s[:10]), np.log(res.adev[:10]), 1)[0]
    assert abs(slope + 0.5) < 0.03


def test_bias_instability_floor(rng):
    b = 0.5
    ctx = _static(n=2**18, rate_hz=10.0)
    y = EFFECTS['bias_instability'].simulate(ctx, {'bi_dph': b}, rng)
    res = allan_deviation(y, 10.0, 'octave')
    mid = (res.tau_s >= 2.0) & (res.tau_s <= 1000.0)
    assert_allclose(np.median(res.adev[mid]), BI_FLOOR * b, rtol=0.1)
    slope = np.polyfit(np.log(res.tau_s[mid]), np.log(res.adev[mid]), 1)[0]
    assert abs(slope) < 0.06  # flat
    theory = BI_FLOOR * b
    inside = (res.ci_low[mid] <= theory * 1.05) & (theory * 0.95 <= res.ci_high[mid])
    assert inside.mean() >= 0.6


def test_rate_random_walk_slope(rng):
    k = 2.0
    ctx = _static(n=2 ** 15, rate_hz=10.0)
    eff = EFFECTS['rate_random_walk']
    # one realisation's ADEV is strongly correlated across taus: average 16 realisations
    runs = [allan_deviation(eff.simulate(ctx, {'rrw_dph_rt_h': k}, rng), 10.0, 'octave')
            for _ in range(16)]
    tau = runs[0].tau_s
    avar = np.mean([r.adev ** 2 for r in runs], axis=0)
    theory = eff.avar(tau, {'rrw_dph_rt_h': k})
    sel = (tau >= 1.0) & (tau <= 300.0)
    assert_allclose(avar[sel], theory[sel], rtol=0.2)
    slope = np.polyfit(np.log(tau[sel]), np.log(np.sqrt(avar[sel])), 1)[0]
    assert abs(slope - 0.5) < 0.05
    # K read at tau = 3 s: ADEV(3 s) = K/60 (deg/h)
    assert_allclose(np.sqrt(eff.avar(3.0, {'rrw_dph_rt_h': k})), k / 60, rtol=1e-12)
    # the single-run intervals cover the theory at a plausible rate
    cover = np.mean([((r.ci_low <= np.sqrt(theory)) & (np.sqrt(theory) <= r.ci_high))[sel]
                     for r in runs])
    assert 0.45 <= cover <= 0.95


def test_quantization_lattice_and_slope(rng):
    q = 0.2  # urad
    rate_hz = 400.0
    ctx = _static(n=100_000, rate_hz=rate_hz)
    true = 30.0 + 500.0 * rng.standard_normal(len(ctx))  # deg/h
    eff = EFFECTS['quantization']
    c = eff.simulate(ctx, {'q_urad': q}, rng, axis='z', rate_dph=true)
    out = true + c
    step_rad = q * 1e-6 * np.sqrt(12.0)  # lattice S = Q·√12
    incr = out / (180 / np.pi * 3600) / rate_hz / step_rad  # angle increments in steps
    assert_allclose(incr, np.round(incr), atol=1e-6)
    # the accumulated angle tracks the true angle within one step
    err = np.cumsum(incr) - np.cumsum(true / (180 / np.pi * 3600) / rate_hz / step_rad)
    assert np.max(np.abs(err)) <= 1.0 + 1e-6
    res = allan_deviation(c, rate_hz, 'octave')
    theory = np.sqrt(eff.avar(res.tau_s, {'q_urad': q}))
    short = res.tau_s <= 0.05
    slope = np.polyfit(np.log(res.tau_s[short]), np.log(res.adev[short]), 1)[0]
    assert abs(slope + 1.0) < 0.05
    assert_allclose(res.adev[short], theory[short], rtol=0.1)


def test_gauss_markov_bump(rng):
    sigma, tc = 1.0, 5.0
    ctx = _static(n=2**18, rate_hz=20.0)
    eff = EFFECTS['gauss_markov']
    y = eff.simulate(ctx, {'sigma_dph': sigma, 'tau_s': tc}, rng)
    assert_allclose(y.std(), sigma, rtol=0.05)
    lag = int(tc * 20)
    r = np.corrcoef(y[:-lag], y[lag:])[0, 1]
    assert_allclose(r, np.exp(-1.0), atol=0.05)
    res = allan_deviation(y, 20.0, 'octave')
    theory = np.sqrt(eff.avar(res.tau_s, {'sigma_dph': sigma, 'tau_s': tc}))
    sel = res.tau_s >= 0.5
    assert_allclose(res.adev[sel][:8], theory[sel][:8], rtol=0.15)
    inside = (res.ci_low[sel] <= theory[sel]) & (theory[sel] <= res.ci_high[sel])
    assert inside.mean() >= 0.5
    peak = res.tau_s[np.argmax(res.adev)]
    assert tc / 2 < peak < 4 * tc  # bump near 1.89 T_c
    # slopes: +1/2 well below T_c, -1/2 well above
    assert_allclose(np.log(theory[1] / theory[0]) / np.log(2), 0.5, atol=0.02)
    assert_allclose(np.log(theory[-1] / theory[-2]) / np.log(2), -0.5, atol=0.02)


def test_shupe_proportional_to_dT_dt():
    spec = {
        'type': 'ramps',
        'start_degC': 20.0,
        'repeat': False,
        'segments': [
            {'rate_degC_per_min': 1.0, 'duration_s': 600.0},
            {'rate_degC_per_min': 0.0, 'duration_s': 600.0},
            {'rate_degC_per_min': -2.0, 'duration_s': 300.0},
            {'rate_degC_per_min': 0.0, 'duration_s': 600.0},
        ],
    }
    ctx = _static(n=21000, rate_hz=10.0, temp=lambda t: temperature_profile(t, spec))
    k = 0.5
    y = EFFECTS['thermal_gradient_bias'].simulate(ctx, {'coef_dph_per_degC_per_min': k})
    t = ctx.t_s
    heat = (t > 10) & (t < 590)
    hold = ((t > 610) & (t < 1190)) | (t > 1510)
    cool = (t > 1210) & (t < 1490)
    assert_allclose(y[heat], k * 1.0, rtol=1e-9)
    assert_allclose(y[hold], 0.0, atol=1e-9)
    assert_allclose(y[cool], -2.0 * k, rtol=1e-9)  # flips sign when cooling
    # does not follow T itself: same T, different dT/dt
    assert np.ptp(y[hold]) < 1e-9 and np.ptp(ctx.temperature_degC[hold]) > 5


def test_temperature_bias_follows_lagged_T():
    ctx = _static(n=20000, rate_hz=10.0, temp=lambda t: 20.0 + 10.0 * (t > 100))
    eff = EFFECTS['temperature_bias']
    p = {'coef_dph_per_degC': 0.02, 'coef2_dph_per_degC2': 0.001, 't_ref_degC': 20.0}
    y0 = eff.simulate(ctx, p)
    d = ctx.temperature_degC - 20.0
    assert_allclose(y0, 0.02 * d + 0.001 * d * d, rtol=1e-12)
    y1 = eff.simulate(ctx, {**p, 'lag_s': 50.0})
    t = ctx.t_s
    k = np.searchsorted(t, 150.0)  # one time constant after the step: 1 - 1/e of the way
    frac = 1 - np.exp(-1.0)
    assert_allclose(y1[k], 0.02 * 10 * frac + 0.001 * (10 * frac) ** 2, rtol=0.01)
    assert_allclose(y1[-1], y0[-1], rtol=1e-6)


def test_warmup_scale_factor_and_motion_effects():
    ctx = _vehicle()
    w = EFFECTS['warmup_transient'].simulate(ctx, {'amplitude_dph': 2.0, 'tau_s': 100.0})
    assert_allclose(w[0], 2.0)
    assert_allclose(w[np.searchsorted(ctx.t_s, 100.0)], 2.0 / np.e, rtol=1e-3)
    static = _static()
    for effect_id in ('scale_factor', 'scale_factor_asymmetry', 'misalignment', 'time_offset'):
        assert_array_equal(EFFECTS[effect_id].simulate(static, EXAMPLE[effect_id], axis='x'), 0)
    sf = EFFECTS['scale_factor'].simulate(ctx, {'sf_ppm': 500.0}, axis='z')
    assert_allclose(sf, 500e-6 * ctx.true_rate_dph[:, 2], rtol=1e-12)
    asym = EFFECTS['scale_factor_asymmetry'].simulate(ctx, {'asym_ppm': 50.0}, axis='z')
    assert np.all(asym >= 0)  # same sign for both turning directions
    turning = np.abs(ctx.true_rate_dph[:, 2]) > 1000
    assert np.any(ctx.true_rate_dph[turning, 2] > 0) and np.any(ctx.true_rate_dph[turning, 2] < 0)
    g = EFFECTS['g_sensitivity'].simulate(static, {'coef_dph_per_g': 0.3}, axis='z')
    assert_allclose(g, 0.3, rtol=1e-12)  # z up: +1 g specific force
    mis = EFFECTS['misalignment'].simulate(ctx, {'angle_mrad': 2.0, 'from_axis': 'z'}, axis='x')
    assert_allclose(mis, 2e-3 * ctx.true_rate_dph[:, 2], rtol=1e-12)
    mag = EFFECTS['magnetic_sensitivity'].simulate(ctx, {'coef_dph_per_gauss': 1.0}, axis='y')
    assert_allclose(mag, ctx.mag_gauss[:, 1])
    with pytest.raises(ConfigError, match='magnetic'):
        EFFECTS['magnetic_sensitivity'].simulate(static, {'coef_dph_per_gauss': 1.0}, axis='y')
    # time offset: residual ∝ angular acceleration
    tof = EFFECTS['time_offset'].simulate(ctx, {'offset_s': 0.01}, axis='z')
    acc = np.gradient(ctx.true_rate_dph[:, 2], ctx.t_s)
    assert np.corrcoef(tof, acc)[0, 1] < -0.99


def test_sinusoid_line_and_alias(rng):
    ctx = _static(n=2**16, rate_hz=100.0)
    eff = EFFECTS['sinusoidal']
    y = eff.simulate(
        ctx, {'amplitude_dph': 0.5, 'frequency_hz': 12.5}
    ) + 0.2 * rng.standard_normal(len(ctx))
    lines = detect_lines(y, 100.0)
    assert abs(lines[0].frequency_hz - 12.5) < 0.05
    assert_allclose(lines[0].amplitude, 0.5, rtol=0.15)
    # above Nyquist it aliases: 130 Hz at 100 Hz -> 30 Hz
    z = eff.simulate(ctx, {'amplitude_dph': 0.5, 'frequency_hz': 130.0})
    lines = detect_lines(z + 0.2 * rng.standard_normal(len(ctx)), 100.0)
    assert abs(lines[0].frequency_hz - 30.0) < 0.05


def test_stochastic_needs_rng_and_has_avar():
    ctx = _static(n=100)
    with pytest.raises(ConfigError):
        EFFECTS['angle_random_walk'].simulate(ctx, {'arw_deg_rt_h': 0.1})
    for effect_id in (
        'angle_random_walk',
        'bias_instability',
        'rate_random_walk',
        'quantization',
        'gauss_markov',
    ):
        assert EFFECTS[effect_id].kind == 'stochastic'
        with pytest.raises(ConfigError):
            EFFECTS[effect_id].regressor(ctx, 'x', {})
    assert EFFECTS['constant_bias'].kind == 'deterministic'


def test_context_rejects_bad_time():
    with pytest.raises(ConfigError):
        SimContext(
            np.array([0.0, 0.0, 1.0]),
            np.zeros((3, 3)),
            np.tile([0, 0, 0, 1.0], (3, 1)),
            np.zeros(3),
            np.zeros((3, 3)),
        )


def test_rate_ramp_adev_slope_plus_one():
    ctx = _static(n=20_000, rate_hz=10.0)
    eff = EFFECTS['rate_ramp']
    y = eff.simulate(ctx, {'ramp_dph_per_h': 36.0})
    assert_allclose(y, 36.0 * ctx.t_s / 3600.0, rtol=1e-12)  # linear trend R·t
    res = allan_deviation(y, 10.0, 'octave')
    # a pure ramp has AVAR R²τ²/2 exactly (R in deg/h per s)
    assert_allclose(res.adev ** 2, eff.avar(res.tau_s, {'ramp_dph_per_h': 36.0}), rtol=1e-6)
    slope = np.polyfit(np.log(res.tau_s), np.log(res.adev), 1)[0]
    assert_allclose(slope, 1.0, atol=1e-6)


def test_first_order_lag_exact_per_step_on_an_irregular_time_base(rng):
    """One lag for simulator and diagnosis: exact discretisation per step, gaps included."""
    from fog_drift_compensator.physics import first_order_lag

    t = np.cumsum(rng.uniform(0.05, 0.15, 3000))
    t[1500:] += 30.0  # a 30 s gap
    x = np.sin(t / 40.0) + 0.1 * rng.standard_normal(t.shape[0])
    lag = 20.0
    y = first_order_lag(x, t, lag)
    ref = np.empty_like(x)  # plain-loop twin of the compiled recursion
    ref[0] = x[0]
    for k in range(1, x.shape[0]):
        a = np.exp(-(t[k] - t[k - 1]) / lag)
        ref[k] = a * ref[k - 1] + (1.0 - a) * x[k]
    assert_allclose(y, ref, rtol=1e-12, atol=1e-14)
    # on a uniform base the fast path gives the same recursion
    tu = np.arange(3000) * 0.1
    yu = first_order_lag(x, tu, lag)
    refu = np.empty_like(x)
    refu[0] = x[0]
    a = np.exp(-0.1 / lag)
    for k in range(1, x.shape[0]):
        refu[k] = a * refu[k - 1] + (1.0 - a) * x[k]
    assert_allclose(yu, refu, rtol=1e-10, atol=1e-12)
    assert np.array_equal(first_order_lag(x, t, 0.0), x)  # no lag: the input


def test_shupe_regressor_is_lag_then_differentiate():
    """thermal_gradient_bias: dT/dt of the lagged (coil) temperature, degC/min."""
    from fog_drift_compensator.physics import first_order_lag

    ctx = _static(n=6000, rate_hz=10.0, temp=lambda t: 20.0 + 5.0 * np.sin(t / 60.0))
    col = EFFECTS['thermal_gradient_bias'].regressor(ctx, 'z', {'lag_s': 30.0})[:, 0]
    want = np.gradient(first_order_lag(ctx.temperature_degC, ctx.t_s, 30.0), ctx.t_s) * 60.0
    assert_allclose(col, want, rtol=1e-12)


def test_grids_of_nonlinear_parameters_are_part_of_the_catalog():
    warm = EFFECTS['warmup_transient'].grid(3600.0)
    taus = [g['tau_s'] for g in warm]
    assert set(warm[0]) == {'tau_s'} and len(taus) == 18 and max(taus) == 900.0
    lags = EFFECTS['temperature_bias'].grid(3600.0, {'lag_s': 45.0})
    assert [g['lag_s'] for g in lags] == [0.0, 30.0, 45.0, 120.0, 600.0]  # the sim's own lag
    assert EFFECTS['constant_bias'].grid(3600.0) == [{}]
    gm = EFFECTS['gauss_markov'].grid(900.0)
    assert gm[0] == {'tau_s': 1.0} and gm[-1]['tau_s'] == pytest.approx(900.0)
    for eff in EFFECTS.values():
        if eff.kind == 'stochastic':
            assert eff.magnitude in eff.parameters and eff.has_avar
        else:
            assert set(eff.channels) <= {'t_s', 'true_rate_dph', 'orientation_xyzw',
                                         'temperature_degC', 'accel_g', 'mag_gauss'}
            assert eff.channels
