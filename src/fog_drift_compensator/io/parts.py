"""Decoded parts: arrays of one batch of messages of one topic, and their assembly.

A :class:`_Part` is what the MCAP and rosbags sources yield (not yet in log-time order);
``_Acc`` grows the arrays of one topic in place while chunks are decoded into it;
``_assemble`` turns a finished part into the ``io.types`` container of its message type.
Package-internal (``io.reader`` is the public API).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fog_drift_compensator.io.cdr import _stamp_of
from fog_drift_compensator.io.msgtypes import _F8_COUNTS, _GETTERS
from fog_drift_compensator.io.types import (
    ImuArrays,
    ScalarArrays,
    Vector3Arrays,
    concat_rows,
    constant_rows,
    take_rows,
)


@dataclass
class _Part:
    """Decoded messages of one topic from one chunk/batch (not yet in log-time order)."""

    n: int
    stamp_ns: np.ndarray
    log_time_ns: np.ndarray
    seq: np.ndarray  # file-order key, for a stable sort on log time
    values: dict[str, np.ndarray]  # field name -> (n, k) float64
    frame_id: str = ''

    @staticmethod
    def concat(parts: list[_Part], key: str) -> _Part:
        if not parts:
            return _empty_part(key)
        if len(parts) == 1:
            return parts[0]
        first = (
            min((p for p in parts if p.n), key=lambda p: (int(p.log_time_ns[0]), int(p.seq[0])))
            if any(p.n for p in parts)
            else parts[0]
        )
        return _Part(
            n=sum(p.n for p in parts),
            stamp_ns=np.concatenate([p.stamp_ns for p in parts]),
            log_time_ns=np.concatenate([p.log_time_ns for p in parts]),
            seq=np.concatenate([p.seq for p in parts]),
            values={k: concat_rows([p.values[k] for p in parts]) for k in parts[0].values},
            frame_id=first.frame_id,
        )

    def sorted(self) -> _Part:
        """Log-time order; ties keep file order (``seq``)."""
        if self.n < 2:
            return self
        lt, sq = self.log_time_ns, self.seq
        if bool(np.all((lt[1:] > lt[:-1]) | ((lt[1:] == lt[:-1]) & (sq[1:] > sq[:-1])))):
            order = None
        else:
            order = np.lexsort((sq, lt))
        if order is None:
            return self
        frame_id = self.frame_id
        return _Part(
            self.n,
            self.stamp_ns[order],
            lt[order],
            sq[order],
            {k: take_rows(v, order) for k, v in self.values.items()},
            frame_id,
        )

    def detached(self) -> _Part:
        """A copy that does not keep the arrays it was sliced from alive (a short rest
        carried to the next piece would hold the whole piece it came from)."""
        def own(a: np.ndarray) -> np.ndarray:
            return a if a.base is None or (a.ndim == 2 and a.strides[0] == 0) else a.copy()
        return _Part(self.n, own(self.stamp_ns), own(self.log_time_ns), own(self.seq),
                     {k: own(v) for k, v in self.values.items()}, self.frame_id)

    def take(self, sel: np.ndarray | slice) -> _Part:
        stamp = self.stamp_ns[sel]
        return _Part(
            int(stamp.shape[0]),
            stamp,
            self.log_time_ns[sel],
            self.seq[sel],
            {k: take_rows(v, sel) for k, v in self.values.items()},
            self.frame_id,
        )


def _empty_part(key: str) -> _Part:
    e = np.zeros(0, dtype=np.int64)
    return _Part(
        0, e, e.copy(), e.copy(), {k: np.zeros((0, n)) for k, n in _F8_COUNTS[key].items()}
    )


class _Acc:
    """Growable arrays of one topic that chunks are decoded into (no concatenation copy)."""

    stamp: np.ndarray
    log: np.ndarray
    seq: np.ndarray
    values: dict[str, np.ndarray]

    def __init__(self, key: str, capacity: int) -> None:
        self.key = key
        self.n = 0
        self.frame_id = ''
        self._first: tuple[int, int] | None = None
        self._alloc(max(int(capacity), 16))

    def _alloc(self, cap: int) -> None:
        old = getattr(self, 'stamp', None)
        stamp = np.empty(cap, dtype=np.int64)
        log = np.empty(cap, dtype=np.int64)
        seq = np.empty(cap, dtype=np.int64)
        values = {k: np.empty((cap, m)) for k, m in _F8_COUNTS[self.key].items()}
        if old is not None and self.n:
            n = self.n
            stamp[:n], log[:n], seq[:n] = self.stamp[:n], self.log[:n], self.seq[:n]
            for k in values:
                values[k][:n] = self.values[k][:n]
        self.stamp, self.log, self.seq, self.values = stamp, log, seq, values
        self.cap = cap

    def reserve(self, m: int) -> int:
        """Room for ``m`` more messages; returns the start index."""
        if self.n + m > self.cap:
            self._alloc(max(2 * self.cap, self.n + m))
        start = self.n
        self.n += m
        return start

    def note_frame(self, frame_id: str, log_time: int, seq: int) -> None:
        if self._first is None or (log_time, seq) < self._first:
            self._first = (log_time, seq)
            self.frame_id = frame_id

    def part(self) -> _Part:
        n = self.n
        return _Part(
            n,
            self.stamp[:n],
            self.log[:n],
            self.seq[:n],
            # a covariance the driver holds constant as one broadcast row (io.types)
            {k: constant_rows(v[:n]) if k.endswith('_covariance') else v[:n]
             for k, v in self.values.items()},
            self.frame_id,
        )


def _part_from_msgs(key: str, msgs: list[Any], log_times: list[int], seq0: int) -> _Part:
    """Generic path: a part from deserialised message objects."""
    n = len(msgs)
    getters = _GETTERS[key]
    values = {
        name: np.array([getters[name](m) for m in msgs], dtype=np.float64).reshape(n, k)
        for name, k in _F8_COUNTS[key].items()
    }
    return _Part(
        n=n,
        stamp_ns=np.array([_stamp_of(m) for m in msgs], dtype=np.int64),
        log_time_ns=np.array(log_times, dtype=np.int64),
        seq=np.arange(seq0, seq0 + n, dtype=np.int64),
        values=values,
        frame_id=msgs[0].header.frame_id if msgs else '',
    )


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (a broadcast row is one already): the covariances read from
    a bag behave alike whether a driver held them constant or not (ImuArrays)."""
    if a.flags.writeable:
        a = a.view()
        a.flags.writeable = False
    return a


def _assemble(key: str, part: _Part) -> ImuArrays | ScalarArrays | Vector3Arrays:
    v = part.values
    if key == 'imu':
        covs = {k: _read_only(constant_rows(v[k])) for k in (
            'orientation_covariance', 'angular_velocity_covariance',
            'linear_acceleration_covariance')}
        return ImuArrays(
            stamp_ns=part.stamp_ns,
            orientation=v['orientation'],
            angular_velocity=v['angular_velocity'],
            linear_acceleration=v['linear_acceleration'],
            # read-only; constant matrices as one broadcast row, from every source (io.types)
            orientation_covariance=covs['orientation_covariance'],
            angular_velocity_covariance=covs['angular_velocity_covariance'],
            linear_acceleration_covariance=covs['linear_acceleration_covariance'],
            frame_id=part.frame_id,
            log_time_ns=part.log_time_ns,
        )
    log = part.log_time_ns
    if key == 'temperature':
        return ScalarArrays(
            part.stamp_ns, v['temperature'][:, 0], v['variance'][:, 0], part.frame_id, log
        )
    if key == 'magnetic_field':
        return Vector3Arrays(
            part.stamp_ns, v['magnetic_field'], v['magnetic_field_covariance'], part.frame_id,
            log
        )
    if key == 'vector3':
        return Vector3Arrays(part.stamp_ns, v['vector'], None, part.frame_id, log)
    if key == 'twist':
        return Vector3Arrays(part.stamp_ns, v['angular'], None, part.frame_id, log)
    # odometry: angular rate and the angular block of the 6x6 twist covariance
    cov = v['twist_covariance'].reshape(-1, 6, 6)[:, 3:, 3:].reshape(-1, 9)
    return Vector3Arrays(part.stamp_ns, v['angular'], np.ascontiguousarray(cov), part.frame_id,
                         log)


_FIELD = {
    'imu': 'imu',
    'temperature': 'temperature',
    'magnetic_field': 'magnetic_field',
    'vector3': 'vector3',
    'twist': 'vector3',
    'odometry': 'vector3',
}
