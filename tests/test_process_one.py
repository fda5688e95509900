"""The one-sample path of Compensator.process (what the node calls while it keeps up) is the
array path bit for bit: drift, corrected rate, flags, uncertainty, counters, rest detector,
evidence and saved state, also with rejected samples, an external rest flag and calls that
switch between one sample and arrays; the compiled window denoiser equals PyWavelets'."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from fog_drift_compensator.compensator import RATE_PRIOR_NATS, Compensator, CompensatorConfig
from fog_drift_compensator.denoise.streaming import StreamingDenoiser
from fog_drift_compensator.denoise.wavelet import denoise
from fog_drift_compensator.frames import DPH_PER_RADPS

FS = 100.0


def _record(rng, n):
    """A FOG at rest with motion bursts (the gate opens and closes), a temperature ramp,
    gravity on z, and a drift of 5 deg/h plus a ramp."""
    t = np.arange(n) / FS
    sigma = 60.0 * 0.01 * np.sqrt(FS) / DPH_PER_RADPS
    drift = (5.0 + 3.0 * t / 3600.0) / DPH_PER_RADPS
    gyro = drift[:, None] * np.array([1.0, 0.5, -1.0]) + sigma * rng.standard_normal((n, 3))
    for s in range(700, n, 1500):  # a turn every 15 s
        gyro[s:s + 150, 2] += 0.2
    accel = np.array([0.0, 0.0, 9.81]) + 0.01 * rng.standard_normal((n, 3))
    temp = 20.0 + 0.002 * t
    return t, gyro, accel, temp


def _one_by_one(comp, t, gyro, accel=None, temp=None, stationary=None, sizes=(1,),
                array_path=False):
    """Drive ``comp`` with the node's call: views of preallocated one-row buffers (or
    chunks of ``sizes`` when > 1); the concatenated results. ``array_path``: the same
    samples as lists, which the array path takes."""
    out = {k: [] for k in ('drift', 'corrected', 'valid', 'training', 'std')}
    tb, gb, ab, Tb, sb = (np.empty(1), np.empty((1, 3)), np.empty((1, 3)), np.empty(1),
                          np.empty(1, dtype=bool))
    pos, i = 0, 0
    while pos < t.size:
        m = sizes[i % len(sizes)]
        i += 1
        if m == 1:
            tb[0], gb[0] = t[pos], gyro[pos]
            kw = {}
            if accel is not None:
                ab[0] = accel[pos]
                kw['accel_mps2'] = ab
            if temp is not None:
                Tb[0] = temp[pos]
                kw['temperature_degC'] = Tb
            if stationary is not None:
                sb[0] = stationary[pos]
                kw['stationary'] = sb
            if array_path:
                kw = {k: v.tolist() for k, v in kw.items()}
                r = comp.process(tb.tolist(), gb.tolist(), **kw)
                assert not comp._one_live
            else:
                r = comp.process(tb, gb, **kw)
                assert comp._one_live  # the one-sample path was taken
        else:
            sl = slice(pos, pos + m)
            r = comp.process(t[sl], gyro[sl],
                             accel_mps2=None if accel is None else accel[sl],
                             temperature_degC=None if temp is None else temp[sl],
                             stationary=None if stationary is None else stationary[sl])
        for k, v in (('drift', r.drift_radps), ('corrected', r.corrected_radps),
                     ('valid', r.valid), ('training', r.training)):
            out[k].append(v.copy())
        out['std'].append(np.tile(r.drift_std_radps, (r.valid.size, 1)))
        pos += m
    return {k: np.concatenate(v) for k, v in out.items()}


def _assert_same(comp, whole, ref, res):
    """Outputs equal the one array call ``whole``; the state equals ``ref``, driven by the
    array path with the same calls (the smoothed input rate depends on the chunking)."""
    assert_array_equal(res['drift'], whole.drift_radps)
    assert_array_equal(res['corrected'], whole.corrected_radps)
    assert_array_equal(res['valid'], whole.valid)
    assert_array_equal(res['training'], whole.training)
    assert_array_equal(res['std'][-1], whole.drift_std_radps)
    assert comp.stats == ref.stats
    assert comp.warnings() == ref.warnings()
    a, b = comp.rest_thresholds(), ref.rest_thresholds()
    assert a.keys() == b.keys()
    for k in a:  # NaN (no noise measured yet) equals NaN here
        assert a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]), k
    assert comp.state == ref.state
    assert_array_equal(comp.w, ref.w)
    assert_array_equal(comp.U, ref.U)
    assert_array_equal(comp._bias_kf, ref._bias_kf)


@pytest.mark.parametrize('mode', ['auto', 'always'])
def test_one_sample_calls_equal_one_array_call_bit_for_bit(rng, mode):
    t, gyro, accel, temp = _record(rng, 9000)
    cfg = CompensatorConfig(training_mode=mode)
    whole = Compensator(cfg).process(t, gyro, accel_mps2=accel, temperature_degC=temp)
    ref = Compensator(cfg)
    assert_array_equal(_one_by_one(ref, t, gyro, accel, temp, array_path=True)['drift'],
                       whole.drift_radps)
    comp = Compensator(cfg)
    res = _one_by_one(comp, t, gyro, accel, temp)
    assert ref.samples_trained > 1000  # the gate opened: DRLS and the bias state worked
    assert 0 < whole.training.mean() < 1.0 or mode == 'always'
    _assert_same(comp, whole, ref, res)


def test_one_sample_path_with_rejected_samples_and_external_rest_flag(rng):
    t, gyro, accel, temp = _record(rng, 6000)
    gyro[100, 1] = np.nan  # non-finite
    accel[2000, 0] = np.inf
    gyro[3000] = 50.0  # out of range
    t[4000] = t[3999]  # duplicate stamp
    gyro[4500:4560] = gyro[4500]  # frozen from the 50th repetition on
    temp[1000:1200] = np.nan  # temperature not available: the last value is held
    stat = np.zeros(t.size, dtype=bool)
    stat[1500:5500] = True
    stat[2500:2600] = False
    cfg = CompensatorConfig()
    whole = Compensator(cfg).process(t, gyro, accel_mps2=accel, temperature_degC=temp,
                                     stationary=stat)
    ref = Compensator(cfg)
    _one_by_one(ref, t, gyro, accel, temp, stationary=stat, array_path=True)
    comp = Compensator(cfg)
    res = _one_by_one(comp, t, gyro, accel, temp, stationary=stat)
    assert set(ref.rejected) == {'non_finite', 'out_of_range', 'non_increasing_stamp',
                                 'frozen'}
    assert ref.samples_trained > 0
    _assert_same(comp, whole, ref, res)
    assert comp.rejected == ref.rejected


def test_switching_between_one_sample_and_arrays_and_state_file(rng, tmp_path):
    """The node falls back to batches when it lags: the two paths hand the state over."""
    t, gyro, accel, temp = _record(rng, 8000)
    cfg = CompensatorConfig()
    sizes = (1,) * 70 + (3, 64, 1, 1, 300)
    whole = Compensator(cfg).process(t, gyro, accel_mps2=accel, temperature_degC=temp)
    ref = Compensator(cfg)
    _one_by_one(ref, t, gyro, accel, temp, sizes=sizes, array_path=True)
    comp = Compensator(cfg)
    res = _one_by_one(comp, t, gyro, accel, temp, sizes=sizes)
    _assert_same(comp, whole, ref, res)
    ref.save_state(tmp_path / 'a.npz')
    comp.save_state(tmp_path / 'b.npz')
    with np.load(tmp_path / 'a.npz') as a, np.load(tmp_path / 'b.npz') as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            assert_array_equal(a[k], b[k])


@pytest.mark.parametrize('cfg', [
    CompensatorConfig(inputs=('time',), training_mode='always', bias_state='residual'),
    CompensatorConfig(),  # temperature inputs without a temperature: held at mid-range
], ids=['time-only', 'default'])
def test_no_accel_no_temperature(rng, cfg):
    t, gyro, _, _ = _record(rng, 5000)
    whole = Compensator(cfg).process(t, gyro)
    ref = Compensator(cfg)
    _one_by_one(ref, t, gyro, array_path=True)
    comp = Compensator(cfg)
    _assert_same(comp, whole, ref, _one_by_one(comp, t, gyro))


def test_configurations_without_the_one_sample_path_still_agree(rng):
    """bias_state off and the rate input take the array path for one sample too."""
    t, gyro, _, temp = _record(rng, 3000)
    for cfg in (CompensatorConfig(bias_state='off'),
                CompensatorConfig(inputs=('time', 'rate'), training_mode='always')):
        whole = Compensator(cfg).process(t, gyro, temperature_degC=temp)
        comp = Compensator(cfg)
        parts = [comp.process(t[k:k + 1], gyro[k:k + 1], temperature_degC=temp[k:k + 1])
                 for k in range(t.size)]
        assert not comp._one_live
        assert_array_equal(np.concatenate([p.drift_radps for p in parts]), whole.drift_radps)


@pytest.mark.parametrize('wavelet,level,W,H,D,mode,C', [
    ('db4', 3, 256, 64, 64, 'soft', 3), ('db4', 3, 96, 16, 32, 'soft', 3),
    ('sym8', 2, 200, 20, 60, 'soft', 3), ('db1', 4, 128, 8, 40, 'hard', 3),
    ('coif2', 2, 300, 30, 60, 'hard', 3), ('bior3.5', 2, 256, 64, 64, 'soft', 3),
    ('db4', 3, 256, 64, 64, 'soft', 2), ('db1', 4, 128, 8, 40, 'hard', 1)])
def test_compiled_window_denoiser_equals_pywavelets(rng, wavelet, level, W, H, D, mode, C):
    d = StreamingDenoiser(W, H, D, C, wavelet, level, mode)
    for trial in range(60):
        x = (rng.standard_normal((W, C)) * rng.uniform(1e-6, 10.0) + rng.uniform(-5, 5)
             + np.cumsum(rng.standard_normal((W, C)), axis=0) * (trial % 3))
        got = d.denoise_window(x)
        ref = denoise(x.T[:, None, :], wavelet, level, mode)[:, 0, W - D - H:W - D].T
        assert_array_equal(got, ref)
    assert d._kernel_ok


@pytest.mark.parametrize('select_s', [0.0, CompensatorConfig().bias_state_rate_select_s])
def test_drift_std_includes_the_bias_state_variance(rng, select_s):
    """The published 1-sigma holds the variance of the bias state's output beside the
    training residual: large (drift_max_radps) before any training, shrinking as rests
    accumulate; unchanged (the residual RMS alone) with bias_state off. The output variance
    is the bias-rate model's P00, or with the model selection that of the two models'
    mixture, p P00 + (1 - p) P_w + p (1 - p) (b - b_w)^2 with p = 1 / (1 + e^(prior - llr))
    (prior: RATE_PRIOR_NATS)."""
    t, gyro, accel, temp = _record(rng, 6000)
    cfg = CompensatorConfig(bias_state_rate_select_s=select_s)
    comp = Compensator(cfg)
    first = comp.process(t[:1], gyro[:1], accel_mps2=accel[:1], temperature_degC=temp[:1])
    assert np.all(first.drift_std_radps >= cfg.drift_max_radps)
    res = comp.process(t[1:], gyro[1:], accel_mps2=accel[1:], temperature_degC=temp[1:])
    resid = comp.training_residual_radps
    kf = comp._bias_kf
    P = kf[:, 1]
    if select_s > 0.0:
        p = 1.0 / (1.0 + np.exp(RATE_PRIOR_NATS - kf[:, 9]))
        assert np.all((p > 0.0) & (p < 1.0)) and np.all(kf[:, 8] > 0.0)
        P = p * kf[:, 1] + (1.0 - p) * kf[:, 8] + p * (1.0 - p) * (kf[:, 0] - kf[:, 7]) ** 2
    assert np.all(np.isfinite(resid)) and np.all(P > 0.0)
    assert_allclose(res.drift_std_radps, np.sqrt(resid ** 2 + P), rtol=1e-12)
    assert np.all(res.drift_std_radps > resid)
    assert np.all(res.drift_std_radps < 0.01 * first.drift_std_radps)
    off = Compensator(CompensatorConfig(bias_state='off'))
    r = off.process(t, gyro, accel_mps2=accel, temperature_degC=temp)
    assert_allclose(r.drift_std_radps, off.training_residual_radps, rtol=0, atol=0)


@pytest.mark.parametrize('change', [{'accel_aiding_tau_s': 1.0},
                                    {'accel_aiding_rotation_rw': 1e-4}],
                         ids=['time', 'rotation'])
def test_accel_aiding_one_sample_path_bit_for_bit(rng, change):
    """The aiding stage (stage 4b) on the one-sample path: the same kernel, bit for bit,
    with tilt updates on (an explicit aiding time or rotation random walk: the FOG grade
    alone has none)."""
    t, gyro, accel, temp = _record(rng, 6000)
    accel[:, 0] += 0.3 * np.sin(t / 7.0)  # a slowly changing specific force
    for s in range(1000, 6000, 1500):  # tilting bursts about x
        gyro[s:s + 100, 0] += 0.1
    cfg = CompensatorConfig(accel_aiding=True, **change)
    whole = Compensator(cfg).process(t, gyro, accel_mps2=accel, temperature_degC=temp)
    ref = Compensator(cfg)
    _one_by_one(ref, t, gyro, accel, temp, array_path=True)
    comp = Compensator(cfg)
    res = _one_by_one(comp, t, gyro, accel, temp)
    _assert_same(comp, whole, ref, res)
    assert_array_equal(comp._aiding.delta, ref._aiding.delta)
    assert np.any(comp._aiding.delta != 0.0)  # the aiding acted
    off = Compensator(CompensatorConfig(accel_aiding=False)).process(
        t, gyro, accel_mps2=accel, temperature_degC=temp)
    assert not np.array_equal(off.drift_radps, whole.drift_radps)


_WARM_THEN_LIVE = r'''
import json, sys
import numpy as np
from fog_drift_compensator import aiding, compensator
from fog_drift_compensator.compensator import Compensator, CompensatorConfig
from fog_drift_compensator.denoise import streaming
from fog_drift_compensator.jit import loaded_signatures

def signatures():
    return loaded_signatures(aiding, compensator, streaming)

temperature = sys.argv[1] == '1'
cfg = CompensatorConfig()
Compensator.warm_up(cfg, temperature=temperature, max_batch=16)
before = signatures()
comp = Compensator(cfg)
rng = np.random.default_rng(1)
n = 4 * cfg.window_size
t = np.arange(n) * 1e-2
g = 1e-4 * rng.standard_normal((n, 3))
a = np.array([0.0, 0.0, 9.81]) + 1e-3 * rng.standard_normal((n, 3))
temp = np.full(n, 25.0)
q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
k = 0
def call(size, with_q):
    global k
    s = slice(k, k + size)
    comp.process(t[s], g[s], accel_mps2=a[s], temperature_degC=temp[s] if temperature else None,
                 orientation_xyzw=q[s] if with_q else None)
    k += size
for i in range(2 * cfg.window_size):
    call(1, i % 5 == 0)
for size in (3, 16):
    call(size, False)
    call(size, True)
after = signatures()
new = {name: sorted(s - before.get(name, set())) for name, s in after.items()
       if s - before.get(name, set())}
print(json.dumps(new))
'''


@pytest.mark.parametrize('temperature', [True, False])
def test_warm_up_leaves_no_kernel_to_the_stream(temperature):
    """``Compensator.warm_up`` loads every kernel a live stream of one-sample calls and
    small batches uses (with and without an orientation): run in a fresh interpreter, so
    that kernels loaded by other tests cannot hide a miss, the stream adds no signature."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, '-c', _WARM_THEN_LIVE, '1' if temperature else '0'],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {}


def test_one_sample_path_on_a_quantized_gyro_with_a_stuck_stretch(rng):
    """A gyro quantized at 36 deg/h (the frozen limit grows with its repeat statistics), then
    stuck: the one-sample path refuses exactly the samples the array path refuses."""
    n = 9000
    t, gyro, accel, temp = _record(rng, n)
    q = 36.0 / DPH_PER_RADPS
    gyro = np.round(gyro / q) * q
    gyro[7000:8500] = gyro[7000]
    cfg = CompensatorConfig()
    whole = Compensator(cfg).process(t, gyro, accel_mps2=accel, temperature_degC=temp)
    ref = Compensator(cfg)
    _one_by_one(ref, t, gyro, accel, temp, array_path=True)
    comp = Compensator(cfg)
    res = _one_by_one(comp, t, gyro, accel, temp)
    assert ref.rejected.get('frozen', 0) > 0
    assert_array_equal(comp._frozen_state.last, ref._frozen_state.last)
    _assert_same(comp, whole, ref, res)
