"""End-to-end throughput of ``fogdc replay`` against rosbags' raw iteration, in the same run.

Builds an MCAP bag of ``--n`` (default 10^6) ``sensor_msgs/Imu`` messages of a simulated
static, heated FOG at 100 Hz (``commands.demo.simulate_recording``, so the compensator trains on
almost every sample: its heaviest path) plus a 1 Hz temperature topic, in a temporary
directory. Then, each the best of ``--repeat`` runs:

- ``fogdc replay BAG -o OUT.mcap`` as a subprocess (process start, imports, numba cache load,
  read, compensate, write two topics, atomic rename: everything);
- ``replay_bag(BAG, OUT)`` in this process (read, compensate, write the outputs; imports and
  the compiled kernels already loaded: the in-process figure, target >= 10^6 msgs/s), with
  its CPU time (all threads), and again with ``copy_inputs=False`` (the corrected Imu and
  the drift only) and with no output file (read and compensate: what the writing costs);
- rosbags ``Reader.messages()`` iterating the raw records of the same bag (no decoding), the
  issue's yardstick (target: replay <= 2x this time);
- the stages in this process: streaming read + stamp re-sort only, ``Compensator.process``
  only (on the same chunks, preloaded), writing the two output topics only;
- a breakdown of ``Compensator.process`` by function (timers wrapped around the
  denoiser, the stationary detector, the wavelon evaluation and the numba DRLS loop).

Usage::

    .venv/bin/python benchmarks/replay.py [--n 1000000] [--repeat 3]

Prints JSON (msgs/s, seconds, ratios, and whether the two targets are met).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fog_drift_compensator import compensator as comp_mod
from fog_drift_compensator.commands.demo import simulate_recording
from fog_drift_compensator.compensator import Compensator
from fog_drift_compensator.io.reader import iter_imu_chunks
from fog_drift_compensator.io.reorder import stamp_ordered
from fog_drift_compensator.io.types import ImuArrays, Vector3Arrays
from fog_drift_compensator.io.writer import McapWriter

CHUNK = 1 << 16


def best_of(repeat: int, fn):
    best, out = float('inf'), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def build(path: Path, n: int) -> None:
    rec = simulate_recording('thermal_ramp', n / 100.0, 100.0, seed=1)
    # only the two topics a live system would record (no truth topics)
    st = np.round((rec['t_s'] + 1.7e9) * 1e9).astype(np.int64)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    ocov = np.zeros((n, 9))
    ocov[:, 0] = -1.0
    from fog_drift_compensator.io.types import ScalarArrays

    with McapWriter(path) as w:
        for i in range(0, n, CHUNK):
            s = slice(i, i + CHUNK)
            w.write_imu('/imu/data_raw', ImuArrays(st[s], q[s], rec['gyro_radps'][s],
                                                   rec['accel_mps2'][s], ocov[s], None, None,
                                                   'imu'))
        w.write_temperature('/imu/temperature',
                            ScalarArrays(st[::100], rec['temperature_degC'][::100]))


def profile_compensator(chunks: list[ImuArrays], temps: list[np.ndarray]) -> dict:
    """Time Compensator.process and its main parts (wrapped timers, no source edits)."""
    from fog_drift_compensator.denoise.streaming import StreamingDenoiser
    from fog_drift_compensator.wnn.drls import DRLS
    from fog_drift_compensator.wnn.network import WaveletNetwork

    acc: dict[str, float] = {}

    def wrap(owner, name, key, is_module=False):
        orig = getattr(owner, name)

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return orig(*a, **k)
            finally:
                acc[key] = acc.get(key, 0.0) + time.perf_counter() - t0
        setattr(owner, name, timed)
        return orig

    saved = [
        (StreamingDenoiser, 'push', wrap(StreamingDenoiser, 'push', 'denoiser_push_s')),
        (Compensator, '_stationary', wrap(Compensator, '_stationary', 'stationary_detector_s')),
        (WaveletNetwork, 'hidden_output',
         wrap(WaveletNetwork, 'hidden_output', 'wavelon_hidden_output_s')),
        (DRLS, 'update_predict', wrap(DRLS, 'update_predict', 'drls_update_predict_numba_s')),
        (comp_mod, '_temperature_features',
         wrap(comp_mod, '_temperature_features', 'temperature_features_s')),
    ]
    try:
        c = Compensator()
        t0 = time.perf_counter()
        for ch, T in zip(chunks, temps, strict=True):
            c.process(ch.stamp_ns * 1e-9, ch.angular_velocity,
                      accel_mps2=ch.linear_acceleration, temperature_degC=T,
                      orientation_xyzw=ch.orientation)
        total = time.perf_counter() - t0
    finally:
        for owner, name, orig in saved:
            setattr(owner, name, orig)
    parts = {k: round(v, 3) for k, v in acc.items()}
    parts['process_total_s'] = round(total, 3)
    parts['process_rest_s'] = round(total - sum(acc.values()), 3)
    return parts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--n', type=int, default=1_000_000, help='Imu messages (default 1e6)')
    parser.add_argument('--repeat', type=int, default=3, help='runs per measurement, best kept')
    args = parser.parse_args(argv)
    n = args.n
    fogdc = str(Path(sys.executable).with_name('fogdc'))
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'in.mcap'
        out = Path(tmp) / 'out.mcap'
        build(bag, n)
        env = dict(os.environ, MPLBACKEND='Agg')

        def replay_cli() -> int:
            r = subprocess.run([fogdc, 'replay', str(bag), '-o', str(out), '--progress',
                                'never'], capture_output=True, text=True, env=env,
                               check=False)
            if r.returncode != 0:
                raise SystemExit(f'fogdc replay failed: {r.stderr}')
            return r.returncode

        replay_cli()  # warm the numba cache and the page cache once (not timed)
        t_replay, _ = best_of(args.repeat, replay_cli)

        from rosbags.rosbag2 import Reader

        def rosbags_raw() -> int:
            k = 0
            with Reader(bag) as reader:
                for _c, _t, _raw in reader.messages():
                    k += 1
            return k

        t_rosbags, k_rosbags = best_of(args.repeat, rosbags_raw)

        from fog_drift_compensator.replay import OUTPUT_COMPRESSION, replay_bag

        Compensator().process(np.arange(1000) * 0.01, np.zeros((1000, 3)))  # kernels loaded
        t_inproc, _ = best_of(args.repeat, lambda: replay_bag(bag, out))
        cpu0 = time.process_time()
        replay_bag(bag, out)
        cpu_inproc = time.process_time() - cpu0
        # the outputs alone (corrected Imu + drift), as before the inputs were copied
        out_nc = Path(tmp) / 'out_no_copy.mcap'
        t_nocopy, _ = best_of(args.repeat, lambda: replay_bag(bag, out_nc, copy_inputs=False))
        t_noout, _ = best_of(args.repeat, lambda: replay_bag(bag, None))

        def read_only():
            return list(stamp_ordered(iter_imu_chunks(bag, '/imu/data_raw', CHUNK), 4096,
                                      CHUNK))

        t_read, chunks = best_of(args.repeat, read_only)
        from fog_drift_compensator.io.reader import read_bag
        from fog_drift_compensator.replay import hold_last

        tb = read_bag(bag, ['/imu/temperature']).temperature['/imu/temperature']
        temps = [hold_last(c.stamp_ns, tb.stamp_ns, tb.value, 5.0) for c in chunks]

        def comp_only():
            c = Compensator()
            res = []
            for ch, T in zip(chunks, temps, strict=True):
                res.append(c.process(ch.stamp_ns * 1e-9, ch.angular_velocity,
                                     accel_mps2=ch.linear_acceleration, temperature_degC=T,
                                     orientation_xyzw=ch.orientation))
            return res

        t_comp, results = best_of(args.repeat, comp_only)

        def write_only():
            with McapWriter(Path(tmp) / 'w.mcap', compression=OUTPUT_COMPRESSION) as w:
                for ch, r in zip(chunks, results, strict=True):
                    w.write_imu('/imu/data_corrected', ImuArrays(
                        ch.stamp_ns, ch.orientation, r.corrected_radps, ch.linear_acceleration,
                        ch.orientation_covariance, ch.angular_velocity_covariance,
                        ch.linear_acceleration_covariance, ch.frame_id))
                    w.write_vector3('/imu/drift', Vector3Arrays(ch.stamp_ns, r.drift_radps,
                                                                frame_id=ch.frame_id))

        t_write, _ = best_of(args.repeat, write_only)
        t_py = best_of(args.repeat, lambda: subprocess.run(
            [sys.executable, '-c', 'import fog_drift_compensator.cli'], check=True))[0]
        breakdown = profile_compensator(chunks, temps)
        size_mb = bag.stat().st_size / 1e6
        out_mb = out.stat().st_size / 1e6
        out_nc_mb = out_nc.stat().st_size / 1e6

    rate = n / t_replay
    result = {
        'messages': n,
        'bag_size_mb': round(size_mb, 1),
        'output_size_mb': round(out_mb, 1),
        'output_no_copy_inputs_size_mb': round(out_nc_mb, 1),
        'replay_end_to_end_s': round(t_replay, 3),
        'replay_end_to_end_msgs_per_s': round(rate),
        'rosbags_raw_iter_s': round(t_rosbags, 3),
        'rosbags_raw_iter_msgs_per_s': round(k_rosbags / t_rosbags),
        'ratio_replay_vs_rosbags_raw_iter': round(t_replay / t_rosbags, 2),
        'target_500k_msgs_per_s_met': bool(rate >= 500_000),
        'target_ratio_le_2_met': bool(t_replay <= 2.0 * t_rosbags),
        'replay_in_process_s': round(t_inproc, 3),
        'replay_in_process_msgs_per_s': round(n / t_inproc),
        'ratio_in_process_vs_rosbags_raw_iter': round(t_inproc / t_rosbags, 2),
        'target_in_process_1M_msgs_per_s_met': bool(n / t_inproc >= 1_000_000),
        'replay_in_process_cpu_s': round(cpu_inproc, 3),  # all threads of this process
        'replay_in_process_no_copy_inputs_s': round(t_nocopy, 3),
        'replay_in_process_no_copy_inputs_msgs_per_s': round(n / t_nocopy),
        'replay_in_process_no_output_s': round(t_noout, 3),  # read + compensate, no writing
        'replay_in_process_no_output_msgs_per_s': round(n / t_noout),
        'output_compression': OUTPUT_COMPRESSION,
        'stage_read_and_sort_s': round(t_read, 3),
        'stage_compensator_s': round(t_comp, 3),
        'stage_compensator_msgs_per_s': round(n / t_comp),
        'stage_write_two_topics_s': round(t_write, 3),  # corrected Imu + drift
        'python_start_and_cli_import_s': round(t_py, 3),
        'compensator_breakdown_s': breakdown,
        'chunk_size': CHUNK,
        'cpu_count': os.cpu_count(),
        'load_avg_1min': round(os.getloadavg()[0], 2),
        'python': platform.python_version(),
        'repeat': args.repeat,
    }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
