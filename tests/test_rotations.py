"""frames.py rotations and the compiled strapdown kernel against scipy's Rotation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fog_drift_compensator.analysis.attitude import heading_error_deg, strapdown
from fog_drift_compensator.frames import (
    earth_rate_enu,
    earth_rate_sensor,
    quat_conjugate,
    quat_multiply,
    quat_to_matrix,
    rotate_to_sensor,
    rotation_vector_to_quat,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
    yaw_twist_deg,
)


@pytest.fixture
def quats():
    return Rotation.random(200, random_state=np.random.default_rng(3)).as_quat()


def test_product_and_conjugate_match_scipy(quats):
    a, b = quats[:100], quats[100:]
    want = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_matrix()
    assert np.allclose(quat_to_matrix(quat_multiply(a, b)), want, atol=1e-14)
    assert np.allclose(quat_to_matrix(quat_conjugate(a)),
                       Rotation.from_quat(a).inv().as_matrix(), atol=1e-14)
    assert np.allclose(quat_multiply(a, quat_conjugate(a)), [0, 0, 0, 1], atol=1e-15)


def test_matrix_and_rotate_to_sensor_match_scipy(quats, rng):
    assert np.allclose(quat_to_matrix(quats), Rotation.from_quat(quats).as_matrix(),
                       atol=1e-14)
    assert np.allclose(quat_to_matrix(3.0 * quats), Rotation.from_quat(quats).as_matrix(),
                       atol=1e-14)  # normalised first
    v = rng.normal(size=(200, 3))
    assert np.allclose(rotate_to_sensor(quats, v), Rotation.from_quat(quats).inv().apply(v),
                       atol=1e-14)
    w = earth_rate_sensor(quats, 45.0)
    assert np.allclose(w, Rotation.from_quat(quats).inv().apply(earth_rate_enu(45.0)),
                       atol=1e-20)


def test_degenerate_quaternions_give_nan_rows():
    q = np.array([[0.0, 0.0, 0.0, 0.0], [np.nan, 0, 0, 1], [0, 0, 0, 1.0]])
    out = rotate_to_sensor(q, [1.0, 2.0, 3.0])
    assert np.all(np.isnan(out[:2])) and np.allclose(out[2], [1, 2, 3])
    assert np.all(np.isnan(quat_to_matrix(q)[:2]))


def test_rotation_vector_and_order_conversions(rng):
    v = rng.normal(size=(50, 3)) * np.array([[1.0]] * 49 + [[1e-14]])
    q = rotation_vector_to_quat(v)
    want = Rotation.from_rotvec(v).as_quat()
    assert np.allclose(q, want, atol=1e-15)
    assert np.array_equal(wxyz_to_xyzw(xyzw_to_wxyz(q)), q)
    assert np.array_equal(xyzw_to_wxyz(q)[:, 0], q[:, 3])


def test_strapdown_kernel_matches_scipy_composition(rng):
    n = 500
    w = rng.normal(scale=0.5, size=(n, 3))
    w[::7] = 0.0  # exact zero increments: the kernel's small-angle branch
    dt = np.full(n, 0.01)
    dt[0] = 0.0
    q0 = Rotation.random(random_state=np.random.default_rng(1)).as_quat()
    got = strapdown(q0, w, dt)
    r = Rotation.from_quat(q0)
    want = np.empty((n, 4))
    for k in range(n):
        r = r * Rotation.from_rotvec(w[k] * dt[k])  # body-frame increment on the right
        want[k] = r.as_quat()
    # same rotation: q and -q are equal, compare as matrices
    assert np.allclose(quat_to_matrix(got), Rotation.from_quat(want).as_matrix(), atol=1e-12)
    assert np.allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-15)


def test_heading_error_is_the_yaw_of_the_error_rotation(rng):
    yaw = rng.uniform(-180, 180, 100)
    err = rng.uniform(-170, 170, 100)
    q_true = Rotation.random(100, random_state=np.random.default_rng(2)).as_quat()
    q_est = (Rotation.from_euler('z', err[:, None], degrees=True)
             * Rotation.from_quat(q_true)).as_quat()  # error about the vertical
    assert np.allclose(heading_error_deg(q_est, q_true), err, atol=1e-9)
    q_yaw = Rotation.from_euler('z', yaw[:, None], degrees=True).as_quat()
    assert np.allclose(yaw_twist_deg(-q_yaw), yaw, atol=1e-9)  # the sign of q is free
