"""benchmarks/imudata_reader.py: R's XDR .rda format read with numpy (files written here)."""

from __future__ import annotations

import gzip
import importlib.util
import lzma
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / 'benchmarks' / 'imudata_reader.py'
_spec = importlib.util.spec_from_file_location('imudata_reader', _PATH)
reader = importlib.util.module_from_spec(_spec)
sys.modules['imudata_reader'] = reader
_spec.loader.exec_module(reader)


class _Xdr:
    """A minimal writer of R's serialisation format version 3 (what ``save`` writes)."""

    def __init__(self):
        self.out = bytearray(b'RDX3\nX\n')
        self.i4(3)
        self.i4(0x040201)
        self.i4(0x030500)
        self.i4(5)
        self.out += b'UTF-8'
        self.syms: list[str] = []

    def i4(self, v):
        self.out += struct.pack('>i', v)

    def chars(self, s):
        b = s.encode()
        self.i4(0x00040009)
        self.i4(len(b))
        self.out += b

    def sym(self, name):
        if name in self.syms:  # a repeated symbol is a reference into the table
            self.i4(((self.syms.index(name) + 1) << 8) | 255)
            return
        self.syms.append(name)
        self.i4(1)
        self.chars(name)

    def nil(self):
        self.i4(254)

    def strs(self, values, attrs=None):
        self.i4(16 | (1 << 9 if attrs else 0))
        self.i4(len(values))
        for v in values:
            self.chars(v)
        self.attrs(attrs)

    def ints(self, values, attrs=None):
        self.i4(13 | (1 << 9 if attrs else 0))
        self.i4(len(values))
        self.out += np.asarray(values, '>i4').tobytes()
        self.attrs(attrs)

    def reals(self, values, attrs=None):
        self.i4(14 | (1 << 9 if attrs else 0) | (1 << 8 if attrs and 'class' in attrs else 0))
        self.i4(len(values))
        self.out += np.asarray(values, '>f8').tobytes()
        self.attrs(attrs)

    def vec(self, items):
        self.i4(19)
        self.i4(len(items))
        for it in items:
            it()

    def attrs(self, attrs):
        if attrs:
            self.pairlist(list(attrs.items()))

    def pairlist(self, items):
        for name, write in items:
            self.i4(2 | (1 << 10))
            self.sym(name)
            write()
        self.nil()


def _rda(path, name, m, freq, compress):
    w = _Xdr()
    cols = ['Gyro. X', 'Gyro. Y', 'Gyro. Z', 'Accel. X', 'Accel. Y', 'Accel. Z']
    attrs = {
        'dim': lambda: w.ints([m.shape[0], m.shape[1]]),
        'dimnames': lambda: w.vec([w.nil, lambda: w.strs(cols)]),
        'freq': lambda: w.reals([freq]),
        'class': lambda: w.strs(['imu', 'matrix']),
    }
    w.pairlist([(name, lambda: w.reals(m.T.reshape(-1), attrs))])
    path.write_bytes(compress(bytes(w.out)))


@pytest.mark.parametrize('compress', [lzma.compress, gzip.compress, lambda b: b])
def test_reads_an_imu_matrix_with_attributes(tmp_path, rng, compress):
    m = rng.standard_normal((500, 6))
    _rda(tmp_path / 'adis_16405_imu1.rda', 'adis_16405_imu1', m, 100.0, compress)
    _rda(tmp_path / 'adis_16405_imu2.rda', 'adis_16405_imu2', m[::-1] * 2, 50.0, compress)
    recs = reader.load_adis16405(tmp_path)
    assert list(recs) == ['adis_16405_imu1', 'adis_16405_imu2']
    np.testing.assert_array_equal(recs['adis_16405_imu1']['gyro_dps'], m[:, :3])
    np.testing.assert_array_equal(recs['adis_16405_imu1']['accel_g'], m[:, 3:])
    np.testing.assert_array_equal(recs['adis_16405_imu2']['gyro_dps'], m[::-1, :3] * 2)
    assert recs['adis_16405_imu1']['rate_hz'] == 100.0
    assert recs['adis_16405_imu2']['rate_hz'] == 50.0


def test_rejects_what_it_cannot_read(tmp_path):
    (tmp_path / 'x.rda').write_bytes(lzma.compress(b'RDA3\nsomething else'))
    with pytest.raises(ValueError, match='not an XDR R data file'):
        reader.read_rda(tmp_path / 'x.rda')
    w = _Xdr()
    w.pairlist([('f', lambda: (w.i4(3), w.nil(), w.nil(), w.nil()))])  # a closure
    (tmp_path / 'y.rda').write_bytes(bytes(w.out))
    with pytest.raises(ValueError, match='type 3'):
        reader.read_rda(tmp_path / 'y.rda')
