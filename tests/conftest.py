"""Shared fixtures: seeded RNG, and an isolated ROS 2 environment for live-graph tests."""

import itertools
import os
import signal

import numpy as np
import pytest

# DDS discovery must never leave loopback, whatever process the tests spawn.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('MPLBACKEND', 'Agg')

# Several tests stop a child process with SIGINT, as a terminal's Ctrl-C. A suite started in
# the background of a non-interactive shell (`make test &`, nohup, some CI runners) inherits
# SIGINT as ignored, and every child would inherit that too and never see the Ctrl-C. A
# Python-level handler here is reset to the default in each exec'ed child.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

_domain_counter = itertools.count(1)


@pytest.fixture
def rng():
    """A seeded generator: every test is reproducible."""
    return np.random.default_rng(20261213)


@pytest.fixture(scope='session')
def node_kernels_cached():
    """The compiled kernels a node's warm-up needs, built once in this process before the
    first node starts (``ros.node.warm_up_stream`` with and without a temperature topic):
    node processes then load them from numba's cache in about a second instead of
    compiling them inside their start-up. From an empty cache (a fresh clone) that compile
    takes 35 s on the development machine, more when it is loaded: time a node test's
    service and stream timeouts would otherwise have to absorb (two node tests of a fresh
    clone once timed out; that this was the cause is likely, not shown)."""
    from fog_drift_compensator.compensator import CompensatorConfig
    from fog_drift_compensator.ros.node import warm_up_stream

    for temperature in (True, False):
        warm_up_stream(CompensatorConfig(), temperature=temperature, reference=False,
                       stationary=False, max_batch=64)


@pytest.fixture
def ros_env(monkeypatch, node_kernels_cached):
    """Environment for a test that starts ROS processes: loopback-only and its own domain
    (and the node's kernels in numba's cache, :func:`node_kernels_cached`).

    Domain ids are spread by pid so that parallel pytest sessions never share a domain.
    """
    domain = 100 + (os.getpid() * 7 + next(_domain_counter)) % 100
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    return env
