"""``io.columns.read_rate_columns`` gives exactly ``read_bag``'s stamps, rates and
accelerations on every path (MCAP columns, general fallback, vector types)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from rosbags.typesys import Stores, get_typestore

from fog_drift_compensator.errors import BagReadError
from fog_drift_compensator.io import columns
from fog_drift_compensator.io.reader import read_bag
from fog_drift_compensator.io.types import ImuArrays
from fog_drift_compensator.io.writer import McapWriter
from test_reader import FORMATS, make_data, messages, write_bag


def _check(bag, topic='/imu/data'):
    ref = read_bag(bag, [topic]).imu[topic]
    got = columns.read_rate_columns(bag, topic, accel=True)
    assert got.rate.shape == (3, len(ref)) and got.rate.flags.c_contiguous
    assert_array_equal(got.stamp_ns, ref.stamp_ns)
    assert_array_equal(got.rate.T, ref.angular_velocity)
    assert_array_equal(got.accel.T, ref.linear_acceleration)
    assert columns.read_rate_columns(bag, topic).accel is None
    return got


@pytest.mark.parametrize('fmt', FORMATS)
def test_every_format_equals_read_bag(tmp_path, rng, fmt):
    store = 'noetic' if fmt == 'ros1' else 'jazzy'
    _check(write_bag(tmp_path / 'bag', fmt, make_data(rng), store=store))


def test_mcap_column_path_taken_and_exact(tmp_path, rng, monkeypatch):
    """A bag of the project writer (one channel, ordered chunks) takes the column path and
    never the general one, with several chunks and a short last one."""
    n = 50_000
    st = 1_700_000_000_000_000_000 + 1_000_000 * np.arange(n, dtype=np.int64)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    bag = tmp_path / 'w.mcap'
    with McapWriter(bag, chunk_size=1 << 18) as w:
        w.write_imu('/imu/data', ImuArrays(st, q, rng.normal(size=(n, 3)),
                                           rng.normal(size=(n, 3)), None, None, None, 'imu'))

    def general(*a, **k):
        raise AssertionError('general path used')

    monkeypatch.setattr(columns, '_general_columns', general)
    got = _check(bag)
    assert len(got) == n


def test_out_of_order_falls_back_and_sorts(tmp_path, rng, monkeypatch):
    data = make_data(rng, n=400)
    ts = get_typestore(Stores.ROS2_JAZZY)
    msgs = [m for m in messages(ts, data) if m[0] == '/imu/data']
    shuffled = [msgs[i] for i in rng.permutation(len(msgs))]
    bag = write_bag(tmp_path / 'bag', 'mcap', data, msgs=shuffled, chunk_size=2048)
    calls = []
    orig = columns._general_columns
    monkeypatch.setattr(columns, '_general_columns',
                        lambda *a, **k: calls.append(1) or orig(*a, **k))
    got = _check(bag)
    assert calls
    assert_array_equal(got.rate.T, data['gyro'])


def test_mixed_frame_ids_decoded_like_read_bag(tmp_path, rng):
    """Payloads of several sizes in one chunk: the chunk goes through the full decoder."""
    frames = [('imu' if i % 3 else 'imu_link_long') for i in range(300)]
    _check(write_bag(tmp_path / 'bag', 'mcap', make_data(rng, n=300, frame_ids=frames)))


def test_vector_topics_and_errors(tmp_path, rng):
    data = make_data(rng)
    bag = write_bag(tmp_path / 'bag', 'mcap', data)
    got = columns.read_rate_columns(bag, '/truth/angular_velocity')
    ref = read_bag(bag, ['/truth/angular_velocity']).vector3['/truth/angular_velocity']
    assert_array_equal(got.rate.T, ref.xyz)
    assert got.accel is None and got.kind == 'vector3'
    with pytest.raises(BagReadError, match='carries no angular rate'):
        columns.read_rate_columns(bag, '/imu/temperature')
    with pytest.raises(BagReadError, match='not found'):
        columns.read_rate_columns(bag, '/nope')
    with pytest.raises(BagReadError):
        columns.read_rate_columns(tmp_path / 'missing.mcap', '/imu/data')
