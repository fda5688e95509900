"""fileio: the one atomic writer and the one strict-JSON sanitiser."""

from __future__ import annotations

import json
import math
import os
import stat

import numpy as np
import pytest

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.fileio import (
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    to_json_safe,
    write_json,
)


def test_atomic_path_replaces_on_success_with_the_usual_mode(tmp_path):
    target = tmp_path / 'out.bin'
    target.write_bytes(b'old')
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.exists() and tmp != target
        tmp.write_bytes(b'new')
        assert target.read_bytes() == b'old'  # nothing under the final name until the end
    assert target.read_bytes() == b'new'
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ['out.bin']


def test_atomic_path_cleans_up_on_failure(tmp_path):
    target = tmp_path / 'out.txt'
    target.write_text('old')
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text('half')
        raise RuntimeError('boom')
    assert target.read_text() == 'old'
    assert [p.name for p in tmp_path.iterdir()] == ['out.txt']


def test_missing_directory_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match='report directory'):
        atomic_write_text(tmp_path / 'nope' / 'a.txt', 'x', what='report')
    with pytest.raises(ConfigError):
        atomic_write_bytes(tmp_path / 'nope' / 'a.bin', b'x')


def test_to_json_safe_and_write_json(tmp_path):
    obj = {'a': np.float64('nan'), 'b': [1.0, math.inf, np.int32(3)], 'c': np.arange(3.0),
           2: (np.bool_(True), np.float32(0.5)), 'd': {'e': -math.inf, 'f': 'text'}}
    safe = to_json_safe(obj)
    assert safe == {'a': None, 'b': [1.0, None, 3], 'c': [0.0, 1.0, 2.0],
                    '2': [True, 0.5], 'd': {'e': None, 'f': 'text'}}
    assert type(safe['b'][2]) is int and type(safe['2'][0]) is bool
    path = write_json(tmp_path / 'r.json', obj)
    text = path.read_text()
    assert 'NaN' not in text and 'Infinity' not in text and text.endswith('\n')
    assert json.loads(text) == safe


def test_to_plain_keeps_non_finite_for_yaml():
    from fog_drift_compensator.fileio import to_plain

    out = to_plain({'a': (np.float64(np.nan), np.int64(2)), 'b': np.array([1.5, np.inf])})
    assert math.isnan(out['a'][0]) and out['a'][1] == 2 and type(out['a'][1]) is int
    assert out['b'] == [1.5, math.inf] and type(out['b']) is list
