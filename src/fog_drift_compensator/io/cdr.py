"""CDR layouts: the byte layout of the supported messages, shared by reader, writer and node.

ROS 2 CDR (XCDR1, OMG DDS-XTypes 1.3 section 7.4.3.5) aligns a primitive of size s to a
multiple of s *relative to the payload start*, i.e. after the 4-byte encapsulation header;
ROS 1 serialisation packs fields without alignment.

- Per message (the node's raw subscription, ``ros/node.py``): :func:`imu_cdr_offset`,
  :func:`imu_cdr_unpack`, :func:`imu_cdr_frame_id`, :func:`imu_cdr_with_rate`,
  :func:`vector3_stamped_cdr` read and patch one serialised ``sensor_msgs/Imu`` in place.
- Vectorised (the bag reader): ``_cdr_layout`` derives the structured dtype of a group of
  payloads of one size from the field tokens of ``io.msgtypes``; ``_decode_cdr`` decodes N
  payloads at once, falling back to the rosbags typestore for odd ones.

The writer's fixed layout (``io.writer.cdr_fixed_dtype``) follows the same alignment rule.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fog_drift_compensator.io.msgtypes import _F8_COUNTS, _GETTERS, _SPECS

__all__ = [
    'CDR_LE',
    'IMU_A',
    'IMU_ACOV',
    'IMU_DOUBLES',
    'IMU_Q',
    'IMU_QCOV',
    'IMU_W',
    'IMU_WCOV',
    'imu_cdr_frame_id',
    'imu_cdr_offset',
    'imu_cdr_unpack',
    'imu_cdr_with_rate',
    'cdr_with_stamp',
    'diagnostic_array_cdr',
    'vector3_stamped_cdr',
]

# ---------------------------------------------------------------- serialised (CDR) Imu
# The node subscribes raw: building rclpy message objects (Imu = Header + Quaternion +
# 2 Vector3 + 3 numpy covariances) and serialising two outputs costs more per sample than
# the rest of the node. ROS 2 CDR (XCDR1, little endian, encapsulation 00 01 00 00) aligns a
# primitive of size s to a multiple of s relative to the payload start (after the 4-byte
# encapsulation header). sensor_msgs/Imu is header.stamp (int32 sec, uint32 nanosec),
# header.frame_id (uint32 length incl. NUL, bytes), then 37 float64 from the next multiple
# of 8: orientation (4), orientation_covariance (9), angular_velocity (3),
# angular_velocity_covariance (9), linear_acceleration (3), linear_acceleration_covariance
# (9). Anything else (big endian, XCDR2) goes through rclpy's deserialiser instead.
CDR_LE = b'\x00\x01\x00\x00'
IMU_DOUBLES = 37
IMU_Q, IMU_QCOV, IMU_W, IMU_WCOV, IMU_A, IMU_ACOV = 0, 4, 13, 16, 25, 28
_HEAD = struct.Struct('<iII')
_STAMP = struct.Struct('<iI')
_IMU = struct.Struct('<37d')
_D3 = struct.Struct('<3d')
_D12 = struct.Struct('<12d')
_PAD = bytes(8)


def imu_cdr_offset(raw: bytes) -> int:
    """Byte offset of the 37 float64 of a little-endian CDR Imu; -1 if not that layout."""
    if raw[:4] != CDR_LE or len(raw) < 16:
        return -1
    n = _HEAD.unpack_from(raw, 4)[2]
    off = 12 + n
    off += -off % 8
    end = 4 + off + 8 * IMU_DOUBLES
    return 4 + off if end <= len(raw) and end + 8 > len(raw) else -1


def imu_cdr_frame_id(raw: bytes) -> str:
    """header.frame_id of a little-endian CDR Imu (or any stamped message)."""
    n = _HEAD.unpack_from(raw, 4)[2]
    return raw[16 : 16 + max(n - 1, 0)].decode('utf-8', 'replace')


def imu_cdr_unpack(raw: bytes, off: int) -> tuple[int, int, tuple]:
    """(sec, nanosec, 37 doubles) of a CDR Imu whose doubles start at ``off``."""
    sec, nsec, _n = _HEAD.unpack_from(raw, 4)
    return sec, nsec, _IMU.unpack_from(raw, off)


def imu_cdr_with_rate(raw: bytes, off: int, rate, cov) -> bytes:
    """Copy of a CDR Imu with angular_velocity and its covariance replaced (no re-encoding)."""
    w = off + 8 * IMU_W
    return raw[:w] + _D12.pack(rate[0], rate[1], rate[2], *cov) + raw[w + 96 :]


def cdr_with_stamp(raw: bytes, ns: int) -> bytes:
    """Copy of a little-endian CDR stamped message (the header first) with header.stamp =
    ``ns`` (int ns since the epoch of its clock)."""
    return raw[:4] + _STAMP.pack(ns // 1_000_000_000, ns % 1_000_000_000) + raw[12:]


def vector3_stamped_cdr(raw_imu: bytes, off: int, x: float, y: float, z: float) -> bytes:
    """CDR geometry_msgs/Vector3Stamped with the header of a CDR Imu (same layout rule).

    The alignment padding after the frame id is written as zeros (the input's padding bytes
    are whatever its serialiser left there).
    """
    end = 16 + _HEAD.unpack_from(raw_imu, 4)[2]
    return raw_imu[:end] + _PAD[: off - end] + _D3.pack(x, y, z)


def diagnostic_array_cdr(sec: int, nanosec: int, frame_id: str,
                         statuses: list[tuple[int, str, str, str, list[tuple[str, str]]]]
                         ) -> bytes:
    """CDR diagnostic_msgs/DiagnosticArray (little endian, the rule above) without the
    rosbags typestore: header (sec, nanosec, frame_id), then each status as (level, name,
    message, hardware_id, [(key, value), ...]). Strings are UTF-8, length-prefixed (uint32
    incl. the NUL), a uint32 aligned to 4; ``level`` is one byte. Equal byte for byte to
    rosbags' ``serialize_cdr`` (tests/test_writer.py)."""
    out = bytearray(CDR_LE)

    def u32(v: int) -> None:
        out.extend(bytes(-(len(out) - 4) % 4))
        out.extend(struct.pack('<I', v))

    def string(text: str) -> None:
        b = text.encode('utf-8')
        u32(len(b) + 1)
        out.extend(b)
        out.append(0)

    out.extend(struct.pack('<iI', sec, nanosec))
    string(frame_id)
    u32(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        out.append(level & 0xFF)
        string(name)
        string(message)
        string(hardware_id)
        u32(len(values))
        for key, value in values:
            string(key)
            string(value)
    return bytes(out)


# ---------------------------------------------------------------- vectorised decoding (reader)
_CDR_LE = 0x0001  # encapsulation (representation) id, big-endian on the wire: 00 01


@dataclass(frozen=True)
class _Layout:
    size: int  # payload size (bytes, incl. the 4-byte encapsulation header) of this group
    dtype: np.dtype
    strlens: tuple[tuple[str, int], ...]  # (field name of a string length, expected value)
    frame_range: tuple[int, int]  # frame_id bytes (without NUL) relative to payload start


def _cdr_layout(
    buf: np.ndarray, off: int, size: int, key: str, ros1: bool = False
) -> _Layout | None:
    """Layout of the payload at ``buf[off:off+size]`` (None if it does not parse).

    ROS 2 CDR: offsets follow the XCDR1 rule, a primitive of size s starts at a multiple of
    s counted from the first byte after the 4-byte encapsulation header; strings carry their
    NUL in the length. ROS 1: no encapsulation header, no alignment, ``Header`` starts with
    ``uint32 seq``, time is two ``uint32``, strings have no NUL.
    """
    base = 0 if ros1 else 4
    if ros1:
        names: list[str] = ['seq', 'sec', 'nanosec']
        formats: list[Any] = ['<u4', '<u4', '<u4']
        offsets: list[int] = [0, 4, 8]
        pos = 12
    else:
        names = ['encap', 'sec', 'nanosec']
        formats = ['>u2', '<i4', '<u4']
        offsets = [0, 4, 8]
        pos = 8  # after builtin_interfaces/Time (two 4-byte fields)
    nul = 0 if ros1 else 1
    strlens: list[tuple[str, int]] = []
    frame_range = (0, 0)
    tokens = (('str', 'frame_id', 0), *_SPECS[key])
    for kind, name, n in tokens:
        if kind == 'str':
            if not ros1:
                pos = (pos + 3) & ~3
            if base + pos + 4 > size:
                return None
            start = off + base + pos
            length = int(buf[start]) | int(buf[start + 1]) << 8
            length |= int(buf[start + 2]) << 16 | int(buf[start + 3]) << 24
            if length < nul or base + pos + 4 + length > size:
                return None
            fname = f'_len_{name}'
            names.append(fname)
            formats.append('<u4')
            offsets.append(base + pos)
            strlens.append((fname, length))
            if name == 'frame_id':
                frame_range = (base + pos + 4, base + pos + 4 + length - nul)
            pos += 4 + length
        else:
            if not ros1:
                pos = (pos + 7) & ~7
            names.append(name)
            formats.append(('<f8', (n,)))
            offsets.append(base + pos)
            pos += 8 * n
    if base + pos > size or (ros1 and base + pos != size):
        return None
    dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets, 'itemsize': size})
    return _Layout(size, dtype, tuple(strlens), frame_range)


def _gather(buf: np.ndarray, offs: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Records of ``dtype`` starting at byte offsets ``offs`` of ``buf`` (a copy or a view)."""
    n = int(offs.shape[0])
    size = dtype.itemsize
    if n == 0:
        return np.zeros(0, dtype=dtype)
    if n > 1:
        step = offs[1:] - offs[:-1]
        d0 = int(step[0])
        if d0 >= size and bool(np.all(step == d0)):
            # regular spacing (one channel per chunk, or a regular interleave): a strided view
            return np.ndarray((n,), dtype=dtype, buffer=buf, offset=int(offs[0]), strides=(d0,))
    # general case: a view with a record starting at every byte, then one fancy-index copy
    every = np.ndarray((buf.shape[0] - size + 1,), dtype=dtype, buffer=buf, strides=(1,))
    return every[offs]


def _decode_cdr(
    buf: np.ndarray,
    offs: np.ndarray,
    lens: np.ndarray,
    key: str,
    generic: Callable[[bytes], Any],
    out: tuple[np.ndarray, dict[str, np.ndarray]] | None = None,
    ros1: bool = False,
) -> tuple[np.ndarray, dict[str, np.ndarray], str]:
    """Decode N CDR payloads ``buf[offs[i]:offs[i]+lens[i]]`` of message kind ``key``.

    Returns (stamp_ns (N,) int64, {field: (N, k) float64}, frame_id of the first message),
    written into ``out`` (preallocated views) when given. Payloads that fit no vectorised
    group are deserialised one by one with ``generic``.
    """
    n = int(offs.shape[0])
    counts = _F8_COUNTS[key]
    if out is None:
        stamp = np.empty(n, dtype=np.int64)
        values = {name: np.empty((n, k)) for name, k in counts.items()}
    else:
        stamp, values = out
    frame_id = ''
    if n == 0:
        return stamp, values, frame_id
    done = np.zeros(n, dtype=bool)
    first_len = int(lens[0])
    sizes = [first_len] if bool(np.all(lens == first_len)) else np.unique(lens).tolist()
    for size in sizes:
        idx = None if len(sizes) == 1 else np.flatnonzero(lens == size)
        goffs = offs if idx is None else offs[idx]
        layout = _cdr_layout(buf, int(goffs[0]), int(size), key, ros1)
        if layout is None:
            continue
        recs = _gather(buf, goffs, layout.dtype)
        ok = np.ones(recs.shape[0], dtype=bool) if ros1 else recs['encap'] == _CDR_LE
        for fname, expect in layout.strlens:
            ok &= recs[fname] == expect
        if not bool(ok.all()):
            sel = np.flatnonzero(ok)
            recs = recs[sel]
            idx = sel if idx is None else idx[sel]
        target: Any = slice(None) if idx is None else idx
        stamp[target] = recs['sec'].astype(np.int64) * 1_000_000_000 + recs['nanosec']
        for name, k in counts.items():
            values[name][target] = recs[name].reshape(-1, k)
        done[target] = True
    if done[0]:
        a, b = _cdr_layout(buf, int(offs[0]), int(lens[0]), key, ros1).frame_range  # type: ignore
        frame_id = bytes(buf[int(offs[0]) + a : int(offs[0]) + b]).decode('utf-8', 'replace')
    if not bool(done.all()):
        getters = _GETTERS[key]
        for i in np.flatnonzero(~done).tolist():
            o, ln = int(offs[i]), int(lens[i])
            msg = generic(bytes(buf[o : o + ln]))
            stamp[i] = _stamp_of(msg)
            for name, k in counts.items():
                values[name][i] = np.asarray(getters[name](msg), dtype=np.float64).reshape(k)
            if i == 0:
                frame_id = msg.header.frame_id
    return stamp, values, frame_id


def _stamp_of(msg: Any) -> int:
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec if hasattr(st, 'nanosec') else st.nsec)


_TYPESTORE: Any = None


def _cdr_deserializer(msgtype: str) -> Callable[[bytes], Any]:
    """Per-message CDR deserialiser (rosbags typestore; the definitions of the supported
    types are the same in every ROS 2 distro). The typestore (~0.3 s to build) is only
    created when a message actually needs it."""

    def deserialize(raw: bytes) -> Any:
        global _TYPESTORE
        if _TYPESTORE is None:
            from rosbags.typesys import Stores, get_typestore

            _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
        return _TYPESTORE.deserialize_cdr(raw, msgtype)

    return deserialize
