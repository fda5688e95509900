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


def test_startup_imports_name_modules_that_exist():
    import importlib
    import importlib.util

    from fog_drift_compensator.cli import COMMANDS

    seen = 0
    for name in COMMANDS:
        module = importlib.import_module(f'fog_drift_compensator.commands.{name}')
        for dep in getattr(module, 'STARTUP_IMPORTS', ()):
            assert importlib.util.find_spec(dep) is not None, (name, dep)
            seen += 1
    assert seen >= 4


def test_startup_imports_pause_the_collector_and_leave_it_on(tmp_path):
    """In a fresh interpreter: the command's heavy modules are imported before it runs,
    the collector is enabled again afterwards, what the imports created is frozen, and
    the command's output is what it always was."""
    out = tmp_path / 'out.mcap'
    code = (
        'import gc, sys\n'
        'from fog_drift_compensator import cli\n'
        'seen = []\n'
        'import fog_drift_compensator.commands.replay as r\n'
        'orig = r._run_one\n'
        'def spy(args):\n'
        "    seen.append(('fog_drift_compensator.replay' in sys.modules, gc.isenabled(),\n"
        '                 gc.get_freeze_count()))\n'
        '    return orig(args)\n'
        'r._run_one = spy\n'
        f'rc = cli.main(["replay", {str(BAG)!r}, "-o", {str(out)!r}])\n'
        'print(rc, seen[0][0], seen[0][1], seen[0][2] > 10000, gc.isenabled())\n')
    p = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[-1].split() == ['0', 'True', 'True', 'True', 'True']
    assert len(read_bag(out).imu['/imu/data_corrected']) == len(
        read_bag(BAG).imu['/imu/data_raw'])


def test_a_broken_yaml_file_is_one_error_line(tmp_path, capsys):
    """Every command reading YAML says where the file is broken in one line
    (``fileio.read_yaml``), not with the parser's multi-line caret block."""
    from fog_drift_compensator.cli import main

    params = tmp_path / 'p.yaml'
    params.write_text('fog_drift_compensator:\n  ros__parameters:\n    hidden_neurons: [1\n')
    config = tmp_path / 'c.yaml'
    config.write_text('rate_hz: 100.0\n\tduration_s: 10\n')
    cases = [
        (['replay', str(BAG), '-o', str(tmp_path / 'o.mcap'), '--params', str(params)],
         f"error: parameter file '{params}': invalid YAML at line 4, column 1: "),
        (['simulate', str(config), '-o', str(tmp_path / 's.mcap')],
         f"error: config '{config}': invalid YAML at line 2, column 1: "),
    ]
    for argv, start in cases:
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and err.startswith(start), err
    assert not list(tmp_path.glob('*.mcap'))
