"""fogdc convert (io/convert.py, commands/convert.py): CSV mappings and units, errors, BROAD.

References: the CSV values that went in; quaternions integrated from known body rates; the
real BROAD trial 04 (rest-phase gyro readings against the optical truth rate).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from fog_drift_compensator.cli import main as cli_main
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.io.convert import (
    BROAD_ATTRIBUTION,
    CsvMapping,
    add_mcap_metadata,
    convert_broad,
    convert_csv,
    flag_at,
    quat_body_rate,
    read_broad,
    read_csv,
)
from fog_drift_compensator.io.reader import list_topics, read_bag, read_metadata

BROAD_DIR = Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'broad'
TRIAL = BROAD_DIR / '04_undisturbed_slow_rotation_with_breaks_A.mat'
REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / 'bags' / 'broad_04_undisturbed_slow_rotation_with_breaks_A.mcap'


def _r(v):
    return repr(float(v))


def write_csv(path, header, rows, delimiter=','):
    lines = [] if header is None else [delimiter.join(header)]
    lines += [delimiter.join(str(v) for v in row) for row in rows]
    path.write_text('\n'.join(lines) + '\n')
    return path


def sample_table(rng, n=50):
    t = np.arange(n) * 0.01 + 12.5
    g = rng.normal(size=(n, 3))
    a = rng.normal(size=(n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    temp = 20 + rng.random(n)
    return t, g, a, q, temp


# ------------------------------------------------------------------------------------------
# CSV
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ('gyro_unit', 'gyro_factor'),
    [('rad/s', 1.0), ('deg/s', math.pi / 180), ('deg/h', math.pi / 180 / 3600)],
)
@pytest.mark.parametrize(('accel_unit', 'accel_factor'), [('m/s2', 1.0), ('g', 9.80665)])
def test_csv_units_roundtrip(tmp_path, rng, gyro_unit, gyro_factor, accel_unit, accel_factor):
    t, g, a, q, temp = sample_table(rng)
    rows = [[_r(t[i]), *map(_r, g[i]), *map(_r, a[i]), _r(temp[i])] for i in range(50)]
    src = write_csv(tmp_path / 'in.csv', ['t', 'gx', 'gy', 'gz', 'ax', 'ay', 'az', 'T'], rows)
    mapping = CsvMapping(
        gyro_unit=gyro_unit,
        accel_cols=('ax', 'ay', 'az'),
        accel_unit=accel_unit,
        temp_col='T',
        frame_id='fog',
    )
    out = tmp_path / 'out.mcap'
    counts = convert_csv(src, out, mapping)
    assert counts == {'/imu/data_raw': 50, '/imu/temperature': 50}
    c = read_bag(out)
    imu = c.imu['/imu/data_raw']
    assert_allclose(imu.angular_velocity, g * gyro_factor, rtol=1e-15, atol=0)
    assert_allclose(imu.linear_acceleration, a * accel_factor, rtol=1e-15, atol=0)
    assert_array_equal(imu.stamp_ns, np.round(t * 1e9).astype(np.int64))
    assert imu.frame_id == 'fog'
    # no quaternion columns: orientation unknown per REP 145
    assert_array_equal(imu.orientation_covariance[:, 0], -1.0)
    assert_array_equal(c.temperature['/imu/temperature'].value, temp)


@pytest.mark.parametrize('order', ['wxyz', 'xyzw'])
def test_csv_quaternion_order(tmp_path, rng, order):
    t, g, _a, q, _temp = sample_table(rng, 20)
    cols = ['qw', 'qx', 'qy', 'qz'] if order == 'wxyz' else ['qx', 'qy', 'qz', 'qw']
    data = q if order == 'wxyz' else q[:, [1, 2, 3, 0]]
    rows = [[_r(t[i]), *map(_r, g[i]), *map(_r, data[i])] for i in range(20)]
    src = write_csv(tmp_path / 'q.csv', ['t', 'gx', 'gy', 'gz', *cols], rows)
    imu, _ = read_csv(src, CsvMapping(quat_cols=tuple(cols), quat_order=order))
    assert_array_equal(imu.orientation, q[:, [1, 2, 3, 0]])  # message order x, y, z, w
    assert_array_equal(imu.orientation_covariance, 0.0)


@pytest.mark.parametrize(('unit', 'factor'), [('ms', 10**6), ('us', 10**3), ('ns', 1)])
def test_csv_integer_times_exact(tmp_path, unit, factor):
    base = 1_700_000_000_000_000_000 // factor
    ticks = base + np.arange(5) * 7
    rows = [[int(v), 0.1, 0.2, 0.3] for v in ticks]
    src = write_csv(tmp_path / 'i.csv', ['time', 'wx', 'wy', 'wz'], rows)
    imu, _ = read_csv(
        src, CsvMapping(time_col='time', time_unit=unit, gyro_cols=('wx', 'wy', 'wz'))
    )
    assert_array_equal(imu.stamp_ns, ticks.astype(np.int64) * factor)


def test_csv_rate_no_header_whitespace(tmp_path, rng):
    g = rng.normal(size=(30, 3))
    src = tmp_path / 'w.txt'
    src.write_text('\n'.join(' '.join(_r(v) for v in row) for row in g) + '\n')
    imu, temp = read_csv(src, CsvMapping(gyro_cols=('0', '1', '2'), time_col=None, rate_hz=400.0))
    assert temp is None
    assert_array_equal(imu.angular_velocity, g)
    assert_array_equal(imu.stamp_ns, np.arange(30) * 2_500_000)


def test_csv_semicolon_and_comments(tmp_path):
    src = tmp_path / 's.csv'
    src.write_text('# exported by some logger\nt;gx;gy;gz\n0;1;2;3\n0.5;4;5;6\n')
    imu, _ = read_csv(src, CsvMapping())
    assert_array_equal(imu.angular_velocity, [[1, 2, 3], [4, 5, 6]])
    assert_array_equal(imu.stamp_ns, [0, 500_000_000])


@pytest.mark.parametrize(
    ('content', 'mapping'),
    [
        ('t;gx;gy;gz\n0,0000;1,5;-2,25;3\n0,0100;4;5,125e-3;-0,5\n', {'delimiter': ';'}),
        ('t;gx;gy;gz\n0,0000;1,5;-2,25;3\n0,0100;4;5,125e-3;-0,5\n', {}),  # sniffed ';'
        ('t\tgx\tgy\tgz\n0,0000\t1,5\t-2,25\t3\n0,0100\t4\t5,125e-3\t-0,5\n', {}),
        ('0,0000 1,5 -2,25 3\n0,0100 4 5,125e-3 -0,5\n',  # whitespace, no header row
         {'time_col': '0', 'gyro_cols': ('1', '2', '3')}),
    ],
)
def test_csv_decimal_comma(tmp_path, content, mapping):
    src = tmp_path / 'eu.csv'
    src.write_text(content)
    imu, _ = read_csv(src, CsvMapping(decimal=',', **mapping))
    assert_array_equal(imu.angular_velocity, [[1.5, -2.25, 3.0], [4.0, 5.125e-3, -0.5]])
    assert_array_equal(imu.stamp_ns, [0, 10_000_000])


def test_csv_decimal_errors_and_hint(tmp_path):
    src = tmp_path / 'eu.csv'
    src.write_text('t;gx;gy;gz\n0,0000;1,5;-2,25;3\n0,0100;4;5,125e-3;-0,5\n')
    # a decimal comma read with the default '.': the error names --decimal ,
    with pytest.raises(ConfigError, match=r"non-numeric value '0,0000' in time column 't' at "
                                          r"line 2 \(a decimal comma\? pass --decimal ,\)$"):
        read_csv(src, CsvMapping(delimiter=';'))
    # no hint for what a decimal comma would not make a number either
    src.write_text('t;gx;gy;gz\n0;1,5,2;0;0\n')
    with pytest.raises(ConfigError, match=r"non-numeric value '1,5,2' in gyro column 'gx' at "
                                          r"line 2$"):
        read_csv(src, CsvMapping())
    # with --decimal , a '.' is not a decimal point (a thousands separator, or a mix)
    for line in ('1.234,5', '1.5'):
        src.write_text(f't;gx;gy;gz\n0;{line};0;0\n')
        with pytest.raises(ConfigError, match=rf"non-numeric value '{line}' in gyro column "
                                              r"'gx' at line 2 \(with --decimal , a '\.' is not "
                                              r"a decimal point\)$"):
            read_csv(src, CsvMapping(decimal=','))
    # the decimal separator cannot be the delimiter too
    for d in (',', '.'):
        with pytest.raises(ConfigError, match=rf"decimal separator '\{d}' and delimiter '\{d}' "
                                              r"are the same"):
            CsvMapping(decimal=d, delimiter=d)
    with pytest.raises(ConfigError, match="decimal separator ';': use '.' or ','"):
        CsvMapping(decimal=';')


def test_cli_decimal_comma(tmp_path, capsys):
    src = tmp_path / 'semi_comma.csv'
    src.write_text('t;gx;gy;gz\n0,0000;1,5;-2,25;3\n0,0100;4;5,125e-3;-0,5\n')
    out = tmp_path / 'o.mcap'
    base = ['convert', str(src), '-o', str(out), '--delimiter', ';']
    assert cli_main(base) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.endswith('(a decimal comma? pass --decimal ,)\n'), err
    assert cli_main([*base, '--decimal', ',']) == 0
    imu = read_bag(out).imu['/imu/data_raw']
    assert_array_equal(imu.angular_velocity, [[1.5, -2.25, 3.0], [4.0, 5.125e-3, -0.5]])
    # refused when it is the delimiter: one error line, nothing written
    out.unlink()
    assert cli_main(['convert', str(src), '-o', str(out), '--delimiter', ',',
                     '--decimal', ',']) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: decimal separator ',' and delimiter ',' are the same")
    assert err.count('\n') == 1
    with pytest.raises(SystemExit) as info:
        cli_main([*base, '--decimal', ';'])
    assert info.value.code == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ['semi_comma.csv']


@pytest.mark.parametrize(
    ('content', 'mapping', 'match'),
    [
        ('t,gx,gy\n0,1,2\n', {}, "gyro column 'gz' not found; columns: t, gx, gy "
                                 r"\(name it with --gyro-cols\)"),
        ('time,gz\n0,1\n', {'gyro_cols': ('_', '_', 'gz')},
         r"time column 't' not found; columns: time, gz \(name it with --time-col\)"),
        ('t,gx,gy,gz\n0,1,2,x\n', {}, r"non-numeric value 'x' in gyro column 'gz' at line 2"),
        (
            't,gx,gy,gz\n0,1,2,3\n1,1,2,\n',
            {},
            "non-numeric value '' in gyro column 'gz' at line 3",
        ),
        ('t,gx,gy,gz\n0,1,2,nan\n', {}, 'non-finite value'),
        ('t,gx,gy,gz\n0,1,2,3\n0,1,2,3\n', {}, 'does not increase at line 3'),
        ('t,gx,gy,gz\n0,1,2\n', {}, 'line 2 has 3 fields'),
        ('', {}, 'empty CSV'),
        ('t,gx,gy,gz\n', {}, 'no data rows'),
        ('gx,gy,gz\n1,2,3\n', {'time_col': None}, 'rate'),
        ('t,gx,gy,gz\n-1,1,2,3\n', {}, 'negative times'),
        (
            '1,2,3\n',
            {'gyro_cols': ('0', '1', '7'), 'time_col': None, 'rate_hz': 1.0},
            r"'7' not found; columns: 0..2 \(no header row\)",
        ),
    ],
)
def test_csv_errors(tmp_path, content, mapping, match):
    src = tmp_path / 'bad.csv'
    src.write_text(content)
    with pytest.raises(ConfigError, match=match):
        read_csv(src, CsvMapping(**mapping))


def test_mapping_validation():
    with pytest.raises(ConfigError, match='gyro unit'):
        CsvMapping(gyro_unit='rpm')
    with pytest.raises(ConfigError, match='needs 4 columns'):
        CsvMapping(quat_cols=('a', 'b', 'c'))
    with pytest.raises(ConfigError, match='positive'):
        CsvMapping(time_col=None, rate_hz=-5.0)
    with pytest.raises(ConfigError, match='both a time column'):
        CsvMapping(time_col='t', rate_hz=100.0)


# ------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------


def test_cli_csv_ok(tmp_path, capsys):
    src = write_csv(tmp_path / 'in.csv', ['time_ms', 'x', 'y', 'z'], [[0, 1, 2, 3], [10, 4, 5, 6]])
    out = tmp_path / 'o.mcap'
    rc = cli_main(
        [
            'convert',
            str(src),
            '-o',
            str(out),
            '--time-col',
            'time_ms',
            '--time-unit',
            'ms',
            '--gyro-cols',
            'x,y,z',
            '--gyro-unit',
            'deg/s',
            '--frame-id',
            'gyro',
        ]
    )
    assert rc == 0
    assert '/imu/data_raw: 2 messages' in capsys.readouterr().out
    imu = read_bag(out).imu['/imu/data_raw']
    assert_allclose(imu.angular_velocity, np.radians([[1, 2, 3], [4, 5, 6]]), rtol=1e-15)
    assert_array_equal(imu.stamp_ns, [0, 10_000_000])
    assert imu.frame_id == 'gyro'
    assert read_metadata(out)['source']['file'] == 'in.csv'
    # existing output is not replaced without --overwrite
    assert (
        cli_main(
            ['convert', str(src), '-o', str(out), '--time-col', 'time_ms', '--gyro-cols', 'x,y,z']
        )
        == 1
    )
    assert 'exists' in capsys.readouterr().err


@pytest.mark.parametrize(
    ('content', 'extra', 'match'),
    [
        ('t,gx,gy,gz\n0,1,2,oops\n', [], 'non-numeric'),
        ('t,gx,gy\n0,1,2\n', [], "column 'gz' not found"),
        ('t,gx,gy,gz\n0,1,2,3\n', ['--gyro-cols', 'gx,gy'], 'needs 3'),
        ('t,gz\n0,3\n', ['--gyro-cols', 'gz'], "e.g. --gyro-cols _,_,gz"),
        ('t,gx,gy,gz\n0,1,2,3\n', ['--quat-cols', 'a,b,c,d'], "column 'a' not found"),
    ],
)
def test_cli_bad_input_no_output(tmp_path, content, extra, match):
    src = tmp_path / 'in.csv'
    src.write_text(content)
    out = tmp_path / 'out.mcap'
    proc = subprocess.run(
        [
            sys.executable,
            '-m',
            'fog_drift_compensator.cli',
            'convert',
            str(src),
            '-o',
            str(out),
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0
    assert proc.stderr.startswith('error: ') or '\nerror: ' in proc.stderr
    assert match in proc.stderr
    assert 'Traceback' not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ['in.csv']  # no output, no temp files


def test_cli_other_bad_inputs(tmp_path, capsys):
    assert cli_main(['convert', str(tmp_path / 'nope.csv'), '-o', str(tmp_path / 'o.mcap')]) == 1
    assert 'no such file' in capsys.readouterr().err
    (tmp_path / 'x.xlsx').write_text('x')
    assert cli_main(['convert', str(tmp_path / 'x.xlsx'), '-o', str(tmp_path / 'o.mcap')]) == 1
    assert '--format' in capsys.readouterr().err
    (tmp_path / 'fake.mat').write_bytes(b'not a mat file at all')
    assert cli_main(['convert', str(tmp_path / 'fake.mat'), '-o', str(tmp_path / 'o.mcap')]) == 1
    assert 'not a readable .mat' in capsys.readouterr().err
    (tmp_path / 'a.csv').write_text('t,gx,gy,gz\n0,1,2,3\n')
    assert cli_main(['convert', str(tmp_path / 'a.csv'), '-o', str(tmp_path / 'o.bag')]) == 1
    assert '.mcap' in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        cli_main(
            [
                'convert',
                str(tmp_path / 'a.csv'),
                '-o',
                str(tmp_path / 'o.mcap'),
                '--gyro-unit',
                'rpm',
            ]
        )
    assert info.value.code == 2
    assert not (tmp_path / 'o.mcap').exists()


def test_directory_input_is_named_a_directory(tmp_path, capsys):
    d = tmp_path / 'logs'
    d.mkdir()
    (tmp_path / 'trial.mat').mkdir()
    for src in (d, tmp_path / 'trial.mat'):
        assert cli_main(['convert', str(src), '-o', str(tmp_path / 'o.mcap')]) == 1
        assert capsys.readouterr().err == (f'error: {src}: is a directory, not a CSV or .mat '
                                           'file\n')
    with pytest.raises(ConfigError, match='is a directory, not a CSV or .mat file'):
        read_csv(d, CsvMapping())
    with pytest.raises(ConfigError, match='is a directory, not a CSV or .mat file'):
        read_broad(tmp_path / 'trial.mat')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['logs', 'trial.mat']


# ------------------------------------------------------------------------------------------
# Quaternion -> body rate
# ------------------------------------------------------------------------------------------


def _integrate(omega, q0, dt):
    """q_{k+1} = q_k ⊗ exp(ω_k dt / 2), body-frame ω (the model quat_body_rate inverts)."""
    from fog_drift_compensator.frames import quat_multiply, wxyz_to_xyzw, xyzw_to_wxyz

    q = [np.asarray(q0, dtype=float)]
    for w in omega:
        ang = np.linalg.norm(w) * dt
        axis = w / np.linalg.norm(w) if ang > 0 else np.zeros(3)
        dq = np.concatenate([[math.cos(ang / 2)], axis * math.sin(ang / 2)])
        q.append(xyzw_to_wxyz(quat_multiply(wxyz_to_xyzw(q[-1]), wxyz_to_xyzw(dq))))
    return np.array(q)


@pytest.mark.parametrize('h', [1, 2, 5])
def test_body_rate_constant_rotation_exact(rng, h):
    dt = 0.01
    w = np.array([0.3, -1.2, 2.0])
    q0 = rng.normal(size=4)
    q0 /= np.linalg.norm(q0)
    q = _integrate(np.tile(w, (200, 1)), q0, dt)
    q[::3] *= -1  # sign of q is irrelevant
    est = quat_body_rate(q, 1 / dt, h)
    assert np.isnan(est[:h]).all() and np.isnan(est[-h:]).all()
    assert_allclose(est[h:-h], np.tile(w, (len(q) - 2 * h, 1)), atol=1e-9)


def test_body_rate_is_body_frame_not_world(rng):
    """Rotating about body x after a 90 deg yaw: the body rate stays on x."""
    yaw = np.array([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    q = _integrate(np.tile([1.0, 0, 0], (50, 1)), yaw, 0.01)
    est = quat_body_rate(q, 100.0, 1)
    assert_allclose(est[1:-1], np.tile([1.0, 0, 0], (49, 1)), atol=1e-9)


def test_body_rate_nan_gaps():
    q = _integrate(np.tile([0.0, 0.0, 0.5], (40, 1)), [1, 0, 0, 0], 0.01)
    q[20] = np.nan
    est = quat_body_rate(q, 100.0, 2)
    bad = np.flatnonzero(np.isnan(est).any(axis=1))
    assert_array_equal(bad, [0, 1, 18, 22, 39, 40])
    assert_allclose(est[3:17], np.tile([0, 0, 0.5], (14, 1)), atol=1e-9)


def test_flag_at():
    from fog_drift_compensator.io.types import Vector3Arrays

    ch = Vector3Arrays(np.array([10, 20, 35]), np.array([[0.0, 0, 0], [1, 0, 0], [0, 0, 0]]))
    assert_array_equal(flag_at(np.array([0, 10, 19, 20, 34, 35, 99]), ch), [0, 0, 0, 1, 1, 0, 0])


# ------------------------------------------------------------------------------------------
# BROAD
# ------------------------------------------------------------------------------------------

broad = pytest.mark.skipif(not TRIAL.exists(), reason='BROAD data not available')


@broad
def test_broad_conversion_real_trial(tmp_path):
    import scipy.io

    out = tmp_path / 'broad.mcap'
    counts = convert_broad(TRIAL, out)
    raw = scipy.io.loadmat(TRIAL, squeeze_me=True)
    n = raw['imu_gyr'].shape[0]
    rate = float(raw['sampling_rate'])
    assert counts['/imu/data_raw'] == n
    c = read_bag(out)
    imu = c.imu['/imu/data_raw']
    assert_array_equal(imu.angular_velocity, raw['imu_gyr'])
    assert_array_equal(imu.linear_acceleration, raw['imu_acc'])
    assert_array_equal(imu.stamp_ns, np.round(np.arange(n) * 1e9 / rate).astype(np.int64))
    ok = np.isfinite(raw['opt_quat']).all(axis=1)
    assert_array_equal(imu.orientation[ok], raw['opt_quat'][ok][:, [1, 2, 3, 0]])
    assert_array_equal(imu.orientation_covariance[~ok, 0], -1.0)
    assert (~ok).sum() > 0  # this trial does lose tracking: the NaN path is exercised
    assert_allclose(c.magnetic_field['/imu/mag'].xyz, raw['imu_mag'] * 1e-6, rtol=1e-15)
    # movement flag round trip through change events
    mv = flag_at(imu.stamp_ns, c.vector3['/truth/movement'])
    assert_array_equal(mv, raw['movement'])
    # attribution in the MCAP metadata
    meta = read_metadata(out)['attribution']
    assert meta['license'] == BROAD_ATTRIBUTION['license'] and 'CC BY 4.0' in meta['license']
    assert 'Laidig' in meta['citation'] and meta['trial'] == TRIAL.stem

    # truth rate against the gyro
    truth = c.vector3['/truth/angular_velocity']
    assert np.isfinite(truth.xyz).all()
    idx = np.searchsorted(imu.stamp_ns, truth.stamp_ns)
    assert_array_equal(imu.stamp_ns[idx], truth.stamp_ns)
    gyro = imu.angular_velocity[idx]
    err_dps = np.degrees(gyro - truth.xyz)
    t_s = truth.stamp_ns * 1e-9
    rest = t_s < 25.0  # every BROAD trial starts with >= 26 s at rest
    bias = err_dps[rest].mean(axis=0)
    # at rest the truth rate is ~0, so gyro - truth is the gyro bias (README: ~0.1-0.25 deg/s
    # per axis; this sensor's z axis has ~0.46 deg/s)
    assert_allclose(bias, np.degrees(gyro[rest].mean(axis=0)), atol=0.02)
    assert np.all(np.abs(bias) < 0.6) and np.linalg.norm(bias) > 0.05
    assert np.all(np.abs(np.degrees(truth.xyz[rest]).mean(axis=0)) < 0.02)
    # during movement the truth follows the gyro closely (rates up to ~100 deg/s)
    moving = flag_at(truth.stamp_ns, c.vector3['/truth/movement']) == 1
    for axis in range(3):
        r = np.corrcoef(gyro[moving, axis], truth.xyz[moving, axis])[0, 1]
        assert r > 0.98, (axis, r)
    rel = np.sqrt(np.mean((gyro[moving] - truth.xyz[moving]) ** 2)) / np.sqrt(
        np.mean(gyro[moving] ** 2)
    )
    assert rel < 0.15


@broad
def test_committed_broad_bag_matches_fresh_conversion():
    assert COMMITTED.exists()
    assert COMMITTED.stat().st_size < 16e6
    trial = read_broad(TRIAL)
    c = read_bag(COMMITTED)
    assert_array_equal(c.imu['/imu/data_raw'].angular_velocity, trial.imu.angular_velocity)
    # the truth rate is computed (quaternion log, arctan2): equal to the last bit with the
    # numpy that converted it, within a few ulp with another (numpy 2.5.5 differs in 12 of
    # 181 800 values by at most 6.7e-16 rad/s); the raw gyro above is copied, bit for bit
    assert_allclose(c.vector3['/truth/angular_velocity'].xyz, trial.truth_rate.xyz,
                    rtol=4 * np.finfo(float).eps, atol=1e-15)
    assert 'CC BY 4.0' in read_metadata(COMMITTED)['attribution']['license']
    readme = (COMMITTED.parent / 'README.md').read_text()
    assert 'CC BY 4.0' in readme and 'Laidig' in readme and COMMITTED.name in readme


def write_broad(path, n, rate=286.0, lost=()):
    """A BROAD-shaped .mat trial of ``n`` samples turning about z at 0.5 rad/s; the
    optical quaternion NaN at the indices ``lost`` (tracking lost)."""
    import scipy.io

    rng = np.random.default_rng(3)
    q = _integrate(np.tile([0.0, 0.0, 0.5], (max(n - 1, 0), 1)), [1, 0, 0, 0], 1 / rate)[:n]
    q[list(lost)] = np.nan
    scipy.io.savemat(path, {
        'imu_gyr': rng.normal(size=(n, 3)), 'imu_acc': rng.normal(size=(n, 3)),
        'imu_mag': rng.normal(size=(n, 3)) * 40, 'opt_quat': q.reshape(n, 4),
        'sampling_rate': rate, 'movement': np.zeros(n)})
    return path


def test_broad_tracking_lost_throughout_writes_without_truth(tmp_path):
    src = write_broad(tmp_path / 'lost.mat', 300, lost=range(300))
    out = tmp_path / 'lost.mcap'
    with pytest.warns(UserWarning) as record:
        counts = convert_broad(src, out)
    assert len(record) == 1
    assert str(record[0].message) == (
        f'{src}: no valid optical samples (opt_quat is NaN throughout: tracking lost); '
        '/truth/angular_velocity is not written')
    assert counts == {'/imu/data_raw': 300, '/imu/mag': 300, '/truth/movement (changes)': 1}
    assert set(list_topics(out)) == {'/imu/data_raw', '/imu/mag', '/truth/movement'}
    imu = read_bag(out).imu['/imu/data_raw']
    assert len(imu) == 300 and (imu.orientation_covariance[:, 0] == -1).all()
    # finite quaternions, but none with a finite partner 2h samples away: also no truth
    src2 = write_broad(tmp_path / 'sparse.mat', 300, lost=[i for i in range(300) if i % 3])
    with pytest.warns(UserWarning, match=r'no truth rate: 100 of 300 optical samples valid, '
                                         r'no two of them 2 x --truth-half-width = 4 samples '
                                         r'apart; /truth/angular_velocity is not written'):
        counts = convert_broad(src2, tmp_path / 'sparse.mcap')
    assert '/truth/angular_velocity' not in counts
    # some tracking: the truth topic is written, without a warning
    counts = convert_broad(write_broad(tmp_path / 'gap.mat', 300, lost=range(100, 200)),
                           tmp_path / 'gap.mcap')
    assert counts['/truth/angular_velocity'] == 300 - 4 - 104
    truth = read_bag(tmp_path / 'gap.mcap').vector3['/truth/angular_velocity']
    assert_allclose(truth.xyz, np.tile([0, 0, 0.5], (len(truth), 1)), atol=1e-9)


@pytest.mark.parametrize(('n', 'h'), [(0, 2), (1, 2), (4, 2), (10, 5)])
def test_broad_too_short_is_an_error(tmp_path, n, h):
    src = write_broad(tmp_path / 'tiny.mat', n)
    with pytest.raises(ConfigError, match=rf'{n} samples?, too short: the truth rate needs '
                                          rf'more than 2 x --truth-half-width = {2 * h}'):
        convert_broad(src, tmp_path / 'tiny.mcap', half_width=h)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['tiny.mat']
    convert_broad(write_broad(tmp_path / 'ok.mat', 2 * h + 1), tmp_path / 'ok.mcap', h)
    assert len(read_bag(tmp_path / 'ok.mcap').vector3['/truth/angular_velocity']) == 1


def test_cli_broad_without_truth_one_line(tmp_path):
    """Through the entry point: one warning line and a bag, or one error line and nothing."""
    write_broad(tmp_path / 'lost.mat', 300, lost=range(300))
    write_broad(tmp_path / 'tiny.mat', 4)
    run = [sys.executable, '-m', 'fog_drift_compensator.cli', 'convert']
    proc = subprocess.run([*run, 'lost.mat', '-o', 'lost.mcap'], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ('warning: lost.mat: no valid optical samples (opt_quat is NaN '
                           'throughout: tracking lost); /truth/angular_velocity is not '
                           'written\n')
    assert '/truth/angular_velocity' not in proc.stdout and 'wrote lost.mcap' in proc.stdout
    proc = subprocess.run([*run, 'tiny.mat', '-o', 'tiny.mcap'], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert proc.stderr.startswith('error: tiny.mat: 4 samples, too short')
    assert proc.stderr.count('\n') == 1 and 'Traceback' not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ['lost.mat', 'lost.mcap', 'tiny.mat']


def test_metadata_splice_readable_by_mcap_and_rosbags(tmp_path):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    src = write_csv(tmp_path / 'in.csv', ['t', 'gx', 'gy', 'gz'], [[0, 1, 2, 3], [1, 4, 5, 6]])
    out = tmp_path / 'o.mcap'
    convert_csv(src, out, CsvMapping())
    twice = tmp_path / 'o2.mcap'
    add_mcap_metadata(out, twice, 'extra', {'k': 'v'})
    with twice.open('rb') as f:
        reader = make_reader(f)
        names = {m.name: m.metadata for m in reader.iter_metadata()}
        assert names == {
            'source': {'file': 'in.csv', 'converter': 'fogdc convert (csv)'},
            'extra': {'k': 'v'},
        }
        assert reader.get_summary().statistics.metadata_count == 2
        assert sum(1 for _ in reader.iter_messages()) == 2
    with AnyReader([twice]) as ar:
        msgs = [ar.deserialize(raw, c.msgtype) for c, _t, raw in ar.messages()]
    assert [m.angular_velocity.z for m in msgs] == [3.0, 6.0]
    assert list_topics(twice) == {'/imu/data_raw': 'sensor_msgs/msg/Imu'}


# ------------------------------------------------------------------------------------------
# Fuzzing: random CSV content only ever gives ConfigError
# ------------------------------------------------------------------------------------------


def test_fuzz_random_csv_only_configerror(tmp_path, record_property):
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    tried = {'n': 0, 'ok': 0}
    number = st.floats(-1e6, 1e6).map(repr)
    cell = st.one_of(
        number,
        number,
        number,
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.integers(-(10**20), 10**20).map(str),
        st.sampled_from(['', 'nan', '1e400', '-0', 'x', '"', '0x1F', ' ', '1,5', '\t']),
        st.text(max_size=4),
    )
    header = st.sampled_from(
        [
            ('t', 'gx', 'gy', 'gz'),
            ('t', 'gx', 'gy', 'gz', 'T'),
            ('gx', 'gy', 'gz'),
            (),
            ('t', 'gx', 'gy', 'gx'),
            ('t', 'g x', 'gy', 'gz'),
        ]
    )

    @settings(
        max_examples=200,
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
    )
    @given(
        head=header,
        rows=st.lists(st.lists(cell, min_size=3, max_size=4), max_size=6),
        index_time=st.booleans(),
        sep=st.sampled_from([',', ';', ' ']),
        mapping=st.sampled_from(
            [
                CsvMapping(),
                CsvMapping(temp_col='T'),
                CsvMapping(time_col=None, rate_hz=100.0),
                CsvMapping(time_unit='ns'),
                CsvMapping(gyro_cols=('0', '1', '2'), time_col=None, rate_hz=1.0),
            ]
        ),
        raw=st.one_of(st.none(), st.binary(max_size=64)),
    )
    def check(head, rows, sep, mapping, raw, index_time):
        src = tmp_path / 'fuzz.csv'
        if raw is not None:
            src.write_bytes(raw)
        else:
            if index_time:  # an increasing first column, so that some inputs are valid
                rows = [[str(i), *r] for i, r in enumerate(rows)]
            src.write_text(sep.join(head) + '\n' + '\n'.join(sep.join(r) for r in rows))
        tried['n'] += 1
        try:
            imu, _ = read_csv(src, mapping)
        except ConfigError:
            return
        tried['ok'] += 1
        assert np.isfinite(imu.angular_velocity).all()
        assert (np.diff(imu.stamp_ns) > 0).all()

    check()
    print(f'fuzzed CSV inputs tried: {tried["n"]} (accepted: {tried["ok"]})')
    record_property('fuzz_inputs_tried', tried['n'])
    assert tried['n'] >= 100
    assert tried['ok'] > 0  # the generator does reach the success path


def test_convert_leaves_no_partial_file_on_writer_failure(tmp_path, monkeypatch):
    """A failure while writing leaves neither the output nor temporary files."""
    from fog_drift_compensator.io import convert as conv

    def boom(*_a, **_k):
        raise ConfigError('injected failure')

    src = write_csv(tmp_path / 'in.csv', ['t', 'gx', 'gy', 'gz'], [[0, 1, 2, 3]])
    monkeypatch.setattr(conv, 'add_mcap_metadata', boom)
    with pytest.raises(ConfigError, match='injected'):
        convert_csv(src, tmp_path / 'out.mcap', CsvMapping())
    assert sorted(p.name for p in tmp_path.iterdir()) == ['in.csv']
    shutil.rmtree(tmp_path / 'nothing', ignore_errors=True)


# ------------------------------------------------------------------ angle outputs (issue 13)


def _integrate_stamps(imu):
    """Angle from Imu rates with the stamp spacing as the interval (backward rectangle)."""
    dt = np.diff(imu.stamp_ns) * 1e-9
    return np.cumsum(imu.angular_velocity[1:] * dt[:, None], axis=0)


def test_angle_increments_use_the_stamp_spacing(tmp_path, rng):
    # 1 kHz KVH-style log, stamps in us with jitter and one dropped sample; increments in deg
    n = 2000
    t_us = np.cumsum(np.r_[0, 1000 + rng.integers(-20, 21, n - 1)])
    t_us[1000:] += 1000  # a gap of one sample
    rate_dps = np.column_stack([np.full(n, 0.5), 2.0 * np.sin(np.arange(n) / 300.0),
                                np.full(n, -10.0)])
    dt = np.diff(t_us, prepend=t_us[0] - 1000) * 1e-6
    inc = rate_dps * dt[:, None]
    rows = [[int(t), *v] for t, v in zip(t_us, inc, strict=True)]
    src = write_csv(tmp_path / 'fog.csv', ['t_us', 'dx', 'dy', 'dz'], rows)
    out = tmp_path / 'fog.mcap'
    assert cli_main(['convert', str(src), '-o', str(out), '--time-col', 't_us',
                     '--time-unit', 'us', '--gyro-kind', 'increment', '--gyro-unit', 'deg',
                     '--gyro-cols', 'dx,dy,dz', '--nominal-rate-hz', '1000']) == 0
    imu = read_bag(out).imu['/imu/data_raw']
    assert len(imu) == n
    assert_array_equal(imu.stamp_ns, t_us * 1000)
    assert_allclose(imu.angular_velocity[1:], np.radians(rate_dps[1:]), rtol=1e-9, atol=1e-12)
    # the first increment has no previous stamp: the median spacing is its interval
    assert_allclose(imu.angular_velocity[0], np.radians(inc[0]) / (np.median(np.diff(t_us))
                                                                   * 1e-6), rtol=1e-9)
    # integrating the rates over their stamps gives back the logged angle
    assert_allclose(_integrate_stamps(imu), np.radians(np.cumsum(inc[1:], axis=0)), rtol=1e-9,
                    atol=1e-12)


def test_kvh_integrated_heading_layout(tmp_path, capsys):
    # kvh.csv: no header row, microseconds, heading rad wrapped to [-pi, pi); 100 Hz, a
    # single-axis FOG on z turning at 10 deg/s for 100 s (2.8 turns)
    n = 10_001
    t_us = 1_326_030_000_000_000 + np.arange(n, dtype=np.int64) * 10_000
    heading = np.radians(10.0) * np.arange(n) * 0.01 + 0.3
    wrapped = (heading + math.pi) % (2 * math.pi) - math.pi
    src = tmp_path / 'kvh.csv'
    src.write_text(''.join(f'{t},{h:.17g}\n' for t, h in zip(t_us, wrapped, strict=True)))
    out = tmp_path / 'kvh.mcap'
    assert cli_main(['convert', str(src), '-o', str(out), '--time-col', '0', '--time-unit',
                     'us', '--gyro-kind', 'angle', '--gyro-cols', '_,_,1']) == 0
    assert f'/imu/data_raw: {n - 1} messages' in capsys.readouterr().out
    imu = read_bag(out).imu['/imu/data_raw']
    assert_array_equal(imu.stamp_ns, t_us[1:] * 1000)  # the first angle has no interval
    assert_allclose(imu.angular_velocity[:, 2], np.radians(10.0), rtol=1e-9)
    assert not imu.angular_velocity[:, :2].any()
    assert_allclose(_integrate_stamps(imu)[-1, 2], heading[-1] - heading[1], rtol=1e-9)
    # orientation unknown (REP 145)
    assert np.all(imu.orientation_covariance[:, 0] == -1)


def test_mis_set_rate_warns_and_rate_hz_overrides(tmp_path, capsys):
    # declared 1000 Hz, delivered 962.4 Hz: 180 deg of increments
    n = 963
    t_ns = np.round(np.arange(n) * 1e9 / 962.4).astype(np.int64)
    inc = np.full(n, 180.0 / n)
    src = write_csv(tmp_path / 'fog.csv', ['t', 'dz'],
                    [[int(t), v] for t, v in zip(t_ns, inc, strict=True)])
    base = ['convert', str(src), '--time-col', 't', '--time-unit', 'ns', '--gyro-kind',
            'increment', '--gyro-unit', 'deg', '--gyro-cols=-,-,dz']
    out = tmp_path / 'a.mcap'
    with warnings.catch_warnings():  # the CLI shows them as 'warning:' lines
        warnings.simplefilter('always')
        assert cli_main([*base, '-o', str(out), '--nominal-rate-hz', '1000']) == 0
    err = capsys.readouterr().err
    assert 'warning:' in err and '962.4 Hz, the nominal rate is 1000 Hz (+3.91 %' in err
    imu = read_bag(out).imu['/imu/data_raw']
    # the stamps are the interval: the integrated angle is the logged one
    total = float(np.degrees(np.sum(imu.angular_velocity[1:, 2] * np.diff(imu.stamp_ns) * 1e-9)))
    assert_allclose(total, 180.0 * (n - 1) / n, rtol=1e-6)
    # --rate-hz replaces the stamp spacing (and is checked against it)
    out2 = tmp_path / 'b.mcap'
    with warnings.catch_warnings():
        warnings.simplefilter('always')
        assert cli_main([*base, '-o', str(out2), '--rate-hz', '1000']) == 0
    assert 'warning:' in capsys.readouterr().err
    with pytest.warns(UserWarning, match='--rate-hz is 1000 Hz'):
        read_csv(src, CsvMapping(gyro_cols=('_', '_', 'dz'), time_col='t', time_unit='ns',
                                 gyro_kind='increment', gyro_unit='deg', rate_hz=1000.0))
    imu2 = read_bag(out2).imu['/imu/data_raw']
    assert_allclose(imu2.angular_velocity[:, 2], np.radians(180.0 / n) * 1000.0, rtol=1e-12)
    assert_array_equal(imu2.stamp_ns, t_ns)
    # within 0.5 %: no warning (the test configuration turns warnings into errors)
    assert cli_main([*base, '-o', str(tmp_path / 'c.mcap'), '--nominal-rate-hz', '965']) == 0


def test_angle_mapping_validation(tmp_path):
    assert CsvMapping(gyro_kind='angle').gyro_unit == 'rad'
    with pytest.raises(ConfigError, match='for increment outputs'):
        CsvMapping(gyro_kind='increment', gyro_unit='deg/s')
    with pytest.raises(ConfigError, match='gyro kind'):
        CsvMapping(gyro_kind='heading')
    with pytest.raises(ConfigError, match='name at least one'):
        CsvMapping(gyro_cols=('_', '-', '_'))
    with pytest.raises(ConfigError, match='nominal rate'):
        CsvMapping(nominal_rate_hz=0.0)
    # a time column and a rate together stay an error for rate outputs
    with pytest.raises(ConfigError, match='both a time column'):
        CsvMapping(time_col='t', rate_hz=100.0)
    CsvMapping(time_col='t', rate_hz=100.0, gyro_kind='increment')
    src = write_csv(tmp_path / 'one.csv', ['t', 'h'], [[0.0, 1.0]])
    with pytest.raises(ConfigError, match='at least 2 samples'):
        read_csv(src, CsvMapping(gyro_cols=('-', '-', 'h'), gyro_kind='angle'))
