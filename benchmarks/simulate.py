#!/usr/bin/env python3
"""Simulator + bag writing speed (issue 3, 'Speed'): 10^6 samples x 3 axes, every effect.

Times, in the same run: the sensor model on a vehicle scenario with every PHYSICS.md effect
on all three axes, and writing the five topics (Imu, Temperature, MagneticField, two
Vector3Stamped) with io.writer.McapWriter. Baseline for the writer: the python ``mcap``
Writer's per-message ``add_message`` on the same CDR payloads (measured on a subset and
scaled per message). Prints one JSON object.

Usage: python benchmarks/simulate.py [--samples 1000000] [--baseline-samples 50000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from fog_drift_compensator.commands.simulate import write_simulation
from fog_drift_compensator.sim.config import simulate_config, validate_config

EVERY_EFFECT = {
    'constant_bias': {'bias_dph': 1.0},
    'angle_random_walk': {'arw_deg_rt_h': 0.05},
    'bias_instability': {'bi_dph': 0.1},
    'rate_random_walk': {'rrw_dph_rt_h': 0.1},
    'rate_ramp': {'ramp_dph_per_h': 0.1},
    'quantization': {'q_urad': 0.05},
    'gauss_markov': {'sigma_dph': 0.05, 'tau_s': 100.0},
    'temperature_bias': {'coef_dph_per_degC': 0.02, 'coef2_dph_per_degC2': 1e-3,
                         'lag_s': 60.0},
    'thermal_gradient_bias': {'coef_dph_per_degC_per_min': 0.5, 'lag_s': 10.0},
    'warmup_transient': {'amplitude_dph': 2.0, 'tau_s': 300.0},
    'earth_rate': {'latitude_deg': 45.0},
    'scale_factor': {'sf_ppm': 300.0},
    'scale_factor_asymmetry': {'asym_ppm': 50.0},
    'g_sensitivity': {'coef_dph_per_g': 0.1},
    'sinusoidal': {'amplitude_dph': 0.2, 'frequency_hz': 7.0},
    'magnetic_sensitivity': {'coef_dph_per_gauss': 0.5},
    'time_offset': {'offset_s': 0.001},
}


def config(samples: int, rate_hz: float) -> dict:
    return validate_config({
        'rate_hz': rate_hz, 'duration_s': samples / rate_hz, 'seed': 1,
        'scenario': {'type': 'vehicle'},
        'temperature': {'type': 'warmup', 'start_degC': 20.0, 'final_degC': 40.0,
                        'tau_s': 900.0},
        'magnetometer': True,
        'effects': {'all': EVERY_EFFECT,
                    'x': {'misalignment': {'angle_mrad': 1.0, 'from_axis': 'z'}},
                    'y': {'misalignment': {'angle_mrad': 1.0, 'from_axis': 'x'}},
                    'z': {'misalignment': {'angle_mrad': 1.0, 'from_axis': 'y'}}},
    })


def baseline_mcap_add_message(path: Path, bag: Path, n: int) -> float:
    """Seconds per message of mcap.Writer.add_message on the first n messages of ``bag``."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    msgs = []
    with open(bag, 'rb') as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        for _, channel, message in reader.iter_messages(log_time_order=False):
            msgs.append((channel.id, message.log_time, bytes(message.data)))
            if len(msgs) >= n:
                break
    t0 = time.perf_counter()
    with open(path, 'wb') as fh:
        writer = Writer(fh)
        writer.start(profile='ros2', library='baseline')
        ids = {}
        for cid, ch in summary.channels.items():
            sch = summary.schemas[ch.schema_id]
            sid = writer.register_schema(sch.name, sch.encoding, sch.data)
            ids[cid] = writer.register_channel(ch.topic, 'cdr', sid)
        for cid, t, data in msgs:
            writer.add_message(ids[cid], t, data, t)
        writer.finish()
    return (time.perf_counter() - t0) / len(msgs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--samples', type=int, default=1_000_000)
    ap.add_argument('--rate-hz', type=float, default=400.0)
    ap.add_argument('--baseline-samples', type=int, default=50_000,
                    help='messages written with mcap add_message for the baseline')
    args = ap.parse_args()
    cfg = config(args.samples, args.rate_hz)
    simulate_config(config(2000, args.rate_hz))  # warm-up
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bench.mcap'
        t0, c0 = time.perf_counter(), time.process_time()
        simulate_config(cfg)
        sim_s, sim_cpu = time.perf_counter() - t0, time.process_time() - c0
        t0, c0 = time.perf_counter(), time.process_time()
        write_simulation(bag, cfg)
        total_s, total_cpu = time.perf_counter() - t0, time.process_time() - c0
        size = bag.stat().st_size
        messages = 5 * args.samples
        write_s = total_s - sim_s
        base_per_msg = baseline_mcap_add_message(Path(tmp) / 'base.mcap', bag,
                                                 args.baseline_samples)
    print(json.dumps({
        'benchmark': 'simulate',
        'samples': args.samples,
        'axes': 3,
        'effects_per_axis': len(EVERY_EFFECT) + 1,
        'topics': 5,
        'messages': messages,
        'simulate_s': round(sim_s, 3),
        'simulate_and_write_s': round(total_s, 3),
        'write_s_estimate': round(write_s, 3),
        'simulate_cpu_s': round(sim_cpu, 3),
        'simulate_and_write_cpu_s': round(total_cpu, 3),
        'load_average_1min': round(os.getloadavg()[0], 2),
        'bag_mb': round(size / 1e6, 2),
        'mcap_add_message_us_per_msg': round(base_per_msg * 1e6, 2),
        'ours_write_us_per_msg': round(write_s / messages * 1e6, 3),
        'ratio_write_mcap_add_message_over_ours': round(base_per_msg * messages / write_s, 2),
        'machine': {'python': platform.python_version(), 'cpus': os.cpu_count()},
    }, indent=1))


if __name__ == '__main__':
    main()
