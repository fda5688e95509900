"""No command writes its output over one of its inputs (``fileio.refuse_overwriting_inputs``):
an output path that names an input (by any path: relative, through a symlink) is refused
with one ``error:`` line and exit 1 before anything is read, and the input is unchanged."""

import shutil
from pathlib import Path

import pytest

from fog_drift_compensator import cli
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.fileio import refuse_overwriting_inputs

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / 'bags' / 'sim_static.mcap'
SIM_YAML = ROOT / 'config' / 'sim' / 'static.yaml'


@pytest.fixture
def inputs(tmp_path):
    bag = tmp_path / 'in.mcap'
    shutil.copyfile(BAG, bag)
    (tmp_path / 'link.mcap').symlink_to(bag)
    (tmp_path / 'sim.csv').write_text('t,gx,gy,gz\n0,0,0,0\n0.01,0,0,0\n')
    (tmp_path / 'link.csv.mcap').symlink_to(tmp_path / 'sim.csv')
    cfg = tmp_path / 'sim.yaml'
    shutil.copyfile(SIM_YAML, cfg)
    return tmp_path


CASES = {
    'replay': ['replay', 'in.mcap', '-o', 'in.mcap'],
    'replay through a symlink': ['replay', 'in.mcap', '-o', 'link.mcap'],
    'replay by another path': ['replay', 'in.mcap', '-o', '../{dir}/in.mcap'],
    'allan --json': ['allan', 'in.mcap', '--json', 'in.mcap'],
    'allan --plot': ['allan', 'in.mcap', '--json', 'a.json', '--plot', 'link.mcap'],
    'diagnose --json': ['diagnose', '--real', 'in.mcap', '--sim', 'link.mcap', '--json',
                        'in.mcap'],
    'simulate': ['simulate', 'sim.yaml', '-o', 'sim.yaml'],
    'tune --out': ['tune', 'in.mcap', '--space', 'sim.yaml', '--out', 'sim.yaml'],
    'convert --overwrite': ['convert', 'sim.csv', '-o', 'link.csv.mcap', '--overwrite'],
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_output_naming_an_input_is_refused_and_the_input_kept(case, inputs, monkeypatch,
                                                              capsys):
    monkeypatch.chdir(inputs)
    before = {p.name: p.read_bytes() for p in inputs.iterdir() if p.is_file()}
    argv = [a.format(dir=inputs.name) for a in CASES[case]]
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == 1, err
    assert err.startswith('error: ') and 'replace that input' in err, err
    assert 'Traceback' not in err
    after = {p.name: p.read_bytes() for p in inputs.iterdir() if p.is_file()}
    assert after == before  # nothing replaced, nothing added (no temp file left)


def test_existing_file_inside_an_input_directory_is_refused(tmp_path):
    bag_dir = tmp_path / 'rosbag2_dir'
    bag_dir.mkdir()
    part = bag_dir / 'rosbag2_dir_0.mcap'
    part.write_bytes(b'x')
    with pytest.raises(ConfigError, match='a file of the input'):
        refuse_overwriting_inputs({'-o': part}, [bag_dir])
    # a new file beside the recording, other outputs and absent options pass
    refuse_overwriting_inputs({'-o': bag_dir / 'new.mcap', '--json': None}, [bag_dir, None])
    refuse_overwriting_inputs({'-o': tmp_path / 'other.mcap'}, [part])


# ------------------------------------------------------------------ outputs checked first
WRITE_CASES = {
    'allan --plot': (['allan', 'in.mcap', '--json', 'a.json', '--plot', 'ro/a.png'],
                     "cannot write --plot 'ro/a.png': Permission denied"),
    'allan --kalibr-yaml': (['allan', 'in.mcap', '--json', 'a.json', '--kalibr-yaml',
                             'gone/k.yaml'], '--kalibr-yaml directory gone does not exist'),
    'replay --report': (['replay', 'in.mcap', '-o', 'o.mcap', '--report', 'ro/rep'],
                        "cannot write --report 'ro/rep': Permission denied"),
    'replay --report under a file': (['replay', 'in.mcap', '-o', 'o.mcap', '--report',
                                      'sim.csv/rep'], 'sim.csv is not a directory'),
    'diagnose --report': (['diagnose', '--real', 'in.mcap', '--sim', 'link.mcap', '--json',
                           'd.json', '--report', 'ro/rep'],
                          "cannot write --report 'ro/rep': Permission denied"),
    'convert': (['convert', 'sim.csv', '-o', 'ro/x.mcap'],
                "cannot write -o/--output 'ro/x.mcap': Permission denied"),
}


@pytest.mark.parametrize('case', sorted(WRITE_CASES))
def test_an_output_that_cannot_be_written_fails_before_the_others(case, inputs, monkeypatch,
                                                                  capsys):
    """Every output is checked before any work (``fileio.check_writable``): a plot, a
    Kalibr file or a report that cannot be written used to fail after the JSON was written
    (allan) or after the whole replay. ``ro/`` refuses new files (mkstemp patched: the
    suite runs as root, which chmod does not stop)."""
    import errno
    import tempfile

    monkeypatch.chdir(inputs)
    (inputs / 'ro').mkdir()
    real_mkstemp = tempfile.mkstemp

    def mkstemp(*args, dir=None, **kwargs):
        if dir is not None and Path(dir).resolve() == (inputs / 'ro').resolve():
            raise PermissionError(errno.EACCES, 'Permission denied')
        return real_mkstemp(*args, dir=dir, **kwargs)

    monkeypatch.setattr(tempfile, 'mkstemp', mkstemp)
    before = sorted(p.relative_to(inputs) for p in inputs.rglob('*'))
    argv, message = WRITE_CASES[case]
    rc = cli.main(argv)
    err = capsys.readouterr().err
    assert rc == 1, err
    (line,) = [ln for ln in err.splitlines() if ln.startswith('error: ')]
    assert message in line, err
    assert 'Traceback' not in err
    assert sorted(p.relative_to(inputs) for p in inputs.rglob('*')) == before
