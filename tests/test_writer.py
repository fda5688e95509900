"""MCAP writer: CDR bytes identical to rosbags, readable by rosbags and by the mcap reader."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from fog_drift_compensator.errors import BagWriteError
from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays
from fog_drift_compensator.io.writer import McapWriter

TS = get_typestore(Stores.ROS2_JAZZY)
T0 = 1_767_225_600 * 10**9


def _imu(rng, n, frame='imu_link', t0=T0):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return ImuArrays(
        stamp_ns=t0 + np.arange(n, dtype=np.int64) * 2_500_000 + 7,
        orientation=q,
        angular_velocity=rng.normal(size=(n, 3)),
        linear_acceleration=rng.normal(size=(n, 3)),
        angular_velocity_covariance=rng.normal(size=(n, 9)),
        frame_id=frame,
    )


def _read_rosbags(path):
    out = {}
    with AnyReader([Path(path)]) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype),
                                                   conn.msgtype))
    return out


@pytest.mark.parametrize('frame', ['', 'a', 'imu', 'imu_link', 'frame_of_seven_'])
def test_cdr_bytes_match_rosbags(tmp_path, rng, frame):
    imu = _imu(rng, 3, frame)
    temp = ScalarArrays(imu.stamp_ns, rng.normal(size=3), rng.random(3), frame_id=frame)
    vec = Vector3Arrays(imu.stamp_ns, rng.normal(size=(3, 3)), frame_id=frame)
    mag = Vector3Arrays(imu.stamp_ns, rng.normal(size=(3, 3)), rng.normal(size=(3, 9)),
                        frame_id=frame)
    path = tmp_path / 'cdr.mcap'
    with McapWriter(path) as writer:
        writer.write_imu('/imu', imu)
        writer.write_temperature('/temp', temp)
        writer.write_vector3('/vec', vec)
        writer.write_magnetic_field('/mag', mag)
    from mcap.reader import make_reader

    Time = TS.types['builtin_interfaces/msg/Time']
    Header = TS.types['std_msgs/msg/Header']
    V3 = TS.types['geometry_msgs/msg/Vector3']
    Q = TS.types['geometry_msgs/msg/Quaternion']

    def header(k):
        s = int(imu.stamp_ns[k])
        return Header(stamp=Time(sec=s // 10**9, nanosec=s % 10**9), frame_id=frame)

    expected = {'/imu': [], '/temp': [], '/vec': [], '/mag': []}
    for k in range(3):
        expected['/imu'].append(TS.serialize_cdr(TS.types['sensor_msgs/msg/Imu'](
            header=header(k), orientation=Q(*imu.orientation[k]),
            orientation_covariance=np.zeros(9), angular_velocity=V3(*imu.angular_velocity[k]),
            angular_velocity_covariance=imu.angular_velocity_covariance[k],
            linear_acceleration=V3(*imu.linear_acceleration[k]),
            linear_acceleration_covariance=np.zeros(9)), 'sensor_msgs/msg/Imu'))
        expected['/temp'].append(TS.serialize_cdr(TS.types['sensor_msgs/msg/Temperature'](
            header=header(k), temperature=temp.value[k], variance=temp.variance[k]),
            'sensor_msgs/msg/Temperature'))
        expected['/vec'].append(TS.serialize_cdr(TS.types['geometry_msgs/msg/Vector3Stamped'](
            header=header(k), vector=V3(*vec.xyz[k])), 'geometry_msgs/msg/Vector3Stamped'))
        expected['/mag'].append(TS.serialize_cdr(TS.types['sensor_msgs/msg/MagneticField'](
            header=header(k), magnetic_field=V3(*mag.xyz[k]),
            magnetic_field_covariance=mag.covariance[k]), 'sensor_msgs/msg/MagneticField'))
    got = {k: [] for k in expected}
    with open(path, 'rb') as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            got[channel.topic].append(bytes(message.data))
    for topic in expected:
        assert got[topic] == [bytes(x) for x in expected[topic]], topic


def test_roundtrip_rosbags_and_mcap_streaming(tmp_path, rng):
    n = 5000
    imu = _imu(rng, n)
    path = tmp_path / 'stream.mcap'
    # small chunks and uneven batches: chunks are cut across calls
    with McapWriter(path, chunk_size=50_000) as writer:
        for a, b in [(0, 1), (1, 700), (700, 701), (701, 4000), (4000, n)]:
            sl = slice(a, b)
            writer.write_imu('/imu/data_raw', ImuArrays(
                imu.stamp_ns[sl], imu.orientation[sl], imu.angular_velocity[sl],
                imu.linear_acceleration[sl], frame_id='imu_link'))
            writer.write_temperature('/imu/temperature', ScalarArrays(
                imu.stamp_ns[sl], 20.0 + imu.angular_velocity[sl, 0]))
    msgs = _read_rosbags(path)
    assert set(msgs) == {'/imu/data_raw', '/imu/temperature'}
    rows = msgs['/imu/data_raw']
    assert len(rows) == n
    stamps = np.array([t for t, _, _ in rows])
    assert_array_equal(stamps, imu.stamp_ns)
    w = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                  for _, m, _ in rows])
    assert_array_equal(w, imu.angular_velocity)
    q = np.array([[m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w]
                  for _, m, _ in rows])
    assert_array_equal(q, imu.orientation)
    assert rows[0][1].header.frame_id == 'imu_link'
    temps = np.array([m.temperature for _, m, _ in msgs['/imu/temperature']])
    assert_array_equal(temps, 20.0 + imu.angular_velocity[:, 0])

    from mcap.reader import make_reader

    with open(path, 'rb') as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 2 * n
        assert len(summary.chunk_indexes) > 10
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        seqs = [m.sequence for _, c, m in reader.iter_messages(topics=['/imu/data_raw'])]
        assert seqs == list(range(n))
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        assert times == sorted(times)
    # non-indexed streaming read (data section only) sees the same messages
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    with open(path, 'rb') as fh:
        count = sum(isinstance(r, Message) for r in StreamReader(fh, validate_crcs=True).records)
    assert count == 2 * n


def test_mcap_ros2_decoding_if_installed(tmp_path, rng):
    decoder = pytest.importorskip('mcap_ros2.decoder')
    path = tmp_path / 'dec.mcap'
    imu = _imu(rng, 10)
    with McapWriter(path) as writer:
        writer.write_imu('/imu', imu)
    from mcap.reader import make_reader

    with open(path, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[decoder.DecoderFactory()])
        vals = [m.angular_velocity.x for _, _, _, m in reader.iter_decoded_messages()]
    assert_array_equal(vals, imu.angular_velocity[:, 0])


def test_write_raw_any_type(tmp_path):
    String = TS.types['std_msgs/msg/String']
    payloads = [TS.serialize_cdr(String(data=f'hello {k}' * k), 'std_msgs/msg/String')
                for k in range(20)]
    path = tmp_path / 'raw.mcap'
    with McapWriter(path, chunk_size=64) as writer:
        writer.write_raw('/chatter', 'std_msgs/msg/String', T0 + np.arange(20), payloads)
        writer.write_vector3('/truth/drift', Vector3Arrays(T0 + np.arange(5), np.ones((5, 3))))
    msgs = _read_rosbags(path)
    assert [m.data for _, m, _ in msgs['/chatter']] == [f'hello {k}' * k for k in range(20)]
    assert [t for t, _, _ in msgs['/chatter']] == list(T0 + np.arange(20))
    assert len(msgs['/truth/drift']) == 5


def test_exception_leaves_no_file(tmp_path, rng):
    path = tmp_path / 'out.mcap'
    with pytest.raises(RuntimeError), McapWriter(path) as writer:
        writer.write_imu('/imu', _imu(rng, 100))
        raise RuntimeError('boom')
    assert list(tmp_path.iterdir()) == []


def test_existing_file_replaced_only_on_success(tmp_path, rng):
    path = tmp_path / 'out.mcap'
    path.write_bytes(b'old')
    with pytest.raises(BagWriteError), McapWriter(path) as writer:
        writer.write_imu('/imu', _imu(rng, 10))
        writer.write_temperature('/imu', ScalarArrays(np.arange(3), np.zeros(3)))  # type clash
    assert path.read_bytes() == b'old'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out.mcap']


def test_bad_inputs(tmp_path):
    with pytest.raises(BagWriteError):
        McapWriter(tmp_path / 'missing_dir' / 'x.mcap')
    with McapWriter(tmp_path / 'x.mcap') as writer:
        with pytest.raises(BagWriteError):
            writer.write_vector3('/v', Vector3Arrays(np.arange(3), np.zeros((2, 3))))
        with pytest.raises(BagWriteError):
            writer.write_vector3('/v', Vector3Arrays(np.array([-1]), np.zeros((1, 3))))
    with pytest.raises(BagWriteError):
        writer.write_vector3('/v', Vector3Arrays(np.arange(3), np.zeros((3, 3))))


def test_every_field_width_checked(tmp_path, rng):
    """A field of the wrong width is refused by name: before, an (N, 3) orientation beside
    an (N, 4) acceleration (the same total width) wrote a bag whose fields were shifted, and
    an (N,) gyro or an (N, 3) covariance a bag that could not be read back."""
    good = _imu(rng, 5)
    n = len(good)
    bad = {
        'orientation': dict(orientation=np.zeros((n, 3)), linear_acceleration=np.zeros((n, 4))),
        'angular_velocity': dict(angular_velocity=np.zeros(n)),
        'angular_velocity_covariance': dict(angular_velocity_covariance=np.zeros((n, 3))),
        'linear_acceleration': dict(linear_acceleration=np.zeros((3, n)).T[:, :2]),
    }
    path = tmp_path / 'x.mcap'
    for name, change in bad.items():
        with pytest.raises(BagWriteError, match=f'{name} must have shape'), \
                McapWriter(path) as writer:
            writer.write_imu('/imu', replace(good, **change))
        assert not path.exists()
    with McapWriter(path) as writer, pytest.raises(BagWriteError, match='vector must have'):
        writer.write_vector3('/v', Vector3Arrays(np.arange(3), np.zeros((3, 1))))


def test_empty_arrays_write_a_channel_without_messages(tmp_path, rng):
    """No rows (e.g. a truth topic none of whose samples survived): the channel is
    declared and holds nothing; the other topics are written as usual (a reshape error
    before)."""
    path = tmp_path / 'e.mcap'
    st = np.arange(5, dtype=np.int64) + 10**18
    with McapWriter(path) as writer:
        writer.write_vector3('/truth/angular_velocity',
                             Vector3Arrays(np.zeros(0, dtype=np.int64), np.zeros((0, 3))))
        writer.write_vector3('/v', Vector3Arrays(st, rng.standard_normal((5, 3))))
    with AnyReader([path]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {'/truth/angular_velocity': 0, '/v': 5}


@pytest.mark.parametrize('compression', ['none', 'lz4', 'zstd'])
def test_compressions(tmp_path, rng, compression):
    path = tmp_path / f'{compression}.mcap'
    imu = _imu(rng, 300)
    with McapWriter(path, compression=compression, chunk_size=10_000) as writer:
        writer.write_imu('/imu', imu)
    rows = _read_rosbags(path)['/imu']
    assert_array_equal([m.linear_acceleration.z for _, m, _ in rows],
                       imu.linear_acceleration[:, 2])


def test_prefetch_keeps_order_raises_in_place_and_stops_early():
    import threading

    from fog_drift_compensator.io.background import prefetch

    assert list(prefetch(iter(range(50)), depth=3)) == list(range(50))

    def failing():
        yield 1
        yield 2
        raise ValueError('bad chunk')

    got = []
    with pytest.raises(ValueError, match='bad chunk'):
        for item in prefetch(failing()):
            got.append(item)
    assert got == [1, 2]

    produced = []

    def endless():
        k = 0
        while True:
            produced.append(k)
            yield k
            k += 1

    gen = prefetch(endless(), depth=2)
    assert next(gen) == 0
    gen.close()  # the consumer stops early: the thread ends
    assert not any(t.name == 'fogdc-prefetch' and t.is_alive() for t in threading.enumerate())
    assert len(produced) <= 5


def test_prefetch_closes_a_generator_stopped_early():
    import time

    from fog_drift_compensator.io.background import prefetch

    closed = []

    def source():
        try:
            k = 0
            while True:
                yield k
                k += 1
        finally:
            closed.append(True)

    gen = prefetch(source(), depth=1)
    assert next(gen) == 0
    gen.close()
    for _ in range(50):
        if closed:
            break
        time.sleep(0.02)
    assert closed == [True]


def test_embedded_definitions_equal_rosbags():
    """The schema texts composed from the embedded definitions (no typestore at start-up)
    are rosbags' Jazzy ones; any other type still comes from rosbags."""
    from fog_drift_compensator.io.writer import _DEFINITIONS, msgdef

    store = TS
    for name in _DEFINITIONS:
        pkg, typ = name.split('/')
        msgtype = f'{pkg}/msg/{typ}'
        assert msgdef(msgtype) == store.generate_msgdef(msgtype, ros_version=2)[0], msgtype
    other = 'nav_msgs/msg/Odometry'
    assert msgdef(other) == store.generate_msgdef(other, ros_version=2)[0]
    with pytest.raises(BagWriteError, match='unknown message type'):
        msgdef('no_msgs/msg/Nothing')


@pytest.mark.parametrize('statuses', [
    [],
    [(0, 'fog: drift compensation', 'training', 'imu', [])],
    [(1, 'a', 'gyro axis x dead (stuck or NaN)', '', [('state', 'ok'), ('k', '')]),
     (2, 'b\u00b0', '\u00e9chec', 'hw\u00b5', [('w', 'x' * 7), ('temperature_degC', '25.5')])],
])
def test_diagnostic_array_cdr_matches_rosbags(statuses):
    from fog_drift_compensator.io.cdr import diagnostic_array_cdr

    store = TS
    T = store.types
    msg = T['diagnostic_msgs/msg/DiagnosticArray'](
        header=T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=1_700_000_123, nanosec=999_999_999),
            frame_id='base_link'),
        status=[T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=lv, name=nm, message=ms, hardware_id=hw,
            values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v) for k, v in vals])
            for lv, nm, ms, hw, vals in statuses])
    want = bytes(store.serialize_cdr(msg, 'diagnostic_msgs/msg/DiagnosticArray'))
    assert diagnostic_array_cdr(1_700_000_123, 999_999_999, 'base_link', statuses) == want
    back = store.deserialize_cdr(want, 'diagnostic_msgs/msg/DiagnosticArray')
    assert [s.message for s in back.status] == [s[2] for s in statuses]
