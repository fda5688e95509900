"""Plain array containers for bag contents: one per message type, arrays of N messages.

These are the contract between the bag readers/writers (``io.reader``, ``io.writer``), the
simulator, ``fogdc replay`` and the diagnosis. Stamps are header stamps in integer
nanoseconds; values are in the units of the ROS message (SI: rad/s, m/s^2, tesla, degC).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def constant_rows(a: np.ndarray) -> np.ndarray:
    """``a`` (N, k) as a read-only broadcast of its first row when every row equals it bit
    for bit (a driver's constant covariance matrix), else ``a`` itself.

    A covariance that does not change is the usual case (most drivers publish a fixed
    matrix): three 9-double covariances are 216 of the 312 bytes of a decoded Imu message,
    so a stream held as broadcasts takes a third of the memory and is copied a third as
    often (``fogdc replay``'s reader, re-sort and writer queues). The row is a copy: the
    broadcast does not keep ``a`` alive. Bitwise, so NaN rows and -0.0 are kept as they
    are written."""
    if a.ndim != 2 or a.shape[0] < 2 or a.strides[0] == 0:
        return a
    bits = a.view(np.int64) if a.dtype == np.float64 and a.flags.c_contiguous else None
    if bits is None or not bool((bits == bits[0]).all()):
        return a
    return np.broadcast_to(a[:1].copy(), a.shape)


def _is_broadcast(a: np.ndarray) -> bool:
    return a.ndim == 2 and a.shape[0] > 1 and a.strides[0] == 0


def concat_rows(arrays: list[np.ndarray]) -> np.ndarray:
    """``np.concatenate(arrays)`` that keeps a broadcast row (:func:`constant_rows`) when
    every piece is one of the same row (pieces of 0 or 1 rows count as such when their row
    is that one)."""
    if len(arrays) == 1:
        return arrays[0]
    nonempty = [a for a in arrays if a.shape[0]]
    if nonempty and any(_is_broadcast(a) for a in nonempty):
        row = next(a for a in nonempty if _is_broadcast(a))[:1]
        bits = row.view(np.int64) if row.dtype == np.float64 else None
        if bits is not None and all(
                (_is_broadcast(a) or a.shape[0] == 1) and a.dtype == row.dtype
                and a.shape[1:] == row.shape[1:]
                and bool((np.ascontiguousarray(a[:1]).view(np.int64) == bits).all())
                for a in nonempty):
            n = sum(a.shape[0] for a in arrays)
            return np.broadcast_to(row, (n,) + row.shape[1:])
    return np.concatenate(arrays)


def take_rows(a: np.ndarray, sel: np.ndarray | slice) -> np.ndarray:
    """``a[sel]`` (an index array, a mask or a slice) that keeps a broadcast row
    (:func:`constant_rows`) a broadcast instead of copying it out."""
    if isinstance(sel, slice) or not _is_broadcast(a):
        return a[sel]
    sel = np.asarray(sel)
    n = int(np.count_nonzero(sel)) if sel.dtype == bool else int(sel.shape[0])
    return np.broadcast_to(a[:1], (n,) + a.shape[1:])


@dataclass
class ImuArrays:
    """N ``sensor_msgs/Imu`` messages.

    Attributes
    ----------
    stamp_ns : (N,) int64, header stamp.
    orientation : (N, 4) float64, quaternion ``[x, y, z, w]`` (message order), sensor->ENU.
    angular_velocity : (N, 3) float64, rad/s.
    linear_acceleration : (N, 3) float64, m/s^2.
    orientation_covariance, angular_velocity_covariance, linear_acceleration_covariance :
        (N, 9) float64, row-major as in the message. Read from a bag (``io.reader``) they
        are read-only: a matrix the driver holds constant (most drivers) as one broadcast
        row (:func:`constant_rows`, strides (0, 8): a third of the memory of a decoded
        message), a varying one as decoded. ``np.array(cov)`` gives a writable copy.
    frame_id : header frame id (the first message's when it varies).
    log_time_ns : (N,) int64 or None, bag record time.
    """

    stamp_ns: np.ndarray
    orientation: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration: np.ndarray
    orientation_covariance: np.ndarray | None = None
    angular_velocity_covariance: np.ndarray | None = None
    linear_acceleration_covariance: np.ndarray | None = None
    frame_id: str = ''
    log_time_ns: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    @property
    def t_s(self) -> np.ndarray:
        """Stamps in seconds (float64)."""
        return self.stamp_ns.astype(np.float64) * 1e-9


@dataclass
class ScalarArrays:
    """N scalar messages (``sensor_msgs/Temperature``: ``value`` in degC, plus variance)."""

    stamp_ns: np.ndarray
    value: np.ndarray
    variance: np.ndarray | None = None
    frame_id: str = ''
    log_time_ns: np.ndarray | None = None  # bag record time, when read from a bag

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


@dataclass
class Vector3Arrays:
    """N vector messages: ``geometry_msgs/Vector3Stamped`` or ``sensor_msgs/MagneticField``.

    ``xyz`` is (N, 3) in the message's units (rad/s for our truth topics, tesla for
    MagneticField).
    """

    stamp_ns: np.ndarray
    xyz: np.ndarray
    covariance: np.ndarray | None = None
    frame_id: str = ''
    log_time_ns: np.ndarray | None = None  # bag record time, when read from a bag

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


@dataclass
class BagContents:
    """What ``io.reader.read_bag`` returns: arrays per topic, plus the topic/type listing."""

    imu: dict[str, ImuArrays] = field(default_factory=dict)
    temperature: dict[str, ScalarArrays] = field(default_factory=dict)
    vector3: dict[str, Vector3Arrays] = field(default_factory=dict)
    magnetic_field: dict[str, Vector3Arrays] = field(default_factory=dict)
    topics: dict[str, str] = field(default_factory=dict)  # topic -> message type name
