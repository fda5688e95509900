"""Reliability of the core on bad samples (issue: reliability, 'Samples'): NaN, +-Inf, 1e308,
saturation, a frozen sensor, stamp jumps backwards and forwards, a rate change mid-stream.
The compensator never emits a non-finite number, counts what it rejected, and its drift
error after the disturbances is back within 10 % of an undisturbed run."""

import numpy as np
import pytest

from fog_drift_compensator.compensator import Compensator, CompensatorConfig
from fog_drift_compensator.frames import DPH_PER_RADPS

DPH = 1.0 / DPH_PER_RADPS
FS = 200.0


def recording(rng, n):
    t = np.arange(n) / FS
    temp = 20.0 + 10.0 * (1.0 - np.exp(-t / 600.0))
    drift = (2.0 + 0.05 * (temp - 20.0) + 3.0 * np.exp(-t / 300.0))[:, None] * [1.0, -0.5, 0.8]
    noise = 60.0 * 0.005 * np.sqrt(FS) * rng.standard_normal((n, 3))
    accel = np.tile([0.0, 0.0, 9.80665], (n, 1)) + 0.002 * rng.standard_normal((n, 3))
    return t, (drift + noise) * DPH, drift * DPH, accel, temp


def conditions(t, gyro, accel, temp):
    """Legal changes of the stream that both runs share: a forward stamp jump (gap) and a
    rate change mid-stream (from 7/10 on, every second sample: 200 -> 100 Hz)."""
    n = t.size
    k = n // 10
    t = t.copy()
    t[5 * k:] += 7.5
    keep = np.ones(n, dtype=bool)
    keep[7 * k::2] = False
    return t[keep], gyro[keep], accel[keep], temp[keep], keep


def disturb(t, gyro, accel, temp):
    """Faults, applied on top of `conditions` (indices well before the rate change)."""
    t, gyro, accel, temp = t.copy(), gyro.copy(), accel.copy(), temp.copy()
    k = 24_000
    gyro[k:k + 50, 0] = np.nan                       # NaN burst
    gyro[k + 500, 1] = np.inf                        # +Inf
    gyro[k + 501, 2] = -np.inf                       # -Inf
    gyro[k + 900, :] = 1e308                         # absurd but finite
    accel[k + 950, 0] = np.nan                       # bad accelerometer
    gyro[2 * k:2 * k + 400, 2] = 35.0                # saturated at full scale
    gyro[3 * k:3 * k + 2000] = gyro[3 * k]           # frozen sensor (10 s)
    t[4 * k:4 * k + 30] = t[4 * k - 500]             # stamps jump backwards
    temp[6 * k:6 * k + 200] = np.nan                 # temperature drop-out
    return t, gyro, accel, temp


@pytest.mark.parametrize('chunk', [None, 1000])
def test_disturbed_stream_recovers_within_10_percent(rng, chunk):
    n = 240_000  # 20 min at 200 Hz
    t, gyro, truth, accel, temp = recording(rng, n)
    t, gyro, accel, temp, keep = conditions(t, gyro, accel, temp)
    truth = truth[keep]
    cfg = CompensatorConfig()  # defaults: training_mode auto (stationary here)
    clean = Compensator(cfg).process(t, gyro, accel_mps2=accel, temperature_degC=temp)
    td, gd, ad, Td = disturb(t, gyro, accel, temp)
    comp = Compensator(cfg)
    if chunk is None:
        res = [comp.process(td, gd, accel_mps2=ad, temperature_degC=Td)]
    else:
        res = [comp.process(td[i:i + chunk], gd[i:i + chunk], accel_mps2=ad[i:i + chunk],
                            temperature_degC=Td[i:i + chunk]) for i in range(0, td.size, chunk)]
    drift = np.concatenate([r.drift_radps for r in res])
    corrected = np.concatenate([r.corrected_radps for r in res])
    valid = np.concatenate([r.valid for r in res])
    assert np.all(np.isfinite(drift)) and np.all(np.isfinite(corrected))
    rej = comp.stats['rejected']
    assert rej['non_finite'] == 50 + 2 + 1
    assert rej['out_of_range'] == 1 + 400
    assert rej['frozen'] == 2000 - 50
    assert rej['non_increasing_stamp'] == 30
    assert comp.stats['gaps'] >= 1
    assert (~valid).sum() == sum(rej.values())
    # accuracy over the last quarter, against the undisturbed run at the same samples
    tail = np.zeros(td.size, dtype=bool)
    tail[-td.size // 4:] = True
    assert valid[tail].all() and clean.valid[tail].all()
    err_d = np.sqrt(np.mean((drift[tail] - truth[tail]) ** 2))
    err_c = np.sqrt(np.mean((clean.drift_radps[tail] - truth[tail]) ** 2))
    assert err_d <= 1.10 * err_c, (err_d / DPH, err_c / DPH)
    assert err_c < 0.5 * np.sqrt(np.mean(truth[tail] ** 2))  # and the clean run is good
