"""The aligned real/simulated pair the diagnosis works on (plain arrays, deg/h).

Built from two bags (:func:`fog_drift_compensator.diagnose.bags.pair_from_bags`), from a bag
and a sim config, or directly from arrays (tests, the BROAD evaluation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fog_drift_compensator.errors import ConfigError


@dataclass
class DiagnosisPair:
    """A real recording and its simulation on one uniform time base.

    Attributes
    ----------
    t_s : (N,) time since power-on, s, uniform.
    real_dph : (N, 3) measured rate of the real recording, deg/h.
    ref_dph : (N, 3) what the simulation predicts for it (the simulated measured rate, or
        true rate plus the simulated deterministic errors), deg/h. The deterministic
        residual is ``real_dph - ref_dph``.
    true_rate_dph : (N, 3) true inertial rate (no Earth rate) or None; used as the regressor
        of motion effects (scale factor, misalignment, time offset). None: ``ref_dph``.
    real_error_dph, sim_error_dph : (N, 3) measured minus true rate of each side, or None.
        Both given: the noise statistics (ADEV) of the two are compared.
    orientation_xyzw : (N, 4) sensor->ENU quaternion or None.
    temperature_degC : (N,) or None.
    accel_g : (N, 3) or None.
    mag_gauss : (N, 3) or None.
    sim_model : the simulation's model ``{axis: {effect_id: params}}`` when known (used to
        report corrected totals and to write ``--model-out``), else None.
    sim_config : the full sim config (dict) when known, else None.
    sim_context : the ``SimContext`` the simulation ran on (``pair_from_config``: the real
        recording's, its true rate without Earth rate, or constant for a static recording
        without a true rate), for a re-simulation on the same context; else None.
    ref_noise_factor : 2 when ``ref_dph`` carries its own noise realisation (sim bag), 1
        when it is noise-free (sim config path); informational.
    """

    t_s: np.ndarray
    real_dph: np.ndarray
    ref_dph: np.ndarray
    true_rate_dph: np.ndarray | None = None
    real_error_dph: np.ndarray | None = None
    sim_error_dph: np.ndarray | None = None
    orientation_xyzw: np.ndarray | None = None
    temperature_degC: np.ndarray | None = None
    accel_g: np.ndarray | None = None
    mag_gauss: np.ndarray | None = None
    sim_model: dict | None = None
    sim_config: dict | None = None
    ref_noise_factor: int = 2
    notes: list[str] = field(default_factory=list)
    sim_context: Any = None

    def __post_init__(self) -> None:
        self.t_s = np.asarray(self.t_s, dtype=np.float64)
        n = self.t_s.shape[0]
        if n < 200:
            raise ConfigError(f'diagnosis needs at least 200 aligned samples, got {n}')
        if np.any(np.diff(self.t_s) <= 0):
            raise ConfigError('time base must be strictly increasing')

        def _arr(x, shape):
            if x is None:
                return None
            a = np.asarray(x, dtype=np.float64)
            try:
                a = a.reshape(shape)
            except ValueError as err:
                raise ConfigError(f'array of shape {a.shape} does not fit {shape}') from err
            if not np.all(np.isfinite(a)):
                raise ConfigError('non-finite values in the aligned recording')
            return a

        self.real_dph = _arr(self.real_dph, (n, 3))
        self.ref_dph = _arr(self.ref_dph, (n, 3))
        self.true_rate_dph = _arr(self.true_rate_dph, (n, 3))
        self.real_error_dph = _arr(self.real_error_dph, (n, 3))
        self.sim_error_dph = _arr(self.sim_error_dph, (n, 3))
        self.orientation_xyzw = _arr(self.orientation_xyzw, (n, 4))
        self.temperature_degC = _arr(self.temperature_degC, (n,))
        self.accel_g = _arr(self.accel_g, (n, 3))
        self.mag_gauss = _arr(self.mag_gauss, (n, 3))

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def rate_hz(self) -> float:
        return float((len(self) - 1) / (self.t_s[-1] - self.t_s[0]))

    @property
    def motion_rate_dph(self) -> np.ndarray:
        """Best available true rate (regressor of motion effects)."""
        return self.true_rate_dph if self.true_rate_dph is not None else self.ref_dph
