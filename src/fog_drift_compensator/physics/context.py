"""The context a sensor model is simulated on: time base, true motion, environment.

The simulator's scenarios build one; ``fogdc diagnose`` builds one from a real recording
(its time base, temperature, orientation and reference rate) and both simulate and fit the
catalog's effects on it. Units follow shared PHYSICS.md: rates deg/h, temperature degC,
acceleration g, field gauss. Orientation is sensor -> ENU, [x, y, z, w] (REP 103/105).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.frames import AXES, quat_to_matrix

__all__ = ['AXES', 'SimContext']


@dataclass
class SimContext:
    """Inputs of the sensor model for N samples.

    Attributes
    ----------
    t_s : (N,) time since power-on, s (strictly increasing).
    true_rate_dph : (N, 3) true inertial angular rate of the sensor axes, deg/h, *excluding*
        Earth rate (the ``earth_rate`` effect adds it through ``orientation_xyzw``).
    orientation_xyzw : (N, 4) sensor->ENU quaternion [x, y, z, w] (REP 103/105).
    temperature_degC : (N,) sensor temperature, degC.
    accel_g : (N, 3) specific force along the sensor axes, g.
    mag_gauss : (N, 3) magnetic field along the sensor axes, gauss, or None.
    """

    t_s: np.ndarray
    true_rate_dph: np.ndarray
    orientation_xyzw: np.ndarray
    temperature_degC: np.ndarray
    accel_g: np.ndarray
    mag_gauss: np.ndarray | None = None
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.t_s = np.asarray(self.t_s, dtype=np.float64)
        n = self.t_s.shape[0]
        if n < 2 or np.any(np.diff(self.t_s) <= 0):
            raise ConfigError('SimContext.t_s must hold >= 2 strictly increasing times')
        self.true_rate_dph = np.asarray(self.true_rate_dph, dtype=np.float64).reshape(n, 3)
        self.orientation_xyzw = np.asarray(self.orientation_xyzw, dtype=np.float64).reshape(n, 4)
        self.temperature_degC = np.asarray(self.temperature_degC, dtype=np.float64).reshape(n)
        self.accel_g = np.asarray(self.accel_g, dtype=np.float64).reshape(n, 3)
        if self.mag_gauss is not None:
            self.mag_gauss = np.asarray(self.mag_gauss, dtype=np.float64).reshape(n, 3)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def rotation_matrices(self) -> np.ndarray:
        """(N, 3, 3) sensor->ENU rotation matrices of ``orientation_xyzw``.

        Cached per array object: assign a new array rather than editing it in place.
        """
        key = id(self.orientation_xyzw)
        hit = self._cache.get('rotation')
        if hit is None or hit[0] != key:
            hit = (key, quat_to_matrix(self.orientation_xyzw))
            self._cache['rotation'] = hit
        return hit[1]

    @property
    def rate_hz(self) -> float:
        """Mean sample rate, Hz."""
        return float((len(self) - 1) / (self.t_s[-1] - self.t_s[0]))
