"""config/foxglove/fog_drift_compensator.json: a valid Foxglove layout whose every topic and
field path exists in what it is opened on.

A bag is replayed with ``replay_bag``; each message path of the layout (``/topic.field[i].sub``
with FoxQL ``.@`` functions) is resolved against the ROS 2 schema (``ros2msg`` text) of its
topic in the replay output MCAP, read with the ``mcap`` package, and the topic must carry
messages. The raw rate and the temperature are the input bag's topics, copied into the replay
output; ``/diagnostics`` is the live node's, and replay writes the same status per chunk, so
the replay output alone opens the whole layout.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / 'config' / 'foxglove' / 'fog_drift_compensator.json'
BAG = REPO / 'bags' / 'sim_static.mcap'
#: topics the layout reads from the input bag, and from the live node only
INPUT_TOPICS = {'/imu/data_raw', '/imu/temperature'}
NODE_ONLY_TOPICS = {'/diagnostics'}
PANEL_TYPES = {'Plot', 'DiagnosticSummary', 'DiagnosticStatusPanel'}
_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
               'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
_NUMERIC = _PRIMITIVES - {'string', 'wstring'}


def _layout() -> dict:
    return json.loads(LAYOUT.read_text())


def _leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) >= {'first', 'second', 'direction'}, node
    assert node['direction'] in ('row', 'column')
    return _leaves(node['first']) + _leaves(node['second'])


def references(layout: dict) -> list[tuple[str, str]]:
    """(panel id, message path or bare topic) of every panel."""
    refs = []
    for pid, cfg in layout['configById'].items():
        kind = pid.split('!')[0]
        if kind == 'Plot':
            refs += [(pid, p['value']) for p in cfg['paths']]
        else:
            refs.append((pid, cfg['topicToRender']))
    return refs


def _schemas(path: Path) -> dict[str, tuple[str, dict, int]]:
    """topic -> (type, {type: [(field type, name)]}, message count) of an MCAP file."""
    from mcap.reader import make_reader

    with path.open('rb') as f:
        summary = make_reader(f).get_summary()
    out = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas[ch.schema_id]
        assert schema.encoding == 'ros2msg'
        defs: dict[str, list] = {}
        current = schema.name.replace('/msg/', '/')
        for line in schema.data.decode().splitlines():
            line = line.split('#')[0].strip()
            if not line or line.startswith('==='):
                continue
            if line.startswith('MSG: '):
                current = line[5:].strip().replace('/msg/', '/')
                continue
            ftype, name = line.split()[:2]
            defs.setdefault(current, []).append((ftype, name))
        out[ch.topic] = (schema.name.replace('/msg/', '/'), defs,
                         summary.statistics.channel_message_counts.get(cid, 0))
    return out


def resolve(path: str, schemas: dict) -> str:
    """The primitive type a Foxglove message path reaches; AssertionError when it does not."""
    topic, _, rest = path.partition('.')
    assert topic in schemas, f'{path}: topic {topic} not in the file ({sorted(schemas)})'
    msgtype, defs, count = schemas[topic]
    assert count > 0, f'{topic}: no messages'
    fields = [f for f in rest.split('.') if f and not f.startswith('@')] if rest else []
    mods = [f for f in rest.split('.') if f.startswith('@')] if rest else []
    cur = msgtype
    for f in fields:
        m = re.fullmatch(r'(\w+)(?:\[(\d+)\])?', f)
        assert m, f'{path}: cannot parse {f!r}'
        name, index = m.group(1), m.group(2)
        assert cur in defs, f'{path}: {cur} is not a message type'
        match = [t for t, n in defs[cur] if n == name]
        assert match, f'{path}: {cur} has no field {name!r} ({[n for _, n in defs[cur]]})'
        ftype = match[0]
        arr = re.fullmatch(r'(.+?)\[(\d*)\]', ftype)
        if index is not None:
            assert arr, f'{path}: {name} is not an array'
            size = arr.group(2)
            assert not size or int(index) < int(size), f'{path}: index {index} >= {size}'
            ftype = arr.group(1)
        else:
            assert not arr, f'{path}: {name} is an array; index it'
        cur = ftype if ftype in _PRIMITIVES else (
            ftype if '/' in ftype else f'{cur.split("/")[0]}/{ftype}')
    if mods:  # FoxQL math functions need a number
        assert cur in _NUMERIC, f'{path}: {mods} applied to {cur}'
    return cur


@pytest.fixture(scope='module')
def replayed(tmp_path_factory):
    from fog_drift_compensator.replay import replay_bag

    out = tmp_path_factory.mktemp('foxglove') / 'replay.mcap'
    replay_bag(BAG, out)
    return out


def test_layout_is_a_foxglove_layout():
    doc = _layout()
    assert set(doc) >= {'configById', 'layout', 'globalVariables', 'userNodes',
                        'playbackConfig'}
    leaves = _leaves(doc['layout'])
    assert sorted(leaves) == sorted(doc['configById'])
    assert {pid.split('!')[0] for pid in leaves} == PANEL_TYPES
    refs = references(doc)
    paths = [r for _, r in refs]
    for axis in 'xyz':  # raw vs corrected per axis, the drift with +-sigma
        assert f'/imu/data_raw.angular_velocity.{axis}.@degrees.@mul(3600)' in paths
        assert f'/imu/data_corrected.angular_velocity.{axis}.@degrees.@mul(3600)' in paths
        assert f'/imu/drift.vector.{axis}.@degrees.@mul(3600)' in paths
    assert sum('angular_velocity_covariance' in p for p in paths) == 6
    assert '/imu/temperature.temperature' in paths and '/diagnostics' in paths
    for pid, cfg in doc['configById'].items():
        if pid.startswith('Plot!'):
            assert all(p['enabled'] and p['timestampMethod'] == 'headerStamp'
                       for p in cfg['paths'])


def test_every_path_exists_in_the_replay_output_or_the_input_bag(replayed):
    out = _schemas(replayed)
    inp = _schemas(BAG)
    seen = set()
    for pid, ref in references(_layout()):
        topic = ref.split('.')[0]
        seen.add(topic)
        if topic in INPUT_TOPICS:  # in the input bag, and copied into the replay output
            assert resolve(ref, inp) in _NUMERIC, (pid, ref)
        if topic not in NODE_ONLY_TOPICS:
            assert resolve(ref, out) in _NUMERIC, (pid, ref)
    assert seen == set(out)  # every topic of the output is shown, and nothing else
    # the sigma paths: sqrt of the output covariance = the drift std (input covariance 0)
    from fog_drift_compensator.io.reader import read_bag

    imu = read_bag(replayed).imu['/imu/data_corrected']
    cov = imu.angular_velocity_covariance[:, [0, 4, 8]]
    assert np.all(np.isfinite(cov)) and np.all(cov >= 0) and np.any(cov > 0)


def test_every_path_exists_in_the_replay_output_alone(replayed):
    """replay_bag copies the raw Imu and the temperature into its output and writes a
    /diagnostics status per chunk: Foxglove opens the output by itself."""
    out = _schemas(replayed)
    for _, ref in references(_layout()):
        resolve(ref, out)
    assert out['/imu/data_raw'][2] == out['/imu/data_corrected'][2]  # every sample, no loss
    assert out['/diagnostics'][0] == 'diagnostic_msgs/DiagnosticArray'


def test_replay_diagnostics_carry_the_node_status(replayed):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with replayed.open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        msgs = [m for *_, m in reader.iter_decoded_messages(topics=['/diagnostics'])]
    assert msgs
    st = msgs[-1].status[0]
    keys = {kv.key: kv.value for kv in st.values}
    assert st.name == 'fog_drift_compensator: drift compensation'
    assert keys['gyro_axes'] == 'x,y,z' and keys['state'] in ('training', 'predicting')
    assert int(keys['samples_published']) == _schemas(replayed)['/imu/data_corrected'][2]


def test_resolver_rejects_wrong_paths(replayed):
    out = _schemas(replayed)
    for bad in ('/imu/drift.vector.w', '/imu/nope.vector.x', '/imu/drift.vector',
                '/imu/data_corrected.angular_velocity_covariance[9]',
                '/imu/data_corrected.angular_velocity_covariance',
                '/imu/data_corrected.header.frame_id.@sqrt'):
        with pytest.raises(AssertionError):
            assert resolve(bad, out) in _NUMERIC
