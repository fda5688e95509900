"""``fogdc simulate``: run a simulation config and write the recording to MCAP."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from fog_drift_compensator.commands.convert import check_mcap_output
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.fileio import refuse_overwriting_inputs
from fog_drift_compensator.frames import DPH_PER_RADPS, G0
from fog_drift_compensator.io.types import ImuArrays, ScalarArrays, Vector3Arrays
from fog_drift_compensator.io.writer import McapWriter
from fog_drift_compensator.sim.config import load_config, simulate_config

DESCRIPTION = """\
Simulate a fiber-optic gyro (3 axes) with the error effects of the physics catalog
(shared PHYSICS.md ids and parameter names, per axis) on a scenario (static,
multi_position, rate_table, vehicle) with a temperature profile, and write an MCAP bag
(ROS 2 CDR; rosbags, the mcap library and Foxglove read it). The config format, every key
and its unit: config/sim/README.md. Same config and seed give a bit-identical bag.

Topics (SI units, REP 103):
  /imu/data_raw            sensor_msgs/Imu: orientation (sensor->ENU), measured angular
                           velocity (rad/s), specific force (m/s^2)
  /imu/temperature         sensor_msgs/Temperature (degC)
  /imu/mag                 sensor_msgs/MagneticField (T), when the config enables it
  /truth/angular_velocity  geometry_msgs/Vector3Stamped: true inertial rate incl. Earth
                           rate (rad/s)
  /truth/drift             geometry_msgs/Vector3Stamped: everything the sensor adds except
                           white noise and quantization (rad/s)
The output must end in .mcap; an existing one is replaced only with --overwrite. It is
written to a temporary name and moved into place only on success.
"""

TOPIC_IMU = '/imu/data_raw'
TOPIC_TEMPERATURE = '/imu/temperature'
TOPIC_MAG = '/imu/mag'
TOPIC_TRUTH_RATE = '/truth/angular_velocity'
TOPIC_TRUTH_DRIFT = '/truth/drift'
#: seconds of data per write batch: topics interleave in time, memory stays bounded
BLOCK_S = 30.0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        'simulate',
        help='simulate a FOG recording from a YAML config into an MCAP bag',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument('config', metavar='CONFIG.yaml', help='simulation config (config/sim/)')
    p.add_argument('-o', '--output', required=True, metavar='OUT.mcap', help='output MCAP file')
    p.add_argument('--overwrite', action='store_true', help='replace an existing output file')
    p.add_argument('--seed', type=int, default=None,
                   help='random seed (non-negative; default: the config seed)')
    p.add_argument('--compression', choices=('auto', 'zstd', 'lz4', 'none'), default='auto',
                   help='MCAP chunk compression (default auto: zstd, else lz4, else none)')
    p.add_argument('--quiet', action='store_true', help='no summary line on stderr')
    p.set_defaults(func=run)
    return p


def write_simulation(path: str | Path, config: dict, seed: int | None = None,
                     compression: str = 'auto') -> dict:
    """Simulate ``config`` (validated) and write the bag; returns a small summary dict."""
    ctx, out = simulate_config(config, seed)
    n = len(ctx)
    start_ns = int(round(config['start_time_s'] * 1e9))
    stamps = start_ns + np.round(ctx.t_s * 1e9).astype(np.int64)
    frame = config['frame_id']
    w_meas = out.measured_dph / DPH_PER_RADPS
    w_true = out.true_dph / DPH_PER_RADPS
    drift = out.drift_dph / DPH_PER_RADPS
    accel = ctx.accel_g * G0
    block = max(1, int(BLOCK_S * ctx.rate_hz))
    with McapWriter(path, compression=compression) as writer:
        for a in range(0, n, block):
            s = slice(a, min(n, a + block))
            writer.write_imu(TOPIC_IMU, ImuArrays(stamps[s], ctx.orientation_xyzw[s],
                                                  w_meas[s], accel[s], frame_id=frame))
            writer.write_temperature(TOPIC_TEMPERATURE, ScalarArrays(
                stamps[s], ctx.temperature_degC[s], frame_id=frame))
            if ctx.mag_gauss is not None:
                writer.write_magnetic_field(TOPIC_MAG, Vector3Arrays(
                    stamps[s], ctx.mag_gauss[s] * 1e-4, frame_id=frame))
            writer.write_vector3(TOPIC_TRUTH_RATE, Vector3Arrays(stamps[s], w_true[s],
                                                                 frame_id=frame))
            writer.write_vector3(TOPIC_TRUTH_DRIFT, Vector3Arrays(stamps[s], drift[s],
                                                                  frame_id=frame))
    return {'samples': n, 'rate_hz': ctx.rate_hz, 'duration_s': float(ctx.t_s[-1]),
            'seed': config['seed'] if seed is None else seed,
            'scenario': config['scenario']['type']}


def run(args: argparse.Namespace) -> int:
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f'--seed must be >= 0, got {args.seed}')
    refuse_overwriting_inputs({'-o/--output': args.output}, [args.config])
    check_mcap_output(Path(args.output), args.overwrite)
    config = load_config(args.config)
    summary = write_simulation(args.output, config, args.seed, args.compression)
    if not args.quiet:
        sys.stderr.write(
            f"wrote {args.output}: {summary['scenario']}, {summary['samples']} samples at "
            f"{summary['rate_hz']:.6g} Hz, seed {summary['seed']}\n")
    return 0
