"""Stamp reordering: re-sort a stream of Imu chunks by header stamp with a bounded buffer.

Bags are stored in log-time (arrival) order; the compensator wants header-stamp order, as the
node sees a live stream re-sorted by its input queue. Used by ``fogdc replay``.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from fog_drift_compensator.io.types import ImuArrays, concat_rows, take_rows

__all__ = ['concat_imu', 'stamp_ordered', 'take_imu']


def take_imu(chunk: ImuArrays, sel: np.ndarray | slice) -> ImuArrays:
    """Rows ``sel`` (index array, mask or slice) of every array of ``chunk``."""
    def t(a):
        return None if a is None else take_rows(a, sel)
    return ImuArrays(chunk.stamp_ns[sel], chunk.orientation[sel], chunk.angular_velocity[sel],
                     chunk.linear_acceleration[sel], t(chunk.orientation_covariance),
                     t(chunk.angular_velocity_covariance),
                     t(chunk.linear_acceleration_covariance), chunk.frame_id,
                     t(chunk.log_time_ns))


def _detached(chunk: ImuArrays) -> ImuArrays:
    """Copies of the arrays of a slice of a larger chunk (broadcast rows kept as they are),
    so that the messages held back do not keep the whole chunk alive."""
    def own(a):
        if a is None or a.base is None or (a.ndim == 2 and a.strides[0] == 0):
            return a
        return a.copy()
    return ImuArrays(own(chunk.stamp_ns), own(chunk.orientation), own(chunk.angular_velocity),
                     own(chunk.linear_acceleration), own(chunk.orientation_covariance),
                     own(chunk.angular_velocity_covariance),
                     own(chunk.linear_acceleration_covariance), chunk.frame_id,
                     own(chunk.log_time_ns))


def concat_imu(parts: list[ImuArrays]) -> ImuArrays:
    """Concatenation of Imu pieces (an optional array is kept only if every piece has it)."""
    if len(parts) == 1:
        return parts[0]

    def c(name):
        vals = [getattr(p, name) for p in parts]
        if any(v is None for v in vals):
            return None
        return concat_rows(vals)
    return ImuArrays(c('stamp_ns'), c('orientation'), c('angular_velocity'),
                     c('linear_acceleration'), c('orientation_covariance'),
                     c('angular_velocity_covariance'), c('linear_acceleration_covariance'),
                     parts[0].frame_id, c('log_time_ns'))


def stamp_ordered(chunks: Iterable[ImuArrays], reorder_window: int = 4096,
                  batch: int = 1) -> Iterator[ImuArrays]:
    """Re-sort a stream of Imu chunks by header stamp with a bounded buffer.

    The last ``reorder_window`` messages (in stamp order) of what has been seen are held back
    until the next chunk arrives, so a message at most that many messages late is put in
    its stamp place. The sort is stable (equal stamps keep arrival order). Pieces are
    coalesced so that every yielded batch but the first and last holds at least ``batch``
    messages (a reader may yield smaller pieces, e.g. one per MCAP chunk; fewer, larger
    compensator calls are cheaper). Memory: at most ``batch + reorder_window`` + one reader piece.
    """
    held: ImuArrays | None = None
    pending: list[ImuArrays] = []
    n_pending = 0
    for ch in chunks:
        if len(ch) == 0:
            continue
        pending.append(ch)
        n_pending += len(ch)
        if n_pending < batch:
            continue
        cur = concat_imu(([held] if held is not None else []) + pending)
        pending, n_pending = [], 0
        st = cur.stamp_ns
        if st.shape[0] > 1 and np.any(st[1:] < st[:-1]):
            cur = take_imu(cur, np.argsort(st, kind='stable'))
        n = len(cur)
        cut = max(0, n - reorder_window)
        if cut:
            yield take_imu(cur, slice(0, cut))
        held = _detached(take_imu(cur, slice(cut, n)))
    rest = ([held] if held is not None else []) + pending
    if rest:
        cur = concat_imu(rest)
        st = cur.stamp_ns
        if st.shape[0] > 1 and np.any(st[1:] < st[:-1]):
            cur = take_imu(cur, np.argsort(st, kind='stable'))
        if len(cur):
            yield cur
