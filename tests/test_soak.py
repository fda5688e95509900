"""Load: 10 minutes at 2 kHz through the live node, and a 1 h 1 kHz bag through replay.

Both are ``slow`` (``make soak``, not ``make test``) and run the measurement code of
``benchmarks/soak_node.py`` and ``benchmarks/soak_replay.py`` (the scripts print the same
figures as JSON). Targets from the reliability issue:

- node, 10 min at 2 kHz: drops counted, target zero; p99 latency reported (printed, not
  asserted: wall times are not test outcomes); resident memory (``VmRSS``) growth after the
  warm-up below 5 MB; the node alive at the end with no error in its log.
- replay of a 1 h, 1 kHz bag (3.6 M messages): peak RSS of the ``fogdc replay`` child below
  500 MB, and no growth with the bag length (a tenth-length bag replayed in the same run is
  the baseline); every input message written, every rate finite, no temp file left.

Drops depend on the machine: on a loaded 2-core host the publisher, the node and the
subscriber compete for the CPU (docs/reliability.md has the measured figures).
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / 'benchmarks'

pytestmark = [
    pytest.mark.slow,
    pytest.mark.filterwarnings('ignore:module .sre_(parse|constants). is deprecated'),
]


def _load(name):
    spec = importlib.util.spec_from_file_location(f'bench_{name}', BENCH / f'{name}.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.ros
def test_node_soak_10_min_at_2_khz(ros_env, record_property):
    pytest.importorskip('rclpy')
    soak_node = _load('soak_node')
    res = soak_node.soak(600.0, 2000.0, 60.0, ros_env)
    print(json.dumps({k: v for k, v in res.items() if k != 'rss_samples_kb'}, indent=2))
    for key in ('drops', 'latency_p99_ms', 'rss_growth_after_warmup_mb'):
        record_property(key, res[key])
    assert res['node_alive_at_end']
    assert res['node_log_errors'] == 0
    assert res['duplicates'] == 0
    assert res['rss_max_growth_after_warmup_mb'] < 5.0
    assert res['drops'] == 0, f"{res['drops']} of {res['sent']} dropped"


def test_replay_soak_1_h_at_1_khz(tmp_path, record_property):
    soak_replay = _load('soak_replay')
    res = soak_replay.soak(3600.0, 1000.0, tmp_path, [])
    print(json.dumps(res, indent=2))
    full = res['runs']['full']
    record_property('peak_rss_mb', full['peak_rss_mb'])
    assert full['returncode'] == 0, full['stderr_tail']
    assert full['input_messages'] == 3_600_000
    assert full['output_messages'] == full['input_messages']
    assert full['output_non_finite'] == 0
    assert full['leftover_temp_files'] == []
    assert full['peak_rss_mb'] < 500.0
    assert res['peak_rss_ratio_full_over_tenth'] < 1.25  # memory does not grow with length
    for p in tmp_path.iterdir():
        if p.suffix == '.mcap':
            os.unlink(p)
