"""Build a :class:`DiagnosisPair` from bags (real + sim bag, or real bag + sim config).

Topic choice: the IMU topic (``--imu-topic`` or the only / first ``sensor_msgs/Imu``), the
first ``sensor_msgs/Temperature`` and ``sensor_msgs/MagneticField`` topics, and as the true
rate a ``geometry_msgs/Vector3Stamped`` (or Twist/Odometry) topic whose name contains
``truth``, ``true`` or ``reference``; a vector topic whose name contains ``drift`` is the
simulated error (measured minus true rate). Wire units are SI (REP 103): rad/s, m/s^2,
tesla; they are converted to the catalog's deg/h, g and gauss here.

Time alignment: both recordings are put on one uniform grid (the real recording's median
step) over their common interval by linear interpolation; time since power-on is taken as
time since the first real sample.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from fog_drift_compensator.diagnose.pair import DiagnosisPair
from fog_drift_compensator.errors import BagReadError, ConfigError
from fog_drift_compensator.frames import DPH_PER_RADPS, G0
from fog_drift_compensator.gyro_axes import fill_nonfinite
from fog_drift_compensator.inputs import orientation_rows
from fog_drift_compensator.io.types import BagContents, ImuArrays

TESLA_TO_GAUSS = 1e4
STOCHASTIC = ('angle_random_walk', 'bias_instability', 'rate_random_walk', 'quantization',
              'gauss_markov')


def _read(path) -> BagContents:
    from fog_drift_compensator.io.reader import read_bag

    return read_bag(path)


def _pick(d: dict, words: tuple[str, ...] = (), exclude: tuple[str, ...] = ()):
    names = sorted(d)
    for name in names:
        low = name.lower()
        if words and not any(w in low for w in words):
            continue
        if any(w in low for w in exclude):
            continue
        return name
    return None


def _imu_topic(bag: BagContents, topic: str | None, path) -> str:
    if topic is not None:
        if topic not in bag.imu:
            raise BagReadError(f'{path}: no sensor_msgs/Imu topic {topic!r} '
                               f'(Imu topics: {sorted(bag.imu) or "none"})')
        return topic
    if not bag.imu:
        raise BagReadError(f'{path}: no sensor_msgs/Imu topic')
    for pref in ('/imu/data', '/imu', '/imu/data_raw'):
        if pref in bag.imu:
            return pref
    return sorted(bag.imu)[0]


class _Channels:
    """Everything one bag offers, as functions of time (s since the real start)."""

    def __init__(self, bag: BagContents, imu_topic: str, t0_ns: int):
        imu = bag.imu[imu_topic]
        self.t = (imu.stamp_ns - t0_ns).astype(np.float64) * 1e-9
        order = np.argsort(self.t, kind='stable')
        self.t = self.t[order]
        keep = np.concatenate(([True], np.diff(self.t) > 0))
        n_dup = int(np.count_nonzero(~keep))
        if n_dup >= 0.5 * keep.size:
            raise ConfigError(
                f'{imu_topic}: {n_dup} of {keep.size} Imu messages repeat an earlier header '
                'stamp (a driver that leaves header.stamp at zero?): the diagnosis needs '
                'the measurement times; fogdc replay --stamps log reads such a bag on its log '
                'times')
        if n_dup:
            warnings.warn(f'{imu_topic}: {n_dup} Imu messages with a duplicate header stamp '
                          'dropped (the first of each stamp is kept)', stacklevel=2)
        sel = order[keep]
        self.t = self.t[keep]
        # axes without a gyro may be NaN: held finite for the alignment, left out of the
        # diagnosis by gyro_axes.check_axes (engine.diagnose); the notes say so
        self.rate, notes = fill_nonfinite(imu.angular_velocity[sel] * DPH_PER_RADPS)
        self.notes = [f'{imu_topic}: {n}' for n in notes]
        self.accel = imu.linear_acceleration[sel] / G0
        self.quat = _orientation(imu, sel)
        self.temp = self._series(bag.temperature, t0_ns, ('temp',), scalar=True)
        self.mag = self._series(bag.magnetic_field, t0_ns, ('mag',), scale=TESLA_TO_GAUSS)
        name = truth_topic(bag.vector3)
        self.truth_topic = name
        self.truth = (self._series({name: bag.vector3[name]}, t0_ns, (),
                                   scale=DPH_PER_RADPS) if name is not None else None)
        self.drift = self._series(bag.vector3, t0_ns, ('drift',), scale=DPH_PER_RADPS)

    def _series(self, d, t0_ns, words, scalar=False, scale=1.0, exclude=()):
        name = _pick(d, words, exclude) or (_pick(d, (), exclude) if scalar or words == ('mag',)
                                            else None)
        if name is None:
            return None
        arr = d[name]
        t = (arr.stamp_ns - t0_ns).astype(np.float64) * 1e-9
        v = (arr.value if scalar else arr.xyz) * scale
        order = np.argsort(t, kind='stable')
        t, v = t[order], v[order]
        keep = np.concatenate(([True], np.diff(t) > 0))
        if keep.sum() < 2:
            return None
        return t[keep], v[keep]


#: Name tokens of a true-rate topic (``geometry_msgs/Vector3Stamped``, or the angular rate of
#: ``TwistStamped`` / ``Odometry``): ``/truth/*``, ``*ground_truth*``, ``*reference*``,
#: ``/odom``, motion-capture rates.
TRUTH_TOKENS = ('truth', 'true', 'groundtruth', 'ground_truth', 'gt', 'reference', 'ref',
                'odom', 'odometry', 'twist', 'mocap', 'vicon', 'optitrack', 'nominal')
#: Tokens that make a vector topic something other than the true rate.
NOT_TRUTH_TOKENS = ('drift', 'movement', 'error', 'bias', 'mag', 'magnetic', 'accel',
                    'acceleration', 'linear', 'gravity')


def truth_topic(vector3: dict) -> str | None:
    """The true-rate topic among the vector topics of a bag, or None.

    A name matches when one of its ``/``-, ``_``- or ``-``-separated tokens (or the whole
    name) holds a :data:`TRUTH_TOKENS` word and none of :data:`NOT_TRUTH_TOKENS`; the first
    match in sorted order wins, names with ``truth`` first.
    """
    import re

    hits = []
    for name in sorted(vector3):
        low = name.lower()
        toks = [t for t in re.split(r'[/_\-.]+', low) if t]
        if any(any(b in t for b in NOT_TRUTH_TOKENS) for t in toks):
            continue
        if ('ground_truth' in low or any(t in TRUTH_TOKENS for t in toks)
                or any(t.startswith(('truth', 'reference', 'odom')) for t in toks)):
            hits.append((0 if 'truth' in low else 1, name))
    return min(hits)[1] if hits else None


#: A motion axis without a true-rate topic: the variance of the motion estimate must exceed
#: this many times its own noise variance (var(real - sim) / 4), else the axis is static.
STATIC_VARIANCE_RATIO = 4.0
#: Smoothing window of the static test, s (the noise of the rate averages out over it).
STATIC_SMOOTH_S = 1.0
#: ... and its standard deviation must exceed this, deg/h (0.01 deg/s): heading changes of a
#: static multi-position test (Earth rate, +-15 deg/h) are not motion.
MIN_MOTION_STD_DPH = 36.0


def motion_estimate(t: np.ndarray, real_rate: np.ndarray, sim_rate: np.ndarray
                    ) -> tuple[np.ndarray, list[str], list[str]]:
    """A motion regressor free of errors-in-variables when no true-rate topic exists.

    The mean ``(real + sim) / 2`` carries the noise ``(n_r + n_s) / 2``, uncorrelated with
    the residual's ``n_r - n_s`` when the two noise levels match (cov = (σ_r² − σ_s²) / 2),
    so a scale factor fitted on it is unbiased; the simulated rate alone would carry
    ``-n_s`` into the residual and a fit would find "-100 % scale factor" in pure noise.
    An axis whose smoothed estimate varies less than :data:`STATIC_VARIANCE_RATIO` times
    the smoothed noise is static: its motion regressor is set to 0 (constant, so the
    scale factor, asymmetry and time-offset candidates, which equal a bias there, drop).

    Returns ``(motion (N, 3) deg/h, moving axes, static axes)``.
    """
    from fog_drift_compensator.diagnose.candidates import moving_average

    mean = 0.5 * (real_rate + sim_rate)
    diff = real_rate - sim_rate
    dt = float(np.median(np.diff(t)))
    w = max(1, int(round(STATIC_SMOOTH_S / dt)))
    out = mean.copy()
    moving, static = [], []
    for j, axis in enumerate('xyz'):
        ms = moving_average(mean[:, j], w)[::w]
        ds = moving_average(diff[:, j], w)[::w]
        noise_var = float(np.var(ds - moving_average(ds, 31))) / 4.0
        var = float(np.var(ms))
        if var > STATIC_VARIANCE_RATIO * noise_var and var > MIN_MOTION_STD_DPH ** 2:
            moving.append(axis)
        else:
            static.append(axis)
            out[:, j] = 0.0
    return out, moving, static


def moving_axes(t: np.ndarray, rate: np.ndarray) -> dict[str, float]:
    """The axes on which one measured rate (N, 3) moves, with the standard deviation of
    its 1 s means (deg/h): the test of :func:`motion_estimate` on a single recording (the
    variance of the 1 s means above :data:`STATIC_VARIANCE_RATIO` times what the sample
    noise leaves in them, sigma^2 / w with sigma from the median absolute first difference,
    which steps of the motion do not move, and their standard deviation above
    :data:`MIN_MOTION_STD_DPH`)."""
    from fog_drift_compensator.diagnose.candidates import moving_average

    dt = float(np.median(np.diff(t)))
    w = max(1, int(round(STATIC_SMOOTH_S / dt)))
    out = {}
    for j, axis in enumerate('xyz'):
        ms = moving_average(rate[:, j], w)[::w]
        d = np.diff(rate[:, j])
        sigma = 1.4826 * float(np.median(np.abs(d - np.median(d)))) / np.sqrt(2.0)
        noise_var = sigma * sigma / w
        var = float(np.var(ms))
        if var > STATIC_VARIANCE_RATIO * noise_var and var > MIN_MOTION_STD_DPH ** 2:
            out[axis] = float(np.sqrt(var))
    return out


def _orientation(imu: ImuArrays, sel: np.ndarray) -> np.ndarray | None:
    """Orientation per kept sample by the node's rule (:func:`inputs.orientation_rows`).

    Messages without one (``orientation_covariance[0] == -1``, a zero or non-unit
    quaternion) between messages that have one take the nearest earlier valid orientation
    (the first valid one before it): orientation changes slowly against the sample rate, and
    a few filler messages must not cost the record its Earth-rate and gravity regressors.
    None when no message carries an orientation.
    """
    cov = imu.orientation_covariance
    q = orientation_rows(imu.orientation[sel], None if cov is None else cov[sel, 0])
    if q is None:
        return None
    bad = ~np.isfinite(q[:, 0])
    if not np.any(bad):
        return q
    idx = np.where(bad, 0, np.arange(q.shape[0]))
    np.maximum.accumulate(idx, out=idx)  # last valid row at or before each row
    first = int(np.argmax(~bad))
    idx[:first] = first
    return q[idx]


def _interp(t_new, series):
    if series is None:
        return None
    t, v = series
    if v.ndim == 1:
        return np.interp(t_new, t, v)
    return np.stack([np.interp(t_new, t, v[:, j]) for j in range(v.shape[1])], 1)


def _interp_quat(t_new, t, q):
    # nearest-sample quaternion (orientation changes slowly against the sample rate);
    # sign-continuity is not needed for the rotation matrix
    idx = np.clip(np.searchsorted(t, t_new), 0, t.shape[0] - 1)
    return q[idx]


def _grid(t_real, t_other):
    lo = max(t_real[0], t_other[0])
    hi = min(t_real[-1], t_other[-1])
    if hi <= lo:
        raise ConfigError('real and simulated recordings do not overlap in time')
    dt = sample_step(t_real)
    n = int(np.floor((hi - lo) / dt + 1e-6)) + 1
    return lo + dt * np.arange(n)


def sample_step(t: np.ndarray) -> float:
    """The recording's sample step: the mean step when the stamps are uniform up to jitter,
    else the median step (robust to gaps).

    The median of jittered stamps (e.g. nanosecond stamps rounded through float64, +-128 ns)
    can miss the mean step by 1e-5 relative; a grid with that step drifts by a sample over an
    hour, and the linear interpolation onto it then averages neighbouring samples (white
    noise looks 30 % smaller at the shortest tau).
    """
    d = np.diff(t)
    med = float(np.median(d))
    mean = float((t[-1] - t[0]) / (t.shape[0] - 1))
    return mean if abs(mean - med) < 1e-3 * med else med


def pair_from_bags(real_path, sim_path, imu_topic: str | None = None) -> DiagnosisPair:
    """Real bag + simulated bag of the same scenario -> aligned pair."""
    real = _read(real_path)
    sim = _read(sim_path)
    rt = _imu_topic(real, imu_topic, real_path)
    st = _imu_topic(sim, imu_topic if imu_topic in sim.imu else None, sim_path)
    t0 = int(real.imu[rt].stamp_ns.min())
    s0 = int(sim.imu[st].stamp_ns.min())
    rc = _Channels(real, rt, t0)
    # the sim shares the scenario time base; if its stamps start elsewhere, align the starts
    sc = _Channels(sim, st, s0 if abs(s0 - t0) > 60e9 else t0)
    t = _grid(rc.t, sc.t)
    notes = [f'real {n}' for n in rc.notes] + [f'sim {n}' for n in sc.notes]
    if abs(s0 - t0) > 60e9:
        notes.append('sim stamps start > 60 s away from the real ones: aligned at the start')
    real_rate = _interp(t, (rc.t, rc.rate))
    sim_rate = _interp(t, (sc.t, sc.rate))
    truth = _interp(t, sc.truth) if sc.truth is not None else _interp(t, rc.truth)
    sim_err = real_err = None
    if truth is not None:
        src = sc if sc.truth is not None else rc
        which = 'sim' if src is sc else 'real'
        notes.append(f'motion source: true-rate topic {src.truth_topic!r} of the {which} bag')
        sim_err = sim_rate - truth  # all errors, white noise and quantization included
        real_err = real_rate - truth
    else:
        truth, moving, static = motion_estimate(t, real_rate, sim_rate)
        notes.append('motion source: no true-rate topic; mean of the real and simulated rates '
                     '(its noise is uncorrelated with their difference when the noise levels '
                     f'match); moving axes: {",".join(moving) or "none"}; static axes '
                     f'(motion regressors dropped): {",".join(static) or "none"}')
        if not moving:
            # static record: the true rate is a constant, and the Allan deviation ignores
            # constants, so the measured rates stand for the errors
            real_err = real_rate - real_rate.mean(axis=0)
            sim_err = sim_rate - sim_rate.mean(axis=0)
            notes.append('static record: noise statistics (ADEV) compared on the measured '
                         'rates (the true rate is constant)')
        else:
            notes.append('record in motion without a true-rate topic: noise statistics '
                         '(ADEV) comparison skipped')
    temp = _interp(t, rc.temp) if rc.temp is not None else _interp(t, sc.temp)
    mag = _interp(t, rc.mag) if rc.mag is not None else None
    quat_src = rc if rc.quat is not None else sc
    quat = (_interp_quat(t, quat_src.t, quat_src.quat) if quat_src.quat is not None else None)
    accel = _interp(t, (rc.t, rc.accel))
    return DiagnosisPair(
        t_s=t, real_dph=real_rate, ref_dph=sim_rate, true_rate_dph=truth,
        real_error_dph=real_err if sim_err is not None else None,
        sim_error_dph=sim_err if real_err is not None else None,
        orientation_xyzw=quat, temperature_degC=temp, accel_g=accel, mag_gauss=mag,
        ref_noise_factor=2, notes=notes)


def context_from_bag(real_path, imu_topic: str | None = None):
    """A :class:`SimContext` on the real recording's time base, plus its measured rate.

    Returns ``(ctx, real_rate_dph, has_truth)``. Without a true-rate topic the measured rate
    stands in for the true rate (its errors then enter the motion regressors).
    """
    ctx, rate, name, _ = _context_from_bag(real_path, imu_topic)
    return ctx, rate, name is not None


def _context_from_bag(real_path, imu_topic: str | None = None):
    from fog_drift_compensator.physics.context import SimContext

    real = _read(real_path)
    rt = _imu_topic(real, imu_topic, real_path)
    t0 = int(real.imu[rt].stamp_ns.min())
    rc = _Channels(real, rt, t0)
    dt = sample_step(rc.t)
    t = rc.t[0] + dt * np.arange(int(np.floor((rc.t[-1] - rc.t[0]) / dt + 1e-6)) + 1)
    rate = _interp(t, (rc.t, rc.rate))
    truth = _interp(t, rc.truth)
    temp = _interp(t, rc.temp)
    if temp is None:
        temp = np.full(t.shape[0], 25.0)
    quat = _interp_quat(t, rc.t, rc.quat) if rc.quat is not None else np.tile(
        [0.0, 0.0, 0.0, 1.0], (t.shape[0], 1))
    ctx = SimContext(t_s=t - t[0] + 0.0, true_rate_dph=truth if truth is not None else rate,
                     orientation_xyzw=quat, temperature_degC=temp,
                     accel_g=_interp(t, (rc.t, rc.accel)),
                     mag_gauss=_interp(t, rc.mag) if rc.mag is not None else None)
    return ctx, rate, (rc.truth_topic if truth is not None else None), rc.notes


def split_model(model: dict) -> tuple[dict, dict]:
    """``{axis: {effect: params}}`` -> (deterministic part, stochastic part)."""
    det, sto = {}, {}
    for axis, effects in (model or {}).items():
        det[axis] = {k: v for k, v in (effects or {}).items() if k not in STOCHASTIC}
        sto[axis] = {k: v for k, v in (effects or {}).items() if k in STOCHASTIC}
    return det, sto


def pair_from_config(real_path, config_path, imu_topic: str | None = None,
                     seed: int = 0) -> DiagnosisPair:
    """Real bag + ``fogdc simulate`` config: simulate the model on the real context.

    The deterministic residual uses the true rate plus the *deterministic* part of the sim
    model (no noise realisation on the sim side: half the residual noise of a sim bag);
    the ADEV comparison uses a full simulation (deterministic + stochastic) of the model.

    The true rate is the real bag's true-rate topic. Without one, a static record
    (:func:`moving_axes`: none) is simulated on a constant true rate (0; the Earth rate is
    the model's, the rest of the constant a bias) and the noise is compared on the measured
    rates, as for a static sim bag; a record in motion without a true rate cannot be
    simulated (its measured rate would carry the real errors into the simulation, and real
    minus sim would show the sim's terms only): ConfigError, naming the moving axes.
    """
    try:
        from fog_drift_compensator import sim as sim_pkg
        load_config = sim_pkg.load_config
        simulate_model = sim_pkg.simulate_model
    except (ImportError, AttributeError) as err:
        raise ConfigError(f'--sim-config needs the simulator (fog_drift_compensator.sim): '
                          f'{err}') from err
    config = load_config(Path(config_path))
    model = _config_model(config)
    ctx, real_rate, truth_name, notes = _context_from_bag(real_path, imu_topic)
    has_truth = truth_name is not None
    notes = [f'real {n}' for n in notes]
    if not has_truth:
        moving = moving_axes(ctx.t_s, real_rate)
        if moving:
            raise ConfigError(
                f'{real_path}: the recording moves on axis '
                + ', '.join(f'{a} (1 s means vary by {v / 3600.0:.3g} deg/s RMS)'
                            for a, v in moving.items())
                + ' and has no true-rate topic (/truth/angular_velocity, *ground_truth*, '
                '*reference*, Twist or Odometry rates): --sim-config cannot simulate its '
                'motion; record the true rate, or simulate the scenario yourself and pass '
                'the bag as --sim')
        ctx.true_rate_dph = np.zeros_like(real_rate)
    lat = next((e['earth_rate']['latitude_deg'] for e in model.values() if 'earth_rate' in e),
               None)
    if has_truth and lat is not None:
        # the truth topic is the true inertial rate *including* Earth rate (as fogdc
        # simulate writes it); the context wants it without, the model adds it back
        from fog_drift_compensator.physics.effects import earth_rate_sensor_dph

        ctx.true_rate_dph = ctx.true_rate_dph - earth_rate_sensor_dph(ctx, lat)
        notes.append('true-rate topic taken to include Earth rate; removed at the sim '
                     f'latitude {lat} deg before simulating')
    rng = np.random.default_rng(seed)
    det, _ = split_model(model)
    out_det = simulate_model(det, ctx, rng)
    out_full = simulate_model(model, ctx, rng)
    true = np.asarray(out_full.true_dph)
    ref = np.asarray(out_det.measured_dph)
    full = np.asarray(out_full.measured_dph)
    if has_truth:
        notes.append(f'motion source: true-rate topic {truth_name!r} of the real bag')
        real_err, sim_err = real_rate - true, full - true
    else:
        notes.append('motion source: real bag has no true-rate topic and is static on every '
                     'axis: simulated on a constant true rate; noise statistics (ADEV) '
                     'compared on the measured rates')
        real_err = real_rate - real_rate.mean(axis=0)
        sim_err = full - full.mean(axis=0)
    return DiagnosisPair(
        t_s=ctx.t_s, real_dph=real_rate, ref_dph=ref, true_rate_dph=true,
        real_error_dph=real_err,
        sim_error_dph=sim_err,
        orientation_xyzw=ctx.orientation_xyzw, temperature_degC=ctx.temperature_degC,
        accel_g=ctx.accel_g, mag_gauss=ctx.mag_gauss, sim_model=model,
        sim_config=config if isinstance(config, dict) else None, ref_noise_factor=1,
        notes=notes, sim_context=ctx)


def _config_model(config) -> dict:
    """The ``{axis: {effect: params}}`` model of a loaded sim config (``effects``)."""
    model = config.get('effects') if isinstance(config, dict) else None
    if not isinstance(model, dict):
        raise ConfigError('sim config has no effects section {axis: {effect: params}}')
    return model


def pair_from_sim_outputs(ctx_real, out_real, out_sim, ctx_sim=None,
                          sim_model: dict | None = None) -> DiagnosisPair:
    """In-memory twin of :func:`pair_from_bags` for two ``simulate_config`` results.

    What the bags would carry: real measured rate, sim measured rate, the sim's true rate
    (``/truth/angular_velocity``, Earth rate included), orientation, temperature, specific
    force and field of the real recording. ``sim_model`` (optional) lets the findings report
    totals (sim value + correction) instead of corrections.
    """
    del ctx_sim  # same scenario: the real context carries the channels
    truth = np.asarray(out_sim.true_dph)
    real = np.asarray(out_real.measured_dph)
    sim = np.asarray(out_sim.measured_dph)
    return DiagnosisPair(
        t_s=ctx_real.t_s - ctx_real.t_s[0], real_dph=real, ref_dph=sim, true_rate_dph=truth,
        real_error_dph=real - truth, sim_error_dph=sim - truth,
        orientation_xyzw=ctx_real.orientation_xyzw, temperature_degC=ctx_real.temperature_degC,
        accel_g=ctx_real.accel_g, mag_gauss=ctx_real.mag_gauss, sim_model=sim_model,
        ref_noise_factor=2)
