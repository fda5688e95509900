"""Soak of the live node: sustained rate, drops, latency and resident memory over time.

Starts ``fog-drift-node`` (shipped defaults, ``save_period_s:=0``) as its own process on a
private ROS domain (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), publishes a static FOG
recording (white noise around a bias, 10 Hz temperature) on ``/imu/data_raw`` at ``--rate``
for ``--duration`` seconds with ``header.stamp`` = the wall clock at publication, and a
third process (raw CDR subscriber) timestamps every ``/imu/data_corrected`` on arrival.
Publisher, subscriber and node are three processes, as in ``benchmarks/node_latency.py``.

Resident memory of the node (``VmRSS`` from ``/proc/PID/status``) is sampled once per second;
the growth is measured from the end of the warm-up (``--warmup``, default 10 % of the run,
at least 10 s, counted in the same stream) to the end. Drops are published minus received
over the whole run (warm-up included); latency percentiles over the whole run. As a
baseline measured in the same run, the first minute's p99 (or first 10 %) is compared with
the last one's (ratio): a node that slows down over time shows a ratio above one.

Prints JSON with units in the keys::

    .venv/bin/python benchmarks/soak_node.py --duration 600 --rate 2000
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fog_drift_compensator.frames import G0

DPH = np.pi / 180.0 / 3600.0

SUBSCRIBER_SOURCE = r"""
import json, struct, sys, time
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import Imu

out_path, capacity = sys.argv[1], int(sys.argv[2])
recv = np.zeros(capacity, dtype=np.int64)
sent = np.zeros(capacity, dtype=np.int64)
n = [0]
unpack = struct.Struct('<iI').unpack_from


def on_out(raw):  # raw CDR: 4-byte encapsulation, then header.stamp (int32 sec, uint32 nsec)
    handle = sub.handle
    while raw is not None:
        now = time.time_ns()
        k = n[0]
        if k < capacity:
            sec, nsec = unpack(raw, 4)
            recv[k] = now
            sent[k] = sec * 1_000_000_000 + nsec
            n[0] = k + 1
        with handle:
            info = handle.take_message(Imu, True)
        raw = None if info is None else info[0]


last_diag = {}


def on_diag(msg):
    for st in msg.status:
        if st.name.startswith('fog_drift_compensator'):
            last_diag.clear()
            last_diag.update({kv.key: kv.value for kv in st.values})


rclpy.init()
node = rclpy.create_node('soak_subscriber')
sub = node.create_subscription(Imu, '/imu/data_corrected', on_out, 1000, raw=True)
node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    np.save(out_path, np.stack([sent[:n[0]], recv[:n[0]]]))
    with open(out_path + '.diag.json', 'w') as f:
        json.dump(last_diag, f)
    node.destroy_node()
    rclpy.try_shutdown()
"""


def vmrss_kb(pid: int) -> int:
    """Resident set size of ``pid`` in kB (``VmRSS`` of /proc/PID/status)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise RuntimeError(f'no VmRSS for pid {pid}')


def cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Publisher:
    """Publishes the input stream from this process (no executor)."""

    def __init__(self):
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Imu, Temperature

        self.rclpy = rclpy
        rclpy.init(args=[])
        self.node = rclpy.create_node('soak_publisher')
        self.pub = self.node.create_publisher(
            Imu, '/imu/data_raw', QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        )
        self.temp_pub = self.node.create_publisher(Temperature, '/imu/temperature', 10)
        self.msg = Imu()
        self.msg.header.frame_id = 'fog'
        self.msg.orientation_covariance[0] = -1.0
        for i in (0, 4, 8):
            self.msg.angular_velocity_covariance[i] = (30 * DPH) ** 2
        self.tmsg = Temperature()
        self.k = 0

    def wait_matched(self, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if (
                self.pub.get_subscription_count() > 0
                and self.node.count_subscribers('/imu/data_corrected') > 0
                and self.node.count_publishers('/imu/data_corrected') > 0
            ):
                time.sleep(1.0)
                return
            time.sleep(0.05)
        raise RuntimeError('node did not come up')

    def stream(self, rate_hz: float, n: int, t0: float, rng) -> tuple[int, int]:
        """Publish ``n`` messages on the schedule t0 + k/rate; (first, last) stamp ns."""
        m, tmsg = self.msg, self.tmsg
        noise = rng.normal(0.0, 30 * DPH, (n, 3)) + np.array([60.0, -45.0, 90.0]) * DPH
        acc = rng.normal(0.0, 2e-3, (n, 3)) + [0.0, 0.0, G0]
        period = 1.0 / rate_hz
        every_temp = max(1, int(rate_hz / 10))
        first = last = 0
        for i in range(n):
            k = self.k
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            ns = time.time_ns()
            if i == 0:
                first = ns
            last = ns
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            av = m.angular_velocity
            av.x, av.y, av.z = noise[i]
            la = m.linear_acceleration
            la.x, la.y, la.z = acc[i]
            self.pub.publish(m)
            if k % every_temp == 0:
                tmsg.header.stamp = m.header.stamp
                tmsg.temperature = 25.0
                self.temp_pub.publish(tmsg)
            self.k = k + 1
        return first, last

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def soak(duration_s: float, rate_hz: float, warmup_s: float, env: dict, seed: int = 1) -> dict:
    """Run the soak; return the figures (see the module docstring)."""
    tmp_dir = tempfile.mkdtemp(prefix='fogdc_soak_node_')
    out = Path(tmp_dir) / 'recv.npy'
    log = Path(tmp_dir) / 'node.log'
    n_total = int(round(rate_hz * duration_s))
    node_exe = str(Path(sys.executable).with_name('fog-drift-node'))
    with open(log, 'wb') as log_f:
        target = subprocess.Popen(
            [node_exe, '--ros-args', '-p', 'save_period_s:=0.0'],
            env=env, stdout=log_f, stderr=subprocess.STDOUT, start_new_session=True,
        )
    sub = subprocess.Popen(
        [sys.executable, '-c', SUBSCRIBER_SOURCE, str(out), str(n_total + 10_000)],
        env=env, start_new_session=True,
    )
    pub = Publisher()
    rng = np.random.default_rng(seed)
    rss_t_s: list[float] = []
    rss_kb: list[int] = []
    segment_first: list[int] = []
    try:
        pub.wait_matched()
        rss_start_kb = vmrss_kb(target.pid)
        cpu0 = cpu_s(target.pid)
        t0 = time.monotonic()
        per_s = int(round(rate_hz))
        first = last = None
        while pub.k < n_total:
            n = min(per_s, n_total - pub.k)
            f, last = pub.stream(rate_hz, n, t0, rng)
            segment_first.append(f)
            if first is None:
                first = f
            rss_t_s.append(time.monotonic() - t0)
            rss_kb.append(vmrss_kb(target.pid))
        wall = time.monotonic() - t0
        cpu_percent = (cpu_s(target.pid) - cpu0) / wall * 100.0
        time.sleep(2.0)  # the last outputs
        node_alive = target.poll() is None
    finally:
        pub.close()
        _stop(sub)
        _stop(target)
    stamps, recv = np.load(out)
    diag_path = Path(str(out) + '.diag.json')
    diag = json.loads(diag_path.read_text()) if diag_path.exists() else {}
    node_received = int(diag['samples_received']) if 'samples_received' in diag else None
    node_published = int(diag['samples_published']) if 'samples_published' in diag else None
    sel = (stamps >= first) & (stamps <= last)
    received = int(np.count_nonzero(sel))
    lat_ms = (recv[sel] - stamps[sel]) * 1e-6
    t_rel_s = (stamps[sel] - first) * 1e-9
    rss_t = np.asarray(rss_t_s)
    rss = np.asarray(rss_kb, dtype=float)
    after = rss_t >= warmup_s
    rss_warm_kb = float(rss[after][0]) if after.any() else float(rss[-1])
    window_s = min(60.0, duration_s / 10.0)
    early = lat_ms[t_rel_s < window_s]
    late = lat_ms[t_rel_s >= t_rel_s.max() - window_s] if received else lat_ms

    def p99(x):
        return float(np.percentile(x, 99)) if x.size else None

    log_text = log.read_text(errors='replace')
    shutil.rmtree(tmp_dir, ignore_errors=True)
    return {
        'duration_s': duration_s,
        'rate_hz': rate_hz,
        'load_average_1min_end': round(os.getloadavg()[0], 2),
        'achieved_rate_hz': n_total / wall,
        'sent': n_total,
        'received': received,
        'drops': n_total - received,
        'drop_fraction': (n_total - received) / n_total,
        # where the drops happen: node input (best-effort queue), core rejections, output
        'node_samples_received': node_received,
        'node_samples_published': node_published,
        'drops_at_node_input': None if node_received is None else n_total - node_received,
        'drops_after_node_output': (None if node_published is None
                                    else node_published - received),
        'node_rejected': {k: v for k, v in diag.items() if k.startswith('rejected_')},
        'node_largest_batch': diag.get('largest_batch'),
        'duplicates': int(sel.sum() - np.unique(stamps[sel]).size),
        'latency_p50_ms': float(np.percentile(lat_ms, 50)) if received else None,
        'latency_p99_ms': p99(lat_ms),
        'latency_p999_ms': float(np.percentile(lat_ms, 99.9)) if received else None,
        'latency_max_ms': float(lat_ms.max()) if received else None,
        'latency_p99_first_window_ms': p99(early),
        'latency_p99_last_window_ms': p99(late),
        'latency_p99_ratio_last_over_first': (
            p99(late) / p99(early) if early.size and late.size else None
        ),
        'latency_window_s': window_s,
        'warmup_s': warmup_s,
        'rss_at_start_kb': rss_start_kb,
        'rss_after_warmup_kb': rss_warm_kb,
        'rss_end_kb': float(rss[-1]),
        'rss_max_kb': float(rss.max()),
        'rss_growth_after_warmup_mb': (float(rss[-1]) - rss_warm_kb) / 1024.0,
        'rss_max_growth_after_warmup_mb': (float(rss[after].max()) - rss_warm_kb) / 1024.0
        if after.any() else 0.0,
        'node_cpu_percent': cpu_percent,
        'node_alive_at_end': node_alive,
        'node_log_errors': sum('[ERROR]' in ln for ln in log_text.splitlines()),
        'node_log_warnings': sum('[WARN]' in ln for ln in log_text.splitlines()),
        'node_log_warning_lines': [ln for ln in log_text.splitlines() if '[WARN]' in ln][:5],
        'rss_samples_kb': [int(x) for x in rss[:: max(1, len(rss) // 60)]],
        'machine_cpus': os.cpu_count(),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=600.0, help='seconds of streaming')
    ap.add_argument('--rate', type=float, default=2000.0, help='input rate, Hz')
    ap.add_argument('--warmup', type=float, default=None,
                    help='seconds before the memory baseline (default max(10, 10 %% of run))')
    ap.add_argument('--domain', type=int, default=150 + os.getpid() % 50)
    args = ap.parse_args(argv)
    warmup = args.warmup if args.warmup is not None else max(10.0, 0.1 * args.duration)
    env = dict(
        os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(args.domain)
    )
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(args.domain))
    print(json.dumps(soak(args.duration, args.rate, warmup, env), indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
