"""fogdc tune (issue 12): space checks, a tiny study end to end, resume after a kill, Dask,
best.yaml loaded by replay and by the node."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import yaml

from fog_drift_compensator.cli import main
from fog_drift_compensator.errors import ConfigError
from fog_drift_compensator.tune.space import parse_space

ROOT = Path(__file__).resolve().parents[1]
SPACE = {'forgetting_factor': {'low': 0.999, 'high': 0.9999999, 'log': True},
         'hidden_neurons': {'low': 2, 'high': 8},
         'evidence_shrink': {'choices': [True, False]}}


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    from fog_drift_compensator.commands.demo import simulate_recording, write_fog_bag

    d = tmp_path_factory.mktemp('tune_bags')
    out = []
    for seed in (1, 2, 3):
        p = d / f'sim{seed}.mcap'
        write_fog_bag(p, simulate_recording('thermal_ramp', 60.0, 100.0, seed))
        out.append(str(p))
    return out


def _space(tmp_path, space=SPACE):
    p = tmp_path / 'space.yaml'
    p.write_text(yaml.safe_dump(space))
    return str(p)


@pytest.mark.parametrize('space, msg', [
    ({'forgeting_factor': {'low': 0.9, 'high': 0.99}}, 'did you mean forgetting_factor'),
    ({'forgetting_factor': {'low': 0.9, 'high': 1.5}}, 'leaves the allowed range'),
    ({'forgetting_factor': {'low': 0.99, 'high': 0.9}}, 'must be below high'),
    ({'hidden_neurons': {'low': 2.5, 'high': 8}}, 'must be an integer'),
    ({'activation': {'choices': ['mexican_hat', 'sinc']}}, "'sinc' is not one of"),
    ({'activation': {'low': 1, 'high': 2}}, 'give choices'),
    ({'gain_limit': {'low': -1.0, 'high': 10.0, 'log': True}}, 'allowed range'),
    ({'temperature_rate_tau_s': {'low': 1.0, 'high': 10.0, 'log': 'yes'}}, 'log must be'),
    ({'window_size': {'low': 128}}, 'needs both low and high'),
    ({'window_size': {'choices': [256], 'low': 1}}, 'not both'),
    ({'inputs': {'choices': [['time', 'bogus']]}}, 'distinct values'),
    ({'hidden_neurons': {'lo': 1, 'high': 3}}, 'unknown key'),
    ([1, 2], 'expected a mapping'),
])
def test_bad_space_is_refused(space, msg):
    with pytest.raises(ConfigError, match=msg):
        parse_space(space)


def test_node_parameters_and_arrays_are_tunable():
    dims = parse_space({'gap_factor': {'low': 2.0, 'high': 10.0},
                        'inputs': {'choices': [['time'], ['time', 'temperature']]}})
    assert dims[0].type == 'double' and dims[1].choices == ('time', 'time,temperature')


def test_bad_space_cli_error(tmp_path, bags, capsys):
    sp = _space(tmp_path, {'no_such_parameter': {'low': 1, 'high': 2}})
    rc = main(['tune', bags[0], '--space', sp, '--out', str(tmp_path / 'b.yaml')])
    assert rc == 1
    err = capsys.readouterr().err
    assert "error: space: 'no_such_parameter' is not a node parameter" in err
    assert not (tmp_path / 'b.yaml').exists()


def test_truth_metric_without_truth_is_an_error(tmp_path):
    from fog_drift_compensator.tune.metrics import score

    with pytest.raises(ConfigError, match='needs /truth'):
        score({'input_bag': 'x'}, {}, None, ['drift_rms'])


def test_tiny_study_end_to_end(tmp_path, bags, capsys):
    from fog_drift_compensator.replay import load_params

    base = tmp_path / 'base.yaml'
    base.write_text('fog_drift_compensator:\n  ros__parameters:\n    gap_factor: 6.0\n'
                    '    sensor_grade: auto\n')
    out = tmp_path / 'best.yaml'
    rc = main(['tune', bags[0], bags[1], '--holdout', bags[2], '--space', _space(tmp_path),
               '--out', str(out), '--trials', '4', '--metric', 'drift_rms',
               '--metric', 'heading_end', '--params', str(base), '--report',
               str(tmp_path / 'rep'), '--seed', '3'])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert 'trial 4 of 4' in cap.err and 'best so far' in cap.err
    assert '| holdout |' in cap.out
    assert (tmp_path / 'best.yaml.journal').exists()
    body = yaml.safe_load(out.read_text())['fog_drift_compensator']['ros__parameters']
    assert set(body) == set(SPACE) | {'gap_factor', 'sensor_grade'}
    assert body['gap_factor'] == 6.0 and isinstance(body['gap_factor'], float)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        pf = load_params(out)
    assert pf.unknown == ()
    assert pf.config.forgetting_factor == body['forgetting_factor']
    assert pf.config.hidden_neurons == body['hidden_neurons']
    assert pf.node_value('gap_factor') == 6.0
    rep = tmp_path / 'rep'
    for f in ('index.md', 'trials.csv', 'compare.csv', 'history.png', 'pareto.png'):
        assert (rep / f).stat().st_size > 0, f
    md = (rep / 'index.md').read_text()
    assert 'holdout' in md and 'never used to choose' in md
    # the CSV columns carry their units, as the JSON keys do
    trials_head = (rep / 'trials.csv').read_text().splitlines()[0].split(',')
    assert trials_head[:4] == ['trial', 'state', 'drift_rms_dph', 'heading_end_deg']
    compare_head = (rep / 'compare.csv').read_text().splitlines()[0].split(',')
    assert compare_head == ['set', 'bag', 'drift_rms_dph_default', 'drift_rms_dph_tuned',
                            'heading_end_deg_default', 'heading_end_deg_tuned', 'error']
    # same study again: nothing left to do, same best
    rc = main(['tune', bags[0], bags[1], '--space', _space(tmp_path), '--out', str(out),
               '--trials', '4', '--metric', 'drift_rms', '--metric', 'heading_end',
               '--params', str(base)])
    assert rc == 0
    err = capsys.readouterr().err
    assert '4 trial(s) already done' in err
    assert 'best: trial ' in err and '(drift_rms ' in err  # the values, also when resumed
    # another metric on the same study is refused
    rc = main(['tune', bags[0], '--space', _space(tmp_path), '--out', str(out),
               '--trials', '5'])
    assert rc == 1
    assert 'was run with --metric drift_rms heading_end' in capsys.readouterr().err


def test_no_truth_metric_scores_a_bag(bags, tmp_path):
    import math

    from fog_drift_compensator.commands.demo import simulate_recording, write_fog_bag
    from fog_drift_compensator.tune.metrics import evaluate_bag

    # thermal_ramp is static throughout: no rest phase starts after the first third
    assert math.isnan(evaluate_bag(bags[0], {}, ['rest_rate'])['rest_rate'])
    p = tmp_path / 'vehicle.mcap'
    write_fog_bag(p, simulate_recording('vehicle', 300.0, 100.0, 1))
    v = evaluate_bag(str(p), {}, ['rest_rate', 'allan_100s'])
    assert math.isfinite(v['allan_100s']) and v['allan_100s'] > 0
    # stops of the vehicle: the score includes the Earth rate (latitude_deg unset)
    assert 1.0 < v['rest_rate'] < 100.0


def _completed(journal: Path, study: str) -> int:
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    from optuna.trial import TrialState

    if not journal.exists():
        return 0
    try:
        st = optuna.load_study(study_name=study,
                               storage=JournalStorage(JournalFileBackend(str(journal))))
    except KeyError:
        return 0
    return sum(t.state == TrialState.COMPLETE for t in st.get_trials(deepcopy=False))


def _wait_for_trials(proc, k: int) -> str:
    """Read the run's stderr until it reports trial k (the journal is not polled: a
    second process taking the journal's lock would race with the run)."""
    seen = ''
    while f'trial {k} of' not in seen:
        line = proc.stderr.readline()
        assert line, f'run ended before trial {k}: {seen}'
        seen += line
    return seen


def test_killed_run_resumes_from_its_journal(tmp_path):
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    from optuna.trial import TrialState

    from fog_drift_compensator.commands.demo import simulate_recording, write_fog_bag

    bag = tmp_path / 'long.mcap'  # long enough that the run is killed half way
    write_fog_bag(bag, simulate_recording('vehicle', 600.0, 100.0, 4))
    out = tmp_path / 'best.yaml'
    journal = tmp_path / 'best.yaml.journal'
    n = 16
    cmd = [sys.executable, '-m', 'fog_drift_compensator.cli', 'tune', str(bag), '--space',
           _space(tmp_path), '--out', str(out), '--trials', str(n), '--study', 'resume-me']
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        _wait_for_trials(proc, 2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
    first = _completed(journal, 'resume-me')
    assert 2 <= first < n
    assert not out.exists()  # killed before the end: nothing written yet
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f'{first}' in r.stderr and 'already done' in r.stderr
    st = optuna.load_study(study_name='resume-me',
                           storage=JournalStorage(JournalFileBackend(str(journal))))
    trials = st.get_trials(deepcopy=False)
    counted = [t for t in trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)
               or (t.state == TrialState.FAIL and 'queued again' not in
                   t.user_attrs.get('why', ''))]
    assert len(counted) == n
    assert not [t for t in trials if t.state == TrialState.RUNNING]
    assert out.exists()


def test_study_through_a_dask_local_cluster(tmp_path, bags):
    distributed = pytest.importorskip('distributed')
    from fog_drift_compensator.tune.study import TuneOptions, run_tune

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address='127.0.0.1:0') as cluster:
        rc = run_tune(TuneOptions(
            bags=bags[:2], space=_space(tmp_path), out=str(tmp_path / 'best.yaml'),
            trials=3, scheduler=cluster.scheduler_address, jobs=2))
    assert rc == 0
    assert (tmp_path / 'best.yaml').exists()
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    st = optuna.load_study(study_name='fogdc-tune', storage=JournalStorage(
        JournalFileBackend(str(tmp_path / 'best.yaml.journal'))))
    done = [t for t in st.trials if t.state.name == 'COMPLETE']
    assert len(done) == 3
    assert all(set(t.user_attrs['per_bag']) == set(bags[:2]) for t in done)


@pytest.mark.ros
@pytest.mark.filterwarnings('ignore:module .sre_(parse|constants). is deprecated')
def test_node_starts_with_best_yaml(tmp_path, bags, ros_env, monkeypatch):
    rclpy = pytest.importorskip('rclpy')
    from rclpy.context import Context

    from fog_drift_compensator.ros.node import FogDriftCompensatorNode

    monkeypatch.setenv('ROS_DOMAIN_ID', '167')
    out = tmp_path / 'best.yaml'
    space = {**SPACE, 'gap_factor': {'low': 2.0, 'high': 8.0},
             'input_support': {'choices': ['clamp', 'extrapolate']}}
    assert main(['tune', bags[0], '--space', _space(tmp_path, space), '--out', str(out),
                 '--trials', '2']) == 0
    body = yaml.safe_load(out.read_text())['fog_drift_compensator']['ros__parameters']
    ctx = Context()
    rclpy.init(args=['test', '--ros-args', '--params-file', str(out)], context=ctx)
    try:
        node = FogDriftCompensatorNode(context=ctx)
        try:
            for k, v in body.items():
                assert node.get_parameter(k).value == v, k
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('jobs', ['1', '2'])
def test_ctrl_c_writes_the_best_so_far(tmp_path, jobs):
    from fog_drift_compensator.commands.demo import simulate_recording, write_fog_bag

    bag = tmp_path / 'long.mcap'
    write_fog_bag(bag, simulate_recording('vehicle', 600.0, 100.0, 5))
    out = tmp_path / 'best.yaml'
    cmd = [sys.executable, '-m', 'fog_drift_compensator.cli', 'tune', str(bag), '--space',
           _space(tmp_path), '--out', str(out), '--trials', '40', '--jobs', jobs]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        head = _wait_for_trials(proc, 2)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
        _, err = proc.communicate(timeout=120)
        err = head + err
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert 'interrupted' in err and 'best: trial' in err
    body = yaml.safe_load(out.read_text())['fog_drift_compensator']['ros__parameters']
    assert set(body) == set(SPACE)


def test_sqlalchemy_storage_url(tmp_path, bags, capsys):
    url = f'sqlite:///{tmp_path / "study.db"}'
    args = ['tune', bags[0], '--space', _space(tmp_path), '--out', str(tmp_path / 'b.yaml'),
            '--storage', url, '--study', 'shared']
    assert main(args + ['--trials', '2']) == 0
    assert main(args + ['--trials', '3']) == 0  # the same study, one more trial
    assert '2 trial(s) already done' in capsys.readouterr().err
    assert not (tmp_path / 'b.yaml.journal').exists()
    import optuna

    st = optuna.load_study(study_name='shared', storage=url)
    assert sum(t.state.name == 'COMPLETE' for t in st.trials) == 3


def test_truth_metric_on_a_bag_without_truth_stops_at_once(tmp_path, capsys):
    import numpy as np

    from fog_drift_compensator.commands.demo import simulate_recording
    from fog_drift_compensator.io.types import ImuArrays
    from fog_drift_compensator.io.writer import McapWriter

    rec = simulate_recording('static', 30.0, 100.0, 7)
    bag = tmp_path / 'no_truth.mcap'
    st = np.round((rec['t_s'] + 1.7e9) * 1e9).astype(np.int64)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (st.size, 1))
    with McapWriter(bag) as w:
        w.write_imu('/imu/data_raw', ImuArrays(st, q, rec['gyro_radps'], rec['accel_mps2']))
    rc = main(['tune', str(bag), '--space', _space(tmp_path), '--out',
               str(tmp_path / 'b.yaml'), '--trials', '20'])
    err = capsys.readouterr().err
    assert rc == 1
    assert 'needs /truth/drift or /truth/angular_velocity' in err
    assert 'trial 2 of 20' not in err
    # the study it could not run is not left behind: the same --out with a no-truth
    # metric starts afresh instead of refusing 'was run with --metric drift_rms'
    rc = main(['tune', str(bag), '--space', _space(tmp_path), '--out',
               str(tmp_path / 'b.yaml'), '--trials', '1', '--metric', 'allan_100s'])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert 'was run with' not in err


def test_scores_leave_out_axes_without_a_gyro():
    """A single-axis unit (x, y constant 0): the report's null axes are left out of
    drift_rms and allan_100s, the constant axes out of rest_rate (was: NaN, every trial
    failed with 'a metric is undefined on every bag')."""
    import numpy as np

    from fog_drift_compensator.config import CompensatorConfig
    from fog_drift_compensator.tune.metrics import score

    rep = {'drift_rms_error_dph': {'corrected': [None, None, 2.0]},
           'allan': {'tau_s': [10.0, 100.0], 'corrected_adev_dph': [[None, None, 5.0],
                                                                    [None, None, 3.0]]}}
    n = 6000
    rng = np.random.default_rng(0)
    gyro = np.zeros((n, 3))
    gyro[:, 2] = 1e-4 + 1e-6 * rng.standard_normal(n)
    gyro[:n // 2, 2] += 0.01 * np.sin(np.arange(n // 2) / 50.0)  # motion, then rest
    corr = gyro.copy()
    corr[:, 2] -= 1e-4
    series = {'stamp_ns': np.arange(n, dtype=np.int64) * 10_000_000,
              'gyro_radps': gyro, 'corrected_radps': corr}
    cfg = CompensatorConfig(window_lag=32, window_hop=16)
    out = score(rep, series, cfg, ['drift_rms', 'allan_100s', 'rest_rate'])
    assert out['drift_rms'] == pytest.approx(2.0)
    assert out['allan_100s'] == pytest.approx(3.0)
    assert np.isfinite(out['rest_rate']) and out['rest_rate'] < 1.0


def test_replay_warnings_of_each_bag_printed_once(tmp_path, bags, capsys):
    """What fogdc replay would warn about a tuning bag (here a FOG without latitude_deg,
    whose Earth rate every trial learns as drift) is printed once per bag, not hidden and
    not repeated per trial."""
    rc = main(['tune', bags[0], bags[1], '--space', _space(tmp_path), '--out',
               str(tmp_path / 'best.yaml'), '--trials', '3', '--seed', '1'])
    err = capsys.readouterr().err
    assert rc == 0, err
    for bag in bags[:2]:
        lines = [ln for ln in err.splitlines()
                 if ln.startswith(f'warning: {Path(bag).name}: FOG-grade sensor')]
        assert len(lines) == 1, err


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), err
    assert 'Traceback' not in err and '[Errno' not in err, err
    return lines[0]


@pytest.mark.parametrize('where', ['tuning', 'holdout', 'imu_topic'])
def test_a_bad_bag_is_refused_before_any_trial(tmp_path, bags, capsys, where):
    """A file that is not a bag, in the tuning set or the holdout, or a bag without the Imu
    topic: one error line before any trial (was: every trial failed with the name doubled,
    'no trial completed', and the journal left behind for the next run to resume)."""
    csv = tmp_path / 'white.csv'
    csv.write_text('t,gx,gy,gz\n0,0,0,0\n')
    out = tmp_path / 'new' / 'b.yaml'
    args = ['tune', bags[0], '--space', _space(tmp_path), '--out', str(out), '--trials', '3']
    if where == 'tuning':
        args[1] = str(csv)
    elif where == 'holdout':
        args += ['--holdout', str(csv)]
    else:
        base = tmp_path / 'base.yaml'
        base.write_text('fog_drift_compensator:\n  ros__parameters:\n    imu_topic: /nope\n')
        args += ['--params', str(base)]
    rc = main(args)
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 1
    if where == 'imu_topic':
        assert f"error: {bags[0]}: no Imu topic '/nope'" in line, line
    else:
        assert line.startswith(f"error: {csv}: unrecognised bag format '.csv'"), line
        assert line.count('white.csv') == 1, line
    assert not (tmp_path / 'new').exists()  # no journal, no directory


def test_a_run_where_no_trial_completes_leaves_nothing(tmp_path, bags, capsys):
    """Every sampled set refused (window_size below window_lag + window_hop + the filter):
    'no trial completed', and neither the journal nor the directory it made is left for
    a later run to resume."""
    out = tmp_path / 'new' / 'b.yaml'
    sp = _space(tmp_path, {'window_size': {'choices': [16]}})
    rc = main(['tune', bags[0], '--space', sp, '--out', str(out), '--trials', '2'])
    err = capsys.readouterr().err
    assert rc == 1
    assert 'trial 2 of 2: pruned: refused' in err
    assert err.strip().splitlines()[-1].startswith('error: no trial completed'), err
    assert not (tmp_path / 'new').exists()


@pytest.fixture
def unwritable_dir(tmp_path):
    """A directory nothing can be created in: chattr +i as root (chmod does not stop root),
    else mode 0555."""
    d = tmp_path / 'ro'
    d.mkdir()
    if os.geteuid() == 0:
        r = subprocess.run(['chattr', '+i', str(d)], capture_output=True)
        if r.returncode != 0:
            pytest.skip(f'chattr +i not possible here: {r.stderr.decode().strip()}')
        try:
            yield d
        finally:
            subprocess.run(['chattr', '-i', str(d)], check=True)
    else:
        d.chmod(0o555)
        try:
            yield d
        finally:
            d.chmod(0o755)


@pytest.mark.parametrize('which', ['--out', '--report', '--report below', '--storage'])
def test_unwritable_output_is_refused_before_any_trial(tmp_path, bags, capsys,
                                                       unwritable_dir, which):
    """An output that cannot be written fails before any trial with one line naming the
    option, the path and the reason (was: all trials run, best.yaml written, then
    'error: [Errno 1] Operation not permitted: ...'); nothing is left behind."""
    out = tmp_path / 'new' / 'best.yaml'
    bad = {'--out': unwritable_dir / 'best.yaml', '--report': unwritable_dir / 'rep',
           '--report below': unwritable_dir / 'a' / 'rep',
           '--storage': unwritable_dir / 'j.journal'}[which]
    args = ['tune', bags[0], '--space', _space(tmp_path), '--trials', '1']
    if which == '--out':
        args += ['--out', str(bad)]
    else:
        args += ['--out', str(out), which.split()[0], str(bad)]
    rc = main(args)
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 1
    assert which.split()[0] in line and str(unwritable_dir) in line, line
    assert 'not permitted' in line or 'Permission denied' in line, line
    assert not (tmp_path / 'new').exists()
    assert not list(unwritable_dir.iterdir())


def _header(text: str) -> str:
    """The comment header of a best.yaml as one line."""
    return ' '.join(ln[2:] for ln in text.splitlines() if ln.startswith('# '))


def test_no_trial_beats_the_defaults_keeps_them(tmp_path, bags, capsys):
    """bias_state off scores worse than the defaults on these bags: best.yaml keeps the
    defaults and says so in its header, with a warning line and in the report (was: the
    worse values written as 'Tuned: ...')."""
    from fog_drift_compensator.replay import load_params

    out = tmp_path / 'best.yaml'
    sp = _space(tmp_path, {'bias_state': {'choices': ['off']},
                           'hidden_neurons': {'low': 2, 'high': 8}})
    rc = main(['tune', bags[0], '--space', sp, '--out', str(out), '--trials', '2',
               '--seed', '1', '--report', str(tmp_path / 'rep')])
    err = capsys.readouterr().err
    assert rc == 0, err
    base = [ln for ln in err.splitlines() if ln.startswith('the defaults on the tuning bags')]
    assert len(base) == 1, err
    warn = [ln for ln in err.splitlines() if ln.startswith('warning: no trial beat')]
    assert warn == [f'warning: no trial beat the defaults on the tuning bags: {out} holds '
                    'the defaults, not tuned values'], err
    text = out.read_text()
    head = _header(text)
    assert 'so this file holds the defaults, not tuned values' in head, head
    assert 'Tuned:' not in head
    body = yaml.safe_load(text)['fog_drift_compensator']['ros__parameters']
    assert body == {'bias_state': 'level', 'hidden_neurons': 6}
    assert load_params(out).config.bias_state == 'level'
    md = (tmp_path / 'rep' / 'index.md').read_text()
    assert '**No trial beat the defaults**' in md and '(not written)' in md


def test_values_that_beat_the_defaults_are_written(tmp_path, bags, capsys):
    """evidence_shrink false scores better than the defaults on this bag: written as tuned,
    the defaults' score beside the trial's in the header, no warning."""
    out = tmp_path / 'best.yaml'
    sp = _space(tmp_path, {'evidence_shrink': {'choices': [False]}})
    rc = main(['tune', bags[0], '--space', sp, '--out', str(out), '--trials', '1'])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert 'no trial beat' not in err
    text = out.read_text()
    head = _header(text)
    assert '(the defaults: drift_rms ' in head and 'Tuned: evidence_shrink' in head, head
    body = yaml.safe_load(text)['fog_drift_compensator']['ros__parameters']
    assert body == {'evidence_shrink': False}


def _study(values):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    st = optuna.create_study(directions=['minimize'] * len(values[0]))
    dist = {'hidden_neurons': optuna.distributions.IntDistribution(2, 12),
            'gain_limit': optuna.distributions.FloatDistribution(1.0, 100.0, log=True)}
    for k, v in enumerate(values):
        st.add_trial(optuna.trial.create_trial(
            params={'hidden_neurons': 2 + k, 'gain_limit': 1.0 + 3 * k}, distributions=dist,
            values=list(v)))
    return st


def test_importance_only_beyond_numerical_noise():
    """Scores equal to the last bits (hidden_neurons 2 vs 9 on a bag at rest): no
    importance, the reason instead (was: gain_limit credited with 0.64 from float noise);
    scores that differ get Optuna's importances."""
    from fog_drift_compensator.tune.report import importance_or_why

    same = _study([(8.734485198224077,), (8.734485198224075,), (8.734485198224077,),
                   (8.73448519822408,)])
    imp, why = importance_or_why(same, ['drift_rms'])
    assert imp == {}
    assert 'all 4 completed trials scored drift_rms 8.73449 deg/h' in why
    assert 'numerical noise' in why
    imp, why = importance_or_why(_study([(3.0,), (1.0,), (2.0,), (5.0,)]), ['drift_rms'])
    assert why == '' and set(imp) == {'hidden_neurons', 'gain_limit'}


def test_identical_scores_give_no_importance_plot(tmp_path, bags, capsys):
    """The network's parameters do not change the output on these bags (see the next test):
    the report has no importance.png (an older one is removed) and says why, stderr warns."""
    rep = tmp_path / 'rep'
    rep.mkdir()
    (rep / 'importance.png').write_bytes(b'of an earlier run')
    sp = _space(tmp_path, {'hidden_neurons': {'low': 2, 'high': 8},
                           'forgetting_factor': {'low': 0.999, 'high': 0.99999}})
    rc = main(['tune', bags[0], '--space', sp, '--out', str(tmp_path / 'b.yaml'),
               '--trials', '3', '--seed', '1', '--report', str(rep)])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert 'warning: all 3 completed trials scored the same drift_rms' in err
    assert not (rep / 'importance.png').exists()
    md = (rep / 'index.md').read_text()
    assert 'Parameter importance: not computed: all 3 completed trials' in md
    assert '![importance]' not in md


def test_every_sampled_parameter_reaches_the_trial_config(tmp_path, bags, monkeypatch):
    """Each parameter of config/tune/space.yaml (and a node parameter, a string array)
    sampled by a trial is the value of the configuration the trial's replay runs with:
    identical scores come from the bags, not from a parameter left out."""
    import optuna

    import fog_drift_compensator.replay as replay
    from fog_drift_compensator.tune.metrics import evaluate_bag_with_warnings
    from fog_drift_compensator.tune.space import load_space, suggest

    dims = load_space(ROOT / 'config' / 'tune' / 'space.yaml') + parse_space(
        {'gap_factor': {'low': 2.0, 'high': 8.0},
         'inputs': {'choices': [['time'], ['time', 'temperature']]}})
    seen = []

    class Stop(Exception):
        pass

    def fake_replay(bag, out, params=None, **kw):
        seen.append(params)
        raise Stop

    monkeypatch.setattr(replay, 'replay_bag', fake_replay)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=5))
    for _ in range(4):
        values = suggest(study.ask(), dims)
        with pytest.raises(Stop):
            evaluate_bag_with_warnings(bags[0], values, ['drift_rms'])
        pf = seen[-1]
        for k, v in values.items():
            got = pf.node_value(k) if k == 'gap_factor' else getattr(pf.config, k)
            assert (list(got) if isinstance(got, tuple) else got) == v, k


def test_history_plot_has_units_and_integer_trial_ticks():
    """history.png: each metric's unit on its y axis, an x label inside the figure, ticks on
    whole trial numbers (was: 'drift_rms', the x label cut off, ticks at 0.25, 0.5...)."""
    from fog_drift_compensator.tune.report import history_fig

    fig = history_fig(_study([(3.0, 1.0), (1.0, 2.0), (2.0, 0.5)]),
                      ['drift_rms', 'heading_end'], [2.5, 1.5])
    try:
        top, bottom = fig.axes
        assert top.get_ylabel() == 'drift_rms (deg/h)'
        assert bottom.get_ylabel() == 'heading_end (deg)'
        assert bottom.get_xlabel() == 'trial number'
        fig.canvas.draw()
        box = bottom.xaxis.label.get_window_extent()
        assert box.y0 >= 0 and box.x0 >= 0  # drawn inside the figure
        lo, hi = bottom.get_xlim()
        ticks = [t for t in bottom.get_xticks() if lo <= t <= hi]
        assert ticks and all(float(t).is_integer() for t in ticks), ticks
        assert any(ln.get_label() == 'base values' for ln in top.get_lines())
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


@pytest.mark.parametrize('text, msg', [
    ('a: [1\n', "invalid YAML at line 2, column 1: expected ',' or ']', but got "
                "'<stream end>' (while parsing a flow sequence at line 1, column 4)"),
    ('hidden_neurons: {low: 2, high: 8}\n\tx: 1\n', 'invalid YAML at line 2, column 1: '),
])
def test_broken_space_yaml_is_one_error_line(tmp_path, bags, capsys, text, msg):
    """A YAML fault in SPACE.yaml is one error line with its line and column (was: the
    parser's eight lines with their caret block)."""
    sp = tmp_path / 'space.yaml'
    sp.write_text(text)
    rc = main(['tune', bags[0], '--space', str(sp), '--out', str(tmp_path / 'b.yaml')])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 1
    assert line.startswith(f"error: space file '{sp}': {msg}"), line


def test_broken_params_yaml_and_binary_space_are_one_error_line(tmp_path, bags, capsys):
    base = tmp_path / 'base.yaml'
    base.write_text('fog_drift_compensator:\n  ros__parameters:\n    gap_factor: [6\n')
    rc = main(['tune', bags[0], '--space', _space(tmp_path), '--out',
               str(tmp_path / 'b.yaml'), '--params', str(base)])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 1 and line.startswith(f"error: parameter file '{base}': invalid YAML at "
                                       'line 4, column 1: '), line
    rc = main(['tune', bags[0], '--space', bags[1], '--out', str(tmp_path / 'b.yaml')])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 1 and line == f"error: space file '{bags[1]}' is not UTF-8 text (byte 0)"


@pytest.mark.ros
@pytest.mark.filterwarnings('ignore:module .sre_(parse|constants). is deprecated')
def test_best_yaml_strings_quoted_for_rcl(tmp_path, ros_env):
    """tune's parameter file quotes every string: rcl reads a bare y (or n, on, off) as a
    bool, and the node refused a file with axes [y] ("Sequence should be of same type")."""
    rclpy = pytest.importorskip('rclpy')
    from rclpy.context import Context

    from fog_drift_compensator.ros.node import FogDriftCompensatorNode
    from fog_drift_compensator.tune.study import node_yaml

    out = tmp_path / 'best.yaml'
    out.write_text(node_yaml({'axes': ['y'], 'training_mode': 'auto'}, 'test'))
    assert "- 'y'" in out.read_text()
    ctx = Context()
    rclpy.init(args=['test', '--ros-args', '--params-file', str(out)], context=ctx)
    try:
        node = FogDriftCompensatorNode(context=ctx)
        try:
            assert node.get_parameter('axes').value == ['y']
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
