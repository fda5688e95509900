"""``fogdc demo``: simulate a FOG recording, replay it through the compensator, summarise.

:func:`simulate_recording` runs the project's simulator (``sim.config.simulate_config``,
the physics catalog of PHYSICS.md) on an embedded config per scenario (:func:`sim_config`);
:func:`write_fog_bag` writes the recording as MCAP with its truth topics.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

SCENARIOS = ('static', 'thermal_ramp', 'vehicle')

#: Heavy modules ``run`` imports (``cli`` imports them first with the collector paused).
STARTUP_IMPORTS = ('fog_drift_compensator.replay', 'fog_drift_compensator.sim.config')

DESCRIPTION = """\
Simulate a 30 min, 100 Hz FOG recording in memory (static, heated from 20 to 45 degC,
with a warm-up transient, temperature and temperature-rate sensitivities, bias instability
and angle random walk), write it to a temporary MCAP, replay it through the compensator
exactly as `fogdc replay` does and print drift RMS error (deg/h) and heading error (deg),
raw vs corrected. No arguments needed; nothing is written outside a temp directory."""


def sim_config(scenario: str = 'thermal_ramp', duration_s: float = 1800.0,
               rate_hz: float = 100.0, seed: int = 0) -> dict:
    """Embedded simulator config (``config/sim/README.md`` format) of a demo scenario.

    A tactical FOG: per-axis constant bias, warm-up transient, temperature and
    temperature-rate sensitivities, bias instability, a slow ramp and angle random walk.
    No Earth rate (the compensator runs without a latitude in the demo). 'static': near
    constant temperature; 'thermal_ramp': 20 -> 45 degC at 1.25 degC/min, then held;
    'vehicle': drives with stops while warming up 20 -> 35 degC.
    """
    from fog_drift_compensator.errors import ConfigError

    if scenario not in SCENARIOS:
        raise ConfigError(f'scenario must be one of {SCENARIOS}, got {scenario!r}')
    temperature = {
        'static': {'type': 'sinusoid', 'mean_degC': 25.0, 'amplitude_degC': 0.3,
                   'period_s': 900.0},
        'thermal_ramp': {'type': 'ramps', 'start_degC': 20.0,
                         'segments': [{'rate_degC_per_min': 1.25, 'duration_s': 1200.0}]},
        'vehicle': {'type': 'warmup', 'start_degC': 20.0, 'final_degC': 35.0,
                    'tau_s': 900.0},
    }[scenario]
    motion = ({'type': 'vehicle', 'stop_s': 60.0, 'drive_s': 120.0} if scenario == 'vehicle'
              else {'type': 'static'})
    effects = {
        'all': {
            'angle_random_walk': {'arw_deg_rt_h': 0.02},
            'bias_instability': {'bi_dph': 0.3},
            'warmup_transient': {'amplitude_dph': 2.0, 'tau_s': 300.0},
            'temperature_bias': {'coef_dph_per_degC': 0.1},
            'thermal_gradient_bias': {'coef_dph_per_degC_per_min': 1.0},
            'rate_ramp': {'ramp_dph_per_h': 0.5},
        },
        'x': {'constant_bias': {'bias_dph': 3.0}},
        'y': {'constant_bias': {'bias_dph': -2.0}},
        'z': {'constant_bias': {'bias_dph': 4.0}},
    }
    if scenario == 'vehicle':
        effects['all']['scale_factor'] = {'sf_ppm': 100.0}
        effects['all']['g_sensitivity'] = {'coef_dph_per_g': 0.1}
    return {'description': f'fogdc demo: {scenario}', 'rate_hz': float(rate_hz),
            'duration_s': float(duration_s), 'seed': int(seed), 'frame_id': 'imu',
            'scenario': motion, 'temperature': temperature, 'effects': effects}


def simulate_recording(scenario: str = 'thermal_ramp', duration_s: float = 1800.0,
                       rate_hz: float = 100.0, seed: int = 0,
                       rng: np.random.Generator | None = None) -> dict:
    """A demo recording from the project simulator (:func:`sim_config` of ``scenario``).

    ``rng`` given: the seed is drawn from it (reproducible with a seeded generator).

    Returns
    -------
    dict with ``t_s`` (N,), ``gyro_radps``, ``truth_rate_radps``, ``truth_drift_radps``,
    ``accel_mps2``, ``orientation_xyzw`` (N, 4), ``temperature_degC`` (N,), ``stationary``
    (N,) bool, ``rate_hz`` and ``source``. measured = truth + drift + white noise.
    """
    import numpy as np

    from fog_drift_compensator.frames import DPH_PER_RADPS, G0
    from fog_drift_compensator.sim.config import simulate_config

    if rng is not None:
        seed = int(rng.integers(0, 2 ** 32))
    ctx, out = simulate_config(sim_config(scenario, duration_s, rate_hz, seed))
    still = ~np.any(ctx.true_rate_dph != 0.0, axis=1)
    return {
        't_s': ctx.t_s, 'gyro_radps': out.measured_dph / DPH_PER_RADPS,
        'truth_rate_radps': out.true_dph / DPH_PER_RADPS,
        'truth_drift_radps': out.drift_dph / DPH_PER_RADPS,
        'accel_mps2': ctx.accel_g * G0, 'temperature_degC': ctx.temperature_degC,
        'orientation_xyzw': ctx.orientation_xyzw, 'stationary': still,
        'rate_hz': float(rate_hz), 'source': 'the simulator of fogdc simulate',
    }


def write_fog_bag(path, rec: dict, t0_s: float = 1.7e9, temperature_rate_hz: float = 1.0,
                  frame_id: str = 'imu') -> None:
    """Write a :func:`simulate_recording` recording as MCAP: ``/imu/data_raw``,
    ``/imu/temperature`` (at ``temperature_rate_hz``), ``/truth/angular_velocity`` and
    ``/truth/drift`` (Vector3Stamped, rad/s)."""
    import numpy as np

    from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays
    from fog_drift_compensator.io.writer import McapWriter

    t = rec['t_s']
    st = np.round((t + t0_s) * 1e9).astype(np.int64)
    n = st.shape[0]
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    ocov = np.zeros((n, 9))
    ocov[:, 0] = -1.0  # no orientation
    k = max(1, int(round(rec['rate_hz'] / temperature_rate_hz)))
    with McapWriter(path) as w:
        w.write_imu('/imu/data_raw', ImuArrays(st, q, rec['gyro_radps'], rec['accel_mps2'],
                                               ocov, None, None, frame_id))
        w.write_temperature('/imu/temperature', ScalarArrays(
            st[::k], rec['temperature_degC'][::k], frame_id=frame_id))
        w.write_vector3('/truth/angular_velocity',
                        Vector3Arrays(st, rec['truth_rate_radps'], frame_id=frame_id))
        w.write_vector3('/truth/drift', Vector3Arrays(st, rec['truth_drift_radps'],
                                                      frame_id=frame_id))


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser('demo', help='simulate a FOG recording and compensate it',
                              description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', choices=SCENARIOS, default='thermal_ramp',
                   help='simulated scenario (default thermal_ramp)')
    p.add_argument('--duration', type=float, default=1800.0, metavar='S',
                   help='recording length, s (default 1800)')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--report', metavar='DIR', help='also write the replay report here')
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    import os
    import tempfile
    import time

    import numpy as np

    from fog_drift_compensator.errors import ConfigError
    from fog_drift_compensator.replay import (
        build_report,
        read_truth,
        replay_bag,
        summary_table,
        write_report,
    )

    if not (10.0 <= args.duration <= 86400.0):
        raise ConfigError(f'--duration must be in [10, 86400] s, got {args.duration}')
    t0 = time.perf_counter()
    rec = simulate_recording(args.scenario, args.duration, 100.0, args.seed)
    with tempfile.TemporaryDirectory(prefix='fogdc-demo-') as d:
        bag = os.path.join(d, 'demo.mcap')
        write_fog_bag(bag, rec)
        res = replay_bag(bag, os.path.join(d, 'corrected.mcap'), collect=True)
        truth = read_truth(bag, res.series['stamp_ns'], res.topics)
        rep = build_report(res, f'simulated {args.scenario} (seed {args.seed})', truth)
    if args.report:
        write_report(rep, args.report)
    print(f'fogdc demo: simulated {args.scenario} FOG, {args.duration:.0f} s at '
          f'{rec["rate_hz"]:.0f} Hz ({rec["source"]}), replayed through the compensator '
          '(defaults)')
    print(summary_table(rep))
    dr = rep['drift_rms_error_dph']
    he = rep['heading_error']
    print(f'drift RMS error (deg/h, norm over x/y/z): raw '
          f'{float(np.linalg.norm(dr["raw"])):.3f} -> corrected '
          f'{float(np.linalg.norm(dr["corrected"])):.3f}')
    print(f'heading error at the end (deg): raw {he["end_raw_deg"]:.3f} -> corrected '
          f'{he["end_corrected_deg"]:.3f}')
    print(f'done in {time.perf_counter() - t0:.1f} s')
    sys.stdout.flush()
    return 0
