"""Verbatim chunk copy (io.chunkcopy, McapWriter.copy_chunks, replay's input copies): the
copied messages are the input's byte for byte, the file reads in rosbags and in the mcap
package, and the copy is refused where it would carry what it must not."""

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer
from numpy.testing import assert_array_equal
from rosbags.highlevel import AnyReader

from fog_drift_compensator.errors import BagWriteError
from fog_drift_compensator.io.chunkcopy import chunk_copy_plan
from fog_drift_compensator.io.reader import read_bag
from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays
from fog_drift_compensator.io.writer import McapWriter, msgdef
from fog_drift_compensator.replay import replay_bag

IMU, TEMP = 'sensor_msgs/msg/Imu', 'sensor_msgs/msg/Temperature'
TF = 'geometry_msgs/msg/Vector3Stamped'
T0 = 1_767_225_600 * 10**9


def _arrays(rng, n=3000, rate_hz=200.0):
    st = T0 + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    imu = ImuArrays(st, q, 1e-4 * rng.normal(size=(n, 3)),
                    np.array([0.0, 0.0, 9.81]) + 1e-2 * rng.normal(size=(n, 3)),
                    angular_velocity_covariance=np.tile(np.eye(3).ravel() * 1e-8, (n, 1)),
                    frame_id='imu')
    temp = ScalarArrays(st[::20] - 1, 30.0 + 0.01 * np.arange(len(st[::20])), frame_id='imu')
    return imu, temp


def _payloads(path):
    """{topic: [(log_time, publish_time, sequence, data)]} as stored, via the mcap package."""
    out = {}
    with open(path, 'rb') as f:
        for _schema, ch, msg in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(ch.topic, []).append((msg.log_time, msg.publish_time, msg.sequence,
                                                 bytes(msg.data)))
    return out


def _foreign_bag(path, rng, *, with_other: bool, compression=CompressionType.ZSTD,
                 index_types=IndexType.ALL):
    """An MCAP written by the mcap package (as a recorder would): the Imu and temperature
    messages interleaved in arrival order in shared chunks, optionally with a third topic."""
    imu, temp = _arrays(rng)
    ours = path.with_name('ours.mcap')
    with McapWriter(ours) as w:
        w.write_imu('/imu/data_raw', imu)
        w.write_temperature('/imu/temperature', temp)
        if with_other:
            w.write_vector3('/other', Vector3Arrays(imu.stamp_ns[::7], rng.normal(size=(
                len(imu.stamp_ns[::7]), 3)), frame_id='base'))
    src = _payloads(ours)
    with open(path, 'wb') as f:
        w = Writer(f, chunk_size=64 * 1024, compression=compression, index_types=index_types)
        w.start(profile='ros2', library='test')
        cids = {}
        for topic, typ in (('/imu/data_raw', IMU), ('/imu/temperature', TEMP), ('/other', TF)):
            if topic in src:
                sid = w.register_schema(name=typ, encoding='ros2msg',
                                        data=msgdef(typ).encode())
                cids[topic] = w.register_channel(topic=topic, message_encoding='cdr',
                                                 schema_id=sid)
        allmsgs = sorted((lt, topic, pt, seq, data) for topic, rows in src.items()
                         for lt, pt, seq, data in rows)
        for lt, topic, pt, seq, data in allmsgs:
            w.add_message(channel_id=cids[topic], log_time=lt, data=data, publish_time=pt,
                          sequence=seq)
        w.finish()
    return imu, temp


def test_copy_keeps_every_message_record(tmp_path, rng):
    """Interleaved Imu + temperature chunks of a foreign writer: copied byte for byte (log
    time, publish time, sequence, payload), with the writer's own topic after them; rosbags
    and the mcap package read the result and its statistics count every message."""
    bag = tmp_path / 'in.mcap'
    imu, _ = _foreign_bag(bag, rng, with_other=False)
    plan = chunk_copy_plan(bag, ['/imu/data_raw', '/imu/temperature'], 'lz4')
    assert plan is not None and len(plan.chunks) > 3
    out = tmp_path / 'out.mcap'
    with McapWriter(out, compression='lz4') as w:
        w.copy_chunks(plan)
        w.write_vector3('/imu/drift', Vector3Arrays(imu.stamp_ns, np.zeros((len(imu), 3)),
                                                   frame_id='imu'))
    src, got = _payloads(bag), _payloads(out)
    assert got['/imu/data_raw'] == src['/imu/data_raw']
    assert got['/imu/temperature'] == src['/imu/temperature']
    assert len(got['/imu/drift']) == len(imu)
    with open(out, 'rb') as f:
        summary = make_reader(f).get_summary()
    by_topic = {c.topic: c.id for c in summary.channels.values()}
    assert len(set(by_topic.values())) == 3  # the new channel did not take a copied id
    counts = summary.statistics.channel_message_counts
    assert counts[by_topic['/imu/data_raw']] == len(imu)
    assert summary.statistics.message_count == sum(len(v) for v in src.values()) + len(imu)
    with AnyReader([Path(out)]) as reader:
        n = {c.topic: 0 for c in reader.connections}
        for conn, _t, raw in reader.messages():
            n[conn.topic] += 1
            if conn.topic == '/imu/data_raw' and n[conn.topic] == 1:
                msg = reader.deserialize(raw, conn.msgtype)
                assert msg.angular_velocity.x == imu.angular_velocity[0, 0]
    assert n == {'/imu/data_raw': len(imu), '/imu/temperature': len(src['/imu/temperature']),
                 '/imu/drift': len(imu)}
    b = read_bag(out)  # the package's own fast reader
    assert_array_equal(b.imu['/imu/data_raw'].angular_velocity, imu.angular_velocity)


def test_copy_refused_where_it_would_carry_too_much(tmp_path, rng):
    """A chunk shared with a topic that is not copied, a topic absent from the bag, and
    compressed chunks when the output is to be uncompressed: no plan (re-encode instead)."""
    mixed = tmp_path / 'mixed.mcap'
    _foreign_bag(mixed, rng, with_other=True)
    assert chunk_copy_plan(mixed, ['/imu/data_raw', '/imu/temperature'], 'lz4') is None
    # the third topic copied too: the chunks hold only copied channels
    assert chunk_copy_plan(mixed, ['/imu/data_raw', '/imu/temperature', '/other'],
                           'lz4') is not None
    plain = tmp_path / 'plain.mcap'
    _foreign_bag(plain, rng, with_other=False)
    assert chunk_copy_plan(plain, ['/nope'], 'lz4') is None
    assert chunk_copy_plan(plain, ['/imu/data_raw'], 'lz4') is None  # shares the chunks
    assert chunk_copy_plan(plain, ['/imu/data_raw', '/imu/temperature'], 'none') is None
    no_mi = tmp_path / 'no_message_index.mcap'  # chunk indexes without message indexes
    _foreign_bag(no_mi, rng, with_other=False, index_types=IndexType.CHUNK)
    assert chunk_copy_plan(no_mi, ['/imu/data_raw', '/imu/temperature'], 'lz4') is None
    replay_bag(no_mi, tmp_path / 'no_mi_out.mcap', chunk_size=700)  # re-encoded instead
    assert len(read_bag(tmp_path / 'no_mi_out.mcap').imu['/imu/data_raw']) == 3000
    raw = tmp_path / 'raw.mcap'
    _foreign_bag(raw, rng, with_other=False, compression=CompressionType.NONE)
    assert chunk_copy_plan(raw, ['/imu/data_raw', '/imu/temperature'], 'none') is not None
    # uncompressed chunks are not copied into a compressed output: re-encoded, compressed
    for compression in ('lz4', 'zstd'):
        assert chunk_copy_plan(raw, ['/imu/data_raw', '/imu/temperature'], compression) is None
        out = tmp_path / f'raw_{compression}.mcap'
        replay_bag(raw, out, chunk_size=700, compression=compression)
        with open(out, 'rb') as f:
            kinds = {ci.compression for ci in make_reader(f).get_summary().chunk_indexes}
        assert kinds == {compression}
        assert len(read_bag(out).imu['/imu/data_raw']) == 3000


def test_copy_after_own_channels_refused_on_an_id_clash(tmp_path, rng):
    bag = tmp_path / 'in.mcap'
    imu, _ = _foreign_bag(bag, rng, with_other=False)
    plan = chunk_copy_plan(bag, ['/imu/data_raw', '/imu/temperature'], 'lz4')
    assert plan is not None
    w = McapWriter(tmp_path / 'out.mcap')
    try:
        w.write_imu('/a', imu)  # takes channel id 0, as the input's first channel
        w.write_imu('/b', imu)
        with pytest.raises(BagWriteError, match='already written'):
            w.copy_chunks(plan)
    finally:
        w.abort()
    assert not (tmp_path / 'out.mcap').exists()


@pytest.mark.parametrize('compression', ['lz4', 'none'])
def test_replay_copy_equals_the_reencoded_copy(tmp_path, rng, monkeypatch, compression):
    """Replay with the verbatim copy and with the copy re-encoded (plan forced off): the
    same input messages and the same outputs; with --compression none a zstd input is
    re-encoded, so no compressed chunk is written."""
    import fog_drift_compensator.io.chunkcopy as cc

    bag = tmp_path / 'in.mcap'
    imu, temp = _foreign_bag(bag, rng, with_other=False)
    fast = tmp_path / 'fast.mcap'
    replay_bag(bag, fast, chunk_size=700, compression=compression)
    monkeypatch.setattr(cc, 'chunk_copy_plan', lambda *a, **k: None)
    slow = tmp_path / 'slow.mcap'
    replay_bag(bag, slow, chunk_size=700, compression=compression)
    a, b = read_bag(fast), read_bag(slow)
    assert set(a.topics) == set(b.topics)
    for topic in ('/imu/data_raw', '/imu/data_corrected'):
        for field in ('stamp_ns', 'angular_velocity', 'linear_acceleration',
                      'angular_velocity_covariance'):
            assert_array_equal(getattr(a.imu[topic], field), getattr(b.imu[topic], field))
    assert_array_equal(a.vector3['/imu/drift'].xyz, b.vector3['/imu/drift'].xyz)
    assert_array_equal(a.temperature['/imu/temperature'].value, temp.value)
    with open(fast, 'rb') as f:
        kinds = {ci.compression for ci in make_reader(f).get_summary().chunk_indexes}
    assert kinds == ({''} if compression == 'none' else {'lz4', 'zstd'})


def test_rosbag2_directory_of_one_mcap_is_copied(tmp_path, rng):
    """A rosbag2 directory written by rosbags (one MCAP file, Imu + temperature in shared
    chunks): replay copies its chunks, and the copied messages are the recorded ones."""
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Bag2Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    bag = tmp_path / 'bag2'
    with Bag2Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        ci = w.add_connection('/imu/data_raw', IMU, typestore=ts)
        ct = w.add_connection('/imu/temperature', TEMP, typestore=ts)
        for k in range(2000):
            ns = T0 + k * 5_000_000
            head = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
                sec=ns // 10**9, nanosec=ns % 10**9), frame_id='imu')
            w_ = rng.normal(0.0, 1e-4, 3)
            msg = T[IMU](head, T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
                         np.zeros(9), T['geometry_msgs/msg/Vector3'](x=w_[0], y=w_[1], z=w_[2]),
                         np.zeros(9), T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=9.81),
                         np.zeros(9))
            w.write(ci, ns, ts.serialize_cdr(msg, IMU))
            if k % 20 == 0:
                w.write(ct, ns + 1, ts.serialize_cdr(T[TEMP](head, 25.0, 0.0), TEMP))
    (mcap_file,) = bag.glob('*.mcap')
    # rosbags writes uncompressed chunks: copied into an uncompressed output, re-encoded
    # (lz4-compressed, the same payloads) into the default one
    assert chunk_copy_plan(bag, ['/imu/data_raw', '/imu/temperature'], 'none') is not None
    assert chunk_copy_plan(bag, ['/imu/data_raw', '/imu/temperature'], 'lz4') is None
    src = _payloads(mcap_file)
    out = tmp_path / 'out.mcap'
    replay_bag(bag, out, chunk_size=500, compression='none')
    got = _payloads(out)
    assert got['/imu/data_raw'] == src['/imu/data_raw']
    assert got['/imu/temperature'] == src['/imu/temperature']
    assert len(got['/imu/data_corrected']) == 2000
    lz4 = tmp_path / 'out_lz4.mcap'
    replay_bag(bag, lz4, chunk_size=500)
    a, b = read_bag(bag), read_bag(lz4)
    for field in ('stamp_ns', 'log_time_ns', 'angular_velocity', 'linear_acceleration'):
        assert_array_equal(getattr(b.imu['/imu/data_raw'], field),
                           getattr(a.imu['/imu/data_raw'], field))
    assert_array_equal(b.temperature['/imu/temperature'].log_time_ns,
                       a.temperature['/imu/temperature'].log_time_ns)
    assert_array_equal(b.imu['/imu/data_corrected'].stamp_ns, a.imu['/imu/data_raw'].stamp_ns)
