"""Accelerometer-aided bias observation in motion (stage of the compensator,
``accel_aiding``, on by default; a FOG gets no tilt updates from its grade preset). The
low-passed specific force cannot tell a tilt from a sustained linear acceleration: the
bias random walk grows only while the sensor tilts, so that a vehicle's speed changes and
turns, which tilt the specific force without a rotation, are not learned as bias
(``config/sim/vehicle_mems.yaml``, docs/compensation.md).

The compensator learns its bias state only while the training gate is open (at rest or
against a reference). In motion the horizontal components of the gyro bias are still
observable from the direction of gravity: a gyro-integrated attitude tilts away from the
accelerometer's gravity direction at the rate of the bias error perpendicular to gravity,
and as the body turns every body axis passes through the horizontal plane. This stage runs
a light attitude (gravity-direction) tracker on the compensated rate and an error-state
Kalman filter whose tilt innovation yields a correction delta(k) (3,) of the compensator's
drift, drift'(k) = drift(k) + delta(k):

- attitude q (sensor -> level frame, heading free) integrated with omega - drift - delta;
- specific force rotated into the level frame and low-passed (time constant
  ``AID_ACCEL_TAU_S``): linear accelerations average out over it (the velocity stays
  bounded), gravity does not;
- every ``AID_INTERVAL_S`` an update of the error state x = [phi_x, phi_y, e_x, e_y, e_z]
  (level-frame tilt error; bias error of the compensated rate, sensor frame; below: the
  scale-factor states):

      phi' = R(q) e                     (the tilt error grows with the bias error)
      z = [a_x, a_y] / |a| = [phi_y, -phi_x] + v     (low-passed specific force)
      Q: e a random walk of density sqrt(sigma^2 dt) / ``accel_aiding_tau_s`` (the
         measured angle random walk over a time; 0 = the grade's, ``GRADE_PRESETS``: a
         FOG gets no tilt updates), growing only over intervals whose mean rotation rate
         about the horizontal axes is at least ``accel_aiding_tilt_rate_radps``: while the
         sensor does not tilt, the tilt cannot tell a change of the bias from a sustained
         acceleration (a car's speed changes and turns, ``config/sim/vehicle_mems.yaml``),
         so the estimate is held; or, with ``accel_aiding_rotation_rw`` > 0 (and no time
         given), one of density ``accel_aiding_rotation_rw`` |omega_h| instead (omega_h
         the mean rotation rate about the horizontal axes over the interval: the error
         that moves in motion is taken as the rate-dependent one, scale factor and
         misalignment, as the rotation changes; a level vehicle gives it none, so its
         speed changes and turns are not learned as bias); phi the gyro's white noise
         (sigma^2 the rest detector's measured variance, dt its sample interval)
      R: ``accel_aiding_tilt_std_rad``^2 times 2 tau / interval (the low-passed
         measurement is correlated over tau: one independent measurement per 2 tau), plus
         2 | |a| - g | / g: a sustained horizontal acceleration h (a turn) tilts the
         low-passed specific force by h / g and lengthens it by h^2 / (2 g)

  only while | |a| - g | < ``AID_ACCEL_GATE`` g (g: the mean |a| at rest); the estimate
  is injected (attitude corrected, delta += e) and the error state reset;
- with the training gate open the compensator's own bias state learns the bias directly,
  much better than the tilt does: delta fades with the larger of the Kalman gain of that
  state's random walk, K = P / (P + sigma^2) (a shadow of its variance P, propagated as in
  :func:`~fog_drift_compensator.compensator._bias_state_kernel`), and a fade of
  ``AID_REST_FADE_S``; the bias error's variance in this filter is reset to that P.

With ``accel_aiding_scale_std`` > 0 the error state also holds a per-axis scale-factor error
s (x = [phi, e, s], phi' = R(q) (e + diag(omega) s), prior std ``accel_aiding_scale_std``,
kept through rests) and the drift includes s times the compensated rate; off by default
(docs/compensation.md).

While the grade (fixed, or measured) gives no tilt updates (a FOG) the tracker is off and
its correction zero; it is initialised from the specific force when a grade with updates is
measured. The heading component (bias along gravity) is not observable here and is left to the rest
phases. The tracker is initialised from the first specific force (tilt only) and is not
saved in the state file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fog_drift_compensator.jit import njit

#: time constant of the low-pass of the level-frame specific force, s
AID_ACCEL_TAU_S = 3.0
#: interval between tilt updates, s
AID_INTERVAL_S = 0.1
#: tilt updates only while the low-passed | |a| - g | stays below this fraction of g
AID_ACCEL_GATE = 0.05
#: time constant of the mean |a| at rest (the gate's gravity), s
AID_GREF_TAU_S = 10.0
#: at rest the correction fades at least with this time constant, s
AID_REST_FADE_S = 0.3
#: error states: tilt (2), bias (3), scale factor (3)
AID_NS = 8
#: the scale-factor error's variance regrows to its prior over this time, s
AID_SCALE_RENEW_S = 3600.0
#: initial tilt variance, rad^2 (the first specific force is not exactly gravity)
AID_TILT_VAR0 = 0.05 ** 2


@dataclass
class AidingState:
    """State of the aiding stage between chunks (:func:`_aiding_kernel`)."""

    q: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))  # wxyz
    alp: np.ndarray = field(default_factory=lambda: np.zeros(3))  # low-passed level accel
    # drift correction: bias rad/s (3), scale-factor error (3)
    delta: np.ndarray = field(default_factory=lambda: np.zeros(6))
    P: np.ndarray = field(default_factory=lambda: np.zeros((AID_NS, AID_NS)))  # covariance
    # tilt sensitivity: sum R[:2] dt (bias), sum R[:2] diag(omega) dt (scale factor)
    Fs: np.ndarray = field(default_factory=lambda: np.zeros((2, 6)))
    # [have q, t_last, time accumulated since the last update, phi noise accumulated,
    #  shadow P of the compensator's bias state, stamp of its last update, |a| at rest]
    f: np.ndarray = field(default_factory=lambda: np.array(
        [0.0, math.nan, 0.0, 0.0, math.nan, math.nan, 0.0, math.nan]))


@njit(cache=True, inline='always')
def _rot(q, v, out):
    """out = R(q) v, q = [w, x, y, z]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    out[0] = (1 - 2 * (y * y + z * z)) * v[0] + 2 * (x * y - w * z) * v[1] \
        + 2 * (x * z + w * y) * v[2]
    out[1] = 2 * (x * y + w * z) * v[0] + (1 - 2 * (x * x + z * z)) * v[1] \
        + 2 * (y * z - w * x) * v[2]
    out[2] = 2 * (x * z - w * y) * v[0] + 2 * (y * z + w * x) * v[1] \
        + (1 - 2 * (x * x + y * y)) * v[2]


@njit(cache=True, inline='always')
def _grade_index(var, dts, fixed_grade, grade_arw):
    """``fixed_grade`` if >= 0, else the grade of the measured angle random walk
    sqrt(var dts) (deg/sqrt(h)) against ``grade_arw``, as the rest detector infers it."""
    if fixed_grade >= 0:
        return fixed_grade
    arw = np.sqrt(var * dts) * (180.0 / np.pi) * 60.0
    for i in range(grade_arw.shape[0] - 1):
        if arw < grade_arw[i]:
            return i
    return grade_arw.shape[0] - 1


@njit(cache=True)
def _aiding_kernel(t, g, a, drift, gate, src, noise, mask, q, alp, delta, P, Fs, f, bias_tau,
                   tilt_std, tau_b, plaus, p0, fixed_grade, grade_arw, grade_tau, scale_std,
                   rot_rw, tilt_rate, out):
    """The aiding stage over the n valid samples of a chunk (module docstring): t (n,),
    g (n, 3) rad/s, a (n, 3) m/s^2 (NaN rows = none), drift (n, 3) the compensator's drift,
    gate (n,) raw training gate, src (n, 3) training source, noise (n, 4) the rest
    detector's measured noise, mask (3,) compensated axes; state q, alp, delta, P, Fs, f in
    place (:class:`AidingState`); bias_tau the aiding's random-walk time (0 = that of the
    grade: ``fixed_grade`` >= 0, else inferred per sample from the measured angle random
    walk against ``grade_arw``, as the rest detector does; ``grade_tau`` per grade, 0 = no
    tilt updates); rot_rw > 0 the random walk per horizontal rotation (then the grade's
    time is not used, only an explicit bias_tau); the random walk in time only over
    intervals whose mean horizontal rotation rate is at least tilt_rate (rad/s);
    out (n, 3) = drift + delta."""
    n = t.shape[0]
    ab = np.empty(3)
    aw = np.empty(3)
    w = np.empty(3)
    r = np.empty(3)
    NS = AID_NS
    wc = np.empty(3)
    PHt = np.empty((NS, 2))
    Kg = np.empty((NS, 2))
    xs = np.empty(NS)
    Pn = np.empty((NS, NS))
    qc = np.empty(4)
    Rr = np.empty((2, 3))
    for k in range(n):
        have_a = np.isfinite(a[k, 0]) and np.isfinite(a[k, 1]) and np.isfinite(a[k, 2])
        var = np.inf
        for j in range(3):
            v = noise[k, j]
            if v > 1e-24 and v < var:
                var = v
        if not np.isfinite(var):
            var = np.nan
        dts = noise[k, 3]
        if not (bias_tau > 0.0 or rot_rw > 0.0) and np.isfinite(var) and np.isfinite(dts) \
                and dts > 0.0 and not grade_tau[_grade_index(var, dts, fixed_grade,
                                                             grade_arw)] > 0.0:
            # a grade without tilt updates (a FOG): the tracker is off, its correction
            # cleared; it starts anew from the specific force once a grade with updates is
            # measured (a FOG's replay does not pay for the attitude it would not use)
            f[0] = 0.0
            for j in range(6):
                delta[j] = 0.0
            for j in range(3):
                out[k, j] = drift[k, j]
            continue
        if f[0] == 0.0:  # initialise the tilt from the first specific force
            if have_a:
                an = np.sqrt(a[k, 0] ** 2 + a[k, 1] ** 2 + a[k, 2] ** 2)
                if an > 0.0:
                    ux, uy, uz = a[k, 0] / an, a[k, 1] / an, a[k, 2] / an
                    # rotation taking u onto +z: q = [1 + u.z, u x z] normalised
                    qw, qx, qy, qz = 1.0 + uz, uy, -ux, 0.0
                    nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
                    if nq > 1e-9:
                        q[0], q[1], q[2], q[3] = qw / nq, qx / nq, qy / nq, qz / nq
                    else:
                        q[0], q[1], q[2], q[3] = 0.0, 1.0, 0.0, 0.0
                    for j in range(3):
                        ab[j] = a[k, j]
                    _rot(q, ab, alp)
                    for i in range(NS):
                        for j in range(NS):
                            P[i, j] = 0.0
                    P[0, 0] = AID_TILT_VAR0
                    P[1, 1] = AID_TILT_VAR0
                    for j in range(2, 5):
                        P[j, j] = p0
                    for j in range(5, 8):
                        P[j, j] = scale_std * scale_std
                    f[0] = 1.0
                    f[1] = t[k]
                    f[2] = 0.0
                    f[3] = 0.0
            for j in range(3):
                out[k, j] = drift[k, j] + delta[j]
            continue
        dt = t[k] - f[1]
        f[1] = t[k]
        # attitude: q <- q (x) exp(w dt / 2), w the compensated rate
        for j in range(3):
            if mask[j]:
                wc[j] = g[k, j] - drift[k, j] - delta[j]
                w[j] = (wc[j] - delta[3 + j] * wc[j]) * dt
            else:
                wc[j] = g[k, j]
                w[j] = g[k, j] * dt
        th = np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        if th > 1e-12:
            s = np.sin(th / 2) / th
            c = np.cos(th / 2)
        else:
            s, c = 0.5, 1.0
        bw, bx, by, bz = c, w[0] * s, w[1] * s, w[2] * s
        a0, a1, a2, a3 = q[0], q[1], q[2], q[3]
        n0 = a0 * bw - a1 * bx - a2 * by - a3 * bz
        n1 = a0 * bx + a1 * bw + a2 * bz - a3 * by
        n2 = a0 * by - a1 * bz + a2 * bw + a3 * bx
        n3 = a0 * bz + a1 * by - a2 * bx + a3 * bw
        nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
        q[0], q[1], q[2], q[3] = n0 / nn, n1 / nn, n2 / nn, n3 / nn
        # level-frame specific force, low-passed
        if have_a and dt > 0.0:
            for j in range(3):
                ab[j] = a[k, j]
            _rot(q, ab, aw)
            al = 1.0 - np.exp(-dt / AID_ACCEL_TAU_S)
            for j in range(3):
                alp[j] += al * (aw[j] - alp[j])
        # tilt sensitivity to the bias and scale-factor errors: sum R[:2] (1, omega) dt
        w0, x0, y0, z0 = q[0], q[1], q[2], q[3]
        Rr[0, 0] = 1 - 2 * (y0 * y0 + z0 * z0)
        Rr[0, 1] = 2 * (x0 * y0 - w0 * z0)
        Rr[0, 2] = 2 * (x0 * z0 + w0 * y0)
        Rr[1, 0] = 2 * (x0 * y0 + w0 * z0)
        Rr[1, 1] = 1 - 2 * (x0 * x0 + z0 * z0)
        Rr[1, 2] = 2 * (y0 * z0 - w0 * x0)
        for i in range(2):
            for m in range(3):
                Fs[i, m] += Rr[i, m] * dt
                Fs[i, 3 + m] += Rr[i, m] * wc[m] * dt
        f[2] += dt
        if np.isfinite(var):
            f[3] += var * dts * dt  # angle random walk over dt (var dts = ARW^2)
        # the compensator's bias state at rest: shadow of its variance, delta fades by K
        rest = False
        if gate[k] and np.isfinite(var) and var > 0.0 and np.isfinite(dts) and dts > 0.0:
            rest = True
            for j in range(3):
                if mask[j] and not (np.isfinite(src[k, j])
                                    and abs(src[k, j]) < plaus + 5.0 * np.sqrt(var)):
                    rest = False
        if have_a and (gate[k] or not f[6] > 0.0):  # |a| at rest: the local gravity
            an = np.sqrt(a[k, 0] ** 2 + a[k, 1] ** 2 + a[k, 2] ** 2)
            if not f[6] > 0.0:
                f[6] = an
            elif dt > 0.0:
                f[6] += (1.0 - np.exp(-dt / AID_GREF_TAU_S)) * (an - f[6])
        if rest:
            Ps = f[4]
            if not np.isfinite(Ps):
                Ps = p0
            if np.isfinite(f[5]) and t[k] > f[5]:
                Ps += var * dts / (tau_b * tau_b) * (t[k] - f[5])
            f[5] = t[k]
            K = Ps / (Ps + var)
            Ps = (1.0 - K) * Ps
            f[4] = Ps
            if np.isfinite(f[7]) and t[k] > f[7]:  # at least the fade of AID_REST_FADE_S
                K = max(K, 1.0 - np.exp(-(t[k] - f[7]) / AID_REST_FADE_S))
            for j in range(3):  # the bias only: a scale-factor error stays
                delta[j] *= 1.0 - K
            f[7] = t[k]
        else:
            f[7] = np.nan
        if f[2] >= AID_INTERVAL_S:
            T = f[2]
            # propagate: F = [[I2, Fs], [0, I3]], Q = diag(phi noise, phi noise, rw^2 T)
            for i in range(NS):
                for j in range(NS):
                    Pn[i, j] = P[i, j]
            for i in range(2):
                for j in range(NS):
                    acc = P[i, j]
                    for m in range(6):
                        acc += Fs[i, m] * P[2 + m, j]
                    Pn[i, j] = acc
            for i in range(NS):
                for j in range(2):
                    acc = Pn[i, j]
                    for m in range(6):
                        acc += Pn[i, 2 + m] * Fs[j, m]
                    P[i, j] = acc
                for j in range(2, NS):
                    P[i, j] = Pn[i, j]
            P[0, 0] += f[3]
            P[1, 1] += f[3]
            tau_a = bias_tau
            if not tau_a > 0.0 and not rot_rw > 0.0 and np.isfinite(var) \
                    and np.isfinite(dts) and dts > 0.0:
                tau_a = grade_tau[_grade_index(var, dts, fixed_grade, grade_arw)]
            aid = (tau_a > 0.0 or rot_rw > 0.0) and np.isfinite(var) and np.isfinite(dts)
            if aid:
                # the rotation about the horizontal axes over the interval (level frame):
                # sum R[:2] omega dt, i.e. T times its mean rate
                hx = Fs[0, 3] + Fs[0, 4] + Fs[0, 5]
                hy = Fs[1, 3] + Fs[1, 4] + Fs[1, 5]
                qb = 0.0
                if tau_a > 0.0 and hx * hx + hy * hy >= (tilt_rate * T) ** 2:
                    # random walk of density ARW / tau, while the sensor tilts
                    qb = var * dts / (tau_a * tau_a) * T
                if rot_rw > 0.0:  # and of density rot_rw |omega_h|
                    qb += rot_rw * rot_rw * (hx * hx + hy * hy) / T
                for j in range(2, 5):
                    P[j, j] += qb
                for j in range(5, 8):
                    P[j, j] += scale_std * scale_std * T / AID_SCALE_RENEW_S
            if rest:  # the bias error is what the compensator's bias state has left
                for i in range(NS):
                    for j in range(2, 5):
                        if i != j:
                            P[i, j] = 0.0
                            P[j, i] = 0.0
                for j in range(2, 5):
                    P[j, j] = f[4]
            for i in range(2):
                for j in range(6):
                    Fs[i, j] = 0.0
            f[2] = 0.0
            f[3] = 0.0
            an = np.sqrt(alp[0] * alp[0] + alp[1] * alp[1] + alp[2] * alp[2])
            gr = f[6]
            dev = abs(an - gr) / gr if gr > 0.0 else np.inf
            if aid and an > 0.0 and dev < AID_ACCEL_GATE and alp[2] > 0.0:
                z0 = alp[0] / an
                z1 = alp[1] / an
                # a sustained horizontal acceleration h (a turn) tilts the low-passed
                # specific force by h / g and lengthens it by h^2 / (2 g): its variance,
                # (h / g)^2 = 2 dev, joins the measurement noise
                Rd = 2.0 * dev
                Rm = tilt_std * tilt_std * max(1.0, 2.0 * AID_ACCEL_TAU_S / T) + Rd
                # H = [[0, 1, 0, 0, 0], [-1, 0, 0, 0, 0]]: P H' columns
                for i in range(NS):
                    PHt[i, 0] = P[i, 1]
                    PHt[i, 1] = -P[i, 0]
                S00 = PHt[1, 0] + Rm
                S01 = PHt[1, 1]
                S10 = -PHt[0, 0]
                S11 = -PHt[0, 1] + Rm
                det = S00 * S11 - S01 * S10
                if det > 0.0:
                    i00, i01, i10, i11 = S11 / det, -S01 / det, -S10 / det, S00 / det
                    for i in range(NS):
                        Kg[i, 0] = PHt[i, 0] * i00 + PHt[i, 1] * i10
                        Kg[i, 1] = PHt[i, 0] * i01 + PHt[i, 1] * i11
                        xs[i] = Kg[i, 0] * z0 + Kg[i, 1] * z1
                    # P = (I - K H) P: (K H)[:, 0] = -K[:, 1], (K H)[:, 1] = K[:, 0]
                    for i in range(NS):
                        for j in range(NS):
                            Pn[i, j] = P[i, j] + Kg[i, 1] * P[0, j] - Kg[i, 0] * P[1, j]
                    for i in range(NS):
                        for j in range(i, NS):
                            v = 0.5 * (Pn[i, j] + Pn[j, i])
                            P[i, j] = v
                            P[j, i] = v
                    # inject: attitude rotated by -phi in the level frame, delta += e
                    px, py = xs[0], xs[1]
                    ang = np.sqrt(px * px + py * py)
                    if ang > 0.0:
                        sh = np.sin(0.5 * ang) / ang
                        cw, cx, cy = np.cos(0.5 * ang), -px * sh, -py * sh
                        a0, a1, a2, a3 = q[0], q[1], q[2], q[3]
                        # q <- q_c (x) q, q_c = [cw, cx, cy, 0]
                        n0 = cw * a0 - cx * a1 - cy * a2
                        n1 = cw * a1 + cx * a0 + cy * a3
                        n2 = cw * a2 - cx * a3 + cy * a0
                        n3 = cw * a3 + cx * a2 - cy * a1
                        nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
                        q[0], q[1], q[2], q[3] = n0 / nn, n1 / nn, n2 / nn, n3 / nn
                        for j in range(3):
                            r[j] = alp[j]
                        qc[0], qc[1], qc[2], qc[3] = cw, cx, cy, 0.0
                        _rot(qc, r, alp)
                    for j in range(3):
                        if mask[j]:
                            delta[j] += xs[2 + j]
                            delta[3 + j] += xs[5 + j]
        for j in range(3):
            if mask[j]:
                c = g[k, j] - drift[k, j] - delta[j]
                out[k, j] = drift[k, j] + delta[j] + delta[3 + j] * c
            else:
                out[k, j] = drift[k, j]
