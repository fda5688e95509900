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


def _bag(path, rates):
    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter

    n = rates.shape[0]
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
