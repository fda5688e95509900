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


def test_sigterm_stops_a_command_and_leaves_no_file(tmp_path):
    """SIGTERM (``timeout``, systemd, a batch scheduler) is handled like Ctrl-C: one
    ``error:`` line, exit 143, and the temp file of the output removed (a 176 MB
    ``.o.mcap.*.tmp`` was left behind)."""
    import signal

    import yaml

    cfg = yaml.safe_load((BAG.parents[1] / 'config' / 'sim' / 'static.yaml').read_text())
    cfg['duration_s'] = 10_000.0  # 10^6 samples: the replay runs for seconds
    (tmp_path / 'long.yaml').write_text(yaml.safe_dump(cfg))
    bag = tmp_path / 'long.mcap'
    subprocess.run([FOGDC, 'simulate', str(tmp_path / 'long.yaml'), '-o', str(bag)],
                   check=True, capture_output=True, timeout=300)
    out_dir = tmp_path / 'out'
    out_dir.mkdir()
    p = subprocess.Popen([FOGDC, 'replay', str(bag), '-o', str(out_dir / 'o.mcap'),
                          '--progress', 'always'], stderr=subprocess.PIPE, text=True)
    try:
        line = p.stderr.readline()  # the first progress line: replay is writing
        assert line.startswith('replay:'), line
        p.send_signal(signal.SIGTERM)
        err = p.communicate(timeout=60)[1]
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 128 + signal.SIGTERM, err
    assert 'error: terminated (SIGTERM)' in err and 'Traceback' not in err
    assert list(out_dir.iterdir()) == []
