"""Compensator configuration: one table of parameters shared by the core, the ROS node
(which declares exactly these, with their ranges) and the YAML files in ``config/``.

Names are the ROS parameter names. ``runtime=True`` parameters may change while running
(they take effect on the next sample); the others are structural (the node declares them
read-only; changing them means building a new Compensator).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from fog_drift_compensator.errors import ConfigError

INPUT_CHOICES = ('time', 'temperature', 'temperature_rate', 'rate')
TRAINING_MODES = ('auto', 'always', 'never', 'stationary', 'reference')
AXIS_CHOICES = ('x', 'y', 'z')
SENSOR_GRADES = ('auto', 'fog', 'tactical', 'mems')
BIAS_STATES = ('off', 'residual', 'level')

#: Rest-detector presets per sensor grade. ``gyro_max_radps`` bounds |mean rate| at rest
#: (bias + Earth rate of the grade); ``gyro_std_radps`` / ``accel_std_mps2`` are the window
#: std thresholds of a fixed grade and the caps of the self-calibrated chi-square test in
#: ``sensor_grade: auto``, which infers the grade from the measured angle random walk: the
#: first grade whose ``arw_below_deg_rt_h`` it is below. ``accel_aiding_tau_s`` is the
#: aiding's bias random walk of the grade (``accel_aiding_tau_s: 0``; 0 = no aiding).
GRADE_PRESETS: dict[str, dict[str, float]] = {
    'fog': {'arw_below_deg_rt_h': 0.08, 'gyro_std_radps': 2e-3, 'gyro_max_radps': 3e-4,
            'accel_std_mps2': 0.05, 'accel_aiding_tau_s': 0.0},
    'tactical': {'arw_below_deg_rt_h': 0.25, 'gyro_std_radps': 5e-3, 'gyro_max_radps': 5e-3,
                 'accel_std_mps2': 0.1, 'accel_aiding_tau_s': 3.0},
    'mems': {'arw_below_deg_rt_h': float('inf'), 'gyro_std_radps': 0.01,
             'gyro_max_radps': 0.02, 'accel_std_mps2': 0.15, 'accel_aiding_tau_s': 1.0},
}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default, ROS type, description, range or choices, runtime flag."""

    name: str
    default: object
    type: str  # 'double' | 'integer' | 'string' | 'string_array' | 'bool'
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    runtime: bool = False


_S = ParamSpec
PARAMETER_SPECS: dict[str, ParamSpec] = {p.name: p for p in (
    _S('wavelet', 'db4', 'string', 'Discrete wavelet of the denoiser (paper: db4).'),
    _S('decomposition_level', 3, 'integer', 'DWT levels N of the denoiser (paper: 3).', 1, 10),
    _S('threshold_mode', 'soft', 'string', 'Detail threshold rule: soft (eq. 1) or hard.',
       choices=('soft', 'hard')),
    _S('window_size', 256, 'integer', 'Sliding denoising window W, samples.', 16, 1 << 20),
    _S('window_hop', 64, 'integer', 'Hop H between denoisings, samples.', 1, 1 << 20),
    _S('window_lag', 64, 'integer',
       'Lag D, samples: the training target of sample k is ready D..D+H-1 samples later.',
       1, 1 << 20),
    _S('hidden_neurons', 6, 'integer', 'Wavelons L of the network (paper: 30).', 1, 1000),
    _S('activation', 'mexican_hat', 'string', 'Wavelon activation (paper: mexican_hat).',
       choices=('mexican_hat', 'gaussian')),
    _S('layout', 'additive', 'string',
       'Initialisation of dilations/translations: additive (one input per wavelon) or ridge.',
       choices=('additive', 'ridge')),
    _S('bias_unit', True, 'bool', 'Add a constant unit (a bias weight) to the wavelons.'),
    _S('inputs', ('time', 'temperature', 'temperature_rate'), 'string_array',
       'Network inputs: any of time, temperature, temperature_rate, rate (paper: rate, time).',
       choices=INPUT_CHOICES),
    _S('input_support', 'clamp', 'string',
       'Prediction outside the inputs seen while training: clamp (each input clipped to its '
       'range over the samples with the training gate open: the drift falls back to the '
       'last well-supported estimate) or extrapolate (eqs. 4-5 as they are; paper).',
       choices=('clamp', 'extrapolate')),
    _S('time_horizon_s', 3600.0, 'double',
       'Time input range [0, horizon] mapped onto the wavelons, s.', 1e-3, 1e9),
    _S('temperature_min_degC', -10.0, 'double', 'Low end of the temperature input range, degC.',
       -273.15, 1000.0),
    _S('temperature_max_degC', 60.0, 'double', 'High end of the temperature input range, degC.',
       -273.15, 1000.0),
    _S('temperature_rate_max_degC_per_min', 2.0, 'double',
       'Temperature-rate input range +-max, degC/min.', 1e-6, 1e3),
    _S('temperature_rate_tau_s', 30.0, 'double',
       'Time constant of the causal smoothing of T before differentiating, s.', 1e-3, 1e5),
    _S('rate_max_dph', 360000.0, 'double', 'Rate input range +-max, deg/h (100 deg/s).',
       1e-6, 1e9),
    _S('forgetting_factor', 0.99999, 'double', 'DRLS forgetting factor lambda (paper: 0.63).',
       1e-6, 1.0, runtime=True),
    _S('initial_gain', 1.0, 'double', 'DRLS initial gain U(0) of every weight.', 1e-12, 1e12),
    _S('gain_limit', 10.0, 'double',
       'Upper bound of every DRLS gain U (windup guard with lambda < 1).', 1e-12, 1e12,
       runtime=True),
    _S('drls_normalised', True, 'bool',
       'Divide the eq. (15) step by max(1, sum U h^2) (stability guard; paper: false).',
       runtime=True),
    _S('drls_shared_step', False, 'bool',
       'With drls_normalised: also divide the step by the square root of the number of '
       'weights sharing the error (less estimation noise, slower tracking; paper: false).',
       runtime=True),
    _S('evidence_shrink', True, 'bool',
       'Do no harm: shrink the drift estimate toward zero (the raw rate) by its own '
       'uncertainty (DRLS residual over the evidence trained on; a Wiener gain). Paper: '
       'false.', runtime=True),
    _S('bias_state', 'level', 'string',
       'Random-walk bias state beside the network: a per-axis Kalman filter updated on the '
       'training source at every sample with the training gate open, its noise (white-noise '
       'variance, sample interval) measured by the rest detector. level (the bias state '
       'carries the drift level and the network, trained on the denoised target as in eq. '
       '15, only how the drift varies with its inputs: each network update is offset in the '
       'bias state so that the output at the trained inputs does not jump), residual (the '
       'bias state absorbs what the network output does not explain; drift = network + bias '
       'state) or off (the network alone; paper).', choices=BIAS_STATES),
    _S('bias_state_tau_s', 30.0, 'double',
       'Averaging time of the bias state at continuous rest, s: its process noise is the '
       'measured white-noise variance times the sample interval over this squared '
       '(q = sigma^2 dt / tau^2), so one value serves every sensor grade.', 1e-3, 1e9,
       runtime=True),
    _S('bias_state_rate_tau_s', 50.0, 'double',
       'Averaging time of a bias-rate state beside the bias state, s (0 = none, the bias a '
       'random walk alone): the state is [bias, bias rate] with the rate an integrated '
       'random walk of spectral density sigma^2 dt / tau_r^4, so that a warm-up or a '
       'temperature ramp is followed without the lag (rate x bias_state_tau_s) of a random '
       'walk; nothing is extrapolated while the training gate is closed.', 0.0, 1e9,
       runtime=True),
    _S('bias_state_rate_select_s', 10.0, 'double',
       'Model selection of the bias state, s (0 = none: the bias-rate model alone): a '
       'random walk alone runs beside the bias-rate model on the same innovations and the '
       'output mixes the two by the rate model\'s posterior probability, from their '
       'predictive log-likelihood ratio forgotten over this time (even prior odds): the '
       'rate model follows a warm-up ramp, the walk holds a level (whose slow curvature the '
       'rate model over- and undershoots). With bias_state_anchor, on FOG records of two '
       'generators, six seeds each (docs/heading_budget.md): drift RMS error 1-6 % lower and '
       'the mean absolute heading contribution of the estimate over 30 min 0.019-0.036 -> '
       '0.016-0.031 deg on five of six scenarios (the sixth unchanged). Needs '
       'bias_state_rate_tau_s > 0.', 0.0, 1e9, runtime=True),
    _S('bias_state_anchor', True, 'bool',
       'With bias_state level, at rest the output is the bias state\'s own filter of the '
       'training source: the change of the network output since the previous sample is taken '
       'out of the bias state before each update, so the network\'s variation with its '
       'inputs does not pass through the bias state\'s lag; while the training gate is closed '
       'the output is the last rest\'s level plus the network\'s change since (the network '
       'bridges motion). Off: the bias state follows the source minus the network output.',
       runtime=True),
    _S('accel_aiding', True, 'bool',
       'Accelerometer-aided bias observation in motion (fog_drift_compensator.aiding): a '
       'gravity-direction tracker on the compensated rate whose tilt innovation (low-passed '
       'level-frame specific force, gated on |a| near g) corrects the drift\'s components '
       'perpendicular to gravity while the training gate is closed; at rest the correction '
       'fades (0.3 s) and the bias state learns directly. Needs the accelerometer; acts on '
       'the grades whose preset gives it a bias random walk (mems, tactical; a FOG gets no '
       'tilt updates). BROAD trials outside shared/: median orientation error 4.17 -> 3.30 '
       'deg; a vehicle\'s sustained accelerations, which tilt the specific force without a '
       'rotation, are not learned as bias because the random walk grows only while the '
       'sensor tilts (accel_aiding_tilt_rate_radps; config/sim/vehicle_mems.yaml: x/y drift '
       'error at most 0.4 % above that without it, docs/compensation.md); paper: false.',
       runtime=True),
    _S('accel_aiding_tau_s', 0.0, 'double',
       'Random walk of the bias in motion assumed by the aiding, as a time: its density is '
       'the measured angle random walk over this (sqrt(sigma^2 dt) / tau, rad/s/sqrt(s)). '
       '0 = from the sensor grade (detected or sensor_grade): mems 1 s, tactical 3 s, fog no '
       'aiding (a FOG\'s bias is far below what the tilt shows against vehicle '
       'accelerations).', 0.0, 1e9, runtime=True),
    _S('accel_aiding_rotation_rw', 0.0, 'double',
       'Random walk of the bias in motion assumed by the aiding per rotation about the '
       'horizontal axes instead of in time (0 = none): density this times the mean '
       'horizontal rotation rate (rad/s/sqrt(s) per rad/s); where > 0 the grade\'s time '
       '(accel_aiding_tau_s 0) is not used. A level vehicle does not excite it, so its '
       'speed changes and turns are not learned as bias (config/sim/vehicle_mems.yaml: x/y '
       'drift error within 0.2 % of that without aiding at 1e-4; BROAD trials outside '
       'shared/: median orientation error 3.32 deg against 3.30 with the MEMS preset, but '
       'more heading and rest drift error, docs/compensation.md).', 0.0, 1.0, runtime=True),
    _S('accel_aiding_tilt_rate_radps', 0.1, 'double',
       'The aiding\'s bias random walk in time grows only over update intervals (0.1 s) '
       'whose mean rotation rate about the horizontal axes is at least this, rad/s (0 = '
       'always): while the sensor does not tilt, the tilt cannot tell a change of the bias '
       'from a sustained acceleration (a car\'s speed changes and turns), so the estimate is '
       'held. 0.1 among 0.05, 0.1 and 0.2 (config/sim/vehicle_mems.yaml: x/y drift error '
       'at most 0.4 % above that without aiding at 0.1 and 0.2, 1.2-1.7x at 0.05, 2-4x at '
       '0).', 0.0, 100.0, runtime=True),
    _S('accel_aiding_tilt_std_rad', 0.01, 'double',
       'Standard deviation of one independent tilt measurement of the aiding (low-passed '
       'specific force direction over 2 x its 3 s time constant), rad.', 1e-6, 1.0,
       runtime=True),
    _S('accel_aiding_scale_std', 0.0, 'double',
       'Prior standard deviation of a per-axis gyro scale-factor error estimated by the aiding '
       'beside the bias (0 = none): the tilt error also grows with it times the rate, and the '
       'drift then includes it times the compensated rate. Off by default: on the BROAD '
       'trials it lowers the orientation error but raises the rate error against the optical '
       'truth (docs/compensation.md).', 0.0, 1.0, runtime=True),
    _S('axes', ('x', 'y', 'z'), 'string_array', 'Gyro axes to compensate (others pass through).',
       choices=AXIS_CHOICES),
    _S('training_mode', 'auto', 'string',
       'When to train: auto (reference if fresh, else while stationary), always, never, '
       'stationary, reference.', choices=TRAINING_MODES, runtime=True),
    _S('stationary_window', 100, 'integer',
       'Samples of the stationary detector window.', 2, 1 << 20),
    _S('sensor_grade', 'auto', 'string',
       'Rest-detector presets: auto (thresholds from the sensor\'s own measured noise, '
       'chi-square test of the window variance; grade inferred from the angle random walk), '
       'fog, tactical or mems (fixed thresholds, GRADE_PRESETS).', choices=SENSOR_GRADES,
       runtime=True),
    _S('stationary_gyro_std_radps', 0.0, 'double',
       'Override: stationary if every gyro axis std over the window is below this, rad/s '
       '(0 = from sensor_grade).', 0.0, 10.0, runtime=True),
    _S('stationary_gyro_max_radps', 0.0, 'double',
       'Override: stationary only if |mean gyro| of every axis is below this, rad/s '
       '(0 = from sensor_grade: fog 3e-4 = 62 deg/h, tactical 5e-3, mems 0.02).',
       0.0, 10.0, runtime=True),
    _S('stationary_accel_std_mps2', 0.0, 'double',
       'Override: stationary if the std of |accel| over the window is below this, m/s^2 '
       '(0 = from sensor_grade).', 0.0, 100.0, runtime=True),
    _S('max_rate_radps', 35.0, 'double',
       'Samples with |gyro| at or above this (rad/s; 35 = 2000 deg/s: set the sensor range, so '
       'saturated samples count) are rejected as out of range.',
       1e-6, 1e6),
    _S('max_accel_mps2', 2000.0, 'double',
       'Samples with |accel| at or above this (m/s^2) are rejected as out of range.', 1e-6, 1e9),
    _S('frozen_samples', 50, 'integer',
       'Bit-identical consecutive gyro triads before the sensor is declared frozen and its '
       'samples are rejected (0 disables); longer where the live output repeats (a gyro '
       'quantized coarser than its noise): the limit at which a live run has a 1e-6 chance, '
       'from the repeat statistics of the runs before.', 0, 1 << 30),
    _S('drift_max_radps', 0.01, 'double',
       'Largest plausible drift, rad/s: a denoised training target (gyro - known rate) '
       'beyond it is never trained on, in every training mode.', 1e-9, 10.0, runtime=True),
    _S('latitude_deg', float('nan'), 'double',
       'Latitude for Earth-rate removal from the training target, deg; unset by default '
       '(leave it out: the node refuses NaN, its range being -90 to 90).',
       -90.0, 90.0, runtime=True),
)}
RUNTIME_PARAMETERS = frozenset(n for n, p in PARAMETER_SPECS.items() if p.runtime)


def _tuple(v):
    if isinstance(v, str):
        return tuple(s.strip() for s in v.split(',') if s.strip())
    return tuple(v)


@dataclass(frozen=True)
class CompensatorConfig:
    """Validated compensator settings (see PARAMETER_SPECS for meaning and ranges)."""

    wavelet: str = 'db4'
    decomposition_level: int = 3
    threshold_mode: str = 'soft'
    window_size: int = 256
    window_hop: int = 64
    window_lag: int = 64
    hidden_neurons: int = 6
    activation: str = 'mexican_hat'
    layout: str = 'additive'
    bias_unit: bool = True
    inputs: tuple = ('time', 'temperature', 'temperature_rate')
    input_support: str = 'clamp'
    time_horizon_s: float = 3600.0
    temperature_min_degC: float = -10.0
    temperature_max_degC: float = 60.0
    temperature_rate_max_degC_per_min: float = 2.0
    temperature_rate_tau_s: float = 30.0
    rate_max_dph: float = 360000.0
    forgetting_factor: float = 0.99999
    initial_gain: float = 1.0
    gain_limit: float = 10.0
    drls_normalised: bool = True
    drls_shared_step: bool = False
    evidence_shrink: bool = True
    bias_state: str = 'level'
    bias_state_tau_s: float = 30.0
    bias_state_rate_tau_s: float = 50.0
    bias_state_rate_select_s: float = 10.0
    bias_state_anchor: bool = True
    accel_aiding: bool = True
    accel_aiding_tau_s: float = 0.0
    accel_aiding_rotation_rw: float = 0.0
    accel_aiding_tilt_rate_radps: float = 0.1
    accel_aiding_tilt_std_rad: float = 0.01
    accel_aiding_scale_std: float = 0.0
    axes: tuple = ('x', 'y', 'z')
    training_mode: str = 'auto'
    stationary_window: int = 100
    sensor_grade: str = 'auto'
    stationary_gyro_std_radps: float = 0.0
    stationary_gyro_max_radps: float = 0.0
    stationary_accel_std_mps2: float = 0.0
    max_rate_radps: float = 35.0
    max_accel_mps2: float = 2000.0
    frozen_samples: int = 50
    drift_max_radps: float = 0.01
    latitude_deg: float = float('nan')
    unknown: tuple = field(default=(), compare=False)

    def __post_init__(self) -> None:
        for name in ('inputs', 'axes'):
            val = getattr(self, name)
            if not isinstance(val, (str, list, tuple, np.ndarray)):
                raise ConfigError(f'{name} must be a list of strings, got {val!r}')
            object.__setattr__(self, name, _tuple(val))
        for name, spec in PARAMETER_SPECS.items():
            val = getattr(self, name)
            if spec.type == 'double':
                if isinstance(val, (bool, np.bool_)):  # True is not 1.0 here
                    raise ConfigError(f'{name} must be a number, got {val!r}')
                try:
                    val = float(val)
                except (TypeError, ValueError) as err:
                    raise ConfigError(f'{name} must be a number, got {val!r}') from err
                if np.isnan(val) and name == 'latitude_deg':
                    # unset: one NaN object, so that configs compare equal (NaN != NaN, but
                    # the dataclass' tuple comparison takes the same object as equal)
                    val = math.nan
                elif not np.isfinite(val) or val < spec.min or val > spec.max:
                    raise ConfigError(
                        f'{name} must be in [{spec.min}, {spec.max}], got {val!r}')
            elif spec.type == 'integer':
                if isinstance(val, bool) or not isinstance(val, (int, np.integer)):
                    if isinstance(val, float) and val.is_integer():
                        val = int(val)
                    else:
                        raise ConfigError(f'{name} must be an integer, got {val!r}')
                val = int(val)
                if val < spec.min or val > spec.max:
                    raise ConfigError(f'{name} must be in [{int(spec.min)}, {int(spec.max)}], '
                                      f'got {val}')
            elif spec.type == 'bool':
                if not isinstance(val, (bool, np.bool_)):
                    raise ConfigError(f'{name} must be true or false, got {val!r}')
                val = bool(val)
            elif spec.type == 'string':
                if not isinstance(val, str):
                    raise ConfigError(f'{name} must be a string, got {val!r}')
                if spec.choices and val not in spec.choices:
                    raise ConfigError(f'{name} must be one of {spec.choices}, got {val!r}')
            elif spec.type == 'string_array':
                if not val:
                    raise ConfigError(f'{name} must list at least one of {spec.choices}')
                bad = [v for v in val if v not in spec.choices]
                if bad or len(set(val)) != len(val):
                    raise ConfigError(f'{name} must be distinct values of {spec.choices}, '
                                      f'got {list(val)}')
            object.__setattr__(self, name, val)
        if self.temperature_max_degC <= self.temperature_min_degC:
            raise ConfigError('temperature_max_degC must exceed temperature_min_degC, got '
                              f'{self.temperature_min_degC}..{self.temperature_max_degC}')
        if self.initial_gain > self.gain_limit:
            raise ConfigError(f'initial_gain ({self.initial_gain}) must not exceed gain_limit '
                              f'({self.gain_limit})')
        # window geometry and wavelet are checked by the denoiser (same messages)
        from fog_drift_compensator.denoise.streaming import StreamingDenoiser

        StreamingDenoiser(self.window_size, self.window_hop, self.window_lag, 1, self.wavelet,
                          self.decomposition_level, self.threshold_mode)

    @classmethod
    def from_params(cls, params: dict, ignore_unknown: bool = False) -> CompensatorConfig:
        """Build from a flat dict keyed by parameter names (e.g. a ``ros__parameters`` map).

        Unknown keys raise ConfigError unless ``ignore_unknown``; they are then listed in
        ``.unknown`` for the caller to warn about.
        """
        known = {k: v for k, v in params.items() if k in PARAMETER_SPECS}
        unknown = tuple(sorted(k for k in params if k not in PARAMETER_SPECS))
        if unknown and not ignore_unknown:
            raise ConfigError(f'unknown compensator parameter(s): {", ".join(unknown)}')
        return cls(**known, unknown=unknown)

    def to_params(self) -> dict:
        out = {}
        for name in PARAMETER_SPECS:
            v = getattr(self, name)
            out[name] = list(v) if isinstance(v, tuple) else v
        return out

    def replace(self, **changes) -> CompensatorConfig:
        bad = [k for k in changes if k not in PARAMETER_SPECS]
        if bad:
            raise ConfigError(f'unknown compensator parameter(s): {", ".join(sorted(bad))}')
        return dataclasses.replace(self, **changes)

    def structural_key(self) -> dict:
        """The parameters a saved state depends on (all non-runtime ones)."""
        return {k: v for k, v in self.to_params().items() if k not in RUNTIME_PARAMETERS}
