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


@pytest.fixture
def ros_env(monkeypatch):
    """Environment for a test that starts ROS processes: loopback-only and its own domain.

    Domain ids are spread by pid so that parallel pytest sessions never share a domain.
    """
    domain = 100 + (os.getpid() * 7 + next(_domain_counter)) % 100
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    return env
