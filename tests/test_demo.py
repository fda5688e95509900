"""fogdc demo runs on the embedded default and prints the summary."""

import numpy as np

from fog_drift_compensator.cli import main
from fog_drift_compensator.commands.demo import simulate_recording


def test_demo_runs_and_prints_summary(capsys):
    assert main(['demo', '--duration', '300']) == 0
    out = capsys.readouterr().out
    assert 'drift RMS error (deg/h' in out
    assert 'heading error at the end (deg)' in out
    line = next(s for s in out.splitlines() if s.startswith('drift RMS error (deg/h, norm'))
    raw, corr = (float(x) for x in line.split(': raw ')[1].split(' -> corrected '))
    assert corr < raw  # the compensator reduces the drift of the default recording


def test_demo_bad_duration(capsys):
    assert main(['demo', '--duration', '1']) != 0
    assert capsys.readouterr().err.startswith('error: ')


def test_simulate_fog_model(rng):
    rec = simulate_recording('vehicle', 600.0, 50.0, rng=rng)
    n = 30000
    assert rec['gyro_radps'].shape == (n, 3) and rec['temperature_degC'].shape == (n,)
    # measured = truth + drift + white noise: the residual is zero-mean white noise
    res = rec['gyro_radps'] - rec['truth_rate_radps'] - rec['truth_drift_radps']
    assert abs(res.mean()) < 5 * res.std() / np.sqrt(res.size)
    assert 0.05 < rec['stationary'].mean() < 0.95
