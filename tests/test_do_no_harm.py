"""Do no harm, never silent (issue 15, item 2).

Every example config of ``config/sim/`` (with ``latitude_deg`` from the config where it
simulates Earth rate) and every BROAD trial in shared/ goes through ``replay_bag`` with
otherwise default parameters: the corrected rate's drift RMS error and end heading error
must be no worse than the raw rate's. Metrics as in ``benchmarks/compensation.py``
(simulated: RMS over samples and axes of (drift estimate - simulated drift), heading error =
integral of the z-rate error; BROAD: 1 s block means against the optical rate, gyro-only strapdown
heading against the optical orientation). Each case also runs as a script:
``python tests/test_do_no_harm.py`` prints the figures.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

from fog_drift_compensator.cli import main
from fog_drift_compensator.compensator import Compensator, CompensatorConfig
from fog_drift_compensator.frames import DPH_PER_RADPS
from fog_drift_compensator.replay import ParamFile, replay_bag

ROOT = Path(__file__).resolve().parents[1]
SIM_CONFIGS = sorted((ROOT / 'config' / 'sim').glob('*.yaml'))
BROAD = ROOT.parent / 'shared' / 'data' / 'broad'
TRIALS = sorted(BROAD.glob('*.mat')) if BROAD.is_dir() else []
TOL = 1.0 + 1e-9  # "no worse than raw" (a relative rounding allowance only)


def _bench():
    """benchmarks/compensation.py (its scoring functions), imported under its own name."""
    if str(ROOT / 'benchmarks') not in sys.path:
        sys.path.insert(0, str(ROOT / 'benchmarks'))
    return importlib.import_module('compensation')


def sim_case(path: Path, tmp: Path) -> dict:
    """Simulate ``path`` into a bag, replay it with defaults (+ the config's latitude)."""
    from fog_drift_compensator.commands.simulate import write_simulation
    from fog_drift_compensator.io.reader import read_bag
    from fog_drift_compensator.sim.config import load_config
    from fog_drift_compensator.sim.model import earth_rate_latitude

    cfg = load_config(path)
    bag = tmp / f'{path.stem}.mcap'
    write_simulation(bag, cfg)
    lat = earth_rate_latitude(cfg['effects'])
    params = {} if lat is None or not np.isfinite(lat) else {'latitude_deg': float(lat)}
    res = replay_bag(bag, None, params=ParamFile(CompensatorConfig(**params)), collect=True)
    s = res.series
    tv = read_bag(bag, ['/truth/angular_velocity', '/truth/drift']).vector3
    truth, drift = tv['/truth/angular_velocity'], tv['/truth/drift']
    assert np.array_equal(truth.stamp_ns, s['stamp_ns'])
    dt = float(np.median(np.diff(s['stamp_ns']))) * 1e-9
    out = {'case': path.stem, 'latitude_deg': params.get('latitude_deg'),
           'warnings': res.warnings, 'trained': int(res.stats['samples_trained'])}
    # drift the compensator must remove: the simulated drift (without Earth rate, which it
    # removes from its target when latitude_deg is set; the example configs all set one)
    for name, est, w in (('raw', np.zeros_like(drift.xyz), s['gyro_radps']),
                         ('corrected', s['drift_radps'], s['corrected_radps'])):
        e = est - drift.xyz
        ez = (w - truth.xyz)[:, 2]
        out[name] = {'drift_rms_error_dph': float(np.sqrt(np.mean(e * e)) * DPH_PER_RADPS),
                     'drift_rms_error_axes_dph': (np.sqrt(np.mean(e * e, axis=0))
                                                  * DPH_PER_RADPS).round(4).tolist(),
                     'heading_error_end_deg': abs(float(np.rad2deg(np.sum(ez) * dt)))}
    return out


def broad_case(path: Path, tmp: Path, bench=None) -> dict:
    """Convert a BROAD trial to a bag, replay it with defaults, score against the optical
    truth."""
    from fog_drift_compensator.io.convert import convert_broad

    bench = bench or _bench()
    bag = tmp / f'{path.stem}.mcap'
    convert_broad(path, bag)
    res = replay_bag(bag, None, params=ParamFile(CompensatorConfig()), collect=True)
    tr = bench.load_broad(path)
    s = res.series
    n = tr['gyro'].shape[0]
    assert s['gyro_radps'].shape[0] == n
    assert np.array_equal(s['gyro_radps'], tr['gyro'])
    out = {'case': path.stem, 'warnings': res.warnings,
           'trained': int(res.stats['samples_trained']),
           'training_fraction': float(np.mean(s['training']))}
    for name, b in (('raw', np.zeros((n, 3))), ('corrected', s['drift_radps'])):
        sc = bench.score_broad(tr, b)
        out[name] = {'drift_rms_error_dph': sc['drift_rms_error_dph'],
                     'heading_error_end_deg': abs(sc['heading_error_end_deg']),
                     'orientation_error_rms_deg': sc['orientation_error_rms_deg']}
    return out


def _no_worse(r: dict) -> None:
    for key in ('drift_rms_error_dph', 'heading_error_end_deg'):
        assert r['corrected'][key] <= TOL * r['raw'][key], (r['case'], key, r)


@pytest.mark.parametrize('path', SIM_CONFIGS, ids=[p.stem for p in SIM_CONFIGS])
def test_sim_examples_no_worse_than_raw(path, tmp_path):
    _no_worse(sim_case(path, tmp_path))


@pytest.mark.skipif(not TRIALS, reason='BROAD recordings not in shared/')
@pytest.mark.parametrize('path', TRIALS, ids=[p.stem[:2] for p in TRIALS])
def test_broad_trials_trained_and_no_worse_than_raw(path, tmp_path):
    r = broad_case(path, tmp_path)
    assert r['trained'] > 0 and r['training_fraction'] > 0.0, r
    _no_worse(r)


# ---------------------------------------------------------------- never silent

def _level(n):
    """Identity orientations (sensor frame = ENU): the Earth rate is known where the
    latitude is set."""
    return np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))


def _never_stationary(rng, n=6000, fs=100.0):
    t = np.arange(n) / fs
    gyro = 1e-4 * rng.standard_normal((n, 3))
    gyro[:, 2] += 0.2 * np.sin(2 * np.pi * 0.3 * t)  # always turning
    accel = np.tile([0.0, 0.0, 9.81], (n, 1)) + 1e-3 * rng.standard_normal((n, 3))
    return t, gyro, accel


def test_never_stationary_warns_with_the_figure(rng):
    t, gyro, accel = _never_stationary(rng)
    comp = Compensator(CompensatorConfig(sensor_grade='fog', latitude_deg=45.0))
    comp.process(t, gyro, accel_mps2=accel, orientation_xyzw=_level(t.size))
    (w,) = comp.warnings()
    assert w.startswith('no training: never stationary')
    assert 'x threshold' in w and 'rad/s' in w
    # the figure is the measured closest approach against its threshold
    th = comp.rest_thresholds()
    assert th['closest_to_rest_ratio'] >= 1.0
    assert f'{th["closest_std_ratio"]:.3g} x threshold' in w


def test_large_bias_at_rest_gets_the_bound_hint(rng):
    """A consumer MEMS gyro at rest with a 2-3 deg/s bias: its noise passes the rest test but
    its |mean| does not, and the warning says which two parameters to raise (with the bias
    it measured); set above it, the compensator trains and says nothing."""
    n, fs = 30_000, 200.0
    t = np.arange(n) / fs
    gyro = np.deg2rad([2.5, -1.8, 3.2]) + np.deg2rad(0.05) * rng.standard_normal((n, 3))
    accel = np.array([0.0, 0.0, 9.81]) + 0.02 * rng.standard_normal((n, 3))
    comp = Compensator(CompensatorConfig())
    comp.process(t, gyro, accel_mps2=accel)
    (w,) = comp.warnings()
    assert w.startswith('no training: never stationary')
    assert 'only the |mean| bound failed there' in w
    bias = float(w.split('its bias (about ')[1].split(' rad/s')[0])
    assert np.deg2rad(3.0) < bias < np.deg2rad(3.5)  # the largest axis, 3.2 deg/s
    ok = Compensator(CompensatorConfig(stationary_gyro_max_radps=0.1, drift_max_radps=0.1))
    ok.process(t, gyro, accel_mps2=accel)
    assert ok.warnings() == [] and ok.samples_trained > 0
    turning = Compensator(CompensatorConfig(sensor_grade='fog', latitude_deg=45.0))
    t2, g2, a2 = _never_stationary(rng)
    turning.process(t2, g2, accel_mps2=a2, orientation_xyzw=_level(t2.size))
    (w2,) = turning.warnings()
    assert w2.startswith('no training') and 'only the |mean| bound' not in w2  # noise failed
    assert 'REP 103' not in w  # a bias of 3 deg/s is a consumer gyro's
    # the same gyro logged in deg/s and read as rad/s: 57 times too large, the units said
    degs = Compensator(CompensatorConfig())
    degs.process(t, np.rad2deg(gyro), accel_mps2=accel)
    (w3,) = degs.warnings()
    assert 'check that the rates are in rad/s (REP 103), not deg/s' in w3, w3


def _still_fog(rng, n=6000):
    """(stamps, ImuArrays) of a FOG at rest for ``n`` samples at 100 Hz."""
    from fog_drift_compensator.io.types import ImuArrays

    st = (10**18 + np.arange(n) * 10_000_000).astype(np.int64)
    return st, ImuArrays(st, np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
                         1e-6 + 1e-6 * rng.standard_normal((n, 3)),
                         np.tile([0.0, 0.0, 9.81], (n, 1)) + 1e-3 * rng.standard_normal((n, 3)))


def test_stale_temperature_is_said(rng, tmp_path, capsys):
    """A temperature topic stamped on another clock (an hour after the Imu): every sample
    sees it stale, and the temperature inputs are fed nothing; replay says so (a bag with
    no temperature topic at all gets its one note instead)."""
    from fog_drift_compensator.io.types import ScalarArrays
    from fog_drift_compensator.io.writer import McapWriter

    st, imu = _still_fog(rng)
    k = np.arange(0, st.size, 100)
    temp = ScalarArrays(st[k] + 3600 * 10**9, np.linspace(20.0, 30.0, k.size))
    bag = tmp_path / 'stale_temp.mcap'
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', imu)
        w.write_temperature('/imu/temperature', temp)
    assert main(['replay', str(bag), '-o', str(tmp_path / 'o.mcap')]) == 0
    err = capsys.readouterr().err
    assert ('warning: temperature input: NaN (missing or stale) on 6000 of 6000 samples'
            in err), err
    fresh = ScalarArrays(st[k], np.linspace(20.0, 30.0, k.size))
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', imu)
        w.write_temperature('/imu/temperature', fresh)
    assert main(['replay', str(bag), '-o', str(tmp_path / 'o.mcap')]) == 0
    assert 'temperature input: NaN' not in capsys.readouterr().err
    bare = tmp_path / 'no_temp.mcap'
    with McapWriter(bare) as w:
        w.write_imu('/imu/data_raw', imu)
    assert main(['replay', str(bare), '-o', str(tmp_path / 'o2.mcap')]) == 0
    err = capsys.readouterr().err
    assert "no temperature topic '/imu/temperature'" in err
    assert 'temperature input: NaN' not in err
    assert '--temperature-topic' not in err
    other = tmp_path / 'other_temp.mcap'  # the driver's temperature under another name
    with McapWriter(other) as w:
        w.write_imu('/imu/data_raw', imu)
        w.write_temperature('/vn100/temp', fresh)
    assert main(['replay', str(other), '-o', str(tmp_path / 'o3.mcap')]) == 0
    err = capsys.readouterr().err
    assert ("no temperature topic '/imu/temperature' in the bag: the temperature inputs see "
            'NaN (held at mid-range); the bag has /vn100/temp: pass it as '
            '--temperature-topic') in err, err


def test_temperature_in_kelvin_is_said(rng, tmp_path, capsys):
    """A temperature topic in Kelvin (about 300): no gyro runs at 300 degC, and replay says
    so with a value (sensor_msgs/Temperature is degC); degC values give no such line."""
    from fog_drift_compensator.io.types import ScalarArrays
    from fog_drift_compensator.io.writer import McapWriter

    st, imu = _still_fog(rng)
    k = np.arange(0, st.size, 100)
    for values, said in ((np.linspace(293.15, 303.15, k.size), True),
                         (np.linspace(20.0, 30.0, k.size), False)):
        bag = tmp_path / 'temp.mcap'
        with McapWriter(bag) as w:
            w.write_imu('/imu/data_raw', imu)
            w.write_temperature('/imu/temperature', ScalarArrays(st[k], values))
        assert main(['replay', str(bag), '-o', str(tmp_path / 'o.mcap')]) == 0
        err = capsys.readouterr().err
        line = [ln for ln in err.splitlines() if 'outside -80 to 150 degC' in ln]
        assert bool(line) == said, err
        if said:
            assert line[0].startswith('warning: temperature input: 6000 of 6000 samples')
            assert 'Kelvin or Fahrenheit?' in line[0]


def test_latitude_without_orientation_is_said(rng, tmp_path, capsys):
    """latitude_deg set, but the Imu carries no orientation (orientation_covariance[0] = -1)
    and no mounting is given: the Earth rate cannot be removed and is learned as drift;
    replay says so, and says nothing once the mounting is given."""
    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter

    n = 6000
    st = (10**18 + np.arange(n) * 10_000_000).astype(np.int64)
    ocov = np.zeros((n, 9))
    ocov[:, 0] = -1.0
    imu = ImuArrays(st, np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
                    5e-5 + 1e-6 * rng.standard_normal((n, 3)),
                    np.tile([0.0, 0.0, 9.81], (n, 1)) + 1e-3 * rng.standard_normal((n, 3)),
                    ocov, None, None, 'imu')
    bag = tmp_path / 'no_orientation.mcap'
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', imu)
    params = tmp_path / 'lat.yaml'
    params.write_text('fog_drift_compensator:\n  ros__parameters:\n    latitude_deg: 48.0\n')
    assert main(['replay', str(bag), '-o', str(tmp_path / 'o.mcap'), '--params',
                 str(params)]) == 0
    err = capsys.readouterr().err
    assert ('warning: Earth rate: latitude_deg is set but the orientation is unknown on 6000 '
            'of 6000 samples') in err, err
    params.write_text('fog_drift_compensator:\n  ros__parameters:\n    latitude_deg: 48.0\n'
                      '    mounting: [0.0, 0.0, 0.0, 1.0]\n')
    assert main(['replay', str(bag), '-o', str(tmp_path / 'o.mcap'), '--params',
                 str(params)]) == 0
    assert 'Earth rate:' not in capsys.readouterr().err


def test_plausibility_bound_and_reference_stale_warn(rng):
    n = 6000
    t = np.arange(n) / 100.0
    gyro = 5e-3 + 1e-4 * rng.standard_normal((n, 3))  # a 1000 deg/h "drift" at rest
    comp = Compensator(CompensatorConfig(training_mode='always', drift_max_radps=1e-3,
                                         latitude_deg=45.0))
    comp.process(t, gyro, orientation_xyzw=_level(n))
    (w,) = comp.warnings()
    assert w.startswith('no training: gate closed by the plausibility bound')
    assert '>= drift_max_radps 0.001' in w
    ref = Compensator(CompensatorConfig(training_mode='reference'))
    ref.process(t, gyro, reference_radps=np.full((n, 3), np.nan))
    assert ref.warnings()[0].startswith('no training: reference stale (fresh on 0 of 6000')


def test_fog_without_latitude_warns_and_trained_mems_is_quiet(rng):
    n = 6000
    t = np.arange(n) / 100.0
    gyro = 1e-5 + 1e-4 * rng.standard_normal((n, 3))
    comp = Compensator(CompensatorConfig())
    comp.process(t, gyro)
    assert comp.samples_trained > 0
    (w,) = comp.warnings()
    assert w.startswith('FOG-grade sensor') and 'latitude_deg' in w and '15 deg/h' in w
    lat = Compensator(CompensatorConfig(latitude_deg=52.0))
    lat.process(t, gyro, orientation_xyzw=_level(n))
    assert lat.warnings() == []
    blind = Compensator(CompensatorConfig(latitude_deg=52.0))  # no orientation to use it
    blind.process(t, gyro)
    assert [w[:11] for w in blind.warnings()] == ['Earth rate:']


def test_replay_prints_one_warning_line_with_the_reason(rng, tmp_path, capsys):
    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter

    t, gyro, accel = _never_stationary(rng)
    st = np.round((t + 1.7e9) * 1e9).astype(np.int64)
    n = t.shape[0]
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    ocov = np.zeros((n, 9))
    ocov[:, 0] = -1.0
    bag = tmp_path / 'turning.mcap'
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', ImuArrays(st, q, gyro, accel, ocov, None, None, 'imu'))
    params = tmp_path / 'p.yaml'
    params.write_text("fog_drift_compensator:\n  ros__parameters:\n    sensor_grade: 'fog'\n"
                      '    latitude_deg: 45.0\n')
    assert main(['replay', str(bag), '-o', str(tmp_path / 'out.mcap'),
                 '--params', str(params)]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith('warning: no training')]
    assert len(lines) == 1, err
    assert 'never stationary' in lines[0] and 'x threshold' in lines[0]



def test_replay_of_zero_header_stamps_warns_with_the_share(rng, tmp_path, capsys):
    """A driver that never sets header.stamp (the bag's log times are all zero too here, so
    --stamps auto has nothing better): every sample after the first is refused as
    non-increasing. Replay says so (one line, the count and the reason) instead of a bare
    "1 of 3000 messages written"."""
    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter

    n = 3000
    gyro = 1e-4 * rng.standard_normal((n, 3))
    imu = ImuArrays(np.zeros(n, dtype=np.int64), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), gyro,
                    np.tile([0.0, 0.0, 9.81], (n, 1)), frame_id='imu')
    bag = tmp_path / 'zero_stamps.mcap'
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', imu)
    assert main(['replay', str(bag), '-o', str(tmp_path / 'out.mcap')]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith('warning: input rejected')]
    assert lines == ['warning: input rejected: 2999 of 3000 samples (100 %), stamp not after '
                     "the previous sample's (header stamps zero or repeated, or out of "
                     'order)'], err


# ---------------------------------------------------------------- fall back, do not extrapolate

def _rest_then_motion(rng, rest_s=60.0, total_s=400.0, fs=100.0):
    n = int(total_s * fs)
    t = np.arange(n) / fs
    rest = t < rest_s
    drift = (2.0 + 0.05 * t) / DPH_PER_RADPS  # a ramp, deg/h -> rad/s
    gyro = drift[:, None] + 1e-4 * rng.standard_normal((n, 3))
    gyro[~rest, 2] += 0.3 * np.sin(2 * np.pi * 0.2 * t[~rest])
    accel = np.tile([0.0, 0.0, 9.81], (n, 1)) + 1e-3 * rng.standard_normal((n, 3))
    accel[~rest, 0] += 0.5
    return t, gyro, accel, rest


def test_prediction_held_at_the_training_support(rng):
    """Outside the inputs seen while training (here: time after the last rest) the drift
    is the last well-supported estimate (clamp), not eqs. (4)-(5) extrapolated."""
    t, gyro, accel, rest = _rest_then_motion(rng)
    late = t > 70.0
    outs = {}
    for mode in ('clamp', 'extrapolate'):
        cfg = CompensatorConfig(input_support=mode, latitude_deg=45.0)
        res = Compensator(cfg).process(t, gyro, accel_mps2=accel)
        assert not res.training[late].any()
        outs[mode] = res.drift_radps
    assert np.all(np.ptp(outs['clamp'][late], axis=0) == 0.0)
    assert np.all(np.ptp(outs['extrapolate'][late], axis=0) > 0.0)


def test_estimate_shrunk_by_its_evidence(rng):
    """Little evidence (a 6 s rest): the output is shrunk toward the raw rate; a long rest:
    (almost) the network output."""
    for rest_s, lo, hi in ((6.0, 0.0, 0.999), (300.0, 0.99, 1.0 + 1e-12)):
        t, gyro, accel, rest = _rest_then_motion(rng, rest_s=rest_s, total_s=rest_s + 20.0)
        y = {}
        for shrink in (True, False):
            cfg = CompensatorConfig(evidence_shrink=shrink, latitude_deg=45.0)
            y[shrink] = Compensator(cfg).process(t, gyro, accel_mps2=accel).drift_radps[-1]
        ratio = y[True] / y[False]
        assert np.all((ratio >= lo) & (ratio <= hi)), (rest_s, ratio)

if __name__ == '__main__':  # print the figures of every case
    import json
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        bench = _bench()
        for p in SIM_CONFIGS:
            print(json.dumps(sim_case(p, Path(d))))
        for p in TRIALS if len(sys.argv) < 2 or sys.argv[1] != 'sim' else []:
            print(json.dumps(broad_case(p, Path(d), bench)))
