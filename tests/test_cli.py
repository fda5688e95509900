"""The ``fogdc`` console entry point (``cli.run``): exit codes, outputs and messages as
``cli.main`` gives them, with the exit's garbage-collector freeze."""

import subprocess
import sys
from pathlib import Path

from fog_drift_compensator.io.reader import read_bag

FOGDC = str(Path(sys.executable).with_name('fogdc'))
BAG = Path(__file__).resolve().parents[1] / 'bags' / 'sim_static.mcap'


def test_console_script_writes_its_output_and_exits_0(tmp_path):
    out = tmp_path / 'out.mcap'
    p = subprocess.run([FOGDC, 'replay', str(BAG), '-o', str(out)], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    b = read_bag(out)
    assert len(b.imu['/imu/data_corrected']) == len(read_bag(BAG).imu['/imu/data_raw'])


def test_console_script_error_exits_1_without_traceback(tmp_path):
    p = subprocess.run([FOGDC, 'replay', str(tmp_path / 'missing.mcap'), '-o',
                        str(tmp_path / 'o.mcap')], capture_output=True, text=True, timeout=300)
    assert p.returncode == 1
    assert p.stderr.startswith('error: ') and 'Traceback' not in p.stderr
    assert not (tmp_path / 'o.mcap').exists()
    usage = subprocess.run([FOGDC], capture_output=True, text=True, timeout=300)
    assert usage.returncode != 0 and 'usage' in usage.stderr.lower()
