"""Read the static IMU records of the R package ``imudata`` (``data/*.rda``) with numpy only.

The ``adis_16405_imu1.rda`` ... ``adis_16405_imu6.rda`` files of the R package imudata
(S. Guerrier, G. Bakalli, R. Molinari, J. Balamuta, A. Radi, W. Yang; data from the
Department of Geomatics Engineering, University of Calgary; licence CC BY-NC-SA 4.0,
https://github.com/SMAC-Group/imudata) are six static records of an Analog Devices ADIS16405
MEMS IMU, 1 000 000 samples at 100 Hz each (2.78 h), gyroscope in deg/s, accelerometer in
g. Their licence does not allow the project to carry them: the user downloads ``data/`` of
that repository and passes the directory (``benchmarks/diagnose_families.py --imudata DIR``).

``read_rda`` implements the part of R's XDR serialisation format (versions 2 and 3; "R
Internals", section 1.8) that such files use: pairlists, symbols, character, logical,
integer and real vectors, lists, attributes and references; xz, gzip or bzip2 compressed
or not. Anything else raises ``ValueError``.
"""

from __future__ import annotations

import bz2
import gzip
import lzma
import struct
from pathlib import Path

import numpy as np

ATTRIBUTION = ('imudata R package (Guerrier, Bakalli, Molinari, Balamuta, Radi, Yang), data '
               'from the Department of Geomatics Engineering, University of Calgary, '
               'CC BY-NC-SA 4.0')

_NIL, _GLOBALENV, _EMPTYENV, _BASEENV, _MISSING, _REF = 254, 253, 242, 241, 251, 255
_PAIRLIST_TYPES = (2, 6, 17)  # LISTSXP, LANGSXP, DOTSXP


class RVector:
    """An R vector: ``value`` (numpy array or list) and ``attributes`` (name -> value)."""

    def __init__(self, value, attributes: dict):
        self.value = value
        self.attributes = attributes


def _decompress(raw: bytes) -> bytes:
    if raw[:6] == b'\xfd7zXZ\x00':
        return lzma.decompress(raw)
    if raw[:2] == b'\x1f\x8b':
        return gzip.decompress(raw)
    if raw[:3] == b'BZh':
        return bz2.decompress(raw)
    return raw


def read_rda(path) -> dict:
    """name -> object of an ``.rda`` / ``.RData`` file (R's ``save`` format, XDR)."""
    raw = _decompress(Path(path).read_bytes())
    if raw[:5] not in (b'RDX2\n', b'RDX3\n') or raw[5:7] != b'X\n':
        raise ValueError(f'{path}: not an XDR R data file (header {raw[:7]!r})')
    pos = 7
    refs: list = []

    def i4() -> int:
        nonlocal pos
        v = struct.unpack_from('>i', raw, pos)[0]
        pos += 4
        return v

    version = i4()
    i4()  # writer's R version
    i4()  # minimal reader version
    if version == 3:
        n_enc = i4()  # native encoding name
        pos += n_enc

    def item():
        nonlocal pos
        flags = i4()
        kind = flags & 0xFF
        has_attr, has_tag = flags & (1 << 9), flags & (1 << 10)
        if kind in (_NIL, _GLOBALENV, _EMPTYENV, _BASEENV, _MISSING):
            return None
        if kind == _REF:
            idx = flags >> 8
            return refs[(idx or i4()) - 1]
        if kind == 1:  # SYMSXP: a CHARSXP follows; symbols enter the reference table
            sym = ('symbol', item())
            refs.append(sym)
            return sym
        if kind in _PAIRLIST_TYPES:
            out = []
            while True:
                if has_attr:
                    item()
                tag = item() if has_tag else None
                out.append((tag[1] if tag else None, item()))
                nxt = struct.unpack_from('>i', raw, pos)[0]
                if (nxt & 0xFF) not in _PAIRLIST_TYPES:
                    item()  # the terminating NILVALUE (or a dotted tail)
                    return out
                pos += 4
                has_attr, has_tag = nxt & (1 << 9), nxt & (1 << 10)
        if kind == 9:  # CHARSXP
            n = i4()
            if n == -1:
                return None
            s = raw[pos:pos + n].decode('utf-8', 'replace')
            pos += n
            return s
        if kind in (10, 13):  # logical, integer
            n = i4()
            value = np.frombuffer(raw, '>i4', n, pos).astype(np.int64)
            pos += 4 * n
        elif kind == 14:  # real
            n = i4()
            value = np.frombuffer(raw, '>f8', n, pos).astype(np.float64)
            pos += 8 * n
        elif kind in (16, 19, 20):  # character, list, expression
            value = [item() for _ in range(i4())]
        else:
            raise ValueError(f'{path}: R object type {kind} at byte {pos} is not supported')
        attrs = item() if has_attr else None
        return RVector(value, {k: v for k, v in (attrs or [])})

    top = item()
    if not isinstance(top, list):
        raise ValueError(f'{path}: expected a pairlist of saved objects')
    return {name: obj for name, obj in top}


def matrix(obj: RVector) -> tuple[np.ndarray, list[str], dict]:
    """(values (rows, cols), column names, other attributes) of an R numeric matrix."""
    rows, cols = (int(v) for v in obj.attributes['dim'].value)
    values = np.asarray(obj.value, dtype=np.float64).reshape(cols, rows).T
    names = []
    dimnames = obj.attributes.get('dimnames')
    if dimnames is not None and len(dimnames.value) == 2 and dimnames.value[1] is not None:
        names = list(dimnames.value[1].value)
    return values, names, obj.attributes


def load_adis16405(directory) -> dict:
    """record name -> {'gyro_dps': (N, 3), 'accel_g': (N, 3), 'rate_hz': float} for every
    ``adis_16405_imu*.rda`` in ``directory`` (sorted)."""
    out = {}
    for path in sorted(Path(directory).glob('adis_16405_imu*.rda')):
        objs = read_rda(path)
        name, obj = next(iter(objs.items()))
        values, names, attrs = matrix(obj)
        gyro = [names.index(f'Gyro. {a}') for a in 'XYZ']
        accel = [names.index(f'Accel. {a}') for a in 'XYZ']
        freq = attrs.get('freq')
        out[name] = {'gyro_dps': values[:, gyro], 'accel_g': values[:, accel],
                     'rate_hz': float(freq.value[0]) if freq is not None else 100.0}
    return out
