"""Frames and Earth rate (shared PHYSICS.md conventions, REP 103/105).

``sensor_msgs/Imu.orientation`` is the rotation from the sensor frame to local ENU, as a
quaternion [x, y, z, w]. Earth rotation in ENU is Omega_ie [0, cos(lat), sin(lat)]; the
component sensed by the gyro triad is that vector expressed in the sensor frame,
omega_s = R(q)^T omega_enu.
"""

from __future__ import annotations

import numpy as np

#: Earth rotation rate Omega_ie, deg/h (PHYSICS.md) and rad/s.
EARTH_RATE_DPH = 15.041067
EARTH_RATE_RADPS = np.deg2rad(EARTH_RATE_DPH) / 3600.0
#: deg/h per rad/s.
DPH_PER_RADPS = 180.0 / np.pi * 3600.0
#: Standard gravity, m/s^2 (the simulator's and the diagnosis' g).
G0 = 9.80665
#: Sensor axes, in the order of every (N, 3) array.
AXES = ('x', 'y', 'z')


def rotate_to_sensor(q_xyzw, v_enu):
    """Express ENU vectors in the sensor frame: R(q)^T v, q sensor->ENU [x, y, z, w].

    q_xyzw : (N, 4) or (4,), v_enu : (N, 3) or (3,). Quaternions are normalised; a zero or
    non-finite quaternion gives NaN rows.
    """
    q = np.atleast_2d(np.asarray(q_xyzw, dtype=np.float64))
    v = np.atleast_2d(np.asarray(v_enu, dtype=np.float64))
    with np.errstate(invalid='ignore', divide='ignore'):
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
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


def earth_rate_sensor(q_xyzw, latitude_deg: float) -> np.ndarray:
    """Earth rate sensed on the sensor axes, rad/s, (N, 3)."""
    q = np.atleast_2d(np.asarray(q_xyzw, dtype=np.float64))
    return rotate_to_sensor(q, np.broadcast_to(earth_rate_enu(latitude_deg), (q.shape[0], 3)))
