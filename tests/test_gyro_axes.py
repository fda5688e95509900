"""Axes that carry a gyro (issue 13, item 1): ``gyro_axes.check_axes`` and ``fogdc allan``
on single-axis (z), two-axis (x, y) and dead-mid-record recordings (``fogdc diagnose``:
tests/test_diagnose.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fog_drift_compensator.analysis.allan import allan_deviation
from fog_drift_compensator.cli import main
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import DPH_PER_RADPS
from fog_drift_compensator.gyro_axes import check_axes, fill_nonfinite, parse_gyro_axes

RATE_HZ = 100.0
N = 30_000


def _rates(rng, live=('x', 'y', 'z')):
    """White noise of ARW 0.05 deg/sqrt(h) in rad/s on the ``live`` axes, 0 elsewhere."""
    w = 60 * 0.05 * np.sqrt(RATE_HZ) * rng.standard_normal((N, 3)) / DPH_PER_RADPS
    for j, axis in enumerate('xyz'):
        if axis not in live:
            w[:, j] = 0.0
    return w


def _bag(path, rates, stamps=None):
    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter

    n = rates.shape[0]
    if stamps is None:
        stamps = 10**18 + np.arange(n, dtype=np.int64) * int(1e9 / RATE_HZ)
    with McapWriter(path) as writer:
        writer.write_imu('/imu/data_raw', ImuArrays(stamps, np.tile([0, 0, 0, 1.0], (n, 1)),
                                                    rates, np.tile([0, 0, 9.8], (n, 1))))


def test_parse_gyro_axes():
    assert parse_gyro_axes('auto') == 'auto' and parse_gyro_axes(None) == 'auto'
    assert parse_gyro_axes('z') == ('z',)
    assert parse_gyro_axes('[z, x]') == ('x', 'z')  # x, y, z order
    assert parse_gyro_axes(['y']) == ('y',)
    for bad in ('q', 'x,x', '', 'x;y'):
        with pytest.raises(ConfigError):
            parse_gyro_axes(bad)


def test_check_axes_single_two_and_dead(rng):
    w = _rates(rng, ('z',))
    c = check_axes(w, 'auto', RATE_HZ)
    assert c.axes == ('z',) and c.status['x'] == 'constant'
    assert [n.split(':')[0] for n in c.notes] == ['axis x', 'axis y']
    c = check_axes(_rates(rng, ('x', 'y')), 'auto', RATE_HZ)
    assert c.axes == ('x', 'y') and c.status['z'] == 'constant'
    # all NaN, NaN tail, stuck tail, isolated NaN
    w = _rates(rng)
    w[:, 0] = np.nan
    w[20_000:, 1] = np.nan
    c = check_axes(w, 'auto', RATE_HZ)
    assert c.axes == ('z',) and c.status == {'x': 'all NaN', 'y': 'dead', 'z': 'gyro'}
    assert c.dead_from['y'] == 20_000 and 't = 200 s' in c.notes[1]
    w = _rates(rng)
    w[25_000:, 2] = w[25_000, 2]
    w[7, 1] = np.nan
    c = check_axes(w, 'auto', RATE_HZ)
    assert c.axes == ('x',) and c.status['y'] == 'non-finite' and c.dead_from['z'] == 25_000
    # a stuck run shorter than the first window is not a dead gyro
    w = _rates(rng)
    w[-50:, 0] = w[-50, 0]
    assert check_axes(w, 'auto', RATE_HZ).axes == ('x', 'y', 'z')
    # explicit list: only those, and still checked
    assert check_axes(_rates(rng), ('z',), RATE_HZ).status['x'] == 'not requested'
    assert check_axes(_rates(rng, ('z',)), ('y', 'z'), RATE_HZ).axes == ('z',)
    # auto looks at the first window; an explicit axis that starts at zero is analysed
    w = _rates(rng)
    w[:2000, 0] = 0.0
    assert check_axes(w, 'auto', RATE_HZ).axes == ('y', 'z')
    assert check_axes(w, ('x', 'y', 'z'), RATE_HZ).axes == ('x', 'y', 'z')


def test_fill_nonfinite_holds_the_last_value():
    w = np.array([[np.nan, 1.0, 0.0], [2.0, np.nan, 0.0], [np.nan, 3.0, 0.0]])
    out, notes = fill_nonfinite(w)
    assert_allclose(out, [[0.0, 1.0, 0.0], [2.0, 1.0, 0.0], [2.0, 3.0, 0.0]])
    assert len(notes) == 2 and notes[0].startswith('axis x: 2 of 3')


def _allan(tmp_path, rates, capsys, *extra):
    bag = tmp_path / 'in.mcap'
    _bag(bag, rates)
    out = tmp_path / 'a.json'
    png = tmp_path / 'a.png'
    kal = tmp_path / 'imu.yaml'
    rc = main(['allan', str(bag), '--json', str(out), '--plot', str(png), '--kalibr-yaml',
               str(kal), *extra])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and kal.exists()
    return json.loads(out.read_text()), err


def _check_axis(doc, rates, axis):
    ref = allan_deviation(rates[:, 'xyz'.index(axis)] * DPH_PER_RADPS, RATE_HZ)
    assert_allclose(doc['axes'][axis]['adev_dph'], ref.adev, rtol=1e-12)
    assert_allclose(doc['axes'][axis]['fit']['terms']['arw_deg_rt_h']['value'], 0.05,
                    rtol=0.08)


def test_fogdc_allan_single_axis_z(tmp_path, rng, capsys):
    w = _rates(rng, ('z',))
    doc, err = _allan(tmp_path, w, capsys)
    assert set(doc['axes']) == {'z'} and set(doc['skipped_axes']) == {'x', 'y'}
    assert 'warning: axis x:' in err and 'warning: axis y:' in err
    assert 'z: q_urad=' in err
    _check_axis(doc, w, 'z')
    # the same through an explicit list: no warning for the axes not asked for
    doc, err = _allan(tmp_path, w, capsys, '--gyro-axes', 'z')
    assert set(doc['axes']) == {'z'} and 'skipped_axes' not in doc and 'warning' not in err


def test_fogdc_allan_two_axis_xy(tmp_path, rng, capsys):
    w = _rates(rng, ('x', 'y'))
    doc, err = _allan(tmp_path, w, capsys)
    assert set(doc['axes']) == {'x', 'y'} and set(doc['skipped_axes']) == {'z'}
    assert 'warning: axis z:' in err
    _check_axis(doc, w, 'x')
    _check_axis(doc, w, 'y')


def test_fogdc_allan_dead_axis_mid_record(tmp_path, rng, capsys):
    w = _rates(rng)
    w[N // 2:, 1] = np.nan
    doc, err = _allan(tmp_path, w, capsys)
    assert set(doc['axes']) == {'x', 'z'}
    assert 'dead' in doc['skipped_axes']['y'] and 't = 150 s' in doc['skipped_axes']['y']
    assert 'warning: axis y:' in err
    _check_axis(doc, w, 'x')
    # a gyro stuck at its last value from mid-record: the same
    w = _rates(rng)
    w[N // 2:, 0] = w[N // 2, 0]
    doc, err = _allan(tmp_path, w, capsys, '--gyro-axes', 'x,y,z')
    assert set(doc['axes']) == {'y', 'z'} and 'stuck' in doc['skipped_axes']['x']


def test_fogdc_allan_few_dropouts_are_joined_like_gaps(tmp_path, rng, capsys):
    """A few non-finite samples (driver dropouts, at most 1 %) are dropped and the rest is
    analysed (ADEV of the finite samples); more, and the axis is left out as before."""
    w = _rates(rng)
    w[1000:1010, 0] = np.nan  # 0.033 %
    w[rng.choice(N, size=2 * N // 100, replace=False), 1] = np.nan  # 2 %
    doc, err = _allan(tmp_path, w, capsys)
    assert set(doc['axes']) == {'x', 'z'} and set(doc['skipped_axes']) == {'y'}
    assert 'warning: axis x: 10 non-finite rate samples (0.033 % of 30000, first at sample ' \
           '1000 (t = 10 s)): dropped' in err
    assert 'left out' in doc['skipped_axes']['y']
    assert doc['axes']['x']['dropped_samples'] == 10 and doc['axes']['z']['dropped_samples'] == 0
    kept = w[np.isfinite(w[:, 0]), 0]
    ref = allan_deviation(kept * DPH_PER_RADPS, RATE_HZ)
    assert_allclose(doc['axes']['x']['adev_dph'], ref.adev, rtol=1e-12)
    assert_allclose(doc['axes']['x']['fit']['terms']['arw_deg_rt_h']['value'], 0.05, rtol=0.08)


def test_fogdc_allan_rate_without_the_gaps(tmp_path, rng, capsys):
    """A 100 s gap in a 100 Hz record: the rate (and Kalibr's update_rate) is the 100 Hz of
    the steps without the gap, not the mean over the gap (83 Hz, an ARW sqrt(100/83) high);
    a 400 Hz driver stamping on a 1 ms clock (steps of 2 and 3 ms) keeps its 400 Hz."""
    w = _rates(rng)
    stamps = 10**18 + np.arange(N, dtype=np.int64) * 10_000_000
    stamps[N // 2:] += 100 * 10**9
    bag = tmp_path / 'gap.mcap'
    _bag(bag, w, stamps)
    out = tmp_path / 'g.json'
    kal = tmp_path / 'k.yaml'
    assert main(['allan', str(bag), '--json', str(out), '--kalibr-yaml', str(kal)]) == 0
    err = capsys.readouterr().err
    assert 'warning: 1 gap(s) longer than 1.5 sample periods' in err and '(100 Hz)' in err
    doc = json.loads(out.read_text())
    assert doc['rate_hz'] == pytest.approx(100.0, rel=1e-12)
    assert 'update_rate: 100 ' in kal.read_text()
    _check_axis(doc, w, 'z')
    ms = np.cumsum(np.where(np.arange(N) % 2 == 0, 2, 3))  # 2, 3, 2, 3 ... ms: 400 Hz
    bag = tmp_path / 'coarse.mcap'
    _bag(bag, w, 10**18 + (ms * 1_000_000).astype(np.int64))
    assert main(['allan', str(bag), '--json', str(out)]) == 0
    assert json.loads(out.read_text())['rate_hz'] == pytest.approx(400.0, rel=1e-3)
    assert 'gap' not in capsys.readouterr().err


def test_fogdc_allan_no_gyro_axis_is_a_clear_error(tmp_path, capsys):
    bag = tmp_path / 'in.mcap'
    _bag(bag, np.zeros((N, 3)))
    rc = main(['allan', str(bag), '--json', str(tmp_path / 'a.json')])
    err = capsys.readouterr().err
    assert rc == 1 and 'no axis carries a gyro signal' in err and 'Traceback' not in err
    assert not (tmp_path / 'a.json').exists()
    with pytest.raises(SystemExit) as exc:
        main(['allan', str(bag), '--json', str(tmp_path / 'a.json'), '--gyro-axes', 'w'])
    assert exc.value.code == 2


# ---------------------------------------------------------------- online: node and replay
def _replay_bag(path, rates, temperature=True):
    from fog_drift_compensator.io.types import ImuArrays, ScalarArrays
    from fog_drift_compensator.io.writer import McapWriter

    n = rates.shape[0]
    stamps = 10**18 + np.arange(n, dtype=np.int64) * int(1e9 / RATE_HZ)
    cov = np.tile(np.diag([1e-8, 2e-8, 3e-8]).ravel(), (n, 1))
    with McapWriter(path) as writer:
        writer.write_imu('/imu/data_raw', ImuArrays(
            stamps, np.tile([0, 0, 0, 1.0], (n, 1)), rates, np.tile([0, 0, 9.8], (n, 1)),
            angular_velocity_covariance=cov, frame_id='fog'))
        if temperature:
            k = np.arange(0, n, 10)
            writer.write_temperature('/imu/temperature',
                                     ScalarArrays(stamps[k], 20.0 + 0.001 * k, frame_id='fog'))


def _drifting(rng, n, live=('x', 'y', 'z')):
    """Bias + ramp + white noise on the ``live`` axes (rad/s), exactly 0 elsewhere."""
    t = np.arange(n) / RATE_HZ
    w = (np.array([60.0, -45.0, 90.0]) + np.outer(t, [2.0, -1.5, 3.0])) / DPH_PER_RADPS
    w = w + rng.normal(0.0, 30.0 / DPH_PER_RADPS, (n, 3))
    for j, axis in enumerate('xyz'):
        if axis not in live:
            w[:, j] = 0.0
    return w


SMALL = {'window_size': 96, 'window_hop': 16, 'window_lag': 32, 'stationary_window': 20,
         'training_mode': 'always'}


def _params(tmp_path, **extra):
    p = tmp_path / 'params.yaml'
    lines = ['fog_drift_compensator:', '  ros__parameters:']
    lines += [f'    {k}: {json.dumps(v)}' for k, v in {**SMALL, **extra}.items()]
    p.write_text('\n'.join(lines) + '\n')
    return p


def _replay(tmp_path, rates, name, **kw):
    from fog_drift_compensator.io.reader import read_bag
    from fog_drift_compensator.replay import load_params, replay_bag

    bag = tmp_path / f'{name}.mcap'
    if not bag.exists():
        _replay_bag(bag, rates)
    out = tmp_path / f'{name}_{kw.get("gyro_axes", "file")}.mcap'
    res = replay_bag(bag, out, params=load_params(_params(tmp_path)), **kw)
    b = read_bag(out)
    return res, b.imu['/imu/data_corrected'], b.vector3['/imu/drift'].xyz, b


def test_axis_gate_decides_per_sample_whatever_the_chunking(rng):
    from fog_drift_compensator.gyro_axes import AxisGate

    n = 6000
    t = 500.0 + np.arange(n) / RATE_HZ
    w = _drifting(rng, n, ('y', 'z'))
    w[3000:, 1] = np.nan  # y dead (NaN) from 30 s
    w[4000:5500, 2] = w[4000, 2]  # z stuck for 15 s, then back
    ref = AxisGate('auto')
    whole = ref.step(t, w).through
    gate = AxisGate('auto')
    cuts = np.r_[0, np.sort(rng.choice(np.arange(1, n), 700, replace=False)), n]
    pieces = [gate.step(t[a:b], w[a:b]).through for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    assert_array_equal = np.testing.assert_array_equal
    assert_array_equal(np.concatenate(pieces), whole)
    assert gate.notes == ref.notes
    win = int(10 * RATE_HZ)  # t - t0 >= 10 s at sample 1000
    assert not whole[:win].any() and whole[win:, 0].all()  # x: no gyro from the decision on
    y_dead = 3000 + 100 - 1  # the 100th NaN in a row
    assert not whole[:y_dead, 1].any() and whole[y_dead:, 1].all()
    z_dead = 4000 + win  # stuck for 10 s
    z = np.flatnonzero(whole[:, 2])
    assert z[0] == z_dead and z[-1] == 5499  # back at the first new value
    assert gate.status() == {'x': 'no gyro', 'y': 'dead', 'z': 'gyro (was dead)'}
    assert gate.report_axes() == () and gate.passed_samples.tolist() == [n - win, n - y_dead,
                                                                        5500 - z_dead]
    assert [s.split(':')[0] for s in gate.notes] == ['axis x', 'axis y', 'axis z', 'axis z']
    # an explicit list: the other axes from the first sample, no first window
    g = AxisGate('[z]')
    assert g.step(t[:3], w[:3]).through.tolist() == [[True, True, False]] * 3
    assert g.decided and g.axes == ('z',) and 'axis x, y passed through' in g.notes[0]
    with pytest.raises(ConfigError):
        AxisGate('q')


def _check_passed_through(cor, drift, rates, axis, first):
    j = 'xyz'.index(axis)
    raw = rates[first:, j]
    assert_array_equal = np.testing.assert_array_equal
    assert_array_equal(cor.angular_velocity[first:, j], np.where(np.isfinite(raw), raw, 0.0))
    assert_array_equal(drift[first:, j], 0.0)
    cov = cor.angular_velocity_covariance[first:, 4 * j]
    assert_allclose(cov, (j + 1) * 1e-8 + 1e6, rtol=1e-12)  # input + "unknown"


def test_replay_single_axis_z(tmp_path, rng, capsys):
    n = 6000
    w = _drifting(rng, n, ('z',))
    res, cor, drift, b = _replay(tmp_path, w, 'z')
    assert (res.n_input, res.n_valid) == (n, n)
    win = int(10 * RATE_HZ)
    for axis in 'xy':
        _check_passed_through(cor, drift, w, axis, win)
    assert res.axis_status == {'x': 'no gyro', 'y': 'no gyro', 'z': 'gyro'}
    assert res.report_axes == ('z',)
    assert any(s.startswith('axis x: rate constant') for s in res.warnings)
    # z is compensated: corrected + drift = input, and the drift tracks the ramp
    assert_allclose(cor.angular_velocity[:, 2] + drift[:, 2], w[:, 2], rtol=0, atol=1e-15)
    assert np.all(np.isfinite(cor.angular_velocity)) and np.all(np.isfinite(drift))
    # the x, y inputs are 0 throughout, so 'auto' and the explicit [z] feed the Compensator
    # the same rates: the z outputs agree exactly; [z] passes x, y through from sample 0
    res2, cor2, drift2, _ = _replay(tmp_path, w, 'z', gyro_axes='[z]')
    np.testing.assert_array_equal(cor2.angular_velocity[:, 2], cor.angular_velocity[:, 2])
    for axis in 'xy':
        _check_passed_through(cor2, drift2, w, axis, 0)
    # the replay output alone holds the raw input and the temperature
    raw = b.imu['/imu/data_raw']
    np.testing.assert_array_equal(raw.angular_velocity, w)
    assert len(b.temperature['/imu/temperature']) == n // 10
    # fogdc replay --report: the x, y figures are null, with a note and warning: lines
    rep_dir = tmp_path / 'rep'
    assert main(['replay', str(tmp_path / 'z.mcap'), '--report', str(rep_dir), '--params',
                 str(_params(tmp_path))]) == 0
    err = capsys.readouterr().err
    assert 'warning: axis x: rate constant' in err and 'warning: axis y:' in err
    rep = json.loads((rep_dir / 'report.json').read_text())
    assert rep['gyro_axes']['analysed'] == ['z']
    assert rep['allan']['raw_adev_dph'][0][:2] == [None, None]
    assert rep['allan']['raw_adev_dph'][0][2] > 0
    assert rep['identification_error']['ratio_rms_pct'][:2] == [None, None]
    assert any(s.startswith('report: axis x (no gyro), y (no gyro) left out') for s in
               rep['notes'])
    assert (rep_dir / 'allan.png').exists() and (rep_dir / 'identification.png').exists()


def test_replay_two_axis_xy(tmp_path, rng):
    n = 6000
    w = _drifting(rng, n, ('x', 'y'))
    res, cor, drift, _ = _replay(tmp_path, w, 'xy')
    assert (res.n_input, res.n_valid) == (n, n) and res.report_axes == ('x', 'y')
    _check_passed_through(cor, drift, w, 'z', int(10 * RATE_HZ))
    for j in (0, 1):  # x, y compensated
        assert_allclose(cor.angular_velocity[:, j] + drift[:, j], w[:, j], rtol=0, atol=1e-15)
        assert np.count_nonzero(drift[:, j]) > n // 2
    # z is 0 throughout: 'auto' and the explicit x,y give the Compensator the same rates
    res2, cor2, drift2, _ = _replay(tmp_path, w, 'xy', gyro_axes='x,y')
    np.testing.assert_array_equal(cor2.angular_velocity[:, :2], cor.angular_velocity[:, :2])
    np.testing.assert_array_equal(drift2[:, :2], drift[:, :2])
    _check_passed_through(cor2, drift2, w, 'z', 0)
    assert res2.axis_status == {'x': 'gyro', 'y': 'gyro', 'z': 'not requested'}


def test_replay_one_axis_dead_mid_record(tmp_path, rng, capsys):
    n = 6000
    w = _drifting(rng, n)
    w[3000:, 1] = np.nan  # y dead from 30 s (NaN)
    w[4000:, 2] = w[4000, 2]  # z stuck from 40 s
    res, cor, drift, _ = _replay(tmp_path, w, 'dead')
    # the first 99 NaN samples are the Compensator's (rejected as non-finite), then y is
    # passed through; nothing else is lost and nothing published is non-finite
    assert (res.n_input, res.n_valid) == (n, n - 99)
    assert res.stats['rejected'] == {'non_finite': 99}
    keep = np.r_[0:3000, 3099:n]
    w = w[keep]
    assert np.all(np.isfinite(cor.angular_velocity)) and np.all(np.isfinite(drift))
    _check_passed_through(cor, drift, w, 'y', 3000)
    z_dead = 4000 + 1000 - 99  # stuck for 10 s, index after the dropped samples
    _check_passed_through(cor, drift, w, 'z', z_dead)
    assert np.all(drift[3000:z_dead, 2] != 0.0)  # compensated until then
    assert_allclose(cor.angular_velocity[:, 0] + drift[:, 0], w[:, 0], rtol=0, atol=1e-15)
    assert res.axis_status == {'x': 'gyro', 'y': 'dead', 'z': 'dead'}
    assert res.report_axes == ('x',)
    assert any('axis y: rate NaN for 100 samples' in s for s in res.warnings)
    assert any('axis z: rate stuck at' in s for s in res.warnings)
    # an explicit list is checked the same way; a bad one is a clear error
    res2, *_ = _replay(tmp_path, None, 'dead', gyro_axes='x,y,z')
    assert res2.axis_status == res.axis_status
    rc = main(['replay', str(tmp_path / 'dead.mcap'), '-o', str(tmp_path / 'o.mcap'),
               '--gyro-axes', 'x,w'])
    err = capsys.readouterr().err
    assert rc != 0 and 'error: --gyro-axes' in err and 'Traceback' not in err
