"""fogdc replay: one pipeline with the node's sample-by-sample use, outputs, report, errors."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from fog_drift_compensator.cli import main
from fog_drift_compensator.commands.demo import simulate_recording, write_fog_bag
from fog_drift_compensator.compensator import Compensator, CompensatorConfig
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.inputs import stamps_s
from fog_drift_compensator.io.reader import read_bag
from fog_drift_compensator.io.types import ImuArrays
from fog_drift_compensator.io.writer import McapWriter
from fog_drift_compensator.replay import (
    NODE_PARAMETERS,
    STAMPS_PEEK,
    hold_last,
    load_params,
    replay_bag,
    stamp_ordered,
)

SMALL = {'window_size': 96, 'window_hop': 16, 'window_lag': 32, 'stationary_window': 20}


@pytest.fixture
def small_bag(tmp_path, rng):
    rec = simulate_recording('thermal_ramp', 60.0, 50.0, rng=rng)
    path = tmp_path / 'in.mcap'
    write_fog_bag(path, rec)
    return path, rec


def _params_file(tmp_path, extra=None, section='fog_drift_compensator'):
    lines = [f'{section}:', '  ros__parameters:']
    for k, v in {**SMALL, **(extra or {})}.items():
        lines.append(f'    {k}: {json.dumps(v) if not isinstance(v, str) else repr(v)}')
    p = tmp_path / 'params.yaml'
    p.write_text('\n'.join(lines) + '\n')
    return p


def test_replay_equals_sample_by_sample(small_bag, tmp_path, monkeypatch):
    """The 'one pipeline' guarantee: chunked replay == the node's one-sample calls, exactly."""
    path, _ = small_bag
    pf = load_params(_params_file(tmp_path))
    calls = []
    orig = Compensator.process

    def counting(self, *a, **k):
        calls.append(len(a[0]))
        return orig(self, *a, **k)

    monkeypatch.setattr(Compensator, 'process', counting)
    res = replay_bag(path, None, params=pf, collect=True, chunk_size=777, reorder_window=50)
    monkeypatch.setattr(Compensator, 'process', orig)
    assert len(calls) >= 3 and sum(calls) == 3000  # several chunks of unequal sizes
    b = read_bag(path)
    imu = b.imu['/imu/data_raw']
    temp = b.temperature['/imu/temperature']
    T = hold_last(imu.stamp_ns, temp.stamp_ns, temp.value, 5.0)
    comp = Compensator(pf.config)
    drift = np.empty((len(imu), 3))
    corr = np.empty((len(imu), 3))
    for k in range(len(imu)):
        r = comp.process(
            stamps_s(imu.stamp_ns[k : k + 1]),  # sec + nanosec * 1e-9, as the node
            imu.angular_velocity[k : k + 1],
            accel_mps2=imu.linear_acceleration[k : k + 1],
            temperature_degC=T[k : k + 1],
            orientation_xyzw=np.full((1, 4), np.nan),
        )
        drift[k], corr[k] = r.drift_radps[0], r.corrected_radps[0]
    assert res.n_valid == len(imu)
    assert comp.samples_trained > 0
    assert_array_equal(res.series['drift_radps'], drift)
    assert_array_equal(res.series['corrected_radps'], corr)
    assert res.stats['samples_trained'] == comp.stats['samples_trained']


def test_outputs_topics_counts_stamps(small_bag, tmp_path, capsys):
    path, rec = small_bag
    out = tmp_path / 'out.mcap'
    assert (
        main(['replay', str(path), '-o', str(out), '--params', str(_params_file(tmp_path))]) == 0
    )
    b = read_bag(out)
    # the outputs, and the inputs copied with a /diagnostics status (--no-copy-inputs: not)
    assert set(b.topics) == {'/imu/data_corrected', '/imu/drift', '/imu/data_raw',
                             '/imu/temperature', '/diagnostics'}
    assert_array_equal(b.imu['/imu/data_raw'].angular_velocity,
                       read_bag(path).imu['/imu/data_raw'].angular_velocity)
    only = tmp_path / 'only.mcap'
    assert main(['replay', str(path), '-o', str(only), '--params', str(_params_file(tmp_path)),
                 '--no-copy-inputs']) == 0
    assert set(read_bag(only).topics) == {'/imu/data_corrected', '/imu/drift'}
    src = read_bag(path).imu['/imu/data_raw']
    cor = b.imu['/imu/data_corrected']
    drift = b.vector3['/imu/drift']
    assert len(cor) == len(drift) == len(src)
    assert_array_equal(cor.stamp_ns, src.stamp_ns)
    assert_array_equal(drift.stamp_ns, src.stamp_ns)
    assert_array_equal(cor.linear_acceleration, src.linear_acceleration)
    assert_array_equal(cor.orientation, src.orientation)
    assert cor.frame_id == src.frame_id
    np.testing.assert_allclose(
        cor.angular_velocity + drift.xyz, src.angular_velocity, rtol=0, atol=1e-15
    )
    assert not np.all(drift.xyz == 0)


def test_invalid_samples_dropped(tmp_path, rng):
    n = 400
    st = (np.arange(n) * 10_000_000 + 10**18).astype(np.int64)
    st[100] = st[99]  # duplicate stamp: rejected by the compensator
    g = rng.normal(0, 1e-4, (n, 3))
    g[200, 1] = np.nan  # non-finite: rejected
    imu = ImuArrays(st, np.tile([0, 0, 0, 1.0], (n, 1)), g, np.tile([0, 0, 9.8], (n, 1)))
    path = tmp_path / 'bad_samples.mcap'
    with McapWriter(path) as w:
        w.write_imu('/imu/data_raw', imu)
    out = tmp_path / 'o.mcap'
    res = replay_bag(path, out, params=load_params(_params_file(tmp_path)))
    assert (res.n_input, res.n_valid) == (n, n - 2)
    assert len(read_bag(out).imu['/imu/data_corrected']) == n - 2


def test_stamp_order_restored(rng):
    n = 1000
    st = np.arange(n, dtype=np.int64) * 1000
    perm = st.copy()
    perm[10], perm[11] = perm[11], perm[10]  # late by one message
    g = rng.normal(size=(n, 3))
    chunks = [
        ImuArrays(
            perm[i : i + 128],
            np.zeros((128, 4))[: len(perm[i : i + 128])],
            g[i : i + 128],
            g[i : i + 128],
        )
        for i in range(0, n, 128)
    ]
    got = np.concatenate([c.stamp_ns for c in stamp_ordered(chunks, 16)])
    assert_array_equal(got, st)


def test_hold_last_causal_and_timeout():
    vs = np.array([10, 20, 30], dtype=np.int64) * 10**9
    q = np.array([5, 10, 15, 23, 30, 40], dtype=np.int64) * 10**9
    out = hold_last(q, vs, np.array([1.0, 2.0, 3.0]), timeout_s=5.0)
    assert math.isnan(out[0])
    assert_array_equal(out[1:5], [1.0, 1.0, 2.0, 3.0])
    assert math.isnan(out[5])  # 10 s old > 5 s timeout


def test_report_keys_with_units(small_bag, tmp_path, capsys):
    path, _ = small_bag
    rep_dir = tmp_path / 'rep'
    assert (
        main(
            [
                'replay',
                str(path),
                '--report',
                str(rep_dir),
                '--params',
                str(_params_file(tmp_path)),
            ]
        )
        == 0
    )
    stdout = capsys.readouterr().out
    assert 'drift RMS error corrected (deg/h)' in stdout
    rep = json.loads((rep_dir / 'report.json').read_text())
    for f in ('identification.png', 'allan.png', 'heading_error.png'):
        assert (rep_dir / f).stat().st_size > 1000
    ie = rep['identification_error']
    assert set(ie) >= {'ratio_rms_pct', 'offset_free_pct', 'rms_error_dph', 'target_rms_dph'}
    assert all(0 < v < 1e4 for v in ie['ratio_rms_pct'])
    assert set(rep['allan']) >= {'tau_s', 'raw_adev_dph', 'corrected_adev_dph'}
    assert set(rep['drift_rms_error_dph']) >= {'raw', 'corrected'}
    assert set(rep['heading_error']) >= {'t_s', 'raw_deg', 'corrected_deg', 'end_raw_deg'}
    assert len(rep['training_residual_dph']) == 3

    unit_suffixes = ('_dph', '_pct', '_s', '_hz', '_deg', '_degC', '_radps')
    plain = {
        'input_bag',
        'imu_topic',
        'temperature_topic',
        'messages_in',
        'messages_out',
        'compensator_stats',
        'config',
        'notes',
        'output_bag',
        'identification_error',
        'allan',
        'drift_rms_error_dph',
        'heading_error',
        'training_fraction',
        'axes',
        'samples',
        'of',
        'how',
        'raw',
        'corrected',
        'state',
        'samples_seen',
        'samples_trained',
        'rejected',
        'gaps',
        'gyro_axes',
        'setting',
        'status',
        'analysed',
    }

    def check(d):
        for k, v in d.items():
            assert k in plain or k.endswith(unit_suffixes), f'key without unit: {k}'
            if isinstance(v, dict) and k != 'config' and k != 'rejected':
                check(v)

    check(rep)


def test_bad_input_error_no_output(tmp_path, capsys):
    out = tmp_path / 'o.mcap'
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(b'not an mcap file at all')
    for argv in (
        ['replay', str(tmp_path / 'missing.mcap'), '-o', str(out)],
        ['replay', str(bad), '-o', str(out)],
    ):
        assert main(argv) != 0
        err = capsys.readouterr().err
        assert err.startswith('error: ') and 'Traceback' not in err
        assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith('.o.mcap')]


def test_missing_topic_and_bad_param(small_bag, tmp_path, capsys):
    path, _ = small_bag
    out = tmp_path / 'o.mcap'
    assert main(['replay', str(path), '-o', str(out), '--imu-topic', '/nope']) != 0
    err = capsys.readouterr().err
    assert err.startswith('error: ') and '/imu/data_raw' in err  # lists the topics
    p = _params_file(tmp_path, {'window_size': 3})
    assert main(['replay', str(path), '-o', str(out), '--params', str(p)]) != 0
    assert 'window_size' in capsys.readouterr().err
    assert not out.exists()


def test_params_unknown_warned(small_bag, tmp_path, capsys):
    path, _ = small_bag
    p = _params_file(
        tmp_path,
        {'foo_bar': 1.0, 'state_file': '/tmp/x', 'imu_topic': '/imu/data_raw'},
        section='/**',
    )
    pf = load_params(p)
    assert pf.unknown == ('foo_bar',)
    assert pf.config.window_size == 96
    out = tmp_path / 'o.mcap'
    assert main(['replay', str(path), '-o', str(out), '--params', str(p)]) == 0
    err = capsys.readouterr().err
    assert 'warning' in err and 'foo_bar' in err
    assert 'state_file' not in err and 'imu_topic' not in err
    # a typo gets the nearest name, and the note reaches the report too
    p = _params_file(tmp_path, {'hiden_neurons': 6})
    assert main(['replay', str(path), '--report', str(tmp_path / 'rep'), '--params',
                 str(p)]) == 0
    line = (f'{p}: unknown parameter(s) ignored: hiden_neurons (did you mean '
            'hidden_neurons?)')
    assert f'warning: {line}' in capsys.readouterr().err
    assert line in json.loads((tmp_path / 'rep' / 'report.json').read_text())['notes']


def test_repo_config_loads():
    pf = load_params('config/fog_drift_compensator.yaml')
    assert pf.unknown == ()
    assert pf.config == CompensatorConfig()


def test_node_parameter_list_matches_ros_layer():
    params = pytest.importorskip('fog_drift_compensator.ros.params', exc_type=ImportError)
    assert set(params.NODE_PARAMETER_SPECS) == set(NODE_PARAMETERS)


def test_progress_plain_lines():
    import io

    from fog_drift_compensator.replay import Progress

    s = io.StringIO()
    p = Progress(1000, stream=s, min_interval_s=0.0)
    for _ in range(4):
        p.update(250)
    p.close()
    lines = s.getvalue().splitlines()
    assert len(lines) == 5 and '\r' not in s.getvalue()
    assert '1000/1000' in lines[-1]


def test_strapdown_heading_error():
    from fog_drift_compensator.replay import heading_error_deg, strapdown

    n = 1000
    dt = np.full(n, 0.01)
    dt[0] = 0.0
    w = np.tile([0.0, 0.0, 0.1], (n, 1))
    q = strapdown([0.0, 0.0, 0.0, 1.0], w, dt)
    np.testing.assert_allclose(2 * np.arctan2(q[-1, 2], q[-1, 3]), 0.1 * 9.99, rtol=1e-12)
    # a constant 1e-3 rad/s error about the vertical: heading error = 1e-3 t, also when the
    # sensor is mounted on its side (body y vertical)
    for q0, axis in (([0.0, 0.0, 0.0, 1.0], 2), ([np.sin(np.pi / 4), 0, 0, np.cos(np.pi / 4)], 1)):
        e = np.zeros((n, 3))
        e[:, axis] = 1e-3
        h = heading_error_deg(strapdown(q0, w * 0 + e, dt), strapdown(q0, w * 0, dt))
        np.testing.assert_allclose(h[-1], np.rad2deg(1e-3 * 9.99), rtol=1e-9)


def test_write_report_strict_json_atomic_files(tmp_path):
    """report/replay.py writes strict JSON (non-finite -> null) and the PNGs, no temp files."""
    from fog_drift_compensator import replay
    from fog_drift_compensator.report import replay as report

    assert replay.write_report is report.write_report  # replay.py re-exports the report
    t = np.linspace(0.0, 10.0, 50)
    rep = {
        'rate_hz': float('nan'),
        'allan': {'of': 'measured', 'tau_s': [0.1, 1.0],
                  'raw_adev_dph': [[1.0, 2.0, 3.0], [0.5, 1.0, 1.5]],
                  'corrected_adev_dph': [[0.9, 1.8, 2.7], [0.4, np.float64('inf'), 1.2]]},
        'heading_error': {'t_s': t.tolist(), 'raw_deg': t.tolist(), 'corrected_deg': t.tolist()},
        '_plot': {'t_s': t, 'gyro': np.zeros((50, 3)), 'target': np.full((50, 3), np.nan),
                  'drift': np.zeros((50, 3)), 'truth_drift': None},
    }
    files = report.write_report(rep, tmp_path / 'rep')
    names = sorted(p.name for p in (tmp_path / 'rep').iterdir())
    assert names == ['allan.png', 'heading_error.png', 'identification.png', 'report.json']
    assert sorted(f.name for f in files) == names
    text = (tmp_path / 'rep' / 'report.json').read_text()
    assert 'NaN' not in text and 'Infinity' not in text and '_plot' not in text
    body = json.loads(text)
    assert body['rate_hz'] is None and body['allan']['corrected_adev_dph'][1][1] is None


def test_stream_equals_read_bag_multi_topic(small_bag):
    """The streamed Imu topic of a multi-topic bag is complete and equals read_bag's."""
    from fog_drift_compensator.io.reader import iter_imu_chunks

    path, _ = small_bag
    whole = read_bag(path, ['/imu/data_raw']).imu['/imu/data_raw']
    parts = list(iter_imu_chunks(path, '/imu/data_raw', 500))
    assert all(len(p) <= 500 for p in parts)
    assert_array_equal(np.concatenate([p.stamp_ns for p in parts]), whole.stamp_ns)
    assert_array_equal(np.concatenate([p.angular_velocity for p in parts]),
                       whole.angular_velocity)


@pytest.mark.parametrize('fmt', ['sqlite3', 'ros1'])
def test_replay_other_formats_match_mcap(tmp_path, rng, fmt):
    """A rosbag2 sqlite3 directory or a ROS 1 bag replays to the same numbers as MCAP."""
    from rosbags.typesys import Stores, get_typestore

    rec = simulate_recording('thermal_ramp', 12.0, 50.0, rng=rng)
    mcap_path = tmp_path / 'ref.mcap'
    write_fog_bag(mcap_path, rec)
    b = read_bag(mcap_path, ['/imu/data_raw', '/imu/temperature'])
    imu, temp = b.imu['/imu/data_raw'], b.temperature['/imu/temperature']
    ts = get_typestore(Stores.ROS2_JAZZY if fmt == 'sqlite3' else Stores.ROS1_NOETIC)
    T = ts.types
    IMU, TEMP = 'sensor_msgs/msg/Imu', 'sensor_msgs/msg/Temperature'

    def header(ns):
        stamp = T['builtin_interfaces/msg/Time'](sec=int(ns // 10**9), nanosec=int(ns % 10**9))
        if fmt == 'ros1':
            return T['std_msgs/msg/Header'](seq=0, stamp=stamp, frame_id='imu')
        return T['std_msgs/msg/Header'](stamp=stamp, frame_id='imu')

    def v3(v):
        return T['geometry_msgs/msg/Vector3'](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    msgs = []
    for k in range(len(imu)):
        q = imu.orientation[k]
        m = T[IMU](header(imu.stamp_ns[k]),
                   T['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3]),
                   imu.orientation_covariance[k].copy(), v3(imu.angular_velocity[k]),
                   imu.angular_velocity_covariance[k].copy(), v3(imu.linear_acceleration[k]),
                   imu.linear_acceleration_covariance[k].copy())
        msgs.append(('/imu/data_raw', IMU, int(imu.stamp_ns[k]), m))
    for k in range(len(temp)):
        m = T[TEMP](header(temp.stamp_ns[k]), float(temp.value[k]), 0.0)
        msgs.append(('/imu/temperature', TEMP, int(temp.stamp_ns[k]) - 1, m))
    msgs.sort(key=lambda x: x[2])
    if fmt == 'sqlite3':
        from rosbags.rosbag2 import StoragePlugin, Writer

        path = tmp_path / 'bag2'
        with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
            conns = {}
            for topic, typ, lt, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=ts)
                w.write(conns[topic], lt, ts.serialize_cdr(msg, typ))
    else:
        from rosbags.rosbag1 import Writer

        path = tmp_path / 'bag1.bag'
        with Writer(path) as w:
            conns = {}
            for topic, typ, lt, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=ts)
                w.write(conns[topic], lt, ts.serialize_ros1(msg, typ))
    pf = load_params(_params_file(tmp_path))
    ref = replay_bag(mcap_path, None, params=pf, collect=True, chunk_size=128)
    got = replay_bag(path, tmp_path / 'out.mcap', params=pf, collect=True, chunk_size=128)
    assert got.n_valid == ref.n_valid == len(imu)
    assert_array_equal(got.series['drift_radps'], ref.series['drift_radps'])
    assert len(read_bag(tmp_path / 'out.mcap').imu['/imu/data_corrected']) == len(imu)


def test_stationary_flag_held_as_the_node_holds_it(small_bag, tmp_path):
    """std_msgs/Bool has no stamp: replay stamps each flag with the last Imu stamp logged
    before it, as the node does on arrival; the result equals a one-by-one node loop."""
    from fog_drift_compensator.inputs import EVENTS, HeldInput, TimeBase

    path, _ = small_bag
    b = read_bag(path)
    imu = b.imu['/imu/data_raw']
    temp = b.temperature['/imu/temperature']
    flag_log = imu.stamp_ns[5::50] + 1  # logged just after an Imu message
    flags = (np.arange(flag_log.size) // 4) % 2 == 0  # stationary 4 flags of 8 (2 s of 4)
    bag = tmp_path / 'flags.mcap'
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', imu)
        w.write_temperature('/imu/temperature', temp)
        w.write_raw('/zupt', 'std_msgs/msg/Bool', flag_log,
                    [b'\x00\x01\x00\x00' + bytes([int(f)]) + bytes(3) for f in flags])
    extra = {'stationary_topic': '/zupt', 'training_mode': 'stationary',
             'stationary_timeout_s': 1.5}
    pf = load_params(_params_file(tmp_path, extra))
    res = replay_bag(bag, None, params=pf, collect=True, chunk_size=333)
    assert res.stats['samples_trained'] > 0

    # the node: Imu one by one; a flag arriving after Imu k is stamped 1 ns after Imu k
    comp = Compensator(pf.config)
    tb = TimeBase(1.0, 5.0)
    held_t = HeldInput(1, 5.0, 1.0)
    held_t.extend(temp.stamp_ns, temp.value)
    held_s = HeldInput(1, 1.5, 1.0, own_clock=False)
    j = 0
    drift = np.empty((len(imu), 3))
    training = np.empty(len(imu), dtype=bool)
    for k in range(len(imu)):
        st = imu.stamp_ns[k : k + 1]
        while j < flag_log.size and flag_log[j] < st[0]:
            held_s.add(int(imu.stamp_ns[k - 1]) + 1, float(flags[j]), 0)
            j += 1
        t, codes, ep = tb.map(stamps_s(st))
        assert not codes.any() or EVENTS[codes[0] - 1] != 'time_jump_backwards'
        r = comp.process(t, imu.angular_velocity[k : k + 1],
                         accel_mps2=imu.linear_acceleration[k : k + 1],
                         temperature_degC=held_t.lookup(st, ep)[:, 0],
                         stationary=held_s.lookup(st, ep)[:, 0] == 1.0)
        drift[k], training[k] = r.drift_radps[0], r.training[0]
    assert_array_equal(res.series['training'], training)
    assert 0 < training.mean() < 1
    assert_array_equal(res.series['drift_radps'], drift)


def _zero_stamped_bag(path, rng, n=3000, fs=50.0):
    """A driver that leaves header.stamp at 0 on the Imu and the temperature topic; the
    recorder's log times are right (1.7e9 s + k / fs; temperature at 1 Hz, 20 -> 30 degC)."""
    from fog_drift_compensator.io.types import ScalarArrays

    log = (1_700_000_000 * 10**9 + np.arange(n) * int(1e9 / fs)).astype(np.int64)
    imu = ImuArrays(np.zeros(n, dtype=np.int64), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
                    1e-5 + 1e-4 * rng.standard_normal((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)),
                    frame_id='imu')
    k = np.arange(0, n, int(fs))
    temp = ScalarArrays(np.zeros(k.size, dtype=np.int64), np.linspace(20.0, 30.0, k.size),
                        None, 'imu')
    with McapWriter(path) as w:
        w.write_imu('/imu/data_raw', imu, log_time_ns=log)
        w.write_temperature('/imu/temperature', temp, log_time_ns=log[k])
    return log


def test_zero_header_stamps_replayed_on_the_log_times(tmp_path, rng):
    """--stamps auto (default): header stamps that do not increase are replaced by the bag's
    log times for every topic (the temperature held by its log time too), with a note; the
    header stamps as they are lose all but the first sample, as before."""
    bag = tmp_path / 'zero.mcap'
    log = _zero_stamped_bag(bag, rng)
    n = log.size
    pf = load_params(_params_file(tmp_path))
    res = replay_bag(bag, tmp_path / 'o.mcap', params=pf, collect=True)
    assert res.stamp_source == 'log' and (res.n_input, res.n_valid) == (n, n)
    (note,) = [w for w in res.warnings if w.startswith('header stamps of /imu/data_raw')]
    peek = min(n, STAMPS_PEEK)
    assert f'on {peek - 1} of the first {peek} messages (all zero)' in note
    assert_array_equal(res.series['stamp_ns'], log)
    temp = res.series['temperature_degC']
    assert np.all(np.isfinite(temp)) and 20.0 <= temp.min() < temp.max() <= 30.0
    out = read_bag(tmp_path / 'o.mcap').imu['/imu/data_corrected']
    assert_array_equal(out.stamp_ns, log)  # the outputs carry the stamps used
    kept = replay_bag(bag, None, params=pf, stamps='header')
    assert kept.stamp_source == 'header' and kept.n_valid == 1
    assert any(w.startswith('input rejected: 2999 of 3000') for w in kept.warnings)


def test_log_stamps_equal_header_stamps_where_they_agree(small_bag, tmp_path):
    """A bag whose header stamps are its log times: auto keeps the header stamps (no note),
    and --stamps log gives the same drift bit for bit."""
    path, _ = small_bag
    pf = load_params(_params_file(tmp_path))
    a = replay_bag(path, None, params=pf, collect=True)
    b = replay_bag(path, None, params=pf, collect=True, stamps='log')
    assert (a.stamp_source, b.stamp_source) == ('header', 'log')
    assert not any(w.startswith('header stamps') for w in a.warnings)
    assert_array_equal(a.series['drift_radps'], b.series['drift_radps'])
    with pytest.raises(ConfigError, match='stamps must be one of'):
        replay_bag(path, None, params=pf, stamps='receive')


def test_cli_stamps_option(tmp_path, rng, capsys):
    bag = tmp_path / 'zero.mcap'
    _zero_stamped_bag(bag, rng, n=1500)
    assert main(['replay', str(bag), '-o', str(tmp_path / 'a.mcap')]) == 0
    err = capsys.readouterr().err
    assert 'warning: header stamps of /imu/data_raw do not increase' in err
    assert main(['replay', str(bag), '-o', str(tmp_path / 'b.mcap'), '--stamps', 'header']) == 0
    err = capsys.readouterr().err
    assert 'warning: input rejected: 1499 of 1500 samples' in err
    assert 'header stamps of' not in err.replace('(header stamps zero', '')


def test_stamps_follow_the_parameter_files_stamp_source(tmp_path, rng, capsys):
    """Without --stamps, the node's stamp_source of the parameter file decides (its
    receive times are the bag's log times); --stamps overrides it."""
    bag = tmp_path / 'zero.mcap'
    _zero_stamped_bag(bag, rng, n=1500)
    for source, used, valid in (('header', 'header', 1), ('receive', 'log', 1500),
                                ('auto', 'log', 1500)):
        pf = load_params(_params_file(tmp_path, {'stamp_source': source}))
        res = replay_bag(bag, None, params=pf)
        assert (res.stamp_source, res.n_valid) == (used, valid), source
    params = _params_file(tmp_path, {'stamp_source': 'header'})
    assert main(['replay', str(bag), '-o', str(tmp_path / 'a.mcap'), '--params', str(params),
                 '--stamps', 'log']) == 0
    assert 'input rejected' not in capsys.readouterr().err
    params = _params_file(tmp_path, {'stamp_source': 'arrival'})
    assert main(['replay', str(bag), '-o', str(tmp_path / 'b.mcap'), '--params',
                 str(params)]) == 1
    assert "stamp_source='arrival': must be one of auto, header, receive" in (
        capsys.readouterr().err)
    assert not (tmp_path / 'b.mcap').exists()


@pytest.mark.parametrize('line, reason', [
    ('latitude_deg: 48', "latitude_deg: 48 is of type integer, the node declares double: it "
                         'refuses the file (write 48.0)'),
    ('latitude_deg: "48.1"', "latitude_deg: '48.1' is of type string, the node declares "
                             'double'),
    ('hidden_neurons: 6.0', 'hidden_neurons: 6.0 is of type double, the node declares integer'),
    ('mounting: [0, 0, 0, 1]', 'mounting: [0, 0, 0, 1] is of type integer_array, the node '
                               'declares double_array: it refuses the file (write [0.0, 0.0, '
                               '0.0, 1.0])'),
    ('temperature_timeout_s: 5', 'temperature_timeout_s: 5 is of type integer'),
])
def test_params_the_node_refuses_are_refused(tmp_path, capsys, line, reason):
    """A value of another ROS type than the node declares (rclpy: "Trying to set parameter
    'latitude_deg' to '48' of type 'INTEGER', expecting type 'DOUBLE'") is refused by
    replay too: a file replay accepted used to stop the node at deployment."""
    params = tmp_path / 'p.yaml'
    params.write_text(f'fog_drift_compensator:\n  ros__parameters:\n    {line}\n')
    out = tmp_path / 'o.mcap'
    bag = Path(__file__).resolve().parents[1] / 'bags' / 'sim_static.mcap'
    assert main(['replay', str(bag), '-o', str(out), '--params', str(params)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"error: parameter file '{params}': {reason}"), err
    assert not out.exists()


def test_clock_reset_outputs_keep_the_input_record_times(tmp_path, rng, capsys):
    """Header stamps that jump back 100 s half-way (a clock reset; the recorder's log times
    run on): the outputs are recorded at the input's log times (they took the header stamp,
    so a viewer or a second replay ordering by log time interleaved the two halves), and
    the report's time runs on across the jump (duration 100 s for 200 s of data before)."""
    n, fs = 20_000, 100.0
    log = (1_700_000_000 * 10**9 + np.arange(n) * int(1e9 / fs)).astype(np.int64)
    stamp = log.copy()
    stamp[n // 2:] -= 100 * 10**9 + (n // 2) * int(1e9 / fs)  # back to 100 s before the start
    imu = ImuArrays(stamp, np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
                    1e-5 + 1e-4 * rng.standard_normal((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)),
                    frame_id='imu')
    bag = tmp_path / 'reset.mcap'
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', imu, log_time_ns=log)
    out = tmp_path / 'o.mcap'
    assert main(['replay', str(bag), '-o', str(out), '--report', str(tmp_path / 'rep')]) == 0
    capsys.readouterr()
    o = read_bag(out)
    corrected = o.imu['/imu/data_corrected']
    assert_array_equal(corrected.log_time_ns, log)
    assert_array_equal(corrected.stamp_ns, stamp)
    assert_array_equal(o.vector3['/imu/drift'].log_time_ns, log)
    rep = json.loads((tmp_path / 'rep' / 'report.json').read_text())
    assert rep['duration_s'] == pytest.approx((n - 1) / fs)
    assert any('jump back 1 time(s)' in note for note in rep['notes'])
    # the output replays whole: one new clock epoch, nothing refused
    again = replay_bag(out, None, imu_topic='/imu/data_corrected')
    assert again.n_valid == n
    assert any(w.startswith('1 clock jump(s) back') for w in again.warnings), again.warnings


def test_nan_input_covariance_is_written_unknown_not_nan(tmp_path, rng):
    """An input angular_velocity_covariance of NaN (a driver's) is written as unknown
    (UNKNOWN_VARIANCE on the diagonal plus the drift variance, 0 off it), the node's rule:
    no output is non-finite."""
    n = 3000
    st = (10**18 + np.arange(n) * 10_000_000).astype(np.int64)
    cov = np.full((n, 9), np.nan)
    imu = ImuArrays(st, np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
                    1e-5 + 1e-4 * rng.standard_normal((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)),
                    None, cov, None, 'imu')
    bag = tmp_path / 'nan_cov.mcap'
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', imu)
    out = tmp_path / 'o.mcap'
    replay_bag(bag, out)
    c = read_bag(out).imu['/imu/data_corrected'].angular_velocity_covariance
    assert np.all(np.isfinite(c))
    assert np.all(c[:, [1, 2, 3, 5, 6, 7]] == 0.0) and np.all(c[:, [0, 4, 8]] >= 1e6)


def test_acceleration_marked_absent_is_no_input(tmp_path, rng):
    """A gyro-only driver (linear_acceleration_covariance[0] = -1, NaN acceleration): every
    sample written, the same drift as the gyro replayed without an acceleration (the
    node's rule, inputs.accel_rows); all were refused as non-finite before."""
    n = 3000
    st = (10**18 + np.arange(n) * 10_000_000).astype(np.int64)
    gyro = 1e-5 + 1e-4 * rng.standard_normal((n, 3))
    acov = np.zeros((n, 9))
    acov[:, 0] = -1.0
    imu = ImuArrays(st, np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), gyro, np.full((n, 3), np.nan),
                    None, None, acov, 'fog')
    bag = tmp_path / 'gyro_only.mcap'
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', imu)
    res = replay_bag(bag, None, collect=True)
    assert res.n_valid == n
    comp = Compensator(CompensatorConfig())
    ref = comp.process(stamps_s(st), gyro, accel_mps2=None)
    assert_array_equal(res.series['drift_radps'], ref.drift_radps)


def test_paper_settings_degrade_and_say_so(tmp_path, capsys):
    """config/paper.yaml (eq. 15 at lambda = 0.63) makes the network diverge: the compensator
    restarts it, never publishes a non-finite value, and replay says why in a warning line
    (the state alone said 'degraded')."""
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / 'o.mcap'
    assert main(['replay', str(root / 'bags' / 'sim_static.mcap'), '-o', str(out), '--params',
                 str(root / 'config' / 'paper.yaml')]) == 0
    err = capsys.readouterr().err
    assert 'warning: degraded: the network diverged' in err and 'forgetting_factor 0.63' in err
    drift = read_bag(out).vector3['/imu/drift'].xyz
    assert np.all(np.isfinite(drift))
