"""Self-calibrating rest detection (issue 15, item 1): thresholds from the sensor's own noise,
``sensor_grade`` presets, explicit thresholds as an override."""

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from fog_drift_compensator.compensator import Compensator, chi2_window_factor
from fog_drift_compensator.config import GRADE_PRESETS, CompensatorConfig

BROAD = Path(__file__).resolve().parents[1].parent / 'shared' / 'data' / 'broad'
TRIALS = sorted(BROAD.glob('*.mat')) if BROAD.is_dir() else []


def _broad(path: Path) -> dict:
    sio = pytest.importorskip('scipy.io')
    d = sio.loadmat(path, squeeze_me=True)
    fs = float(d['sampling_rate'])
    g = np.asarray(d['imu_gyr'], float)
    return {'t': np.arange(g.shape[0]) / fs, 'gyro': g, 'accel': np.asarray(d['imu_acc'], float),
            'rest': np.asarray(d['movement']) == 0}


def _moving_sensor(rng, n=30_000, fs=100.0, sigma=1e-4, bias=2e-5):
    """FOG-grade noise (ARW ~0.035 deg/sqrt(h) at 100 Hz), rest alternating with 20 s turns."""
    t = np.arange(n) / fs
    rest = (t % 60.0) < 40.0
    gyro = bias + sigma * rng.standard_normal((n, 3))
    gyro[~rest, 2] += 0.3 * np.sin(2 * np.pi * 0.2 * t[~rest])
    gyro[~rest, 0] += 0.05
    accel = np.tile([0.0, 0.0, 9.81], (n, 1)) + 1e-3 * rng.standard_normal((n, 3))
    accel[~rest, 0] += 0.5 * np.sin(2 * np.pi * 0.5 * t[~rest])
    return t, gyro, accel, rest


@pytest.mark.skipif(not TRIALS, reason='BROAD recordings not in shared/')
@pytest.mark.parametrize('path', TRIALS, ids=[p.stem[:2] for p in TRIALS])
def test_real_mems_rest_seen_and_trained_with_defaults(path):
    """BROAD (real MEMS): FOG-grade fixed thresholds never see rest; the defaults do."""
    tr = _broad(path)
    comp = Compensator(CompensatorConfig())
    res = comp.process(tr['t'], tr['gyro'], accel_mps2=tr['accel'])
    th = comp.rest_thresholds()
    assert th['grade'] == 'mems'
    assert 0.1 < th['arw_deg_rt_h'] < 1.0
    assert res.training[tr['rest']].mean() > 0.7  # most of the rest phases
    assert res.training[~tr['rest']].mean() < 0.002  # (almost) never in motion
    assert comp.samples_trained > 0
    assert np.any(res.drift_radps != 0.0)
    fog = Compensator(CompensatorConfig(sensor_grade='fog'))
    assert not fog.process(tr['t'], tr['gyro'], accel_mps2=tr['accel']).training.any()
    assert fog.rest_thresholds()['closest_mean_ratio'] > 1.0  # the MEMS bias > 62 deg/h


def test_simulated_fog_rest_seen_never_motion(rng):
    t, gyro, accel, rest = _moving_sensor(rng)
    comp = Compensator(CompensatorConfig())
    res = comp.process(t, gyro, accel_mps2=accel)
    th = comp.rest_thresholds()
    assert th['grade'] == 'fog'
    assert th['gyro_std_threshold_radps'] < 3e-4  # from the noise, far below the fog cap
    assert not res.training[~rest].any()
    assert res.training[rest].mean() > 0.8


def test_presets_and_explicit_override(rng):
    t, gyro, accel, rest = _moving_sensor(rng, n=12_000)
    mems = Compensator(CompensatorConfig(sensor_grade='mems'))
    mems.process(t, gyro, accel_mps2=accel)
    th = mems.rest_thresholds()
    assert th['grade'] == 'mems'
    assert th['gyro_std_threshold_radps'] == GRADE_PRESETS['mems']['gyro_std_radps']
    assert th['gyro_max_threshold_radps'] == GRADE_PRESETS['mems']['gyro_max_radps']
    # explicit thresholds win over the grade: a zero-width mean bound never sees rest
    tight = Compensator(CompensatorConfig(stationary_gyro_max_radps=1e-9))
    assert not tight.process(t, gyro, accel_mps2=accel).training.any()
    assert tight.rest_thresholds()['gyro_max_threshold_radps'] == 1e-9
    loose = Compensator(CompensatorConfig(stationary_gyro_std_radps=1.0,
                                          stationary_gyro_max_radps=1.0,
                                          stationary_accel_std_mps2=10.0))
    assert loose.process(t, gyro, accel_mps2=accel).training[100:].all()


def test_self_calibrated_detector_arrays_equal_single_samples_and_causal(rng):
    t, gyro, accel, _ = _moving_sensor(rng, n=4_000)
    cfg = CompensatorConfig()
    whole = Compensator(cfg).process(t, gyro, accel_mps2=accel)
    assert whole.training.any() and not whole.training.all()
    comp = Compensator(cfg)
    parts, pos, sizes = [], 0, [1, 1, 7, 64, 1, 300, 5, 99, 100, 1000]
    while pos < t.size:
        m = sizes[len(parts) % len(sizes)]
        s = slice(pos, pos + m)
        parts.append(comp.process(t[s], gyro[s], accel_mps2=accel[s]))
        pos += m
    assert_array_equal(np.concatenate([p.training for p in parts]), whole.training)
    assert_array_equal(np.concatenate([p.drift_radps for p in parts]), whole.drift_radps)
    k = 1500
    g2 = gyro.copy()
    g2[k + 1:] *= 3.0
    out = Compensator(cfg).process(t, g2, accel_mps2=accel)
    assert_array_equal(out.training[:k + 1], whole.training[:k + 1])
    assert_array_equal(out.drift_radps[:k + 1], whole.drift_radps[:k + 1])


def test_chi2_factor_of_the_default_window():
    assert chi2_window_factor(100) == pytest.approx(2.32, abs=0.01)
    assert chi2_window_factor(1000) < chi2_window_factor(100)
