"""Bag reading (io/reader.py): every format, fast path == generic path, streaming, errors.

Bags are built in ``tmp_path`` with independent writers: rosbags' rosbag2 writer (sqlite3 and
MCAP storage), rosbags' ROS 1 writer, and the ``mcap`` library's writer for bare MCAP files
(zstd, lz4 and uncompressed chunks, CRCs on). Reference values are the arrays that went in.
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from rosbags.typesys import Stores, get_typestore

from fog_drift_compensator.errors import BagReadError
from fog_drift_compensator.io import cdr, reader, rosbags_source
from fog_drift_compensator.io.reader import iter_imu_chunks, list_topics, read_bag

IMU = 'sensor_msgs/msg/Imu'
TEMP = 'sensor_msgs/msg/Temperature'
MAG = 'sensor_msgs/msg/MagneticField'
VEC = 'geometry_msgs/msg/Vector3Stamped'
TWIST = 'geometry_msgs/msg/TwistStamped'
ODOM = 'nav_msgs/msg/Odometry'

STORES = {
    'jazzy': Stores.ROS2_JAZZY,
    'humble': Stores.ROS2_HUMBLE,
    'noetic': Stores.ROS1_NOETIC,
}


# ------------------------------------------------------------------------------------------
# Reference data and message construction
# ------------------------------------------------------------------------------------------


def make_data(rng, n=700, frame_ids=None):
    """Random sample arrays (the reference) for every supported type."""
    t0 = 1_700_000_000_123_456_789
    stamp = t0 + np.arange(n, dtype=np.int64) * 5_000_000 + rng.integers(0, 1000, n)
    nt = n // 7
    data = {
        'stamp': stamp,
        'log': stamp + 1_000_000 + rng.integers(0, 1000, n),
        'quat': rng.normal(size=(n, 4)),
        'ocov': rng.normal(size=(n, 9)),
        'gyro': rng.normal(size=(n, 3)) * 0.1,
        'gcov': rng.normal(size=(n, 9)),
        'acc': rng.normal(size=(n, 3)) * 9.8,
        'acov': rng.normal(size=(n, 9)),
        'frame_ids': frame_ids or ['imu_link'] * n,
        't_stamp': stamp[::7][:nt] + 17,
        'temp': 25 + rng.normal(size=nt),
        'tvar': rng.random(nt),
        'mag': rng.normal(size=(nt, 3)) * 5e-5,
        'mcov': rng.normal(size=(nt, 9)),
        'vec': rng.normal(size=(nt, 3)),
        'twist': rng.normal(size=(nt, 6)),
        'odom_cov': rng.normal(size=(nt, 36)),
    }
    data['quat'] /= np.linalg.norm(data['quat'], axis=1, keepdims=True)
    return data


def _header(ts, stamp, frame, ros1):
    header_t = ts.types['std_msgs/msg/Header']
    time_t = ts.types['builtin_interfaces/msg/Time']
    st = time_t(sec=int(stamp // 10**9), nanosec=int(stamp % 10**9))
    if ros1:
        return header_t(seq=0, stamp=st, frame_id=frame)
    return header_t(stamp=st, frame_id=frame)


def messages(ts, data, ros1=False, odom_child='base_link'):
    """(topic, msgtype, log_time, msg) for the reference data, log-time sorted."""
    T = ts.types
    vec3, quat = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion']
    out = []
    for i in range(len(data['stamp'])):
        q = data['quat'][i]
        msg = T[IMU](
            header=_header(ts, data['stamp'][i], data['frame_ids'][i], ros1),
            orientation=quat(x=q[0], y=q[1], z=q[2], w=q[3]),
            orientation_covariance=data['ocov'][i].copy(),
            angular_velocity=vec3(*data['gyro'][i]),
            angular_velocity_covariance=data['gcov'][i].copy(),
            linear_acceleration=vec3(*data['acc'][i]),
            linear_acceleration_covariance=data['acov'][i].copy(),
        )
        out.append(('/imu/data', IMU, int(data['log'][i]), msg))
    for j, st in enumerate(data['t_stamp']):
        lt = int(st) + 2_000_000
        hdr = _header(ts, st, 'imu_link', ros1)
        out.append(('/imu/temperature', TEMP, lt, T[TEMP](hdr, data['temp'][j], data['tvar'][j])))
        out.append(
            (
                '/imu/mag',
                MAG,
                lt + 1,
                T[MAG](hdr, vec3(*data['mag'][j]), data['mcov'][j].copy()),
            )
        )
        out.append(('/truth/angular_velocity', VEC, lt + 2, T[VEC](hdr, vec3(*data['vec'][j]))))
        tw = T['geometry_msgs/msg/Twist'](vec3(*data['twist'][j, :3]), vec3(*data['twist'][j, 3:]))
        out.append(('/ref/twist', TWIST, lt + 3, T[TWIST](hdr, tw)))
        pose = T['geometry_msgs/msg/Pose'](
            T['geometry_msgs/msg/Point'](1.0, 2.0, 3.0), quat(x=0.0, y=0.0, z=0.0, w=1.0)
        )
        odom = T[ODOM](
            header=hdr,
            child_frame_id=odom_child,
            pose=T['geometry_msgs/msg/PoseWithCovariance'](pose, np.zeros(36)),
            twist=T['geometry_msgs/msg/TwistWithCovariance'](tw, data['odom_cov'][j].copy()),
        )
        out.append(('/odom', ODOM, lt + 4, odom))
    out.sort(key=lambda x: x[2])
    return out


def write_bag(path, fmt, data, store='jazzy', msgs=None, compression='zstd', chunk_size=8192):
    """Write the reference data in format fmt; returns the path to pass to the reader."""
    ts = get_typestore(STORES[store])
    ros1 = fmt == 'ros1'
    msgs = msgs if msgs is not None else messages(ts, data, ros1=ros1)
    path = Path(path)
    if fmt == 'ros1':
        from rosbags.rosbag1 import Writer as Writer1

        bag = path.with_suffix('.bag')
        with Writer1(bag) as w:
            conns = {}
            for topic, typ, lt, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=ts)
                w.write(conns[topic], lt, ts.serialize_ros1(msg, typ))
        return bag
    if fmt in ('sqlite3', 'rosbag2-mcap'):
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.SQLITE3 if fmt == 'sqlite3' else StoragePlugin.MCAP
        with Writer(path, version=9, storage_plugin=plugin) as w:
            conns = {}
            for topic, typ, lt, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=ts)
                w.write(conns[topic], lt, ts.serialize_cdr(msg, typ))
        return path
    assert fmt == 'mcap'
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapW

    bag = path.with_suffix('.mcap')
    comp = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, '': CompressionType.NONE}
    with bag.open('wb') as f:
        w = McapW(f, chunk_size=chunk_size, compression=comp[compression], enable_data_crcs=True)
        w.start(profile='ros2', library='test')
        chans = {}
        for topic, typ, lt, msg in msgs:
            if topic not in chans:
                text = ts.generate_msgdef(typ, ros_version=2)[0]
                sid = w.register_schema(typ, 'ros2msg', text.encode())
                chans[topic] = w.register_channel(topic, 'cdr', sid)
            w.add_message(chans[topic], lt, ts.serialize_cdr(msg, typ), lt)
        w.finish()
    return bag


def check_contents(c, data, odom=True):
    imu = c.imu['/imu/data']
    assert_array_equal(imu.stamp_ns, data['stamp'])
    assert_array_equal(imu.log_time_ns, data['log'])
    assert_array_equal(imu.orientation, data['quat'])
    assert_array_equal(imu.angular_velocity, data['gyro'])
    assert_array_equal(imu.linear_acceleration, data['acc'])
    assert_array_equal(imu.orientation_covariance, data['ocov'])
    assert_array_equal(imu.angular_velocity_covariance, data['gcov'])
    assert_array_equal(imu.linear_acceleration_covariance, data['acov'])
    assert imu.frame_id == data['frame_ids'][0]
    t = c.temperature['/imu/temperature']
    assert_array_equal(t.stamp_ns, data['t_stamp'])
    assert_array_equal(t.value, data['temp'])
    assert_array_equal(t.variance, data['tvar'])
    m = c.magnetic_field['/imu/mag']
    assert_array_equal(m.xyz, data['mag'])
    assert_array_equal(m.covariance, data['mcov'])
    assert_array_equal(c.vector3['/truth/angular_velocity'].xyz, data['vec'])
    assert_array_equal(c.vector3['/ref/twist'].xyz, data['twist'][:, 3:])
    if odom:
        o = c.vector3['/odom']
        assert_array_equal(o.xyz, data['twist'][:, 3:])
        cov = data['odom_cov'].reshape(-1, 6, 6)[:, 3:, 3:].reshape(-1, 9)
        assert_array_equal(o.covariance, cov)
        assert o.frame_id == 'imu_link'


FORMATS = ['mcap', 'rosbag2-mcap', 'sqlite3', 'ros1']


# ------------------------------------------------------------------------------------------
# Reading every format
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize('fmt', FORMATS)
@pytest.mark.parametrize('fast', [True, False])
def test_read_every_format(tmp_path, rng, fmt, fast):
    data = make_data(rng)
    store = 'noetic' if fmt == 'ros1' else 'jazzy'
    bag = write_bag(tmp_path / 'bag', fmt, data, store=store)
    c = read_bag(bag, fast=fast)
    check_contents(c, data)
    assert c.topics['/imu/data'] in (IMU, 'sensor_msgs/Imu')
    assert set(c.topics) == {
        '/imu/data',
        '/imu/temperature',
        '/imu/mag',
        '/truth/angular_velocity',
        '/ref/twist',
        '/odom',
    }


@pytest.mark.parametrize('store', ['humble', 'jazzy'])
@pytest.mark.parametrize('fmt', ['mcap', 'sqlite3'])
def test_distro_type_names(tmp_path, rng, store, fmt):
    data = make_data(rng, n=120)
    c = read_bag(write_bag(tmp_path / 'bag', fmt, data, store=store))
    check_contents(c, data)


def test_ros1_type_names(tmp_path, rng):
    data = make_data(rng, n=100)
    bag = write_bag(tmp_path / 'bag', 'ros1', data, store='noetic')
    topics = list_topics(bag)
    assert reader.normalize_msgtype(topics['/imu/data']) == IMU
    check_contents(read_bag(bag), data)
    assert reader.normalize_msgtype('sensor_msgs/Imu') == IMU


@pytest.mark.parametrize('compression', ['zstd', 'lz4', ''])
def test_mcap_compressions_fast_equals_generic(tmp_path, rng, compression):
    data = make_data(rng, n=900)
    bag = write_bag(tmp_path / 'bag', 'mcap', data, compression=compression, chunk_size=4096)
    fast, slow = read_bag(bag), read_bag(bag, fast=False)
    check_contents(fast, data)
    check_contents(slow, data)
    a, b = fast.imu['/imu/data'], slow.imu['/imu/data']
    for name in ('stamp_ns', 'log_time_ns', 'orientation', 'angular_velocity'):
        assert_array_equal(getattr(a, name), getattr(b, name))


def test_variable_frame_id_mixed_sizes(tmp_path, rng):
    """Different frame_id lengths give several constant-size groups, still exact."""
    n = 300
    frames = [('imu', 'imu_link', 'a_much_longer_frame_name')[i % 3] for i in range(n)]
    data = make_data(rng, n=n, frame_ids=frames)
    for fmt in ('mcap', 'sqlite3', 'ros1'):
        bag = write_bag(tmp_path / fmt, fmt, data, store='noetic' if fmt == 'ros1' else 'jazzy')
        check_contents(read_bag(bag), data)
        check_contents(read_bag(bag, fast=False), data)


def test_same_size_different_string_split_goes_generic(tmp_path, rng):
    """Odometry with frame/child lengths swapped has equal sizes but other offsets."""
    data = make_data(rng, n=70)
    ts = get_typestore(Stores.ROS2_JAZZY)
    msgs = messages(ts, data)
    odoms = [m for m in msgs if m[0] == '/odom']
    for k, (_t, _typ, _lt, msg) in enumerate(odoms):
        if k % 2:
            msg.header.frame_id, msg.child_frame_id = 'base_link', 'imu_link'
    bag = write_bag(tmp_path / 'bag', 'mcap', data, msgs=msgs)
    c = read_bag(bag)
    assert_array_equal(c.vector3['/odom'].xyz, data['twist'][:, 3:])


def test_out_of_order_log_times(tmp_path, rng):
    """Messages written out of log-time order come back sorted (stable)."""
    data = make_data(rng, n=400)
    ts = get_typestore(Stores.ROS2_JAZZY)
    msgs = [m for m in messages(ts, data) if m[0] == '/imu/data']
    perm = rng.permutation(len(msgs))
    shuffled = [msgs[i] for i in perm]
    bag = write_bag(tmp_path / 'bag', 'mcap', data, msgs=shuffled, chunk_size=2048)
    imu = read_bag(bag).imu['/imu/data']
    assert_array_equal(imu.log_time_ns, data['log'])
    assert_array_equal(imu.angular_velocity, data['gyro'])
    pieces = list(iter_imu_chunks(bag, '/imu/data', chunk_size=50))
    assert_array_equal(np.concatenate([p.log_time_ns for p in pieces]), data['log'])
    assert_array_equal(np.concatenate([p.angular_velocity for p in pieces]), data['gyro'])


@pytest.mark.parametrize('fmt', FORMATS)
def test_streaming_concatenates_to_full_read(tmp_path, rng, fmt):
    data = make_data(rng, n=1000)
    store = 'noetic' if fmt == 'ros1' else 'jazzy'
    bag = write_bag(tmp_path / 'bag', fmt, data, store=store)
    full = read_bag(bag, ['/imu/data']).imu['/imu/data']
    pieces = list(iter_imu_chunks(bag, '/imu/data', chunk_size=97))
    assert [len(p) for p in pieces] == [97] * (1000 // 97) + [1000 % 97]
    assert sum(len(p) for p in pieces) == len(full)
    for name in (
        'stamp_ns',
        'log_time_ns',
        'orientation',
        'angular_velocity',
        'linear_acceleration',
        'angular_velocity_covariance',
    ):
        assert_array_equal(np.concatenate([getattr(p, name) for p in pieces]), getattr(full, name))
    assert {p.frame_id for p in pieces} == {'imu_link'}


def test_selected_topics_only(tmp_path, rng):
    data = make_data(rng, n=50)
    bag = write_bag(tmp_path / 'bag', 'mcap', data)
    c = read_bag(bag, ['/imu/temperature'])
    assert list(c.temperature) == ['/imu/temperature'] and not c.imu
    assert '/imu/data' in c.topics


def test_empty_topic_and_unsupported_topics_skipped(tmp_path, rng):
    ts = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / 'bag'
    from rosbags.rosbag2 import StoragePlugin, Writer

    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        w.add_connection('/imu/data', IMU, typestore=ts)
        c = w.add_connection('/chatter', 'std_msgs/msg/String', typestore=ts)
        w.write(
            c, 1, ts.serialize_cdr(ts.types['std_msgs/msg/String']('hi'), 'std_msgs/msg/String')
        )
    out = read_bag(bag)
    assert out.topics['/chatter'] == 'std_msgs/msg/String'
    assert len(out.imu['/imu/data']) == 0
    assert out.imu['/imu/data'].angular_velocity.shape == (0, 3)


# ------------------------------------------------------------------------------------------
# Errors
# ------------------------------------------------------------------------------------------


def test_missing_file(tmp_path):
    with pytest.raises(BagReadError, match='no such file'):
        read_bag(tmp_path / 'nope.mcap')


def test_zero_length_file(tmp_path):
    (tmp_path / 'empty.mcap').write_bytes(b'')
    with pytest.raises(BagReadError, match='empty file'):
        read_bag(tmp_path / 'empty.mcap')
    (tmp_path / 'empty.bag').write_bytes(b'')
    with pytest.raises(BagReadError, match='empty file'):
        list_topics(tmp_path / 'empty.bag')


def test_wrong_extension_and_non_bag_directory(tmp_path, rng):
    (tmp_path / 'data.csv').write_text('t,gx\n0,1\n')
    with pytest.raises(BagReadError, match='unrecognised bag format'):
        read_bag(tmp_path / 'data.csv')
    (tmp_path / 'dir').mkdir()
    with pytest.raises(BagReadError, match='no metadata.yaml'):
        read_bag(tmp_path / 'dir')
    (tmp_path / 'fake.mcap').write_bytes(b'hello world, not an mcap')
    with pytest.raises(BagReadError, match='not an MCAP'):
        read_bag(tmp_path / 'fake.mcap')
    (tmp_path / 'fake.bag').write_bytes(b'#ROSBAG V1.2 nope')
    with pytest.raises(BagReadError, match='not a ROS 1 bag'):
        read_bag(tmp_path / 'fake.bag')
    bag = write_bag(tmp_path / 'real', 'mcap', make_data(rng, n=10))
    shutil.copy(bag, tmp_path / 'real.dat')
    with pytest.raises(BagReadError, match='.mcap extension'):
        read_bag(tmp_path / 'real.dat')


@pytest.mark.parametrize('fmt', FORMATS)
def test_missing_topic_lists_existing(tmp_path, rng, fmt):
    store = 'noetic' if fmt == 'ros1' else 'jazzy'
    bag = write_bag(tmp_path / 'bag', fmt, make_data(rng, n=30), store=store)
    with pytest.raises(BagReadError) as info:
        read_bag(bag, ['/imu/nope'])
    text = str(info.value)
    assert "'/imu/nope' not found" in text
    assert '/imu/data (sensor_msgs/msg/Imu)' in text or '/imu/data (sensor_msgs/Imu)' in text
    assert '/imu/temperature' in text
    with pytest.raises(BagReadError, match='not found'):
        list(iter_imu_chunks(bag, '/imu/nope'))


@pytest.mark.parametrize('fmt', ['mcap', 'sqlite3'])
def test_wrong_type(tmp_path, rng, fmt):
    bag = write_bag(tmp_path / 'bag', fmt, make_data(rng, n=30))
    with pytest.raises(BagReadError, match='not sensor_msgs/msg/Imu'):
        list(iter_imu_chunks(bag, '/imu/temperature'))
    ts = get_typestore(Stores.ROS2_JAZZY)
    bag2 = tmp_path / 'chatter'
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if fmt == 'mcap' else StoragePlugin.SQLITE3
    with Writer(bag2, version=9, storage_plugin=plugin) as w:
        c = w.add_connection('/imu/data', 'std_msgs/msg/String', typestore=ts)
        w.write(
            c, 1, ts.serialize_cdr(ts.types['std_msgs/msg/String']('x'), 'std_msgs/msg/String')
        )
    with pytest.raises(BagReadError, match="unsupported message type 'std_msgs/msg/String'"):
        read_bag(bag2, ['/imu/data'])


def test_foreign_imu_schema(tmp_path, rng):
    """A topic whose schema is some other package's Imu is named, never mis-decoded."""
    from mcap.writer import Writer as McapW

    bag = tmp_path / 'foreign.mcap'
    with bag.open('wb') as f:
        w = McapW(f)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('xsens_msgs/msg/Imu', 'ros2msg', b'float64 x')
        ch = w.register_channel('/imu/data', 'cdr', sid)
        w.add_message(ch, 1, b'\x00\x01\x00\x00' + bytes(8), 1)
        w.finish()
    with pytest.raises(BagReadError, match="foreign IMU schema 'xsens_msgs/msg/Imu'"):
        read_bag(bag, ['/imu/data'])
    with pytest.warns(UserWarning, match='foreign IMU schema'):
        c = read_bag(bag)
    assert not c.imu


def test_truncated_and_corrupt_mcap(tmp_path, rng):
    data = make_data(rng, n=500)
    bag = write_bag(tmp_path / 'bag', 'mcap', data, compression='', chunk_size=4096)
    raw = bag.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(BagReadError, match='truncated'):
        read_bag(cut)
    with pytest.raises(BagReadError, match='truncated'):
        list_topics(cut)
    # flip a byte inside a chunk's payload: the chunk CRC catches it
    bad = bytearray(raw)
    bad[2000] ^= 0x40
    corrupt = tmp_path / 'corrupt.mcap'
    corrupt.write_bytes(bytes(bad))
    with pytest.raises(BagReadError, match='corrupt'):
        read_bag(corrupt)


def test_truncated_rosbag2_and_ros1(tmp_path, rng):
    data = make_data(rng, n=300)
    d = write_bag(tmp_path / 'sq', 'sqlite3', data)
    db = next(d.glob('*.db3'))
    db.write_bytes(db.read_bytes()[:3000])
    with pytest.raises(BagReadError):
        read_bag(d)
    b = write_bag(tmp_path / 'r1', 'ros1', data, store='noetic')
    b.write_bytes(b.read_bytes()[:5000])
    with pytest.raises(BagReadError):
        read_bag(b)
    m = write_bag(tmp_path / 'r2m', 'rosbag2-mcap', data)
    (m / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed')
    with pytest.raises(BagReadError, match='metadata'):
        read_bag(m)


def test_streaming_bad_chunk_size(tmp_path, rng):
    bag = write_bag(tmp_path / 'bag', 'mcap', make_data(rng, n=10))
    with pytest.raises(BagReadError, match='chunk_size'):
        list(iter_imu_chunks(bag, '/imu/data', chunk_size=0))


# ------------------------------------------------------------------------------------------
# Fuzzing: damaged MCAP bytes only ever give BagReadError
# ------------------------------------------------------------------------------------------

_FUZZ_TRIED = {'mcap': 0, 'read_ok': 0}


@pytest.fixture(scope='module')
def fuzz_base(tmp_path_factory):
    from numpy.random import default_rng

    d = tmp_path_factory.mktemp('fuzz')
    data = make_data(default_rng(7), n=60)
    blobs = {}
    for comp in ('', 'zstd'):
        bag = write_bag(
            d / f'base_{comp or "none"}', 'mcap', data, compression=comp, chunk_size=1500
        )
        blobs[comp] = bag.read_bytes()
    return d, blobs


def test_fuzz_damaged_mcap_only_bagreaderror(fuzz_base, record_property):
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    d, blobs = fuzz_base

    @settings(
        max_examples=200,
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(
        comp=st.sampled_from(['', 'zstd']),
        cut=st.one_of(st.none(), st.integers(min_value=0, max_value=1 << 16)),
        flips=st.lists(st.tuples(st.integers(0, 1 << 16), st.integers(0, 7)), max_size=6),
        junk=st.binary(max_size=16),
        where=st.integers(0, 1 << 16),
    )
    def check(comp, cut, flips, junk, where):
        raw = bytearray(blobs[comp])
        for pos, bit in flips:
            raw[pos % len(raw)] ^= 1 << bit
        if junk:
            w = where % len(raw)
            raw[w : w + len(junk)] = junk
        if cut is not None:
            raw = raw[: cut % (len(raw) + 1)]
        path = d / 'fuzz.mcap'
        path.write_bytes(bytes(raw))
        _FUZZ_TRIED['mcap'] += 1
        for call in (
            lambda: read_bag(path),
            lambda: list_topics(path),
            lambda: list(iter_imu_chunks(path, '/imu/data', chunk_size=16)),
        ):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter('ignore')  # e.g. a flipped schema name -> warning
                    call()
                _FUZZ_TRIED['read_ok'] += 1
            except BagReadError:
                pass

    check()
    print(
        f'fuzzed MCAP inputs tried: {_FUZZ_TRIED["mcap"]} '
        f'(reader calls that succeeded: {_FUZZ_TRIED["read_ok"]} of {3 * _FUZZ_TRIED["mcap"]})'
    )
    record_property('fuzz_inputs_tried', _FUZZ_TRIED['mcap'])
    assert _FUZZ_TRIED['mcap'] >= 100


# ------------------------------------------------------------------------------------------
# The fast path is really taken, and agrees with io.writer.McapWriter output
# ------------------------------------------------------------------------------------------


class _NoGeneric:
    def deserialize_cdr(self, *_a, **_k):
        raise AssertionError('per-message deserialiser used on constant-size messages')


@pytest.mark.parametrize('fmt', ['mcap', 'rosbag2-mcap'])
def test_mcap_fast_path_uses_no_generic_reader(tmp_path, rng, monkeypatch, fmt):
    data = make_data(rng, n=200)
    bag = write_bag(tmp_path / 'bag', fmt, data)

    def no_rosbags(*_a, **_k):
        raise AssertionError('rosbags reader used on the MCAP fast path')

    monkeypatch.setattr(rosbags_source, '_any_reader', no_rosbags)
    monkeypatch.setattr(cdr, '_TYPESTORE', _NoGeneric())
    check_contents(read_bag(bag), data)
    assert sum(len(p) for p in iter_imu_chunks(bag, '/imu/data')) == 200


def test_sqlite3_vectorised_without_per_message_deserialiser(tmp_path, rng, monkeypatch):
    data = make_data(rng, n=150)
    bag = write_bag(tmp_path / 'bag', 'sqlite3', data)
    monkeypatch.setattr(cdr, '_TYPESTORE', _NoGeneric())
    check_contents(read_bag(bag), data)


def test_roundtrip_with_project_writer(tmp_path, rng):
    """McapWriter (one channel per chunk, overlapping chunk time ranges) -> reader."""
    from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays
    from fog_drift_compensator.io.writer import McapWriter

    n = 5000
    stamp = 10**18 + np.arange(n, dtype=np.int64) * 2_500_000
    imu = ImuArrays(
        stamp,
        rng.normal(size=(n, 4)),
        rng.normal(size=(n, 3)),
        rng.normal(size=(n, 3)),
        angular_velocity_covariance=rng.normal(size=(n, 9)),
        frame_id='fog_link',
    )
    temp = ScalarArrays(stamp[::10] + 1, 30 + rng.normal(size=n // 10), frame_id='fog_link')
    vec = Vector3Arrays(stamp + 2, rng.normal(size=(n, 3)), frame_id='fog_link')
    mag = Vector3Arrays(stamp + 3, rng.normal(size=(n, 3)), rng.normal(size=(n, 9)))
    bag = tmp_path / 'w.mcap'
    with McapWriter(bag, chunk_size=1 << 16) as w:
        for i in range(0, n, 1000):  # streaming batches
            w.write_imu(
                '/imu',
                ImuArrays(
                    imu.stamp_ns[i : i + 1000],
                    imu.orientation[i : i + 1000],
                    imu.angular_velocity[i : i + 1000],
                    imu.linear_acceleration[i : i + 1000],
                    angular_velocity_covariance=imu.angular_velocity_covariance[i : i + 1000],
                    frame_id='fog_link',
                ),
            )
        w.write_temperature('/temp', temp)
        w.write_vector3('/truth', vec)
        w.write_magnetic_field('/mag', mag)
    c = read_bag(bag)
    got = c.imu['/imu']
    assert_array_equal(got.stamp_ns, stamp)
    assert_array_equal(got.log_time_ns, stamp)
    assert_array_equal(got.orientation, imu.orientation)
    assert_array_equal(got.angular_velocity, imu.angular_velocity)
    assert_array_equal(got.angular_velocity_covariance, imu.angular_velocity_covariance)
    assert_array_equal(got.orientation_covariance, 0.0)
    assert got.frame_id == 'fog_link'
    assert_array_equal(c.temperature['/temp'].value, temp.value)
    assert_array_equal(c.vector3['/truth'].xyz, vec.xyz)
    assert_array_equal(c.magnetic_field['/mag'].covariance, mag.covariance)
    pieces = list(iter_imu_chunks(bag, '/imu', chunk_size=777))
    assert_array_equal(np.concatenate([p.angular_velocity for p in pieces]), imu.angular_velocity)
    assert_array_equal(np.concatenate([p.stamp_ns for p in pieces]), stamp)
    slow = read_bag(bag, ['/imu'], fast=False).imu['/imu']
    assert_array_equal(slow.angular_velocity, got.angular_velocity)


def test_unchunked_and_summaryless_mcap_fall_back_to_rosbags(tmp_path, rng):
    """Legal MCAP layouts the fast path does not index are still read (through rosbags)."""
    from mcap.writer import IndexType
    from mcap.writer import Writer as McapW

    data = make_data(rng, n=80)
    ts = get_typestore(Stores.ROS2_JAZZY)
    msgs = messages(ts, data)
    for name, kwargs in (
        ('unchunked', {'use_chunking': False}),
        ('noindex', {'index_types': IndexType.NONE}),
        ('no_message_index', {'index_types': IndexType.CHUNK, 'chunk_size': 2000}),
    ):
        bag = tmp_path / f'{name}.mcap'
        with bag.open('wb') as f:
            w = McapW(f, **kwargs)
            w.start(profile='ros2', library='test')
            chans = {}
            for topic, typ, lt, msg in msgs:
                if topic not in chans:
                    text = ts.generate_msgdef(typ, ros_version=2)[0]
                    sid = w.register_schema(typ, 'ros2msg', text.encode())
                    chans[topic] = w.register_channel(topic, 'cdr', sid)
                w.add_message(chans[topic], lt, ts.serialize_cdr(msg, typ), lt)
            w.finish()
        check_contents(read_bag(bag), data)
        pieces = list(iter_imu_chunks(bag, '/imu/data', chunk_size=33))
        assert_array_equal(np.concatenate([p.angular_velocity for p in pieces]), data['gyro'])


def test_streaming_tail_after_other_channels_chunk(tmp_path, rng):
    """The Imu topic's last chunk is followed (in start-time order) by another channel's
    chunk that starts inside it: the held-back tail must still be emitted."""
    from fog_drift_compensator.io.types import ImuArrays, Vector3Arrays
    from fog_drift_compensator.io.writer import McapWriter

    n = 1000
    stamp = np.arange(n, dtype=np.int64) * 1_000_000 + 10**9
    gyro = rng.normal(size=(n, 3))
    imu = ImuArrays(stamp, np.tile([0.0, 0, 0, 1], (n, 1)), gyro, np.zeros((n, 3)))
    bag = tmp_path / 'tail.mcap'
    with McapWriter(bag, chunk_size=1 << 15) as w:
        w.write_imu('/imu', imu)
        w.write_vector3('/late', Vector3Arrays(stamp[950:] + 1, np.ones((50, 3))))
    ix = reader._open_mcap_index(bag)
    starts = [c.start_time for c in ix.chunks]
    assert len(starts) > 2 and starts[-1] == stamp[950] + 1  # the layout this test needs
    for size in (64, 10_000):
        pieces = list(iter_imu_chunks(bag, '/imu', chunk_size=size))
        assert_array_equal(np.concatenate([p.angular_velocity for p in pieces]), gyro)


@pytest.mark.parametrize('mode', ['FILE', 'MESSAGE'])
def test_compressed_rosbag2(tmp_path, rng, mode):
    """zstd file/message-compressed rosbag2 (read through rosbags, decoded vectorised)."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    data = make_data(rng, n=90)
    ts = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / 'z'
    w = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(getattr(CompressionMode, mode), CompressionFormat.ZSTD)
    with w:
        conns = {}
        for topic, typ, lt, msg in messages(ts, data):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], lt, ts.serialize_cdr(msg, typ))
    check_contents(read_bag(bag), data)
    check_contents(read_bag(bag, fast=False), data)


def test_ros1_vectorised_without_per_message_deserialiser(tmp_path, rng, monkeypatch):
    from rosbags.highlevel import AnyReader

    data = make_data(rng, n=150)
    bag = write_bag(tmp_path / 'bag', 'ros1', data, store='noetic')

    def no_deserialize(*_a, **_k):
        raise AssertionError('per-message deserialiser used on constant-size ROS 1 messages')

    monkeypatch.setattr(AnyReader, 'deserialize', no_deserialize)
    check_contents(read_bag(bag), data)


# ------------------------------------------------------------------------------------------
# Package structure: io/ is a DAG of modules
# ------------------------------------------------------------------------------------------


def _module_imports(path):
    """Project modules a source file imports (module level and inside functions)."""
    import ast

    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            out.update(f'{node.module}.{a.name}' for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m.startswith('fog_drift_compensator.')}


def test_io_has_no_import_cycle():
    from pathlib import Path

    import fog_drift_compensator.io as io_pkg

    root = Path(io_pkg.__file__).parent
    mods = {f'fog_drift_compensator.io.{p.stem}': p for p in root.glob('*.py')
            if p.stem != '__init__'}
    graph = {m: _module_imports(p) & set(mods) for m, p in mods.items()}
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for n in graph[m]:
            assert state.get(n) != 1, f'import cycle: {" -> ".join(stack + [m, n])}'
            if n not in state:
                visit(n, stack + [m])
        state[m] = 2

    for m in mods:
        if m not in state:
            visit(m, [])
    assert len(mods) >= 10  # the reader is split along its seams
    # the reader keeps its public names
    for name in ('SUPPORTED_TYPES', 'iter_imu_chunks', 'list_topics', 'message_count',
                 'normalize_msgtype', 'read_bag', 'read_metadata'):
        assert hasattr(reader, name)


def test_play_command_and_ros_player_do_not_import_each_other():
    from pathlib import Path

    import fog_drift_compensator as pkg

    root = Path(pkg.__file__).parent
    assert 'fog_drift_compensator.commands.play' not in _module_imports(root / 'ros/player.py')
    assert not any(m.startswith('fog_drift_compensator.commands')
                   for m in _module_imports(root / 'io/rawbag.py'))


# ------------------------------------------------------------------------------------------
# Constant covariances held as one broadcast row
# ------------------------------------------------------------------------------------------


def test_constant_rows_bitwise():
    from fog_drift_compensator.io.types import concat_rows, constant_rows, take_rows

    row = np.array([1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4])
    a = np.tile(row, (50, 1))
    c = constant_rows(a)
    assert c.strides[0] == 0 and not c.flags.writeable
    assert_array_equal(c, a)
    assert not np.shares_memory(c, a)  # the broadcast does not keep the decoded array alive
    b = a.copy()
    b[7, 1] = -0.0  # equal as floats, not as bytes: written as it came
    assert constant_rows(b) is b
    nan = np.full((5, 9), np.nan)
    assert constant_rows(nan).strides[0] == 0  # the same bits: one row
    # concatenation keeps one row only when every piece is that row
    assert concat_rows([c, c[:1], c[:3]]).strides[0] == 0
    assert concat_rows([c, c[:1], c[:3]]).shape == (54, 9)
    other = constant_rows(np.tile(2 * row, (4, 1)))
    mixed = concat_rows([c, other])
    assert mixed.strides[0] != 0
    assert_array_equal(mixed, np.concatenate([a, np.tile(2 * row, (4, 1))]))
    assert_array_equal(concat_rows([c, b]), np.concatenate([a, b]))
    # rows taken by mask, index array or slice stay one row
    mask = np.arange(50) % 3 == 0
    for sel in (mask, np.array([4, 2, 2, 9]), slice(3, 20)):
        t = take_rows(c, sel)
        assert t.strides[0] == 0
        assert_array_equal(t, a[sel])
    assert_array_equal(take_rows(b, mask), b[mask])


@pytest.mark.parametrize('fmt', ['mcap', 'sqlite3'])
def test_constant_covariances_streamed_as_one_row(tmp_path, rng, fmt):
    """A driver's constant covariance matrices are read as one broadcast row (a third of
    the memory of a decoded Imu message), the values those written; a matrix that changes
    in one message is read as it is, in every piece and in the whole read."""
    data = make_data(rng, n=1200)
    for key in ('ocov', 'gcov', 'acov'):
        data[key] = np.tile(data[key][0], (1200, 1))
    data['gcov'][700, 4] = 2.0  # one message differs: that chunk is read row by row
    bag = write_bag(tmp_path / 'bag', fmt, data, chunk_size=4096)
    full = read_bag(bag, ['/imu/data']).imu['/imu/data']
    assert full.orientation_covariance.strides[0] == 0
    assert full.angular_velocity_covariance.strides[0] != 0
    # read-only alike, constant or not (a write fails the same way on every bag)
    for cov in (full.orientation_covariance, full.angular_velocity_covariance):
        assert not cov.flags.writeable
        with pytest.raises(ValueError, match='read-only'):
            cov[0, 0] = 1.0
    assert np.array(full.angular_velocity_covariance).flags.writeable
    check_contents(read_bag(bag), data)
    pieces = list(iter_imu_chunks(bag, '/imu/data', chunk_size=300))
    for name, key in (('orientation_covariance', 'ocov'),
                      ('angular_velocity_covariance', 'gcov'),
                      ('linear_acceleration_covariance', 'acov')):
        assert_array_equal(np.concatenate([getattr(p, name) for p in pieces]), data[key])
    if fmt == 'mcap':  # decoded per chunk: the pieces away from the changed message are rows
        assert sum(p.linear_acceleration_covariance.strides[0] == 0 for p in pieces) == 4
        assert pieces[0].angular_velocity_covariance.strides[0] == 0
