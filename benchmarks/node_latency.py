"""Input -> output latency, drops and CPU of the fog_drift_compensator node vs a bare echo node.

For each rate (default 1 kHz and 2 kHz) and each target -- a bare rclpy echo node (subscribe
Imu with the node's input QoS, publish it with the node's output QoS) and the real node
(``fog-drift-node``, shipped defaults) -- this script starts the target as its own process on
a private ROS domain (loopback only), publishes a static FOG recording (white noise around a
bias, 10 Hz temperature) at the rate for ``--duration`` seconds with ``header.stamp`` = the
wall clock at publication, and timestamps every output on arrival (same host clock). A
2 s warm-up (not counted) precedes each measurement. Publisher, subscriber and target are
three processes (the subscriber takes raw CDR and reads the stamp from the bytes), so that
the measuring side does not limit what is measured.

Each target runs under each of ``--executors`` (default both): rclpy's
``SingleThreadedExecutor`` (``rclpy.spin``) and ``rclpy.experimental.EventsExecutor``; the
targets are then named ``echo_single``, ``node_single``, ``echo_events``, ``node_events``
and the node is the shipped entry point, ``fog-drift-node --executor single|events``. The
echo spins with ``spin_once`` in a ``rclpy.ok()`` loop under both (what ``rclpy.spin`` does
for the single-threaded executor; the node's ``events`` path does the same): measured with
the Jazzy wheel here, ``EventsExecutor.spin()`` in a process fed by another process
dispatched no callback at all (0 of 5000 messages echoed, the process busy at ~30 % CPU and
deaf to SIGTERM), while ``spin_once`` in a loop dispatches every one.

Prints JSON: per rate, per target ``latency_p50_ms``, ``latency_p99_ms``, ``drops`` (published
minus received), ``received``, ``cpu_percent`` (target process, user+system over the window,
100 = one core), ``achieved_rate_hz`` (what the publisher managed), and the ratios
node/echo of p99 latency and CPU measured in the same run.

    .venv/bin/python benchmarks/node_latency.py                  # 1 and 2 kHz, 30 s each
    .venv/bin/python benchmarks/node_latency.py --duration 5     # quick look
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fog_drift_compensator.frames import G0

ECHO_SOURCE = r"""
import sys
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from sensor_msgs.msg import Imu


class Echo(Node):
    def __init__(self):
        super().__init__('echo')
        self.pub = self.create_publisher(Imu, '/imu/data_corrected', QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(Imu, '/imu/data_raw', self.pub.publish, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=200,
            reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE))


rclpy.init()
node = Echo()
if sys.argv[1] == 'events':
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor()
else:
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor()
executor.add_node(node)
try:
    while rclpy.ok():  # EventsExecutor.spin() of the Jazzy wheel dispatches nothing here
        executor.spin_once(timeout_sec=0.1)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
"""

#: the shipped node entry point of this interpreter's environment
NODE_EXE = Path(sys.executable).with_name('fog-drift-node')

DPH = np.pi / 180.0 / 3600.0
#: Frame id of the input stream; the subscriber counts only messages carrying it.
FRAME_ID = f'bench{os.getpid()}'


def _cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    tick = os.sysconf('SC_CLK_TCK')
    return (int(fields[11]) + int(fields[12])) / tick  # utime + stime


SUBSCRIBER_SOURCE = r"""
import signal, struct, sys, time
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import Imu

out_path = sys.argv[1]
# only our publisher's messages count (frame id 'bench<pid>'): CDR string at byte 16
tag = sys.argv[2].encode() + b'\x00'
recv = np.zeros(1 << 21, dtype=np.int64)
sent = np.zeros(1 << 21, dtype=np.int64)
n = [0]
unpack = struct.Struct('<iI').unpack_from


def on_out(raw):  # raw CDR: 4-byte encapsulation, then header.stamp (int32 sec, uint32 nsec)
    # take what is already queued too: the executor's per-callback cost must not limit us
    handle = sub.handle
    while raw is not None:
        now = time.time_ns()
        k = n[0]
        if k < recv.shape[0] and raw[16:16 + len(tag)] == tag:
            sec, nsec = unpack(raw, 4)
            recv[k] = now
            sent[k] = sec * 1_000_000_000 + nsec
            n[0] = k + 1
        with handle:
            info = handle.take_message(Imu, True)
        raw = None if info is None else info[0]


rclpy.init()
node = rclpy.create_node('latency_subscriber')
sub = node.create_subscription(Imu, '/imu/data_corrected', on_out, 1000, raw=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    np.save(out_path, np.stack([sent[:n[0]], recv[:n[0]]]))
    node.destroy_node()
    rclpy.try_shutdown()
"""


class Publisher:
    """Publishes the input stream (this process does nothing else: no executor)."""

    def __init__(self):
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Imu, Temperature

        self.rclpy = rclpy
        rclpy.init(args=[])
        self.node = rclpy.create_node('latency_publisher')
        self.Imu = Imu
        self.Temperature = Temperature
        self.pub = self.node.create_publisher(
            Imu, '/imu/data_raw', QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        )
        self.temp_pub = self.node.create_publisher(Temperature, '/imu/temperature', 10)

    def wait_matched(self, timeout_s=60.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if (
                self.pub.get_subscription_count() > 0
                and self.node.count_subscribers('/imu/data_corrected') > 0
                and self.node.count_publishers('/imu/data_corrected') > 0
            ):
                time.sleep(1.0)  # let the output side finish matching too
                return
            time.sleep(0.05)
        raise RuntimeError('target did not come up')

    def stream(self, rate_hz, duration_s, rng):
        """Publish at ``rate_hz``; return (first stamp ns, last stamp ns, count, seconds)."""
        m = self.Imu()
        m.header.frame_id = FRAME_ID
        m.orientation_covariance[0] = -1.0
        m.angular_velocity_covariance[0] = m.angular_velocity_covariance[
            4
        ] = m.angular_velocity_covariance[8] = (30 * DPH) ** 2
        tmsg = self.Temperature()
        n = int(rate_hz * duration_s)
        noise = rng.normal(0.0, 30 * DPH, (n, 3)) + np.array([60.0, -45.0, 90.0]) * DPH
        acc = rng.normal(0.0, 2e-3, (n, 3)) + [0.0, 0.0, G0]
        period = 1.0 / rate_hz
        every_temp = max(1, int(rate_hz / 10))
        t0 = time.monotonic()
        first = last = 0
        for k in range(n):
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            ns = time.time_ns()
            if k == 0:
                first = ns
            last = ns
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            av = m.angular_velocity
            av.x, av.y, av.z = noise[k]
            la = m.linear_acceleration
            la.x, la.y, la.z = acc[k]
            self.pub.publish(m)
            if k % every_temp == 0:
                tmsg.header.stamp = m.header.stamp
                tmsg.temperature = 25.0
                self.temp_pub.publish(tmsg)
        return first, last, n, time.monotonic() - t0

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def _stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def measure(target_cmd, env, rate_hz, duration_s, seed, tmp_dir):
    out = Path(tmp_dir) / f'recv_{os.getpid()}_{int(rate_hz)}_{seed}.npy'
    target = subprocess.Popen(
        target_cmd,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    sub = subprocess.Popen(
        [sys.executable, '-c', SUBSCRIBER_SOURCE, str(out), FRAME_ID],
        env=env,
        start_new_session=True,
    )
    pub = Publisher()
    rng = np.random.default_rng(seed)
    try:
        pub.wait_matched()
        pub.stream(rate_hz, 2.0, rng)  # warm-up, not counted
        time.sleep(0.5)
        cpu0, sub0, pub0 = _cpu_s(target.pid), _cpu_s(sub.pid), _cpu_s(os.getpid())
        w0 = time.monotonic()
        first, last, sent, elapsed = pub.stream(rate_hz, duration_s, rng)
        wall = time.monotonic() - w0
        cpu = (_cpu_s(target.pid) - cpu0) / wall * 100.0
        cpu_sub = (_cpu_s(sub.pid) - sub0) / wall * 100.0
        cpu_pub = (_cpu_s(os.getpid()) - pub0) / wall * 100.0
        time.sleep(1.0)  # the last outputs
    finally:
        pub.close()
        _stop(sub)
        _stop(target)
    stamps, recv = np.load(out)
    out.unlink()
    sel = (stamps >= first) & (stamps <= last)
    n = int(np.count_nonzero(sel))
    lat_ms = (recv[sel] - stamps[sel]) * 1e-6
    return {
        'latency_p50_ms': float(np.percentile(lat_ms, 50)) if n else None,
        'latency_p99_ms': float(np.percentile(lat_ms, 99)) if n else None,
        'latency_max_ms': float(lat_ms.max()) if n else None,
        'drops': int(sent - n),
        'received': n,
        'sent': int(sent),
        'achieved_rate_hz': sent / elapsed,
        'cpu_percent': cpu,
        'harness_subscriber_cpu_percent': cpu_sub,
        'harness_publisher_cpu_percent': cpu_pub,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=30.0, help='seconds per measurement')
    ap.add_argument(
        '--rates', type=float, nargs='+', default=[1000.0, 2000.0], help='input rates, Hz'
    )
    # outside the test suite's domains (100-199, tests/conftest.py)
    ap.add_argument('--domain', type=int, default=200 + os.getpid() % 30)
    ap.add_argument('--executors', nargs='+', choices=('single', 'events'),
                    default=['single', 'events'],
                    help='rclpy executors to measure, each for the echo and the node: '
                         'SingleThreadedExecutor (what rclpy.spin uses) and '
                         'rclpy.experimental.EventsExecutor')
    args = ap.parse_args(argv)
    env = dict(
        os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(args.domain)
    )
    os.environ.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(args.domain))
    node_args = ['--ros-args', '-p', 'save_period_s:=0.0']
    targets = {}
    for ex in args.executors:
        sfx = '' if ex == 'single' and len(args.executors) == 1 else f'_{ex}'
        targets[f'echo{sfx}'] = [sys.executable, '-c', ECHO_SOURCE, ex]
        targets[f'node{sfx}'] = [str(NODE_EXE), '--executor', ex, *node_args]
    import tempfile

    tmp_dir = tempfile.mkdtemp(prefix='fogdc_latency_')
    load_start = os.getloadavg()[0]
    result = {'duration_s': args.duration, 'machine_cpus': os.cpu_count(), 'rates': {}}
    for rate in args.rates:
        per = {}
        for name, cmd in targets.items():
            per[name] = measure(cmd, env, rate, args.duration, int(rate), tmp_dir)
        names = [k[4:] for k in targets if k.startswith('echo')]
        for sfx in names:
            e, n = per[f'echo{sfx}'], per[f'node{sfx}']
            if e['latency_p99_ms'] and n['latency_p99_ms']:
                per[f'p99_latency_ratio_node_over_echo{sfx}'] = (n['latency_p99_ms']
                                                                 / e['latency_p99_ms'])
                per[f'p50_latency_ratio_node_over_echo{sfx}'] = (n['latency_p50_ms']
                                                                 / e['latency_p50_ms'])
            per[f'cpu_ratio_node_over_echo{sfx}'] = (n['cpu_percent']
                                                     / max(e['cpu_percent'], 1e-9))
        if len(names) == 2:  # both executors: the node on each against the single echo
            base = per[f'echo{names[0]}']['latency_p99_ms']
            for sfx in names:
                p99 = per[f'node{sfx}']['latency_p99_ms']
                if base and p99:
                    per[f'p99_ratio_node{sfx}_over_echo{names[0]}'] = p99 / base
        result['rates'][f'{rate:g}_hz'] = per
    # other processes on the machine compete with all three processes measured here
    result['load_average_1min_start'] = load_start
    result['load_average_1min_end'] = os.getloadavg()[0]
    import shutil

    shutil.rmtree(tmp_dir, ignore_errors=True)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
