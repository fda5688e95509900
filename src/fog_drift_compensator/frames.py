"""Frames, rotations, Earth rate and the shared constants (PHYSICS.md conventions, REP 103/105).

The one home of ``DPH_PER_RADPS``, ``EARTH_RATE_DPH`` / ``EARTH_RATE_RADPS``, ``G0``,
``AXES`` and of the quaternion algebra (Hamilton product, conjugate, rotation matrix,
rotation-vector exponential, yaw twist). Quaternions are [x, y, z, w] (message and scipy
order) everywhere; :func:`wxyz_to_xyzw` converts scalar-first data at the boundary.

``sensor_msgs/Imu.orientation`` is the rotation from the sensor frame to local ENU, as a
quaternion [x, y, z, w]. Earth rotation in ENU is Omega_ie [0, cos(lat), sin(lat)]; the
component sensed by the gyro triad is that vector expressed in the sensor frame,
omega_s = R(q)^T omega_enu.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

#: Earth rotation rate Omega_ie, deg/h (PHYSICS.md) and rad/s.
EARTH_RATE_DPH = 15.041067
EARTH_RATE_RADPS = np.deg2rad(EARTH_RATE_DPH) / 3600.0
#: deg/h per rad/s.
DPH_PER_RADPS = 180.0 / np.pi * 3600.0
#: Standard gravity, m/s^2 (the simulator's and the diagnosis' g).
G0 = 9.80665
#: Sensor axes, in the order of every (N, 3) array.
AXES = ('x', 'y', 'z')


def hamilton_product(ax, ay, az, aw, bx, by, bz, bw):
    """Hamilton product a (x) b of quaternions given by components [x, y, z, w].

    Plain arithmetic, so it works on scalars, on numpy arrays (broadcast) and inside
    numba-compiled kernels (``analysis.attitude`` compiles this very function); the one
    place the product is written. Returns (x, y, z, w).
    """
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def quat_multiply(a_xyzw: ArrayLike, b_xyzw: ArrayLike) -> np.ndarray:
    """Hamilton product a (x) b of [x, y, z, w] quaternions, (..., 4), broadcast.

    Same convention as ``scipy.spatial.transform.Rotation``: ``R(a (x) b) = R(a) R(b)``.
    """
    a = np.asarray(a_xyzw, dtype=np.float64)
    b = np.asarray(b_xyzw, dtype=np.float64)
    return np.stack(hamilton_product(a[..., 0], a[..., 1], a[..., 2], a[..., 3],
                                     b[..., 0], b[..., 1], b[..., 2], b[..., 3]), axis=-1)


def quat_conjugate(q_xyzw: ArrayLike) -> np.ndarray:
    """Conjugate [-x, -y, -z, w] (the inverse of a unit quaternion), (..., 4)."""
    q = np.array(q_xyzw, dtype=np.float64)
    q[..., :3] *= -1.0
    return q


def quat_normalize(q_xyzw: ArrayLike) -> np.ndarray:
    """Unit quaternions (..., 4); a zero or non-finite quaternion gives NaN."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    with np.errstate(invalid='ignore', divide='ignore'):
        return q / np.linalg.norm(q, axis=-1, keepdims=True)


def wxyz_to_xyzw(q_wxyz: ArrayLike) -> np.ndarray:
    """Scalar-first [w, x, y, z] (e.g. optical tracking, BROAD) -> message order [x, y, z, w]."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    return q[..., [1, 2, 3, 0]]


def xyzw_to_wxyz(q_xyzw: ArrayLike) -> np.ndarray:
    """Message order [x, y, z, w] -> scalar-first [w, x, y, z]."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    return q[..., [3, 0, 1, 2]]


def quat_to_matrix(q_xyzw: ArrayLike) -> np.ndarray:
    """(..., 3, 3) rotation matrices R(q) of quaternions [x, y, z, w] (sensor -> ENU).

    The quaternion is normalised first (a zero or non-finite one gives NaN); equal to
    ``Rotation.from_quat(q).as_matrix()`` of scipy for valid input
    (``tests/test_rotations.py``). Row j of R is the ENU axis j seen in the sensor frame
    (``R^T e_j``), e.g. rows 1 and 2 are North and Up on the sensor axes.
    """
    q = quat_normalize(q_xyzw)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def rotation_vector_to_quat(rotvec: ArrayLike) -> np.ndarray:
    """exp(theta / 2): quaternion [x, y, z, w] of rotation vectors (..., 3), rad.

    ``sin(|theta|/2)/|theta|`` takes its limit 1/2 below 1e-12 rad (as the strapdown
    kernel does); equal to ``Rotation.from_rotvec(theta).as_quat()``.
    """
    v = np.asarray(rotvec, dtype=np.float64)
    th = np.linalg.norm(v, axis=-1, keepdims=True)
    safe = np.where(th > 1e-12, th, 1.0)
    f = np.where(th > 1e-12, np.sin(0.5 * safe) / safe, 0.5)
    c = np.where(th > 1e-12, np.cos(0.5 * th), 1.0)
    return np.concatenate([v * f, c], axis=-1)


def yaw_twist_deg(q_xyzw: ArrayLike) -> np.ndarray:
    """Twist about the navigation z axis (vertical) of quaternions [x, y, z, w]:
    2 atan2(q_z, q_w), wrapped to [-180, 180) deg (the sign of q does not matter)."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    h = np.rad2deg(2.0 * np.arctan2(q[..., 2], q[..., 3]))
    return (h + 180.0) % 360.0 - 180.0


def rotate_to_sensor(q_xyzw: ArrayLike, v_enu: ArrayLike) -> np.ndarray:
    """Express ENU vectors in the sensor frame: R(q)^T v, q sensor->ENU [x, y, z, w].

    q_xyzw : (N, 4) or (4,), v_enu : (N, 3) or (3,). Quaternions are normalised; a zero or
    non-finite quaternion gives NaN rows. Returns (N, 3).
    """
    q = np.atleast_2d(np.asarray(q_xyzw, dtype=np.float64))
    v = np.atleast_2d(np.asarray(v_enu, dtype=np.float64))
    q = quat_normalize(q)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    # rotation by the conjugate quaternion (inverse rotation): v' = q* v q
    vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
    # t = 2 * cross(-q_vec, v)
    tx = 2.0 * (-(y * vz - z * vy))
    ty = 2.0 * (-(z * vx - x * vz))
    tz = 2.0 * (-(x * vy - y * vx))
    out = np.empty((q.shape[0], 3))
    out[:, 0] = vx + w * tx + (-(y * tz - z * ty))
    out[:, 1] = vy + w * ty + (-(z * tx - x * tz))
    out[:, 2] = vz + w * tz + (-(x * ty - y * tx))
    return out


def earth_rate_enu(latitude_deg: float) -> np.ndarray:
    """Omega_ie [0, cos(lat), sin(lat)] in ENU, rad/s."""
    lat = np.deg2rad(latitude_deg)
    return EARTH_RATE_RADPS * np.array([0.0, np.cos(lat), np.sin(lat)])


def earth_rate_sensor(q_xyzw: ArrayLike, latitude_deg: float) -> np.ndarray:
    """Earth rate sensed on the sensor axes, rad/s, (N, 3)."""
    q = np.atleast_2d(np.asarray(q_xyzw, dtype=np.float64))
    return rotate_to_sensor(q, np.broadcast_to(earth_rate_enu(latitude_deg), (q.shape[0], 3)))
