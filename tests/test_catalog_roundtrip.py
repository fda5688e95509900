"""Catalog round trip: what the simulator can simulate, the diagnosis can recognise.

For every effect of the physics catalog (PHYSICS.md) a pair is simulated with
``sim.simulate_config``: "sim" without the effect, "real" with it on one axis, both with the
same modest base sensor (bias 0.3 deg/h, ARW 0.01 deg/sqrt(h), Earth rate at 45 deg) and
their own seeded noise. The diagnosis of that axis must name the effect (first among the
findings for a deterministic effect, among the findings for a noise term) with its
parameters within the stated tolerance. Records are short (30 min at 20 Hz, or 1 h at 10 Hz
for slow noise) and one axis is diagnosed, so the whole file runs in well under a minute.
Both sides share one scenario context (motion, temperature) as a recording and its
simulation do.

An effect the diagnosis cannot identify on such a record is listed in :data:`NOT_RECOGNISED`
with the reason; its case still runs, as a strict xfail (it fails the suite if it starts to
pass, so the list stays true).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from fog_drift_compensator.diagnose.bags import pair_from_sim_outputs
from fog_drift_compensator.diagnose.engine import diagnose
from fog_drift_compensator.physics import EFFECTS
from fog_drift_compensator.sim import simulate_model, validate_config
from fog_drift_compensator.sim.config import build_sim_context
from test_diagnose import BASE, HEADINGS, RAMPS, STATIC, TABLE  # tests/ is on sys.path

RATE_HZ = 20.0
SINE_T = {'type': 'sinusoid', 'mean_degC': 25.0, 'amplitude_degC': 6.0, 'period_s': 900.0}
#: g-sensitivity needs non-gravitational specific force: on static positions the gravity
#: projection on an axis is the up row of the rotation, i.e. the Earth-rate design's column
VEHICLE = {'type': 'vehicle'}
#: a field with an east component: along a sensor axis it is not a combination of the
#: north and up Earth-rate columns (a purely north/up field would be)
FIELD = {'enabled': True, 'field_enu_gauss': [0.12, 0.2, -0.42]}

#: slow noise terms need a longer record to stand above ARW at long τ (same sample count)
LONG = {'duration_s': 3600.0, 'rate_hz': 10.0}

#: effect -> (scenario, temperature, axis, {effect params in "real"}, {param: tolerance},
#: extra config, base without these effects in both). Tolerances are relative, except
#: where a tuple ('abs', x) is given.
CASES: dict[str, tuple] = {
    'constant_bias': (HEADINGS, None, 'x', {'bias_dph': 0.8}, {'bias_dph': 0.25}, {}, ()),
    'angle_random_walk': (STATIC, None, 'z', {'arw_deg_rt_h': 0.013},
                          {'arw_deg_rt_h': 0.1}, {}, ()),
    'bias_instability': (STATIC, None, 'z', {'bi_dph': 0.5}, {'bi_dph': 0.25}, LONG, ()),
    'rate_random_walk': (STATIC, None, 'z', {'rrw_dph_rt_h': 3.0},
                         {'rrw_dph_rt_h': 0.25}, LONG, ()),
    'rate_ramp': (STATIC, None, 'z', {'ramp_dph_per_h': 2.0}, {'ramp_dph_per_h': 0.25}, {},
                  ()),
    'quantization': (STATIC, None, 'z', {'q_urad': 1.0}, {'q_urad': 0.25}, {}, ()),
    'gauss_markov': (STATIC, None, 'z', {'sigma_dph': 0.5, 'tau_s': 60.0},
                     {'sigma_dph': 0.25, 'tau_s': 0.35}, {}, ()),
    'temperature_bias': (STATIC, SINE_T, 'z',
                         {'coef_dph_per_degC': 0.05, 'coef2_dph_per_degC2': 0.01},
                         {'coef_dph_per_degC': 0.25, 'coef2_dph_per_degC2': 0.25}, {}, ()),
    'thermal_gradient_bias': (STATIC, RAMPS, 'z', {'coef_dph_per_degC_per_min': 0.3},
                              {'coef_dph_per_degC_per_min': 0.25}, {}, ()),
    'warmup_transient': (STATIC, None, 'z', {'amplitude_dph': 0.8, 'tau_s': 200.0},
                         {'amplitude_dph': 0.25, 'tau_s': 0.35}, {}, ()),
    'earth_rate': (HEADINGS, None, 'x', {'latitude_deg': 45.0}, {'latitude_deg': ('abs', 3.0)},
                   {}, ('earth_rate',)),
    'scale_factor': (TABLE, None, 'z', {'sf_ppm': 150.0}, {'sf_ppm': 0.1}, {}, ()),
    'scale_factor_asymmetry': (TABLE, None, 'z', {'asym_ppm': 150.0}, {'asym_ppm': 0.1}, {},
                               ()),
    'g_sensitivity': (VEHICLE, None, 'x', {'coef_dph_per_g': 5.0}, {'coef_dph_per_g': 0.25},
                      {}, ()),
    'sinusoidal': (STATIC, None, 'z', {'amplitude_dph': 0.5, 'frequency_hz': 0.37},
                   {'amplitude_dph': 0.25, 'frequency_hz': 1e-3}, {}, ()),
    'magnetic_sensitivity': (HEADINGS, None, 'x', {'coef_dph_per_gauss': 2.0},
                             {'coef_dph_per_gauss': 0.25}, {'magnetometer': FIELD}, ()),
    'misalignment': (TABLE, None, 'x', {'angle_mrad': 0.2, 'from_axis': 'z'},
                     {'angle_mrad': 0.1}, {}, ()),
    'time_offset': (TABLE, None, 'z', {'offset_s': 0.002}, {'offset_s': 0.25}, {}, ()),
}

#: effects the diagnosis cannot identify on such a record, and why
NOT_RECOGNISED: dict[str, str] = {
    'rate_ramp': (
        'the deterministic stage selects the ramp (2 (deg/h)/h over 30 min; held-out gain '
        'about 390 nats), but over this record the long-tau Allan-variance excess it leaves '
        'is fitted as well by a rate random walk (chi2 10.8 against 10.2 for the ramp, '
        'tau <= T/4): one record cannot tell a trend from a random-walk realisation, and the '
        'diagnosis reports [rate_ramp, rate_random_walk] as not identifiable (the ramp/RRW '
        'ambiguity of docs/diagnose.md)'),
}


def _cfg(scenario, temperature, effects, extra, duration_s=1800.0):
    cfg = {'rate_hz': RATE_HZ, 'duration_s': duration_s, 'scenario': copy.deepcopy(scenario),
           'temperature': copy.deepcopy(temperature or {'type': 'constant',
                                                         'value_degC': 25.0}),
           'effects': copy.deepcopy(effects)}
    cfg.update(copy.deepcopy(extra))
    return cfg


def _within(found, true, tol) -> bool:
    if isinstance(tol, tuple):
        return abs(found - true) <= tol[1]
    return abs(found - true) <= tol * abs(true)


def test_every_catalog_effect_has_a_case():
    """No effect is left out: each has a round-trip case (passing, or listed with a reason)."""
    assert sorted(CASES) == sorted(EFFECTS)
    assert set(NOT_RECOGNISED) <= set(CASES)


def _params(effect_id):
    if effect_id in NOT_RECOGNISED:
        return pytest.param(effect_id, marks=pytest.mark.xfail(
            strict=True, reason=NOT_RECOGNISED[effect_id]))
    return effect_id


def simulate_pair(effect_id: str):
    """One scenario context; "sim" and "real" sensor models simulated on it with their own
    seeded noise (the same motion and temperature on both sides, as a real recording and its
    simulation share them)."""
    scenario, temperature, axis, params, _, extra, drop = CASES[effect_id]
    base = {k: v for k, v in BASE.items() if k not in drop}
    real_effects = {'all': base, axis: {effect_id: params}}
    if effect_id == 'earth_rate':  # part of the true rate: on every axis or none
        real_effects = {'all': {**base, effect_id: params}}
    sim_cfg = validate_config(_cfg(scenario, temperature, {'all': base}, extra))
    real_cfg = validate_config(_cfg(scenario, temperature, real_effects, extra))
    ctx = build_sim_context(sim_cfg, np.random.default_rng(5))
    out_r = simulate_model(real_cfg['effects'], ctx, np.random.default_rng(11))
    out_s = simulate_model(sim_cfg['effects'], ctx, np.random.default_rng(22))
    return pair_from_sim_outputs(ctx, out_r, out_s, sim_model=sim_cfg['effects'])


@pytest.mark.parametrize('effect_id', [_params(e) for e in EFFECTS])
def test_simulated_effect_is_recognised(effect_id):
    _, _, axis, params, tols, _, _ = CASES[effect_id]
    result, _ = diagnose(simulate_pair(effect_id), axes=(axis,))
    effects = [f['effect'] for f in result['findings']]
    assert effect_id in effects, (effects, result['not_identifiable'])
    if EFFECTS[effect_id].kind == 'deterministic':
        assert effects[0] == effect_id, effects
    found = next(f for f in result['findings'] if f['effect'] == effect_id)
    assert found['axis'] == axis
    for name, tol in tols.items():
        got = found['parameters'][name]
        assert _within(got, params[name], tol), (name, got, params[name], found['parameters'])
    if effect_id == 'misalignment':
        assert found['parameters']['from_axis'] == params['from_axis']
